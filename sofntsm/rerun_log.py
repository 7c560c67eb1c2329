"""Rerun recordings of finished runs, laid out like the paper's figures.

Every trace signal becomes scalar series on the "sim_time" timeline (s), written columnar: all
entities' columns in one Arrow record batch, which rerun splits into one chunk per entity in a single
native call, so a 5 s run at 1 kHz costs a few tens of milliseconds. A per-joint signal
"q" of shape (n_steps, n) becomes one entity per joint, /q/1 ... /q/n; the adaptive parameters v_hat
and a_hat are numbered from 0 as in the paper (/v_hat/0 = v̂0); a scalar signal "m2" is /m2. The
planar arm is drawn per sample (LineStrips2D, columnar too) with the desired pose as a fainter ghost,
events are TextLog entries, and wall-clock series of real-time runs go on a "wall_time" timeline.
The default blueprint mirrors Figs 3-8 (Figs 9-11 are the same panels of the noise scenario) and,
for a comparison, Figs 12-14.

rerun-sdk (pinned 0.41.x; its API changes between minor versions) is the optional extra "rerun":
it is imported only when something is logged, since importing it takes about half a second.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from core.events import Event

if TYPE_CHECKING:
    import rerun as rr
    import rerun.blueprint as rrb

    from sofntsm.run import CompletedRun
    from core.trace import Trace

APPLICATION_ID = "sofntsm"
TIMELINE = "sim_time"  # simulated time, s (stored by rerun as a duration in ns)
WALL_TIMELINE = "wall_time"  # wall-clock time since the run started, s
SPAWN = "spawn"  # `to` value: start a local viewer (loopback) and stream to it

WallSeries = tuple[ArrayLike, ArrayLike]  # (wall time in s, shape (m,); values, shape (m,) or (m, k))

# Parameters numbered from 0 as in the paper (v̂0, v̂1, v̂2; â0, â1, â2); all else counts joints from 1.
ZERO_BASED = frozenset({"v_hat", "a_hat"})
# The arm's pose: the plant's true joint angles where the trace has them (measured ones may be noisy).
ARM_POSE_SIGNALS = ("q_true", "q")
UNITS = {
    "q": "rad", "q_desired": "rad", "q_true": "rad", "e": "rad",
    "qdot": "rad/s", "qdot_desired": "rad/s", "qdot_true": "rad/s", "edot": "rad/s",
    "eddot": "rad/s²", "qddot_est": "rad/s²", "qddot_true": "rad/s²",
    "tau": "N m", "tau_d": "N m", "tau_eq": "N m", "tau_au": "N m", "tau_dot": "N m/s", "m2": "kg",
}


@dataclass(frozen=True)
class Figure:
    """One of the paper's figures: its signals overlaid, one panel per joint (or all components in one
    panel). Signals a run lacks are left out; a figure with none of its signals is not drawn. ghosts:
    the reference signals, drawn fainter."""

    key: str  # view and PNG file name
    title: str
    group: str  # blueprint tab
    signals: tuple[str, ...]
    ghosts: tuple[str, ...] = ()
    per_joint: bool = True
    unit: str = ""


TRACKING, CONTROL, PLANT = "Tracking (Figs 3-5)", "Control (Figs 6-8)", "Plant"
# Positions and velocities: the true ones (the plant's) drawn over the measured ones (what the controller
# saw, noisy in Fig. 9).
PAPER_FIGURES = (
    Figure("fig03_positions", "Fig. 3 Position tracking", TRACKING, ("q_desired", "q", "q_true"), ("q_desired",),
           unit="rad"),
    Figure("fig04_velocities", "Fig. 4 Velocity tracking", TRACKING, ("qdot_desired", "qdot", "qdot_true"),
           ("qdot_desired",), unit="rad/s"),
    Figure("fig05_position_errors", "Fig. 5 Position tracking errors", TRACKING, ("e",), unit="rad"),
    Figure("fig05_velocity_errors", "Fig. 5 Velocity tracking errors", TRACKING, ("edot",), unit="rad/s"),
    Figure("fig06_torques", "Fig. 6 Control torques", CONTROL, ("tau",), unit="N m"),
    # s for SOFNTSM and Boukattaya et al., w = diag(H) ρ for Mobayen et al.
    Figure("fig07_sliding_surfaces", "Fig. 7 Sliding surfaces s", CONTROL, ("s", "w")),
    Figure("fig07_sigma", "Fig. 7 Second-order sliding surfaces σ", CONTROL, ("sigma",)),
    Figure("fig08_adaptive", "Fig. 8 Adaptive parameters", CONTROL, ("v_hat", "a_hat", "gamma_hat"), per_joint=False),
    Figure("disturbance", "Disturbance torque τd", PLANT, ("tau_d",), unit="N m"),
    Figure("acceleration", "Acceleration estimate vs true", PLANT, ("qddot_true", "qddot_est"), unit="rad/s²"),
    Figure("load", "Load mass m2", PLANT, ("m2",), per_joint=False, unit="kg"),
)
COMPARISON_FIGURES = (  # every controller's signals in one panel per joint; the ghosts from the first run only
    Figure("fig12_positions", "Fig. 12 Position tracking", "Comparison (Figs 12-14)", ("q",), ("q_desired",),
           unit="rad"),
    Figure("fig13_errors", "Fig. 13 Position tracking errors", "Comparison (Figs 12-14)", ("e",), unit="rad"),
    Figure("fig14_torques", "Fig. 14 Control torques", "Comparison (Figs 12-14)", ("tau",), unit="N m"),
)
OTHER = "Other signals"
REFERENCE_SIGNALS = frozenset({"q_desired", "qdot_desired"})  # shared by a comparison's controllers: no name prefix
NOT_PLOTTED = frozenset({"t"})

# RGBA. Series of a figure in order; the reference in dark grey; controllers of a comparison.
SERIES_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75))
GHOST_COLOR = (90, 90, 90)
CONTROLLER_COLORS = {"sofntsm": (214, 39, 40), "boukattaya": (31, 119, 180), "mobayen": (44, 160, 44),
                     "computed_torque": (148, 103, 189)}
ARM_COLOR, ARM_GHOST_COLOR = (31, 119, 180, 255), (200, 200, 200, 110)


# ---- signals and their entities ---------------------------------------------------------------

def trace_signals(trace: "Trace | Mapping[str, np.ndarray]") -> dict[str, np.ndarray]:
    """The filled rows of every signal, by name."""
    if isinstance(trace, Mapping):
        return {name: np.asarray(values) for name, values in trace.items()}
    return {name: trace[name] for name in trace.names()}


def component_labels(name: str, values: np.ndarray) -> list[str]:
    """Labels of a signal's components: [""] for a scalar signal, "1".."n" per joint, "0".. for ZERO_BASED."""
    if values.ndim == 1:
        return [""]
    first = 0 if name in ZERO_BASED else 1
    return [str(first + j) for j in range(values.shape[1])]


