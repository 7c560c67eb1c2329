"""Scaling and quantization between SI joint values and CiA 402 wire units: the only place they happen.

Built from a drive configuration. Positions go to 0x6064 counts (INTEGER32), velocities to 0x606C
velocity units (INTEGER32), torques to 0x6071 per mille of the rated torque (INTEGER16), each
rounded to the nearest integer (ties to even, as np.rint) and saturated to its type. The same
functions run in the virtual drive, in the bus master and in the direct loop's codec option, so a
lockstep run over the bus and the direct loop see bit-identical numbers.

Plain Python floats and ints per joint, not numpy: for a handful of joints numpy's per-call cost
was most of the codec's time in the 1 kHz loop (three calls per period on each side), and Python's
round() is the same round-half-to-even, its float arithmetic the same IEEE double arithmetic."""

from __future__ import annotations

import math
from operator import truediv
from collections.abc import Sequence

import numpy as np

from bridge.cia402.config import JointDrive

INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1
INT16_MIN, INT16_MAX = -(2**15), 2**15 - 1


def _to_int(value: float, low: int, high: int) -> int:
    """Nearest integer (ties to even), saturated to [low, high]; NaN raises ValueError."""
    if value >= high:
        return high
    if value <= low:
        return low
    return round(value)


def _to_int32s(values: list[float], scales: list[float]) -> list[int]:
    """_to_int(x * scale) within INTEGER32 per value: a loop, not a comprehension (in Python 3.11 a
    comprehension is a function call of its own, a good part of the cost for a few joints)."""
    out = []
    for x, scale in zip(values, scales):
        v = x * scale
        out.append(INT32_MAX if v >= INT32_MAX else INT32_MIN if v <= INT32_MIN else round(v))
    return out


def _floats(values) -> list[float]:
    return values.tolist() if isinstance(values, np.ndarray) else [float(v) for v in values]


class Cia402Codec:
    """Per joint: rad <-> counts, rad/s <-> velocity units, N m (joint side) <-> per mille.

    torque_limit_nm (per joint, optional) lowers the drives' max torque 0x6072 to the largest per-mille
    value within it; the clamp to max torque is the drive's (limit_torque)."""

    def __init__(self, joints: Sequence[JointDrive], torque_limit_nm: Sequence[float] = ()):
        self.n_joints = len(joints)
        self._position_scale = [j.direction * j.counts_per_rad for j in joints]  # counts per rad
        self._velocity_scale = [j.direction * j.velocity_units_per_rad_s for j in joints]  # units per rad/s
        # per mille per joint N m: 1000 / (rated motor torque x gear ratio), signed by the direction
        self._torque_scale = [j.direction * 1000.0 / j.rated_joint_torque_nm for j in joints]
        max_permille = [j.max_torque_permille for j in joints]
        if len(torque_limit_nm):
            if len(torque_limit_nm) != self.n_joints:
                raise ValueError(f"torque_limit_nm has {len(torque_limit_nm)} values for {self.n_joints} joints")
            max_permille = [min(m, math.floor(limit * abs(scale)))
                            for m, limit, scale in zip(max_permille, torque_limit_nm, self._torque_scale)]
            if min(max_permille) < 1:
                raise ValueError(f"torque limit {list(torque_limit_nm)} N m is below one per mille of rated torque")
        self.max_torque_permille = np.array(max_permille, dtype=np.int64)  # 0x6072 to configure
        self._max_permille = [int(m) for m in max_permille]  # the same, as ints for the per-period clamp

    @property
    def torque_limit_nm(self) -> np.ndarray:
        return self.max_torque_permille / np.abs(self._torque_scale)

    # --- drive -> master ----------------------------------------------------------------------
    def state_to_wire(self, q, qdot) -> tuple[list[int], list[int]]:
        """(0x6064 counts, 0x606C units) per joint, within INTEGER32."""
        return _to_int32s(_floats(q), self._position_scale), _to_int32s(_floats(qdot), self._velocity_scale)

    def state_from_wire(self, counts, units) -> tuple[np.ndarray, np.ndarray]:
        """(q in rad, qdot in rad/s) from wire integers."""
        q = np.array(list(map(truediv, counts, self._position_scale)))
        qdot = np.array(list(map(truediv, units, self._velocity_scale)))
        return q, qdot

    def quantize_state(self, q, qdot) -> tuple[np.ndarray, np.ndarray]:
        """What the master decodes from what the drive encodes."""
        return self.state_from_wire(*self.state_to_wire(q, qdot))

    # --- master -> drive ----------------------------------------------------------------------
    def torque_to_wire(self, tau_nm) -> list[int]:
        """0x6071 per mille per joint (within INTEGER16) from finite joint torques (N m)."""
        return [_to_int(x * s, INT16_MIN, INT16_MAX) for x, s in zip(_floats(tau_nm), self._torque_scale)]

    def command_to_wire(self, tau_nm: list[float]) -> tuple[list[int], bool]:
        """limit_torque(torque_to_wire(tau_nm)) in one pass, the master's per-period encoding: (0x6071 per
        mille per joint, whether any was clamped to max torque). tau_nm: finite floats, a list."""
        wire, clamped = [], False
        for x, s, m in zip(tau_nm, self._torque_scale, self._max_permille):
            w = INT16_MAX if (v := x * s) >= INT16_MAX else INT16_MIN if v <= INT16_MIN else round(v)
            if w > m:
                w, clamped = m, True
            elif w < -m:
                w, clamped = -m, True
            wire.append(w)
        return wire, clamped

    def limit_torque(self, permille) -> tuple[list[int], list[bool]]:
        """The drive's clamp to max torque 0x6072: (limited per mille, which joints were clamped)."""
        limited = [min(max(int(w), -m), m) for w, m in zip(permille, self._max_permille)]
        return limited, [a != int(b) for a, b in zip(limited, permille)]

    def torque_from_wire(self, permille) -> np.ndarray:
        """Joint torques (N m) from per mille (integers)."""
        return np.array(list(map(truediv, permille, self._torque_scale)))
