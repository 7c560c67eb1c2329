"""Rerun recordings of finished runs, laid out like the paper's figures (sofntsm.rerun_blueprint).

Every trace signal becomes scalar series on the "sim_time" timeline (s), sent columnar with rerun's
public API (rr.send_columns with rr.Scalars.columns, one call per entity): a per-joint signal "q" of
shape (n_steps, n) becomes one entity per joint, /q/1 ... /q/n; the adaptive parameters v_hat and
a_hat are numbered from 0 as in the paper (/v_hat/0 = v̂0); a scalar signal "m2_actual" is
/m2_actual. Series names and colours are static SeriesLines columns. The arm is drawn per sample
from the nominal model's forward kinematics (RobotModel.joint_positions), the desired pose as a
fainter ghost: a planar chain as LineStrips2D, a spatial one as LineStrips3D, with the nominal
model's URDF (if it has one) moving with the actual pose (sofntsm.rerun_urdf). Events are TextLog
entries, and wall-clock series of real-time runs go on a "wall_time" timeline.

A trace is sent _ROWS_PER_CHUNK periods at a time (one send_columns per entity and chunk, the arm's
poses computed per chunk), so that neither this process nor Rerun's encoder holds a long run whole:
a spilled core.trace.Trace is read from its file a chunk at a time.

rerun-sdk (pinned 0.41.x; its API changes between minor versions) is the optional extra "rerun":
it is imported only when something is logged, since importing it takes about half a second.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Union

import numpy as np
from numpy.typing import ArrayLike

from core.events import Event
from sofntsm.figures import (ARM_POSE_SIGNALS, COMPARISON_FIGURES, NOT_PLOTTED, REFERENCE_SIGNALS, SERIES_COLORS,
                             component_labels, controller_color, entity_path, event_rows, series_colors,
                             series_name, trace_signals)
from sofntsm.rerun_blueprint import TIMELINE, WALL_TIMELINE, ArmExtent, comparison_blueprint, run_blueprint
from sofntsm.rerun_jobs import comparison_recording, run_recording
from sofntsm.rerun_sink import APPLICATION_ID, SPAWN, Sink  # noqa: F401  (SPAWN: a `to` of log_run)
from sofntsm.rerun_urdf import UrdfArm, send_urdf, urdf_root

if TYPE_CHECKING:
    from core.trace import Trace
    from sofntsm.run import CompletedRun

WallSeries = tuple[ArrayLike, ArrayLike]  # (wall time in s, shape (m,); values, shape (m,) or (m, k))
# A chain's points for joint angles: q samples (m, n) in rad -> (m, n + 1, 3) in m (RobotModel.joint_positions).
JointPositions = Callable[[np.ndarray], np.ndarray]
# The arm's poses once computed: {"desired": (m, n + 1, 3), "actual": (m, n + 1, 3)}, m.
ArmPoses = Mapping[str, np.ndarray]
Arm = Union[JointPositions, ArmPoses, None]

_ROWS_PER_CHUNK = 1 << 16  # periods sent to Rerun at a time
ARM_COLOR, ARM_GHOST_COLOR = (31, 119, 180, 255), (200, 200, 200, 110)
ARM_POSES = ("desired", "actual")  # drawn in this order: the ghost below


# ---- the arm --------------------------------------------------------------------------------

def arm_poses(signals: Mapping[str, np.ndarray], joint_positions: JointPositions) -> dict[str, np.ndarray]:
    """The chain's points per sample for the desired pose (q_desired) and the actual one (the plant's
    q_true, else the measured q), those of them the trace has."""
    sources = {"desired": "q_desired", "actual": next((name for name in ARM_POSE_SIGNALS if name in signals), None)}
    return {pose: np.asarray(joint_positions(np.asarray(signals[source], dtype=float)), dtype=float)
            for pose, source in sources.items() if source in signals and np.ndim(signals[source]) == 2}


def _poses(signals: Mapping[str, np.ndarray], arm: JointPositions | ArmPoses, what: str) -> dict[str, np.ndarray]:
    poses = ({pose: np.asarray(points, dtype=float) for pose, points in arm.items()} if isinstance(arm, Mapping)
             else arm_poses(signals, arm))
    for pose, points in poses.items():
        if points.ndim != 3 or points.shape[2] != 3 or len(points) != len(signals["t"]):
            raise ValueError(f"{what}: the {pose} arm has points of shape {points.shape}, "
                             f"expected ({len(signals['t'])}, joints + 1, 3)")
    return poses


def arm_extent(poses: Mapping[str, np.ndarray]) -> ArmExtent | None:
    """Planar when every point has z = 0 (drawn in 2-D); the reach: the farthest point and a margin."""
    if not poses:
        return None
    planar = all(not np.any(points[..., 2]) for points in poses.values())
    reach = max(float(np.max(np.linalg.norm(points, axis=-1), initial=0.0)) for points in poses.values())
    return ArmExtent(planar, 1.1 * reach if reach > 0 else 1.0)


def _send_arm(rec, rr, prefix: str, t: Any, poses: Mapping[str, np.ndarray], planar: bool, color,
              static: bool = True) -> None:
    for pose in ARM_POSES:
        if pose not in poses:
            continue
        points = poses[pose]
        if planar:  # Rerun draws 2-D with y pointing down: y stored negated shows the arm upright
            strips, archetype = points[..., :2] * np.array([1.0, -1.0]), rr.LineStrips2D
        else:
            strips, archetype = points, rr.LineStrips3D
        path = f"{prefix}/arm/{pose}"
        rec.send_columns(path, indexes=[t], columns=archetype.columns(strips=strips.astype(np.float32)))
        if not static:  # the style is sent with the first chunk
            continue
        ghost = pose == "desired"
        style = dict(colors=[_rgba(ARM_GHOST_COLOR if ghost else color)], radii=[0.05 if ghost else 0.025])
        if planar:
            style["draw_order"] = [1.0 if ghost else 2.0]
        rec.send_columns(path, indexes=[], columns=archetype.columns(**style))


# ---- series and events ----------------------------------------------------------------------

def _ns(t_s: ArrayLike) -> np.ndarray:
    # Rounded to whole ns here: rerun's own float conversion truncates, putting t = 0.003 s at 2999999 ns.
    return np.rint(np.asarray(t_s, dtype=float) * 1e9).astype("timedelta64[ns]")


def _rgba(color: Sequence[int]) -> int:
    """rerun's packed colour: 0xRRGGBBAA."""
    r, g, b, a = (*color, 255)[:4]
    return (r << 24) | (g << 16) | (b << 8) | a