def entity_path(prefix: str, name: str, label: str) -> str:
    return f"{prefix}/{name}" + (f"/{label}" if label else "")


def figure_panels(figure: Figure, signals: Mapping[str, np.ndarray]) -> list[tuple[str, list[tuple[str, str]]]]:
    """The panels of a figure a run can fill: [(panel title, [(signal, component label), ...]), ...]."""
    present = [name for name in figure.signals if name in signals]
    if not present:
        return []
    if not figure.per_joint:
        return [(figure.title, [(name, label) for name in present for label in component_labels(name, signals[name])])]
    n = max(len(component_labels(name, signals[name])) for name in present)
    return [(f"{figure.title}, joint {j}", [(name, str(j)) for name in present
                                            if str(j) in component_labels(name, signals[name])])
            for j in range(1, n + 1)]


def unplaced_signals(signals: Mapping[str, np.ndarray], figures: Sequence[Figure] = PAPER_FIGURES) -> list[str]:
    """Signals no figure shows (controller internals such as λ or τ̇): each gets a panel of its own."""
    placed = {name for figure in figures for name in figure.signals} | NOT_PLOTTED
    return [name for name in signals if name not in placed]


def series_name(name: str, label: str) -> str:
    unit = UNITS.get(name)
    return f"{name}{label}" + (f" ({unit})" if unit else "")


