"""Performance indices of a run, per joint, over the sampled interval [t_0, t_f] (Yi & Zhai 2019, Table 4).

ISV integrates the torque the actuators applied (the trace's `tau_applied`: after a drive's clamp and
quantization, one period late with next_period actuation) where the hardware tells it, else the
commanded `tau`; RunMetrics.isv_signal says which. Peak |τ| and chattering are of the command.

Integrals use the trapezoid rule on the samples. A torque held constant over each control period
(zero-order hold) would be integrated exactly by the left rectangle rule instead; the two differ by
O(dt) per torque jump, which is below the precision the paper's table reports.

A trace's indices are accumulated over chunks of _ROWS_PER_CHUNK periods (trace_metrics), so that a
long run's metrics cost one chunk, whether its trace is in memory or spilled to disk (core.trace).
A run of one chunk (up to ~65 s at 1 kHz) gets exactly numpy's whole-array sums; a longer one the
sum of its chunks' sums, which differs from those in the last bits only, the same in memory or spilled.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, fields

import numpy as np
from numpy.typing import ArrayLike

from core.trace import APPLIED_TORQUE, Trace

# The last sample of an RMS window may sit a rounding error below t_f − window; this fraction of the
# window keeps it in.
_WINDOW_TOLERANCE = 1e-9


@dataclass(frozen=True)
class JointMetrics:
    """Indices of one joint. The paper's Table 4 labels IAE, ITAE, ISV rad, rad s and (N m)², dropping one s."""

    iae: float  # ∫|e| dt, rad·s
    itae: float  # ∫ t|e| dt, rad·s²
    isv: float  # ∫ τ² dt, N²·m²·s
    peak_torque_nm: float  # max |τ|
    final_error_rad: float  # |e(t_f)|
    chattering_nm_per_s: float  # total variation of τ per second: Σ|τ_k+1 − τ_k| / (t_f − t_0)
    rms_error_rad: float | None = None  # RMS of e over the samples in the last rms_window_s, if asked for


COMMANDED, APPLIED = "tau", APPLIED_TORQUE  # the trace signals ISV can integrate
_ISV_OF = {COMMANDED: "the commanded torque (tau)", APPLIED: "the torque the actuators applied (tau_applied)"}


@dataclass(frozen=True)
class RunMetrics:
    joints: tuple[JointMetrics, ...]
    isv_signal: str = COMMANDED  # the torque ISV integrates: APPLIED or COMMANDED

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    def to_dict(self) -> dict[str, dict[str, float]]:
        """{metric: {"joint1": value, ...}} with plain floats; metrics not computed are left out."""
        rows = [asdict(joint) for joint in self.joints]
        return {
            field.name: {f"joint{j}": float(row[field.name]) for j, row in enumerate(rows, start=1)}
            for field in fields(JointMetrics)
            if all(row[field.name] is not None for row in rows)
        }


_ROWS_PER_CHUNK = 1 << 16  # periods of a trace taken at a time: a long trace's metrics cost no more than this


class _Indices:
    """The indices accumulated over consecutive chunks of samples, each chunk starting with the last
    sample of the one before (so that the trapezoids and differences span chunks). A run of one chunk
    is computed exactly as numpy computes it on the whole arrays; a longer one is the sum of its
    chunks' sums, the same for a trace in memory as for a spilled one."""

    def __init__(self, n_joints: int, t_final: float, rms_window_s: float | None):
        zeros = np.zeros(n_joints)
        self.iae, self.itae, self.isv, self.variation, self.peak = zeros, zeros, zeros, zeros, np.full(n_joints, -np.inf)
        self.window_from = None if rms_window_s is None else t_final - rms_window_s * (1 + _WINDOW_TOLERANCE)
        self.squares, self.in_window = zeros, 0
        self.t0: float | None = None
        self.last_abs_e = zeros

    def add(self, t: np.ndarray, e: np.ndarray, tau: np.ndarray, applied: np.ndarray, first: bool) -> None:
        # C order whatever the chunk's layout (a spilled trace's is column-major): numpy sums a reduction
        # along a contiguous axis pairwise, along a strided one in order; so the sums are the same either way
        t, e, tau, applied = (np.ascontiguousarray(values) for values in (t, e, tau, applied))
        if np.any(np.diff(t) <= 0):
            raise ValueError("t must be strictly increasing")
        if first:
            self.t0 = float(t[0])
        abs_e = np.abs(e)
        # numpy's own trapezoid: scipy.integrate's is the same rule and costs ~0.35 s of import per run
        self.iae = self.iae + np.trapezoid(abs_e, t, axis=0)
        self.itae = self.itae + np.trapezoid(t[:, None] * abs_e, t, axis=0)
        self.isv = self.isv + np.trapezoid(applied**2, t, axis=0)
        own = slice(None) if first else slice(1, None)  # the sample shared with the chunk before counts there
        self.peak = np.maximum(self.peak, np.max(np.abs(tau[own]), axis=0, initial=-np.inf))
        self.variation = self.variation + np.sum(np.abs(np.diff(tau, axis=0)), axis=0)
        if self.window_from is not None:
            in_window = t[own] >= self.window_from
            self.squares = self.squares + np.add.reduce(e[own][in_window] ** 2, axis=0)
            self.in_window += int(np.count_nonzero(in_window))
        self.last_abs_e = abs_e[-1]

    def metrics(self, t_final: float, isv_signal: str) -> RunMetrics:
        chattering = self.variation / (t_final - self.t0)
        rms = [None] * len(self.iae) if self.window_from is None else list(np.sqrt(self.squares / self.in_window))
        return RunMetrics(
            tuple(
                JointMetrics(
                    iae=float(self.iae[j]),
                    itae=float(self.itae[j]),
                    isv=float(self.isv[j]),
                    peak_torque_nm=float(self.peak[j]),
                    final_error_rad=float(self.last_abs_e[j]),
                    chattering_nm_per_s=float(chattering[j]),
                    rms_error_rad=None if rms[j] is None else float(rms[j]),
                )
                for j in range(len(self.iae))
            ),
            isv_signal,
        )


