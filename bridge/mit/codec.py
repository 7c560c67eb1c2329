"""The MIT-mode wire format (the mini-cheetah actuator's, as CubeMars AK, T-Motor, MyActuator, Robstride
and DAMIAO drives speak it in MIT mode) and its quantization: the only place scaling happens.

Command, 8 bytes to the drive's CAN id, big-endian bit fields: position 16 bit, velocity 12, kp 12,
kd 12, feed-forward torque 12. Reply, 6 bytes on the master's id: the drive's id, position 16,
velocity 12, torque 12. Every field is linear between the model's limits as the firmware's
float_to_uint / uint_to_float: x is clamped to [x_min, x_max], then
int((x - x_min) * (2^bits - 1) / span) (truncated, not rounded), and back i * span / (2^bits - 1) + x_min.
So zero is not on the grid of a symmetric field: a zero torque command decodes to -T_MAX / 4095.
Computed here in double precision; the firmwares use float32 (an integer can differ by one where
the product lands within float32 rounding of a whole number).

Special frames on the command id: FF x7 then FC (enter motor mode), FD (exit), FE (set zero).

Plain Python per joint, as bridge.cia402.codec: for two joints numpy's call cost dominates."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from bridge.mit.config import MitJoint

ENTER_MOTOR_MODE = bytes([0xFF] * 7 + [0xFC])
EXIT_MOTOR_MODE = bytes([0xFF] * 7 + [0xFD])
SET_ZERO = bytes([0xFF] * 7 + [0xFE])
SPECIAL = {ENTER_MOTOR_MODE: "enter", EXIT_MOTOR_MODE: "exit", SET_ZERO: "zero"}
COMMAND_LENGTH, REPLY_LENGTH = 8, 6
P_BITS, V_BITS, KP_BITS, KD_BITS, T_BITS = 16, 12, 12, 12, 12


def float_to_uint(x: float, x_min: float, x_max: float, bits: int) -> int:
    """The published formula, with the clamp its callers apply first (NaN raises ValueError)."""
    x = min(max(x, x_min), x_max)
    return int((x - x_min) * float((1 << bits) - 1) / (x_max - x_min))


def uint_to_float(i: int, x_min: float, x_max: float, bits: int) -> float:
    return i * (x_max - x_min) / float((1 << bits) - 1) + x_min


def pack_command(p: int, v: int, kp: int, kd: int, t: int) -> bytes:
    return bytes((p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (kp >> 8), kp & 0xFF, kd >> 4,
                  ((kd & 0xF) << 4) | (t >> 8), t & 0xFF))


def unpack_command(data) -> tuple[int, int, int, int, int]:
    d = data
    return ((d[0] << 8) | d[1], (d[2] << 4) | (d[3] >> 4), ((d[3] & 0xF) << 8) | d[4], (d[5] << 4) | (d[6] >> 4),
            ((d[6] & 0xF) << 8) | d[7])


def pack_reply(drive_id: int, p: int, v: int, t: int) -> bytes:
    return bytes((drive_id, p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (t >> 8), t & 0xFF))


def unpack_reply(data) -> tuple[int, int, int, int]:
    """(drive id, position, velocity, torque) integers."""
    d = data
    return d[0], (d[1] << 8) | d[2], (d[3] << 4) | (d[4] >> 4), ((d[4] & 0xF) << 8) | d[5]


def cycle_frame_lengths(n_joints: int) -> list[int]:
    """Data bytes of one period's frames: a command and a reply per joint."""
    return [COMMAND_LENGTH] * n_joints + [REPLY_LENGTH] * n_joints


def _floats(values) -> list[float]:
    return values.tolist() if isinstance(values, np.ndarray) else [float(v) for v in values]