def series_colors(signals: Mapping[str, np.ndarray],
                  figures: Sequence[Figure] = PAPER_FIGURES) -> dict[tuple[str, str], tuple[int, ...]]:
    """Colour of each (signal, component label): by its place among the series of its panel (the
    reference grey); unplaced signals by component."""
    colors: dict[tuple[str, str], tuple[int, ...]] = {}
    for figure in figures:
        for _, members in figure_panels(figure, signals):
            drawn = [member for member in members if member[0] not in figure.ghosts]
            for member in members:
                colors.setdefault(member, GHOST_COLOR if member[0] in figure.ghosts else
                                  SERIES_COLORS[drawn.index(member) % len(SERIES_COLORS)])
    for name in unplaced_signals(signals, figures):
        for k, label in enumerate(component_labels(name, signals[name])):
            colors[(name, label)] = SERIES_COLORS[k % len(SERIES_COLORS)]
    return colors


# ---- the planar arm ---------------------------------------------------------------------------

def arm_strips(q_rad: np.ndarray, link_lengths_m: tuple[float, float]) -> np.ndarray:
    """Base, elbow and tip of the planar two-link arm per sample, shape (n_steps, 3, 2), in m, in the
    2-D view's frame: Rerun draws 2-D with y pointing down, so y is stored negated to show the arm
    upright (x right, y up). q1 from the x-axis, q2 relative to link 1."""
    l1, l2 = link_lengths_m
    q1, q12 = q_rad[:, 0], q_rad[:, 0] + q_rad[:, 1]
    points = np.zeros((len(q_rad), 3, 2))
    points[:, 1, 0], points[:, 1, 1] = l1 * np.cos(q1), l1 * np.sin(q1)
    points[:, 2, 0], points[:, 2, 1] = points[:, 1, 0] + l2 * np.cos(q12), points[:, 1, 1] + l2 * np.sin(q12)
    points[:, :, 1] *= -1.0
    return points


# ---- events ---------------------------------------------------------------------------------

TEXT_LOG_LEVEL = {"info": "INFO", "warning": "WARN", "error": "ERROR"}  # an event's severity in rerun


def event_rows(events: Sequence[Event]) -> list[tuple[float, str, str]]:
    """(t in s, text, TextLog level) sorted by time."""
    return sorted((float(e.t_s), e.text, TEXT_LOG_LEVEL[e.severity]) for e in events)


# ---- writing --------------------------------------------------------------------------------

def _ns(t_s: ArrayLike) -> np.ndarray:
    # Rounded to whole ns here: rerun's own float conversion truncates, putting t = 0.003 s at 2999999 ns.
    return np.rint(np.asarray(t_s, dtype=float) * 1e9).astype("timedelta64[ns]")


def _rgba(color: Sequence[int]) -> int:
    """rerun's packed colour: 0xRRGGBBAA."""
    r, g, b, a = (*color, 255)[:4]
    return (r << 24) | (g << 16) | (b << 8) | a