def _send_series(rec, rr, path: str, t: Any, values: np.ndarray, name: str, color: Sequence[int],
                 static: bool = True) -> None:
    rec.send_columns(path, indexes=[t], columns=rr.Scalars.columns(scalars=values))
    if static:
        rec.send_columns(path, indexes=[], columns=rr.SeriesLines.columns(names=[name], colors=[_rgba(color)]))


def _send_signals(rec, rr, prefix: str, t: Any, signals: Mapping[str, np.ndarray],
                  colors: Mapping[tuple[str, str], tuple[int, ...]], name_prefix: str = "", static: bool = True) -> None:
    for name, values in signals.items():
        if name in NOT_PLOTTED:
            continue
        values = np.asarray(values, dtype=float)
        columns = [values] if values.ndim == 1 else np.ascontiguousarray(values.T)
        shown_prefix = "" if name in REFERENCE_SIGNALS else name_prefix
        for label, column in zip(component_labels(name, values), columns):
            _send_series(rec, rr, entity_path(prefix, name, label), t, column, shown_prefix + series_name(name, label),
                         colors.get((name, label), SERIES_COLORS[0]), static)


def _send_events(rec, rr, prefix: str, rows: list[tuple[float, str, str]]) -> None:
    if rows:
        t, text, level = zip(*rows)
        rec.send_columns(f"{prefix}/events", indexes=[rr.TimeColumn(TIMELINE, duration=_ns(t))],
                         columns=rr.TextLog.columns(text=list(text), level=list(level)))


def _send_wall_series(rec, rr, prefix: str, wall_series: Mapping[str, WallSeries]) -> None:
    for name, (wall_t_s, values) in wall_series.items():  # a time column each: the series need not share times
        t = rr.TimeColumn(WALL_TIMELINE, duration=_ns(wall_t_s))
        values = np.asarray(values, dtype=float)
        columns = [values] if values.ndim == 1 else np.ascontiguousarray(values.T)
        labels = [""] if values.ndim == 1 else [str(j + 1) for j in range(values.shape[1])]
        for k, (label, column) in enumerate(zip(labels, columns)):
            _send_series(rec, rr, entity_path(f"{prefix}/realtime", name, label), t, column, f"{name}{label}",
                         SERIES_COLORS[k % len(SERIES_COLORS)])


