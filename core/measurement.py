"""The measurement path: what the controller sees of the true joint state, as pluggable stages.

A stage maps the state sampled at time t (q in rad, qdot in rad/s, shape (n,)) to the measured state.
Stages compose with `Chain`; scenario files choose them as data (`measurement_from_spec`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike

from core.scenario_schema import NoiseTable, QuantizerTable
from core.spec import SpecError, SpecReader

NoiseTarget = Literal["q", "qdot", "both"]
_NOISE_CHANNELS: dict[str, tuple[int, ...]] = {"q": (0,), "qdot": (1,), "both": (0, 1)}

# A time within this fraction of hold_s below a multiple k·hold_s counts as that multiple, so that
# t = k·dt computed (or accumulated) in floating point switches the held value at the intended period.
_BOUNDARY_TOLERANCE = 1e-6

NOISE_BLOCK = 256  # hold periods drawn from one generator (GaussianNoise)


_FLOAT64 = np.dtype(float)


def _float_copy(x: ArrayLike) -> np.ndarray:
    """np.array(x, dtype=float), cheaper for what a plant gives: a float64 array."""
    return x.copy() if x.__class__ is np.ndarray and x.dtype == _FLOAT64 else np.array(x, dtype=float)


class MeasurementStage(Protocol):
    def reset(self) -> None:
        """Return to the state at the start of a run."""
        ...

    def __call__(self, t: float, q: ArrayLike, qdot: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(q_meas, qdot_meas) for the state (q, qdot) sampled at time t (s)."""
        ...