class _Batch:
    """Columns of many entities on one timeline (or static, timeline None), sent as one Arrow record
    batch: rerun splits it into one chunk per entity in a single native call, several times cheaper
    than one send_columns per entity. Fields carry rerun's entity/archetype/component metadata, so the
    chunks are the ones send_columns would make."""

    def __init__(self, timeline: str | None = None, t_s: ArrayLike | None = None):
        import pyarrow as pa

        self.pa, self.timeline = pa, timeline
        self.fields, self.arrays = [], []
        if timeline is not None:
            self.fields.append(pa.field(timeline, pa.duration("ns")))
            self.arrays.append(pa.array(_ns(t_s), pa.duration("ns")))

    def add(self, path: str, descriptor: Any, array: Any) -> None:
        """array: one component batch per row, or a plain (non-list) array of one component per row."""
        self.fields.append(self.pa.field(f"{path}:{descriptor.component}", array.type, metadata={
            "rerun:kind": "data", "rerun:entity_path": path, "rerun:archetype": descriptor.archetype,
            "rerun:component": descriptor.component, "rerun:component_type": descriptor.component_type}))
        self.arrays.append(array)

    def send(self, rec: "rr.RecordingStream", rr: Any) -> None:
        if len(self.fields) > (self.timeline is not None):
            batch = self.pa.RecordBatch.from_arrays(self.arrays, schema=self.pa.schema(self.fields))
            rr.send_record_batch(batch, recording=rec, index=self.timeline)


def _add_signals(data: _Batch, styles: _Batch, rr: Any, prefix: str, signals: Mapping[str, np.ndarray],
                 colors: Mapping[tuple[str, str], tuple[int, ...]], name_prefix: str = "") -> None:
    pa = data.pa
    for name, values in signals.items():
        if name in NOT_PLOTTED:
            continue
        values = np.asarray(values, dtype=float)
        columns = [values] if values.ndim == 1 else np.ascontiguousarray(values.T)
        for label, column in zip(component_labels(name, values), columns):
            path = entity_path(prefix, name, label)
            data.add(path, rr.Scalars.descriptor_scalars(), pa.array(column, pa.float64()))
            prefix_name = "" if name in REFERENCE_SIGNALS else name_prefix
            styles.add(path, rr.SeriesLines.descriptor_names(), pa.array([prefix_name + series_name(name, label)]))
            styles.add(path, rr.SeriesLines.descriptor_colors(),
                       pa.array([_rgba(colors.get((name, label), SERIES_COLORS[0]))], pa.uint32()))


def _add_arm(data: _Batch, styles: _Batch, rr: Any, prefix: str, signals: Mapping[str, np.ndarray],
             link_lengths_m: tuple[float, float], color=ARM_COLOR) -> None:
    pa = data.pa
    pose = next((name for name in ARM_POSE_SIGNALS if name in signals), None)
    for name, source, strip_color, radius_m, order in (("desired", "q_desired", ARM_GHOST_COLOR, 0.05, 1.0),
                                                       ("actual", pose, color, 0.025, 2.0)):
        if source is None or source not in signals or np.ndim(signals[source]) != 2 or signals[source].shape[1] != 2:
            continue
        path = f"{prefix}/arm/{name}"
        strips = arm_strips(np.asarray(signals[source], dtype=float), link_lengths_m)
        # Built in Arrow directly: rerun's own conversion of (n, 3, 2) strips takes ~25 ms per 5000 rows.
        points = pa.FixedSizeListArray.from_arrays(pa.array(strips.astype(np.float32).ravel()), 2)
        strip = pa.ListArray.from_arrays(pa.array(np.arange(0, 3 * len(strips) + 1, 3, dtype=np.int32)), points)
        strip = strip.cast(_strip_type(rr))
        # One strip per row, as an explicit list: a list-typed column would be read as the rows' batches.
        data.add(path, rr.LineStrips2D.descriptor_strips(),
                 pa.ListArray.from_arrays(pa.array(np.arange(len(strips) + 1, dtype=np.int32)), strip))
        styles.add(path, rr.LineStrips2D.descriptor_colors(), pa.array([_rgba(strip_color)], pa.uint32()))
        styles.add(path, rr.LineStrips2D.descriptor_radii(), pa.array([radius_m], pa.float32()))
        styles.add(path, rr.LineStrips2D.descriptor_draw_order(), pa.array([order], pa.float32()))


