"""Reference trajectories q_d(t) with exact derivatives up to third order, built from plain data.

A reference holds, per joint, a sum of analytic terms (or a spline through a CSV table). Scenario files
describe it as data (`reference_from_spec`); nothing in them is ever evaluated as code.

`Reference` implements the interface controllers consume (controller.reference): a callable
`ref(t) -> ReferenceSample` with an attribute `n_joints`.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np
from numpy.polynomial import Polynomial
from numpy.typing import ArrayLike

from controller.reference import ReferenceSample
from core import scenario_schema as schema
from core.spec import SpecError, SpecReader

N_DERIVATIVES = 4
"""Orders carried by every term: the value and its first three time derivatives."""


class Term(Protocol):
    """One additive component of a joint's reference."""

    def derivatives(self, t_s: np.ndarray) -> np.ndarray:
        """Value and first three derivatives at the times t_s (s, shape (N,)); shape (4, N)."""
        ...


def _require_finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


@dataclass(frozen=True)
class Constant:
    value: float  # rad

    def __post_init__(self) -> None:
        _require_finite("value", self.value)

    def derivatives(self, t_s: np.ndarray) -> np.ndarray:
        out = np.zeros((N_DERIVATIVES, t_s.size))
        out[0] = self.value
        return out


@dataclass(frozen=True)
class Exponential:
    """amplitude·exp(−rate·t): amplitude in rad, rate in 1/s (≥ 0, a decay)."""

    amplitude: float
    rate: float

    def __post_init__(self) -> None:
        _require_finite("amplitude", self.amplitude)
        if _require_finite("rate", self.rate) < 0:
            raise ValueError(f"rate must be >= 0 (the term is amplitude·exp(−rate·t)), got {self.rate}")

    def derivatives(self, t_s: np.ndarray) -> np.ndarray:
        factors = (-self.rate) ** np.arange(N_DERIVATIVES)
        return factors[:, None] * (self.amplitude * np.exp(-self.rate * t_s))


@dataclass(frozen=True)
class Sinusoid:
    """amplitude·sin(omega·t + phase): amplitude in rad, omega in rad/s, phase in rad."""

    amplitude: float
    omega_rad_s: float
    phase_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "omega_rad_s", "phase_rad"):
            _require_finite(name, getattr(self, name))

    def derivatives(self, t_s: np.ndarray) -> np.ndarray:
        # d^k/dt^k sin(ωt + φ) = ω^k sin(ωt + φ + kπ/2)
        order = np.arange(N_DERIVATIVES)[:, None]
        angle = self.omega_rad_s * t_s + self.phase_rad + order * (np.pi / 2)
        return self.amplitude * self.omega_rad_s**order * np.sin(angle)


class MinJerkSegment(NamedTuple):
    t_start: float  # s
    t_end: float  # s
    q_start: float  # rad
    q_end: float  # rad


# Normalized minimum-jerk profile on τ ∈ [0, 1]: goes 0 → 1 with zero velocity and acceleration at both ends.
_MIN_JERK_PROFILE = Polynomial([0, 0, 0, 10, -15, 6])
# Row k: coefficients of τ^0 … τ^5 in the k-th derivative of the profile.
_MIN_JERK_COEFFICIENTS = np.array(
    [np.pad(_MIN_JERK_PROFILE.deriv(k).coef, (0, k)) for k in range(N_DERIVATIVES)]
)


