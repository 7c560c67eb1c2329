"""The default Rerun blueprints: the paper's Figs 3-8 in tabs, one panel per joint for any joint count
(Figs 9-11 are the same panels of the noise scenario), the arm and the event log beside them; for a
comparison, Figs 12-14 first and then each controller's own figures. rerun is imported on use."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from sofntsm.figures import (COMPARISON_FIGURES, OTHER, PAPER_FIGURES, component_labels, entity_path,
                             figure_panels, unplaced_signals)

if TYPE_CHECKING:
    import rerun.blueprint as rrb

TIMELINE = "sim_time"  # simulated time, s (stored by rerun as a duration in ns)
WALL_TIMELINE = "wall_time"  # wall-clock time since the run started, s


@dataclass(frozen=True)
class ArmExtent:
    """How the arm was drawn: planar (LineStrips2D, in a 2-D view) or spatial (LineStrips3D), the
    half-width of a 2-D view that holds it, m, and the entities of the URDFs drawn beside a
    comparison's arms (a run's are under /arm)."""

    planar: bool
    reach_m: float
    urdf_paths: tuple[str, ...] = ()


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


def _arm_view(rrb: Any, paths: list[str], arm: ArmExtent) -> Any:
    name = "Arm (desired pose as ghost)"
    reach = arm.reach_m
    if not arm.planar:  # the eye out front and above, far enough off for the whole reach (z up, as URDF's)
        eye = rrb.EyeControls3D(position=(0.6 * reach, -2.0 * reach, 1.2 * reach), look_target=(0.3 * reach, 0.0, 0.2 * reach),
                                eye_up=(0.0, 0.0, 1.0))
        return rrb.Spatial3DView(name=name, origin="/", contents=paths, eye_controls=eye)
    bounds = rrb.VisualBounds2D(x_range=[-reach, reach], y_range=[-reach, reach])
    return rrb.Spatial2DView(name=name, origin="/", contents=paths, visual_bounds=bounds)


def _grid(rrb: Any, name: str, views: list) -> "rrb.Grid":
    return rrb.Grid(*views, grid_columns=2 if len(views) > 1 else 1, name=name)


def _panels(rrb: Any) -> tuple:
    """The side panels and the time panel folded away (the figures get the room), time on sim_time."""
    return (rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
            rrb.TimePanel(timeline=TIMELINE, state="collapsed"))


def _layout(rrb: Any, tabs: list, side: list) -> "rrb.Blueprint":
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Tabs(*tabs, name="Signals"), rrb.Vertical(*side, row_shares=[2, 1][: len(side)]),
                       column_shares=[3, 1]),
        *_panels(rrb),
    )


def run_blueprint(signals: Mapping[str, np.ndarray], *, arm: ArmExtent | None = None,
                  wall_series: Sequence[str] = ()) -> "rrb.Blueprint":
    """Tabs of the paper's figures (one panel per joint, two columns), the arm (if drawn) and the
    event log beside them."""
    import rerun.blueprint as rrb

    tabs = [_grid(rrb, name, views) for name, views in _figure_views(rrb, "", signals).items()]
    if wall_series:
        tabs.append(_grid(rrb, f"Real time ({WALL_TIMELINE} timeline)",
                          [_series_view(rrb, name, [f"/realtime/{name}/**"]) for name in wall_series]))
    side = [rrb.TextLogView(name="Events", origin="/events")]
    if arm is not None:
        side.insert(0, _arm_view(rrb, ["/arm/**"], arm))
    return _layout(rrb, tabs, side)


def comparison_blueprint(signals_by_controller: Mapping[str, Mapping[str, np.ndarray]], *,
                         arm: ArmExtent | None = None) -> "rrb.Blueprint":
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
    if arm is not None:
        arms = [f"/{first}/arm/desired"] + [f"/{name}/arm/actual" for name in names] + list(arm.urdf_paths)
        side.insert(0, _arm_view(rrb, arms, arm))
    return _layout(rrb, tabs, side)