class MitCodec:
    """Per joint: joint rad, rad/s and N m <-> the drive's field integers (direction included).

    torque_limit_nm (per joint, optional): the master's clamp is to the field integers whose decoded
    torque lies within min(limit, T_MAX) (limit_torque); without it, the field's range."""

    def __init__(self, joints: Sequence[MitJoint], torque_limit_nm: Sequence[float] = ()):
        self.n_joints = len(joints)
        self._d = [float(j.direction) for j in joints]
        self._p = [(-j.p_max_rad, j.p_max_rad) for j in joints]
        self._v = [(-j.v_max_rad_s, j.v_max_rad_s) for j in joints]
        self._t = [(-j.t_max_nm, j.t_max_nm) for j in joints]
        if len(torque_limit_nm) and len(torque_limit_nm) != self.n_joints:
            raise ValueError(f"torque_limit_nm has {len(torque_limit_nm)} values for {self.n_joints} joints")
        limits = [min(j.t_max_nm, float(lim)) for j, lim in zip(joints, torque_limit_nm)] if len(torque_limit_nm) \
            else [j.t_max_nm for j in joints]
        self._t_bounds = [self._torque_bounds(j, limit) for j, limit in enumerate(limits)]
        # uint_to_float's operands per joint: (direction, x_max - x_min, 2^bits - 1, x_min)
        self._p_decode = [(d, hi - lo, float((1 << P_BITS) - 1), lo) for d, (lo, hi) in zip(self._d, self._p)]
        self._v_decode = [(d, hi - lo, float((1 << V_BITS) - 1), lo) for d, (lo, hi) in zip(self._d, self._v)]

    def _torque_bounds(self, j: int, limit: float) -> tuple[int, int]:
        """The smallest and largest torque integers that decode within [-limit, limit]."""
        lo, hi = self._t[j]
        top = (1 << T_BITS) - 1
        low = max(0, float_to_uint(-limit, lo, hi, T_BITS) - 1)
        while uint_to_float(low, lo, hi, T_BITS) < -limit:
            low += 1
        high = min(top, float_to_uint(limit, lo, hi, T_BITS) + 1)
        while uint_to_float(high, lo, hi, T_BITS) > limit:
            high -= 1
        if high < low:
            raise ValueError(f"torque limit {limit:g} N m of joint {j + 1} is below one step of its torque field")
        return low, high

    @property
    def torque_limit_nm(self) -> np.ndarray:
        """Per joint, the largest torque the master puts on the wire (N m)."""
        return np.array([min(-self._decode_t(j, low), self._decode_t(j, high))
                         for j, (low, high) in enumerate(self._t_bounds)])

    def _decode_t(self, j: int, i: int) -> float:
        lo, hi = self._t[j]
        return uint_to_float(i, lo, hi, T_BITS)

    # --- drive -> master ----------------------------------------------------------------------
    def state_to_wire(self, q, qdot) -> tuple[list[int], list[int]]:
        """(position, velocity) field integers per joint, saturated to the fields."""
        return ([float_to_uint(d * x, lo, hi, P_BITS) for x, d, (lo, hi) in zip(_floats(q), self._d, self._p)],
                [float_to_uint(d * x, lo, hi, V_BITS) for x, d, (lo, hi) in zip(_floats(qdot), self._d, self._v)])

    def position_from_wire(self, j: int, i: int) -> float:
        lo, hi = self._p[j]
        return self._d[j] * uint_to_float(i, lo, hi, P_BITS)

    def velocity_from_wire(self, j: int, i: int) -> float:
        lo, hi = self._v[j]
        return self._d[j] * uint_to_float(i, lo, hi, V_BITS)

    def positions_from_wire(self, positions) -> list[float]:
        """position_from_wire of every joint (the same operations, the per-joint constants looked up once)."""
        return [d * (i * span / top + lo) for i, (d, span, top, lo) in zip(positions, self._p_decode)]

    def velocities_from_wire(self, velocities) -> list[float]:
        return [d * (i * span / top + lo) for i, (d, span, top, lo) in zip(velocities, self._v_decode)]

    def state_from_wire(self, positions, velocities) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.positions_from_wire(positions)), np.array(self.velocities_from_wire(velocities))

    def quantize_state(self, q, qdot) -> tuple[np.ndarray, np.ndarray]:
        """What the master decodes from what the drives encode."""
        return self.state_from_wire(*self.state_to_wire(q, qdot))

    def position_step(self, j: int) -> float:
        lo, hi = self._p[j]
        return (hi - lo) / ((1 << P_BITS) - 1)

    def velocity_step(self, j: int) -> float:
        lo, hi = self._v[j]
        return (hi - lo) / ((1 << V_BITS) - 1)

    # --- master -> drive ----------------------------------------------------------------------
    def torque_to_wire(self, tau_nm) -> list[int]:
        """Feed-forward torque field integers from finite joint torques (N m), saturated to +-T_MAX."""
        return [float_to_uint(d * x, lo, hi, T_BITS) for x, d, (lo, hi) in zip(_floats(tau_nm), self._d, self._t)]

    def limit_torque(self, wire) -> tuple[list[int], list[bool]]:
        """The master's clamp to the torque limit: (limited integers, which joints were clamped)."""
        limited = [min(max(int(w), low), high) for w, (low, high) in zip(wire, self._t_bounds)]
        return limited, [a != int(b) for a, b in zip(limited, wire)]

    def torque_from_wire(self, wire) -> np.ndarray:
        """Joint torques (N m) the drives apply from torque field integers (kp = kd = 0)."""
        return np.array([d * uint_to_float(int(w), lo, hi, T_BITS) for w, d, (lo, hi) in zip(wire, self._d, self._t)])

    def torque_nm(self, j: int, i: int) -> float:
        lo, hi = self._t[j]
        return self._d[j] * uint_to_float(i, lo, hi, T_BITS)

    def impedance_fields(self, joint: MitJoint) -> tuple[int, int, int, int]:
        """(position target, velocity target, kp, kd) field integers of a joint's command."""
        d, p, v = joint.direction, (-joint.p_max_rad, joint.p_max_rad), (-joint.v_max_rad_s, joint.v_max_rad_s)
        imp = joint.impedance
        if imp is None:  # kp = kd = 0: the targets (0 rad, 0 rad/s) do not act
            return float_to_uint(0.0, *p, P_BITS), float_to_uint(0.0, *v, V_BITS), 0, 0
        return (float_to_uint(d * imp.position_rad, *p, P_BITS), float_to_uint(d * imp.velocity_rad_s, *v, V_BITS),
                float_to_uint(imp.kp, 0.0, joint.kp_max, KP_BITS), float_to_uint(imp.kd, 0.0, joint.kd_max, KD_BITS))