def _check_window(rms_window_s: float | None) -> None:
    if rms_window_s is not None and not rms_window_s > 0:
        raise ValueError(f"rms_window_s must be > 0, got {rms_window_s}")


def compute_metrics(
    t_s: ArrayLike, e_rad: ArrayLike, tau_nm: ArrayLike, *, rms_window_s: float | None = None,
    tau_applied_nm: ArrayLike | None = None,
) -> RunMetrics:
    """Indices from samples: t (s, shape (N,), increasing), tracking error e = q − q_d (rad, shape (N, n)),
    commanded torque τ (N m, shape (N, n)) and, if known, the torque applied (N m, same shape), which
    ISV then integrates. ITAE weighs by t itself, so t should start at the run's t = 0."""
    t = np.asarray(t_s, dtype=float)
    e = np.asarray(e_rad, dtype=float)
    tau = np.asarray(tau_nm, dtype=float)
    applied = tau if tau_applied_nm is None else np.asarray(tau_applied_nm, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"t must be 1-D with at least 2 samples, got shape {t.shape}")
    for name, values in (("e", e), ("tau", tau), ("tau_applied", applied)):
        if values.ndim != 2 or values.shape[0] != t.size:
            raise ValueError(f"{name} must have shape (len(t), n_joints) = ({t.size}, n), got {values.shape}")
    if not e.shape == tau.shape == applied.shape:
        raise ValueError(f"e, tau and tau_applied must have the same shape, got {e.shape}, {tau.shape} and "
                         f"{applied.shape}")
    _check_window(rms_window_s)
    indices = _Indices(e.shape[1], float(t[-1]), rms_window_s)
    indices.add(t, e, tau, applied, first=True)
    return indices.metrics(float(t[-1]), COMMANDED if tau_applied_nm is None else APPLIED)


def trace_metrics(trace: Trace, *, rms_window_s: float | None = None) -> RunMetrics:
    """A run's indices from its trace: the error of the true state where the trace has it (q_true, a
    simulated plant), else of the measured one; ISV of tau_applied where the trace has it, else of tau.
    Taken _ROWS_PER_CHUNK periods at a time (a spilled trace is read so, never whole)."""
    if trace.length < 2:
        raise ValueError(f"t must be 1-D with at least 2 samples, got shape ({trace.length},)")
    _check_window(rms_window_s)
    measured = "q_true" if "q_true" in trace else "q"
    applied = APPLIED if APPLIED in trace else COMMANDED
    t_final = float(trace["t"][-1])
    indices = _Indices(trace.shapes()["tau"][0], t_final, rms_window_s)
    names = ["t", measured, "q_desired", "tau", applied]
    for k, chunk in enumerate(trace.chunks(_ROWS_PER_CHUNK, list(dict.fromkeys(names)), overlap=1)):
        indices.add(chunk["t"], chunk[measured] - chunk["q_desired"], chunk["tau"], chunk[applied], first=k == 0)
    return indices.metrics(t_final, applied)


def isv_caption(metrics_by_controller: Mapping[str, RunMetrics]) -> str:
    """The line under a table that says which torque its ISV integrates."""
    which = sorted({metrics.isv_signal for metrics in metrics_by_controller.values()})
    if len(which) == 1:
        return f"ISV: ∫ τ² dt of {_ISV_OF[which[0]]}"
    rows = [f"{name}: {_ISV_OF[metrics.isv_signal]}" for name, metrics in metrics_by_controller.items()]
    return "ISV: ∫ τ² dt of " + "; ".join(rows)