def _strip_type(rr: Any) -> Any:
    """rerun's Arrow type of one LineStrip2D (its points are non-nullable)."""
    return rr.components.LineStrip2DBatch([[[0.0, 0.0], [1.0, 1.0]]]).as_arrow_array().type


def _send_events(rec: "rr.RecordingStream", rr: Any, prefix: str, rows: list[tuple[float, str, str]]) -> None:
    if rows:
        t, text, level = zip(*rows)
        rec.send_columns(f"{prefix}/events", indexes=[rr.TimeColumn(TIMELINE, duration=_ns(t))],
                         columns=rr.TextLog.columns(text=list(text), level=list(level)))


def _send_wall_series(rec: "rr.RecordingStream", rr: Any, prefix: str, wall_series: Mapping[str, WallSeries]) -> None:
    for name, (wall_t_s, values) in wall_series.items():  # a batch each: the series need not share their times
        data, styles = _Batch(WALL_TIMELINE, wall_t_s), _Batch()
        values = np.asarray(values, dtype=float)
        columns = [values] if values.ndim == 1 else np.ascontiguousarray(values.T)
        labels = [""] if values.ndim == 1 else [str(j + 1) for j in range(values.shape[1])]
        for k, (label, column) in enumerate(zip(labels, columns)):
            path = entity_path(f"{prefix}/realtime", name, label)
            data.add(path, rr.Scalars.descriptor_scalars(), data.pa.array(column, data.pa.float64()))
            styles.add(path, rr.SeriesLines.descriptor_names(), data.pa.array([f"{name}{label}"]))
            styles.add(path, rr.SeriesLines.descriptor_colors(),
                       data.pa.array([_rgba(SERIES_COLORS[k % len(SERIES_COLORS)])], data.pa.uint32()))
        styles.send(rec, rr)
        data.send(rec, rr)


def _log_one(rec, rr, prefix: str, signals: Mapping[str, np.ndarray], events: Sequence[Event],
             link_lengths_m, wall_series, colors, name_prefix: str = "", arm_color=ARM_COLOR) -> None:
    data, styles = _Batch(TIMELINE, signals["t"]), _Batch()
    _add_signals(data, styles, rr, prefix, signals, colors, name_prefix)
    if link_lengths_m is not None:
        _add_arm(data, styles, rr, prefix, signals, link_lengths_m, arm_color)
    styles.send(rec, rr)
    data.send(rec, rr)
    _send_events(rec, rr, prefix, event_rows(events))
    if wall_series:
        _send_wall_series(rec, rr, prefix, wall_series)


def _check(signals: Mapping[str, np.ndarray], what: str) -> None:
    if "t" not in signals:
        raise ValueError(f"{what}: the trace has no time signal 't'")
    n = len(signals["t"])
    for name, values in signals.items():
        if len(values) != n:
            raise ValueError(f"{what}: signal {name!r} has {len(values)} rows, 't' has {n}")


def is_viewer(to: str | os.PathLike) -> bool:
    """Whether a recording target is a viewer (SPAWN or a gRPC URL) rather than an .rrd path."""
    return isinstance(to, str) and (to == SPAWN or to.startswith(("rerun://", "rerun+http://", "rerun+https://")))


def partial_path(path: Path) -> Path:
    """Where an .rrd is written until it is complete (then moved to path)."""
    return path.with_name(path.name + ".partial")