class MinJerk:
    """Quintic minimum-jerk moves between rest positions, held constant before, between and after them.

    Segments are in time order and may touch but not overlap; each starts where the previous one ended.
    The jerk steps at a segment's ends; at such an instant the value is that of the interval that starts
    there (right-continuous), matching a sample that stands for the control period it begins.
    """

    def __init__(self, segments: Sequence[MinJerkSegment | Sequence[float]]):
        self.segments = tuple(MinJerkSegment(*map(float, segment)) for segment in segments)
        if not self.segments:
            raise ValueError("needs at least one segment")
        for i, segment in enumerate(self.segments):
            for name, value in segment._asdict().items():
                _require_finite(f"segment {i} {name}", value)
            if not segment.t_end > segment.t_start:
                raise ValueError(f"segment {i}: t_end ({segment.t_end}) must be after t_start ({segment.t_start})")
        for i, (previous, segment) in enumerate(zip(self.segments, self.segments[1:]), start=1):
            if segment.t_start < previous.t_end:
                raise ValueError(
                    f"segment {i} starts at {segment.t_start} s, before segment {i - 1} ends ({previous.t_end} s)"
                )
            if not math.isclose(segment.q_start, previous.q_end, rel_tol=1e-9, abs_tol=1e-12):
                raise ValueError(
                    f"segment {i} starts at {segment.q_start} rad but segment {i - 1} ends at {previous.q_end} rad"
                )
        columns = np.array(self.segments).T
        self._t_start, self._t_end, self._q_start, q_end = columns
        self._duration = self._t_end - self._t_start
        self._rise = q_end - self._q_start

    def derivatives(self, t_s: np.ndarray) -> np.ndarray:
        # The last segment started at or before t governs; before the first one, segment 0 (at τ = 0) does.
        i = np.maximum(np.searchsorted(self._t_start, t_s, side="right") - 1, 0)
        duration = self._duration[i]
        tau = np.clip((t_s - self._t_start[i]) / duration, 0.0, 1.0)
        profile = _MIN_JERK_COEFFICIENTS @ tau ** np.arange(_MIN_JERK_COEFFICIENTS.shape[1])[:, None]
        out = profile * (self._rise[i] / duration ** np.arange(N_DERIVATIVES)[:, None])
        out[0] += self._q_start[i]
        out[1:, (t_s < self._t_start[i]) | (t_s >= self._t_end[i])] = 0.0
        return out