Chunks = Callable[[], Iterator[tuple[Mapping[str, np.ndarray], Mapping[str, np.ndarray]]]]  # (signals, poses)


def _log_one(rec, rr, prefix: str, chunks: Chunks, events: Sequence[Event], planar: bool, wall_series, colors,
             name_prefix: str = "", arm_color=ARM_COLOR, urdf: UrdfArm | None = None) -> None:
    for k, (signals, poses) in enumerate(chunks()):
        if k:  # the chunk before written out first: Rerun's queue would otherwise hold the run
            rec.flush()
        t = rr.TimeColumn(TIMELINE, duration=_ns(signals["t"]))
        _send_signals(rec, rr, prefix, t, signals, colors, name_prefix, static=k == 0)
        _send_arm(rec, rr, prefix, t, poses, planar, arm_color, static=k == 0)
        if _draws_urdf(urdf, poses, planar):
            actual = next(name for name in ARM_POSE_SIGNALS if name in signals)
            send_urdf(rec, rr, t, signals[actual], urdf, prefix.strip("/"))
    _send_events(rec, rr, prefix, event_rows(events))
    if wall_series:
        _send_wall_series(rec, rr, prefix, wall_series)


def _signal_chunks(trace: "Trace | Mapping[str, np.ndarray]", signals: Mapping[str, np.ndarray],
                   rows: int) -> Iterator[Mapping[str, np.ndarray]]:
    """The trace's signals over consecutive periods, `rows` at a time: a Trace's chunks (read from
    its file if it spilled), a mapping's arrays sliced."""
    if not isinstance(trace, Mapping):
        yield from trace.chunks(rows)
        return
    for start in range(0, len(signals["t"]), rows):
        yield {name: values[start:start + rows] for name, values in signals.items()}


def _recorded(trace: "Trace | Mapping[str, np.ndarray]", arm: Arm, what: str) -> tuple[
        dict[str, np.ndarray], ArmExtent | None, Chunks]:
    """(the trace's signals, the arm's extent, what gives its chunks with their poses). A trace of
    one chunk has its poses computed once; a longer one twice: for the extent, then chunk by chunk
    as they are sent (they are never all held)."""
    signals = trace_signals(trace)
    _check(signals, what)
    if arm is None:
        return signals, None, lambda: ((chunk, {}) for chunk in _signal_chunks(trace, signals, _ROWS_PER_CHUNK))
    if isinstance(arm, Mapping) or len(signals["t"]) <= _ROWS_PER_CHUNK:
        poses = _poses(signals, arm, what)

        def chunks():
            for start, chunk in zip(range(0, len(signals["t"]), _ROWS_PER_CHUNK),
                                    _signal_chunks(trace, signals, _ROWS_PER_CHUNK)):
                yield chunk, {pose: points[start:start + _ROWS_PER_CHUNK] for pose, points in poses.items()}

        return signals, arm_extent(poses), chunks

    def chunks():
        for chunk in _signal_chunks(trace, signals, _ROWS_PER_CHUNK):
            yield chunk, _poses(chunk, arm, what)

    extents = [arm_extent(poses) for _, poses in chunks()]
    extent = None if None in extents else ArmExtent(all(e.planar for e in extents), max(e.reach_m for e in extents))
    return signals, extent, chunks


def _draws_urdf(urdf: UrdfArm | None, poses: Mapping[str, np.ndarray], planar: bool) -> bool:
    """The URDF is drawn beside a spatial arm (a planar one keeps its 2-D view), posed as the actual arm."""
    return urdf is not None and "actual" in poses and not planar


def _check(signals: Mapping[str, np.ndarray], what: str) -> None:
    if "t" not in signals:
        raise ValueError(f"{what}: the trace has no time signal 't'")
    n = len(signals["t"])
    for name, values in signals.items():
        if len(values) != n:
            raise ValueError(f"{what}: signal {name!r} has {len(values)} rows, 't' has {n}")


# ---- recordings -----------------------------------------------------------------------------

