"""What the master accepts from a drive's TPDOs: CAN has no authentication, so a forged or corrupted
frame with the right id and length decodes to numbers like any other. Per joint, from the drive
file (bridge.cia402.config.JointDrive; defaults far beyond the paper's runs):

- position actual within [position_min_rad, position_max_rad], velocity actual within
  +- max_velocity_rad_s;
- the position step since the last period served within position_jump_margin_rad of what the
  mean velocity of the two gives over the time between them: |dq - (v_k + v_k-1) / 2 * n dt| (exact
  for a constant acceleration; the margin covers quantization and measurement noise), n the periods
  between them (1 in lockstep; real time may skip periods), the margin n times as wide.

Checked in wire units (counts, velocity units), once per period served. A value that fails stops
the run (the caller raises SafeStop with the text)."""

from __future__ import annotations

from collections.abc import Sequence

from bridge.cia402.config import JointDrive


class Plausibility:
    def __init__(self, joints: Sequence[JointDrive], period_s: float):
        self._joints = joints
        self._limits = []  # per joint: (counts low, counts high, |units| max, counts per unit-period, margin counts)
        for j in joints:
            scale = j.direction * j.counts_per_rad
            low, high = sorted((j.position_min_rad * scale, j.position_max_rad * scale))
            self._limits.append((low, high, j.max_velocity_rad_s * j.velocity_units_per_rad_s,
                                 j.counts_per_rad / j.velocity_units_per_rad_s * period_s,
                                 j.position_jump_margin_rad * j.counts_per_rad))
        self.reset()

    def reset(self) -> None:
        """A new run: no previous period to compare the first one with."""
        self._previous: tuple[int, list[int], list[int]] | None = None

    def check(self, k: int, counts: list[int], units: list[int]) -> tuple[int, str] | None:
        """None if every joint's values of period k are plausible, else (joint, what is wrong). Keeps
        a copy of the values as the previous period's only when they pass."""
        previous = self._previous
        if previous is None:  # the first period: no step to check
            k0, counts0, units0, n = k, counts, units, 0
        else:
            k0, counts0, units0 = previous
            n = k - k0
        for j, ((low, high, speed, per_unit, margin), c, u, c0, u0) in enumerate(
                zip(self._limits, counts, units, counts0, units0)):
            if not low <= c <= high:
                return j, self._text_position(j, c)
            if abs(u) > speed:
                joint = self._joints[j]
                return j, (f"velocity actual {u} units = {u / (joint.direction * joint.velocity_units_per_rad_s):.6g} "
                           f"rad/s is beyond +-max_velocity_rad_s = {joint.max_velocity_rad_s:g} rad/s")
            if n > 0:
                off = abs(c - c0 - n * per_unit * 0.5 * (u + u0))
                if off > n * margin:
                    joint = self._joints[j]
                    return j, (f"position actual jumped from {c0} to {c} counts in {n} period(s), "
                               f"{off / joint.counts_per_rad:.6g} rad off what its velocity gives "
                               f"(position_jump_margin_rad = {joint.position_jump_margin_rad:g} per period)")
        self._previous = (k, list(counts), list(units))
        return None

    def _text_position(self, j: int, c: int) -> str:
        joint = self._joints[j]
        q = c / (joint.direction * joint.counts_per_rad)
        return (f"position actual {c} counts = {q:.6g} rad is outside [position_min_rad, position_max_rad] = "
                f"[{joint.position_min_rad:g}, {joint.position_max_rad:g}] rad")