class SplineTable:
    """A joint position tabulated at strictly increasing times, through a C² cubic spline.

    Clamped ends (zero velocity at the first and last sample) make the constant hold outside the table's
    time range continuous in velocity, not only in position.
    """

    def __init__(self, t_s: ArrayLike, q_rad: ArrayLike):
        t = np.asarray(t_s, dtype=float)
        q = np.asarray(q_rad, dtype=float)
        if t.ndim != 1 or q.shape != t.shape:
            raise ValueError(f"t and q must be 1-D of equal length, got shapes {t.shape} and {q.shape}")
        if t.size < 2:
            raise ValueError(f"needs at least 2 samples, got {t.size}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
            raise ValueError("t and q must be finite")
        if np.any(np.diff(t) <= 0):
            raise ValueError("t must be strictly increasing")
        from scipy.interpolate import CubicSpline  # here: importing scipy.interpolate takes ~0.35 s

        self._spline = CubicSpline(t, q, bc_type="clamped")
        self._t_first, self._t_last = t[0], t[-1]

    def derivatives(self, t_s: np.ndarray) -> np.ndarray:
        t_held = np.clip(t_s, self._t_first, self._t_last)
        out = np.stack([self._spline(t_held, nu=k) for k in range(N_DERIVATIVES)])
        out[1:, (t_s < self._t_first) | (t_s > self._t_last)] = 0.0
        return out


class Reference:
    """Joint references q_d(t), each joint a sum of terms."""

    def __init__(self, joints: Sequence[Sequence[Term]]):
        self._joints = tuple(tuple(terms) for terms in joints)
        if not self._joints:
            raise ValueError("needs at least one joint")
        for j, terms in enumerate(self._joints):
            if not terms:
                raise ValueError(f"joint {j} has no terms")
        self.n_joints = len(self._joints)

    def __call__(self, t: float) -> ReferenceSample:
        """The sample at time t (s)."""
        return ReferenceSample(*self._derivatives(np.array([float(t)]))[:, 0, :])

    def sample_many(self, t_s: ArrayLike) -> ReferenceSample:
        """Samples at the times t_s (s, shape (N,)), for traces and plots; each field has shape (N, n_joints)."""
        t = np.asarray(t_s, dtype=float)
        if t.ndim != 1:
            raise ValueError(f"t_s must be 1-D, got shape {t.shape}")
        return ReferenceSample(*self._derivatives(t))

    def _derivatives(self, t_s: np.ndarray) -> np.ndarray:
        """Shape (4, N, n_joints)."""
        return np.stack([sum(term.derivatives(t_s) for term in terms) for terms in self._joints], axis=-1)


def paper_reference() -> Reference:
    """Yi & Zhai (2019), eq. 23, in rad:
    qd1 = 1.45 − 1.4 e^(−t) + 0.6 e^(−4t),  qd2 = 1.25 + e^(−t) − 0.5 e^(−4t)."""
    return Reference(
        [
            [Constant(1.45), Exponential(-1.4, 1.0), Exponential(0.6, 4.0)],
            [Constant(1.25), Exponential(1.0, 1.0), Exponential(-0.5, 4.0)],
        ]
    )


# --- CSV tables ---------------------------------------------------------------------------------------


class ReferenceCsvError(ValueError):
    """A reference CSV file that cannot be read or is malformed; line and column are 1-based."""

    def __init__(self, path: Path | str, problem: str, line: int | None = None, column: int | None = None):
        self.path = Path(path)
        self.problem = problem
        self.line = line
        self.column = column
        where = "".join(f":{n}" for n in (line, column) if n is not None)
        super().__init__(f"{self.path}{where}: {problem}")


CSV_SHORTEST_STEP_S = 1e-6  # between rows of a reference table


def load_reference_csv(path: Path | str) -> tuple[np.ndarray, np.ndarray]:
    """Read a reference table: returns t (s, shape (N,)) and q (rad, shape (N, n_joints)).

    Format: a header line naming the columns (e.g. `t_s,q1_rad,q2_rad`), then one row per sample: time
    first, then one position per joint. Times increase by at least CSV_SHORTEST_STEP_S and stay within
    +-1e6 s, positions within +-1e3 rad (core.scenario_schema); blank lines and lines starting with `#`
    are skipped.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ReferenceCsvError(path, f"cannot read the file ({exc})") from exc

    header: list[str] | None = None
    rows: list[list[float]] = []
    reader = csv.reader(text.splitlines())
    for cells in reader:
        line = reader.line_num
        cells = [cell.strip() for cell in cells]
        if not any(cells) or cells[0].startswith("#"):
            continue
        if header is None:
            if len(cells) < 2:
                raise ReferenceCsvError(path, "the header needs a time column and at least one joint column", line)
            if all(_parses_as_float(cell) for cell in cells):
                raise ReferenceCsvError(
                    path, "expected a header line naming the columns (e.g. t_s,q1_rad), found numbers", line
                )
            header = cells
            continue
        if len(cells) != len(header):
            problem = f"expected {len(header)} columns as in the header, found {len(cells)}"
            raise ReferenceCsvError(path, problem, line)
        row = []
        for column, cell in enumerate(cells, start=1):
            try:
                value = float(cell)
            except ValueError:
                raise ReferenceCsvError(path, f"{cell!r} is not a number", line, column) from None
            if not math.isfinite(value):
                raise ReferenceCsvError(path, f"{cell!r} is not finite", line, column)
            limit = schema.REFERENCE_TIME_LIMIT_S if column == 1 else schema.REFERENCE_ANGLE_LIMIT_RAD
            if abs(value) > limit:
                what = "a time (s)" if column == 1 else "an angle (rad)"
                raise ReferenceCsvError(path, f"{cell!r}: {what} must be within +-{limit:g}", line, column)
            row.append(value)
        if rows and row[0] <= rows[-1][0]:
            problem = f"time {row[0]} does not increase (previous row: {rows[-1][0]})"
            raise ReferenceCsvError(path, problem, line, 1)
        if rows and row[0] - rows[-1][0] < CSV_SHORTEST_STEP_S:  # the spline's derivatives would overflow
            problem = f"time {row[0]} is less than {CSV_SHORTEST_STEP_S:g} s after the previous row's ({rows[-1][0]})"
            raise ReferenceCsvError(path, problem, line, 1)
        rows.append(row)

    if header is None:
        raise ReferenceCsvError(path, "the file has no header line")
    if len(rows) < 2:
        raise ReferenceCsvError(path, f"needs at least 2 data rows, found {len(rows)}")
    table = np.array(rows)
    return table[:, 0], table[:, 1:]


def _parses_as_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


# --- building from a parsed scenario table --------------------------------------------------------------


def _term_from_spec(reader: SpecReader) -> Term:
    """One term, its values within the bounds of core.scenario_schema's term records."""
    term_type = reader.string("type", choices=("constant", "exponential", "sinusoid", "min_jerk"))
    if term_type == "constant":
        return Constant(reader.convert(schema.ConstantTerm).value)
    if term_type == "exponential":
        term = reader.convert(schema.ExponentialTerm)
        return Exponential(term.amplitude, term.rate)
    if term_type == "sinusoid":
        term = reader.convert(schema.SinusoidTerm)
        return Sinusoid(term.amplitude, term.omega_rad_s, term.phase_rad)
    reader.allow_keys("type", "segments")
    segments = []
    for segment in reader.tables("segments"):
        read = segment.convert(schema.MinJerkSegmentTable)
        if read.t_end - read.t_start < schema.MIN_JERK_SHORTEST_S and read.t_end > read.t_start:
            raise SpecError(f"{segment.key}.t_end", f"the move must last at least {schema.MIN_JERK_SHORTEST_S:g} s, "
                                                    f"got {read.t_end - read.t_start:g} s")
        segments.append(MinJerkSegment(read.t_start, read.t_end, read.q_start, read.q_end))
    try:
        return MinJerk(segments)
    except ValueError as exc:  # ordering and continuity across segments
        raise SpecError(f"{reader.key}.segments", str(exc)) from exc


def reference_from_spec(
    spec: Mapping[str, Any], n_joints: int, *, base_dir: Path | str = ".", key: str = "reference"
) -> Reference:
    """Build a reference from a parsed scenario table.

    Either `{"joints": [{"terms": [{"type": "constant", "value": 1.45}, ...]}, ...]}`, one entry per joint,
    term types constant(value), exponential(amplitude, rate), sinusoid(amplitude, omega_rad_s, phase_rad = 0),
    min_jerk(segments = [{t_start, t_end, q_start, q_end}, ...]); or `{"csv": "path.csv"}`, a relative path
    being resolved against base_dir. Bad data raises SpecError naming the key path under `key`;
    a malformed CSV file raises ReferenceCsvError.
    """
    reader = SpecReader(spec, key)
    reader.allow_keys("joints", "csv")
    if reader.has("joints") == reader.has("csv"):
        raise SpecError(key, "give exactly one of 'joints' (terms per joint) or 'csv' (a table file)")

    if reader.has("csv"):
        path = Path(base_dir) / reader.string("csv")
        t_s, q_rad = load_reference_csv(path)
        if q_rad.shape[1] != n_joints:
            problem = f"{path} has {q_rad.shape[1]} joint columns, the scenario has {n_joints} joints"
            raise SpecError(f"{key}.csv", problem)
        return Reference([[SplineTable(t_s, q_rad[:, j])] for j in range(n_joints)])

    joint_readers = reader.tables("joints")
    if len(joint_readers) != n_joints:
        raise SpecError(f"{key}.joints", f"expected {n_joints} joints, got {len(joint_readers)}")
    joints = []
    for joint in joint_readers:
        joint.allow_keys("terms")
        joints.append([_term_from_spec(term) for term in joint.tables("terms")])
    return Reference(joints)