def log_run(trace: "Trace | Mapping[str, np.ndarray]", events: Sequence[Event] = (), *, to: str | os.PathLike,
            scenario: str = "", controller: str = "", arm: Arm = None, urdf: UrdfArm | None = None,
            wall_series: Mapping[str, WallSeries] | None = None,
            deferred: bool = False) -> Path | None | Callable[[], Path | None]:
    """Record one finished run with the default blueprint. to: an .rrd path, SPAWN ("spawn": a local
    viewer) or a viewer's URL (e.g. "rerun+http://127.0.0.1:9876/proxy"). arm: the nominal model's
    joint_positions to draw the arm with (or the ArmPoses it gave), None to leave the arm out; urdf:
    the model's URDF, drawn in 3-D with the actual pose.
    wall_series: {name: (wall time s, values)} of a real-time run (period jitter, frame latency, bus
    load), put on the "wall_time" timeline. Returns the .rrd path written, or None when streaming to
    a viewer; deferred: returns at once what finishes the recording and returns that, while rerun
    writes on its own threads."""
    import rerun as rr

    signals, extent, chunks = _recorded(trace, arm, "log_run")

    def log(rec) -> None:
        _log_one(rec, rr, "", chunks, events, extent is not None and extent.planar, wall_series,
                 series_colors(signals), urdf=urdf)

    def blueprint():
        return run_blueprint(signals, arm=extent, wall_series=tuple(wall_series or ()))

    name = " · ".join(part for part in (scenario, controller) if part) or APPLICATION_ID
    finish = Sink(to).start(rr, name, blueprint, log)
    return finish if deferred else finish()


def log_comparison(runs: Mapping[str, tuple["Trace | Mapping[str, np.ndarray]", Sequence[Event]]],
                   to: str | os.PathLike, *, scenario: str = "",
                   arm: JointPositions | Mapping[str, ArmPoses] | None = None,
                   urdf: UrdfArm | None = None) -> Path | None:
    """Record several controllers' runs of one scenario in one recording, each under /CONTROLLER/...,
    with a blueprint that overlays them like Figs 12-14 (plus each controller's own Figs 3-8 tab and
    all arms in one view). arm: the nominal model's joint_positions, or {controller: ArmPoses};
    the rest as for log_run."""
    import rerun as rr

    if not runs:
        raise ValueError("no runs to compare")
    recorded = {name: _recorded(trace, None if arm is None else arm[name] if isinstance(arm, Mapping) else arm,
                                f"log_comparison: {name}") for name, (trace, _) in runs.items()}
    signals_by_controller = {name: signals for name, (signals, _, _) in recorded.items()}
    extents = [extent for _, extent, _ in recorded.values()]
    extent = None if arm is None or None in extents else ArmExtent(
        all(e.planar for e in extents), max(e.reach_m for e in extents))
    if extent is not None and not extent.planar and urdf is not None:
        extent = dataclasses.replace(extent, urdf_paths=tuple(f"{urdf_root(urdf, name)}/**" for name in runs))

    def log(rec) -> None:
        for k, (name, (_, events)) in enumerate(runs.items()):
            signals, color = signals_by_controller[name], controller_color(name, k)
            # The compared signals (q, e, τ) in the controller's colour, its other panels as in a single run.
            colors = series_colors(signals) | {(signal, label): color for figure in COMPARISON_FIGURES
                                               for signal in figure.signals if signal in signals
                                               for label in component_labels(signal, signals[signal])}
            _log_one(rec, rr, f"/{name}", recorded[name][2], events,
                     extent is not None and extent.planar, None, colors, name_prefix=f"{name} ",
                     arm_color=(*color, 255), urdf=urdf)

    def blueprint():
        return comparison_blueprint(signals_by_controller, arm=extent)

    return Sink(to).start(rr, " · ".join(part for part in (scenario, "comparison") if part), blueprint, log)()


# ---- CompletedRuns --------------------------------------------------------------------------

def with_arm_poses(kind: str, arguments: dict[str, Any]) -> dict[str, Any]:
    """run_recording's ("run") or comparison_recording's ("comparison") arguments with the arm's
    poses computed here instead of the model: for a process the model cannot be sent to."""
    arm = arguments.get("arm")
    if arm is None or isinstance(arm, Mapping):
        return arguments
    if kind == "run":
        return arguments | {"arm": arm_poses(trace_signals(arguments["trace"]), arm)}
    return arguments | {"arm": {name: arm_poses(trace_signals(trace), arm)
                                for name, (trace, _) in arguments["runs"].items()}}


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