# Columns of the comparison table, as in the paper's Table 4, with the units of the integrals as defined.
_TABLE_COLUMNS = (("iae", "IAE (rad·s)"), ("itae", "ITAE (rad·s²)"), ("isv", "ISV (N²·m²·s)"))
_COLUMN_GAP = "  "


def _common_joint_count(metrics_by_controller: dict[str, RunMetrics]) -> int:
    if not metrics_by_controller:
        raise ValueError("no controllers to tabulate")
    n_joints = {metrics.n_joints for metrics in metrics_by_controller.values()}
    if len(n_joints) != 1:
        raise ValueError(f"controllers differ in their number of joints: {sorted(n_joints)}")
    return n_joints.pop()


def marked_names(names: Iterable[str], marks: Mapping[str, str] | None) -> tuple[dict[str, str], list[str]]:
    """({name: name as shown}, footnote lines): a controller with a note (a run that was clamped or
    stopped, say) is shown as "name [k]" and its note becomes footnote "[k] name: note", k from 1; a
    note for a controller with no row (a run stopped before it had indices) is a footnote of its own."""
    marks = marks or {}
    shown, notes = {}, []
    for name in names:
        if marks.get(name):
            notes.append(f"[{len(notes) + 1}] {name}: {marks[name]}")
            shown[name] = f"{name} [{len(notes)}]"
        else:
            shown[name] = name
    notes += [f"{name} (no row): {note}" for name, note in marks.items() if note and name not in shown]
    return shown, notes


def format_table(metrics_by_controller: dict[str, RunMetrics], marks: Mapping[str, str] | None = None) -> str:
    """Plain-text comparison laid out like the paper's Table 4: one row per controller, columns IAE, ITAE,
    ISV, each split per joint. Under it, which torque ISV integrates (isv_caption), and marks: a note per
    controller (see marked_names)."""
    n = _common_joint_count(metrics_by_controller)
    shown, notes = marked_names(metrics_by_controller, marks)

    joint_labels = [f"Joint {j}" for j in range(1, n + 1)]
    cells = {
        name: [f"{getattr(joint, metric):.5g}" for metric, _ in _TABLE_COLUMNS for joint in metrics.joints]
        for name, metrics in metrics_by_controller.items()
    }
    width = max(len(text) for text in [*joint_labels, *(c for row in cells.values() for c in row)])
    # Joint columns wide enough for each group title to fit over its n columns.
    longest_title = max(len(title) for _, title in _TABLE_COLUMNS)
    width = max(width, -(-(longest_title - (n - 1) * len(_COLUMN_GAP)) // n))
    group_width = n * width + (n - 1) * len(_COLUMN_GAP)
    name_width = max(len("Controllers"), *(len(name) for name in shown.values()))

    def line(first: str, rest: list[str]) -> str:
        return _COLUMN_GAP.join([first.ljust(name_width), *rest]).rstrip()

    lines = [
        line("Controllers", [title.center(group_width) for _, title in _TABLE_COLUMNS]),
        line("Joints", [label.rjust(width) for _ in _TABLE_COLUMNS for label in joint_labels]),
    ]
    lines += [line(shown[name], [cell.rjust(width) for cell in row]) for name, row in cells.items()]
    return "\n".join(lines + [isv_caption(metrics_by_controller)] + notes)


def format_markdown_table(
    metrics_by_controller: dict[str, RunMetrics], indices: tuple[tuple[str, str], ...] = _TABLE_COLUMNS,
    marks: Mapping[str, str] | None = None,
) -> str:
    """The comparison as a Markdown (GFM) table in the paper's Table 4 layout: a header row with each
    index title over its joint columns, a "Joints" row, then one row per controller. indices:
    (JointMetrics field, title) pairs, Table 4's IAE, ITAE, ISV unless given. Below it, with ISV among
    them, which torque ISV integrates (isv_caption), and marks: a note per controller (see marked_names)."""
    n = _common_joint_count(metrics_by_controller)
    shown, notes = marked_names(metrics_by_controller, marks)

    def row(cells: list[str]) -> str:
        return "| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |"

    # GFM has no spanning cells: each title stands over its first joint column, the others left blank.
    lines = [
        row(["Controllers", *(cell for _, title in indices for cell in [title] + [""] * (n - 1))]),
        row(["---", *["---:"] * (n * len(indices))]),
        row(["Joints", *[f"Joint {j}" for _ in indices for j in range(1, n + 1)]]),
    ]
    for name, metrics in metrics_by_controller.items():
        cells = []
        for field_name, _ in indices:
            values = [getattr(joint, field_name) for joint in metrics.joints]
            cells += ["—" if value is None else f"{value:.5g}" for value in values]
        lines.append(row([shown[name], *cells]))
    if any(field_name == "isv" for field_name, _ in indices):
        notes = [isv_caption(metrics_by_controller), *notes]
    # the notes below the table, one a line (a Markdown hard break: two trailing spaces)
    return "\n".join(lines + ([""] + [note + "  " for note in notes] if notes else []))