class Identity:
    """The controller sees the true state."""

    def reset(self) -> None:
        pass

    def __call__(self, t: float, q: ArrayLike, qdot: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        return _float_copy(q), _float_copy(qdot)


class GaussianNoise:
    """Zero-mean Gaussian white noise, each value held for hold_s (sample-and-hold), added to q, qdot or both.

    variance_rad2 is in rad² on positions, (rad/s)² on velocities. joints lists the 0-based joint indices
    that get noise (None: all).

    The value held over [k·hold_s, (k+1)·hold_s) on joint j is draw k mod B of the B = NOISE_BLOCK
    standard normals of a generator seeded with (seed, channel, j, k // B), channel 0 for q and 1 for
    qdot. It depends on nothing else: a run is reproducible whatever the calling pattern, noise on q is
    the same whether or not qdot also gets noise, and a stage restricted to some joints draws, for them,
    what a stage over all joints draws. (A generator per block, not per period: seeding one costs
    ~7 µs, 87 µs a period for six joints on both channels.)
    """

    def __init__(
        self,
        variance_rad2: float,
        hold_s: float,
        seed: int,
        on: NoiseTarget = "q",
        joints: Sequence[int] | None = None,
    ):
        if not (math.isfinite(variance_rad2) and variance_rad2 >= 0):
            raise ValueError(f"variance_rad2 must be finite and >= 0, got {variance_rad2}")
        if not (math.isfinite(hold_s) and hold_s > 0):
            raise ValueError(f"hold_s must be finite and > 0, got {hold_s}")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        if on not in _NOISE_CHANNELS:
            raise ValueError(f"on must be one of {', '.join(_NOISE_CHANNELS)}, got {on!r}")
        if joints is not None and (any(j < 0 for j in joints) or len(set(joints)) != len(joints)):
            raise ValueError(f"joints must be distinct non-negative indices, got {list(joints)}")
        self.variance_rad2 = variance_rad2
        self.hold_s = hold_s
        self.seed = seed
        self.on = on
        self.joints = None if joints is None else tuple(joints)
        self._std = math.sqrt(variance_rad2)
        self._block_for: tuple[int, int] | None = None  # (block k // B, number of joints) _block is for
        self._block = np.empty((NOISE_BLOCK, 2, 0))  # [k mod B, channel, joint]: offsets of the block

    def reset(self) -> None:
        self._block_for = None

    def __call__(self, t: float, q: ArrayLike, qdot: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        q = np.array(q, dtype=float)
        qdot = np.array(qdot, dtype=float)
        period = math.floor(t / self.hold_s + _BOUNDARY_TOLERANCE)
        if period < 0:
            raise ValueError(f"noise is defined for t >= 0, got t = {t}")
        block, index = divmod(period, NOISE_BLOCK)
        if self._block_for != (block, q.size):
            self._block = self._draw(block, q.size)
            self._block_for = (block, q.size)
        held = self._block[index]
        return q + held[0], qdot + held[1]

    def _draw(self, block: int, n_joints: int) -> np.ndarray:
        """Offsets for the hold periods of one block, shape (B, 2, n_joints): [k mod B, 0] on q, [., 1] on qdot."""
        joints = range(n_joints) if self.joints is None else self.joints
        if any(j >= n_joints for j in joints):
            raise ValueError(f"noise joints {list(joints)} out of range for {n_joints} joints")
        offsets = np.zeros((NOISE_BLOCK, 2, n_joints))
        for channel in _NOISE_CHANNELS[self.on]:
            for j in joints:
                rng = np.random.default_rng((self.seed, channel, j, block))
                offsets[:, channel, j] = self._std * rng.standard_normal(NOISE_BLOCK)
        return offsets


class Quantizer:
    """Rounds positions and velocities to the nearest multiple of their least significant bit (ties to even)."""

    def __init__(self, q_lsb_rad: float, qdot_lsb_rad_s: float):
        for name, lsb in (("q_lsb_rad", q_lsb_rad), ("qdot_lsb_rad_s", qdot_lsb_rad_s)):
            if not (math.isfinite(lsb) and lsb > 0):
                raise ValueError(f"{name} must be finite and > 0, got {lsb}")
        self.q_lsb_rad = q_lsb_rad
        self.qdot_lsb_rad_s = qdot_lsb_rad_s

    def reset(self) -> None:
        pass

    def __call__(self, t: float, q: ArrayLike, qdot: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        return (
            self.q_lsb_rad * np.rint(np.asarray(q, dtype=float) / self.q_lsb_rad),
            self.qdot_lsb_rad_s * np.rint(np.asarray(qdot, dtype=float) / self.qdot_lsb_rad_s),
        )


class Chain:
    """Applies stages in order, each to the output of the previous one."""

    def __init__(self, *stages: MeasurementStage):
        self.stages = stages

    def reset(self) -> None:
        for stage in self.stages:
            stage.reset()

    def __call__(self, t: float, q: ArrayLike, qdot: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        q_meas, qdot_meas = np.array(q, dtype=float), np.array(qdot, dtype=float)
        for stage in self.stages:
            q_meas, qdot_meas = stage(t, q_meas, qdot_meas)
        return q_meas, qdot_meas


def measurement_from_spec(spec: Mapping[str, Any], n_joints: int, *, key: str = "measurement") -> MeasurementStage:
    """Build the measurement path from a parsed scenario table; an empty table is the identity.

    `{"noise": {"type": "gaussian", "variance": 0.001, "hold_s": 0.01, "seed": 1, "on": "q", "joints": [0, 1]},
    "quantizer": {"q_lsb_rad": ..., "qdot_lsb_rad_s": ...}}`, both optional ("on" defaults to "q", "joints"
    to all). Noise comes first: the sensor is noisy, then its reading is quantized.
    """
    reader = SpecReader(spec, key)
    reader.allow_keys("noise", "quantizer")
    stages: list[MeasurementStage] = []
    if reader.has("noise"):
        noise_key = f"{key}.noise"
        noise = reader.table("noise").convert(NoiseTable)
        joints = None if noise.joints is None else list(noise.joints)
        for i, j in enumerate(joints or ()):
            if j >= n_joints:
                raise SpecError(
                    f"{noise_key}.joints[{i}]", f"joint index {j} out of range for {n_joints} joints (0-based)"
                )
        if joints is not None and len(set(joints)) != len(joints):
            raise SpecError(f"{noise_key}.joints", f"repeated joint index in {joints}")
        stages.append(GaussianNoise(variance_rad2=noise.variance, hold_s=noise.hold_s, seed=noise.seed,
                                    on=noise.on, joints=joints))
    if reader.has("quantizer"):
        quantizer = reader.table("quantizer").convert(QuantizerTable)
        stages.append(Quantizer(quantizer.q_lsb_rad, quantizer.qdot_lsb_rad_s))
    if not stages:
        return Identity()
    return stages[0] if len(stages) == 1 else Chain(*stages)