class _Sink:
    """Where a recording goes: an .rrd file (written beside its place and moved there when complete),
    a spawned local viewer, or a running viewer's gRPC URL."""

    def __init__(self, to: str | os.PathLike):
        self.to = to
        self.path = None if is_viewer(to) else Path(to)
        self.partial = None if self.path is None else partial_path(self.path)

    def open(self, rr: Any, recording_name: str) -> "rr.RecordingStream":
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()))
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            rec.save(self.partial)
        elif self.to == SPAWN:
            rec.spawn()  # starts `rerun`, streamed to over 127.0.0.1:9876
        else:
            rec.connect_grpc(self.to)
        rec.send_recording_name(recording_name)
        return rec

    def close(self, rec: "rr.RecordingStream") -> Path | None:
        rec.flush()
        rec.disconnect()
        if self.path is not None:
            os.replace(self.partial, self.path)
        return self.path

    def abort(self, rec: "rr.RecordingStream") -> None:
        rec.disconnect()
        if self.partial is not None:
            self.partial.unlink(missing_ok=True)

    def start(self, rr: Any, recording_name: str, blueprint: Callable[[], "rrb.Blueprint"],
              log) -> Callable[[], Path | None]:
        """Open, log(rec), send the blueprint; returns what closes the recording. Between the two,
        rerun encodes and writes on its own threads, so the caller may do other work meanwhile. A
        failure leaves no file behind. The blueprint is built after the data is sent, for the same reason."""
        rec = self.open(rr, recording_name)
        try:
            log(rec)
            rec.send_blueprint(blueprint(), make_active=True, make_default=True)
        except BaseException:
            self.abort(rec)
            raise

        def finish() -> Path | None:
            try:
                return self.close(rec)
            except BaseException:
                self.abort(rec)
                raise

        return finish


def log_run(trace: "Trace | Mapping[str, np.ndarray]", events: Sequence[Event] = (), *, to: str | os.PathLike,
            scenario: str = "", controller: str = "", link_lengths_m: tuple[float, float] | None = None,
            wall_series: Mapping[str, WallSeries] | None = None,
            deferred: bool = False) -> Path | None | Callable[[], Path | None]:
    """Record one finished run with the default blueprint. to: an .rrd path, SPAWN ("spawn": a local
    viewer) or a viewer's URL (e.g. "rerun+http://127.0.0.1:9876/proxy"). link_lengths_m: (l1, l2) of the
    planar arm to draw it, None to leave it out. wall_series: {name: (wall time s, values)} of a
    real-time run (period jitter, frame latency, bus load), put on the "wall_time" timeline.
    Returns the .rrd path written, or None when streaming to a viewer; deferred: returns at once
    what finishes the recording and returns that, while rerun writes on its own threads."""
    import rerun as rr

    signals = trace_signals(trace)
    _check(signals, "log_run")

    def blueprint() -> "rrb.Blueprint":
        return run_blueprint(signals, arm_reach_m=_reach(link_lengths_m), wall_series=tuple(wall_series or ()))

    name = " · ".join(part for part in (scenario, controller) if part) or APPLICATION_ID
    finish = _Sink(to).start(rr, name, blueprint, lambda rec: _log_one(
        rec, rr, "", signals, events, link_lengths_m, wall_series, series_colors(signals)))
    return finish if deferred else finish()


def log_comparison(runs: Mapping[str, tuple["Trace | Mapping[str, np.ndarray]", Sequence[Event]]],
                   to: str | os.PathLike, *,
                   scenario: str = "", link_lengths_m: tuple[float, float] | None = None) -> Path | None:
    """Record several controllers' runs of one scenario in one recording, each under /CONTROLLER/...,
    with a blueprint that overlays them like Figs 12-14 (plus each controller's own Figs 3-8 tab and
    all arms in one view). Arguments as for log_run."""
    import rerun as rr

    if not runs:
        raise ValueError("no runs to compare")
    signals_by_controller = {name: trace_signals(trace) for name, (trace, _) in runs.items()}
    for name, signals in signals_by_controller.items():
        _check(signals, f"log_comparison: {name}")

    def blueprint() -> "rrb.Blueprint":
        return comparison_blueprint(signals_by_controller, arm_reach_m=_reach(link_lengths_m))

    def log(rec) -> None:
        for k, (name, (_, events)) in enumerate(runs.items()):
            signals, color = signals_by_controller[name], controller_color(name, k)
            # The compared signals (q, e, τ) in the controller's colour, its other panels as in a single run.
            colors = series_colors(signals) | {(signal, label): color for figure in COMPARISON_FIGURES
                                               for signal in figure.signals if signal in signals
                                               for label in component_labels(signal, signals[signal])}
            _log_one(rec, rr, f"/{name}", signals, events, link_lengths_m, None, colors,
                     name_prefix=f"{name} ", arm_color=(*color, 255))

    return _Sink(to).start(rr, " · ".join(part for part in (scenario, "comparison") if part), blueprint, log)()


