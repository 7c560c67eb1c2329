"""SI joint values <-> ODrive wire values: float32 motor turns, turns/s and motor N m. The only place
the gear ratio, the direction and float32 rounding happen; the virtual drives, the bus master and
the direct loop's codec option all use it, so a lockstep run and the direct loop see the same numbers.

Wire values are Python floats holding float32 values exactly (struct's "f" rounds to nearest,
as the drive's and the master's C casts do); an estimate beyond float32's range goes to the wire
as an infinity (which the master's plausibility check refuses)."""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence

import numpy as np

from bridge.odrive.config import OdriveJoint

_F32 = struct.Struct("<f")
TWO_PI = 2.0 * math.pi


def f32(value: float) -> float:
    """value rounded to float32 (to nearest), as a Python float; beyond float32's range: +-inf."""
    try:
        return _F32.unpack(_F32.pack(value))[0]
    except OverflowError:
        return math.copysign(math.inf, value)


def f32_at_most(value: float) -> float:
    """The largest float32 not above value (value > 0, finite)."""
    rounded = f32(value)
    return rounded if rounded <= value else float(np.nextafter(np.float32(rounded), np.float32(0)))


def _floats(values) -> list[float]:
    return values.tolist() if isinstance(values, np.ndarray) else [float(v) for v in values]


class OdriveCodec:
    """Per joint: rad <-> motor turns (x direction x gear / 2 pi), N m at the joint <-> N m at the motor.

    torque_limit_nm (per joint, joint side, optional): the scenario's limit; the wire limit is the
    largest float32 motor torque within both it and the drive file's torque_limit_nm."""

    def __init__(self, joints: Sequence[OdriveJoint], torque_limit_nm: Sequence[float] = ()):
        self.n_joints = len(joints)
        self._turns_per_rad = [j.direction * j.gear_ratio / TWO_PI for j in joints]
        self._joint_nm_per_motor_nm = [j.direction * j.gear_ratio for j in joints]
        limits = [f32_at_most(j.torque_limit_nm) for j in joints]
        if len(torque_limit_nm):
            if len(torque_limit_nm) != self.n_joints:
                raise ValueError(f"torque_limit_nm has {len(torque_limit_nm)} values for {self.n_joints} joints")
            for i, (limit_nm, joint) in enumerate(zip(torque_limit_nm, joints)):
                motor = f32_at_most(limit_nm / joint.gear_ratio)
                while motor * joint.gear_ratio > limit_nm:  # the joint torque it gives stays within the limit
                    motor = float(np.nextafter(np.float32(motor), np.float32(0)))
                limits[i] = min(limits[i], motor)
        self.motor_torque_limit_nm = limits  # float32 values, motor side

    @property
    def torque_limit_nm(self) -> np.ndarray:
        """Joint side."""
        return np.abs(np.array(self._joint_nm_per_motor_nm)) * self.motor_torque_limit_nm

    # --- drive -> master ----------------------------------------------------------------------
    def state_to_wire(self, q, qdot) -> tuple[list[float], list[float]]:
        """(Pos_Estimate turns, Vel_Estimate turns/s) per joint, float32."""
        return ([f32(x * s) for x, s in zip(_floats(q), self._turns_per_rad)],
                [f32(x * s) for x, s in zip(_floats(qdot), self._turns_per_rad)])

    def state_from_wire(self, turns, turns_s) -> tuple[np.ndarray, np.ndarray]:
        """(q rad, qdot rad/s) from wire values."""
        return (np.array([x / s for x, s in zip(turns, self._turns_per_rad)]),
                np.array([x / s for x, s in zip(turns_s, self._turns_per_rad)]))

    def quantize_state(self, q, qdot) -> tuple[np.ndarray, np.ndarray]:
        return self.state_from_wire(*self.state_to_wire(q, qdot))

    # --- master -> drive ----------------------------------------------------------------------
    def torque_to_wire(self, tau_nm) -> list[float]:
        """Input_Torque (N m at the motor, float32) per joint from finite joint torques (N m)."""
        return [f32(x / s) for x, s in zip(_floats(tau_nm), self._joint_nm_per_motor_nm)]

    def limit_torque(self, wire) -> tuple[list[float], list[bool]]:
        """The clamp to the torque limit (motor N m): (limited values, which joints were clamped)."""
        limited = [min(max(w, -m), m) for w, m in zip(wire, self.motor_torque_limit_nm)]
        return limited, [a != b for a, b in zip(limited, wire)]

    def torque_from_wire(self, wire) -> np.ndarray:
        """Joint torques (N m) from Input_Torque values."""
        return np.array([w * s for w, s in zip(wire, self._joint_nm_per_motor_nm)])