def _reach(link_lengths_m: tuple[float, float] | None) -> float | None:
    """Half-width of the arm view, m: the arm's reach and a margin; None when no arm is drawn."""
    return None if link_lengths_m is None else 1.1 * (link_lengths_m[0] + link_lengths_m[1])


def controller_color(name: str, k: int) -> tuple[int, int, int]:
    return CONTROLLER_COLORS.get(name, SERIES_COLORS[k % len(SERIES_COLORS)])


def link_lengths_m(run: "CompletedRun") -> tuple[float, float]:
    """(l1, l2) of the run's true (plant) arm, m."""
    parameters = run.scenario.plant_parameters
    return float(parameters["l1"]), float(parameters["l2"])


def run_recording(run: "CompletedRun", to: str | os.PathLike) -> dict[str, Any]:
    """log_run's arguments for a CompletedRun recorded to `to` (plain values: they also go to the
    trace-writer child)."""
    return dict(trace=run.result.trace.signals, events=list(run.result.events), to=to, scenario=run.scenario.name,
                controller=run.controller, link_lengths_m=link_lengths_m(run), wall_series=run.wall_series)


def comparison_recording(runs: Mapping[str, "CompletedRun"], to: str | os.PathLike) -> dict[str, Any]:
    """log_comparison's arguments for the controllers' CompletedRuns of one scenario."""
    first = next(iter(runs.values()))
    return dict(runs={name: (run.result.trace.signals, list(run.result.events)) for name, run in runs.items()},
                to=to, scenario=first.scenario.name, link_lengths_m=link_lengths_m(first))


def start_run_trace(run: "CompletedRun", to: str | os.PathLike) -> Callable[[], Path | None] | None:
    """Start the recording of a CompletedRun (to: as for log_run); returns what finishes it (rerun
    writes meanwhile), as sofntsm.run.write_run_dir's extra writers do. A run that stopped before its
    first period has nothing to record (metrics.json says why): None."""
    if run.result.trace.length == 0:
        return None
    return log_run(**run_recording(run, to), deferred=True)


def start_run_rrd(run: "CompletedRun", folder: Path,
                  file_name: str = "trace.rrd") -> Callable[[], Path | None] | None:
    """start_run_trace to folder/file_name."""
    return start_run_trace(run, Path(folder) / file_name)


def write_run_rrd(run: "CompletedRun", folder: Path, file_name: str = "trace.rrd") -> Path | None:
    """trace.rrd of a CompletedRun into folder, written before this returns (see start_run_rrd)."""
    finish = start_run_rrd(run, folder, file_name)
    return finish() if finish else None


def write_comparison_rrd(runs: Mapping[str, "CompletedRun"], to: str | os.PathLike) -> Path | None:
    """The controllers' CompletedRuns of one scenario as one comparison recording (see log_comparison)."""
    return log_comparison(**comparison_recording(runs, to))


# ---- blueprints -----------------------------------------------------------------------------

def _series_view(rrb: Any, title: str, paths: list[str]) -> "rrb.TimeSeriesView":
    return rrb.TimeSeriesView(name=title, origin="/", contents=paths)


def _figure_views(rrb: Any, prefix: str, signals: Mapping[str, np.ndarray], figures=PAPER_FIGURES) -> dict[str, list]:
    """Views by blueprint tab: the paper's figures, then one view per unplaced signal."""
    tabs: dict[str, list] = {}
    for figure in figures:
        for title, members in figure_panels(figure, signals):
            tabs.setdefault(figure.group, []).append(
                _series_view(rrb, title, [entity_path(prefix, name, label) for name, label in members]))
    for name in unplaced_signals(signals, figures):
        paths = [entity_path(prefix, name, label) for label in component_labels(name, signals[name])]
        tabs.setdefault(OTHER, []).append(_series_view(rrb, name, paths))
    return tabs


def _arm_view(rrb: Any, paths: list[str], reach_m: float | None = None) -> "rrb.Spatial2DView":
    bounds = None if reach_m is None else rrb.VisualBounds2D(x_range=[-reach_m, reach_m], y_range=[-reach_m, reach_m])
    return rrb.Spatial2DView(name="Arm (desired pose as ghost)", origin="/", contents=paths, visual_bounds=bounds)


def _grid(rrb: Any, name: str, views: list) -> "rrb.Grid":
    return rrb.Grid(*views, grid_columns=2 if len(views) > 1 else 1, name=name)


def _panels(rrb: Any) -> tuple:
    """The side panels and the time panel folded away (the figures get the room), time on sim_time."""
    return (rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
            rrb.TimePanel(timeline=TIMELINE, state="collapsed"))


def run_blueprint(signals: Mapping[str, np.ndarray], *, arm_reach_m: float | None = None,
                  wall_series: Sequence[str] = ()) -> "rrb.Blueprint":
    """Tabs of the paper's figures (one panel per joint, two columns), the arm and the event log beside them."""
    import rerun.blueprint as rrb

    tabs = [_grid(rrb, name, views) for name, views in _figure_views(rrb, "", signals).items()]
    if wall_series:
        tabs.append(_grid(rrb, f"Real time ({WALL_TIMELINE} timeline)",
                          [_series_view(rrb, name, [f"/realtime/{name}/**"]) for name in wall_series]))
    side = [rrb.TextLogView(name="Events", origin="/events")]
    if arm_reach_m is not None:
        side.insert(0, _arm_view(rrb, ["/arm/**"], arm_reach_m))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Tabs(*tabs, name="Signals"), rrb.Vertical(*side, row_shares=[2, 1][: len(side)]),
                       column_shares=[3, 1]),
        *_panels(rrb),
    )


def comparison_blueprint(signals_by_controller: Mapping[str, Mapping[str, np.ndarray]], *,
                         arm_reach_m: float | None = None) -> "rrb.Blueprint":
    """Figs 12-14 first (every controller in each panel, the first controller's reference as the ghost),
    then a tab per controller with its own figures."""
    import rerun.blueprint as rrb

    names = list(signals_by_controller)
    first = names[0]
    comparison = []
    for figure in COMPARISON_FIGURES:
        for title, members in figure_panels(figure, signals_by_controller[first]):
            label = members[0][1]
            paths = [entity_path(f"/{first}", ghost, label) for ghost in figure.ghosts
                     if ghost in signals_by_controller[first]]
            paths += [entity_path(f"/{name}", signal, label) for name in names for signal in figure.signals
                      if signal in signals_by_controller[name] and signal not in figure.ghosts]
            comparison.append(_series_view(rrb, title, paths))
    tabs = [_grid(rrb, COMPARISON_FIGURES[0].group, comparison)]
    for name in names:
        groups = _figure_views(rrb, f"/{name}", signals_by_controller[name])
        tabs.append(rrb.Tabs(*(_grid(rrb, group, views) for group, views in groups.items()), name=name))
    side = [rrb.TextLogView(name="Events", origin="/", contents=[f"/{name}/events" for name in names])]
    if arm_reach_m is not None:
        arms = [f"/{first}/arm/desired"] + [f"/{name}/arm/actual" for name in names]
        side.insert(0, _arm_view(rrb, arms, arm_reach_m))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Tabs(*tabs, name="Signals"), rrb.Vertical(*side, row_shares=[2, 1][: len(side)]),
                       column_shares=[3, 1]),
        *_panels(rrb),
    )
