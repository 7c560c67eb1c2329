"""The paper's figures as data, shared by the Rerun blueprint (sofntsm.rerun_blueprint) and the static
report (sofntsm.report): which signals each figure overlays, one panel per joint for any joint count
(or all components in one panel), their units, names and colours.

A per-joint signal "q" of shape (n_steps, n) has components "1" ... "n"; the adaptive parameters
v_hat and a_hat are numbered from 0 as in the paper (v̂0, v̂1, v̂2); a scalar signal such as
"m2_actual" has one component, "". No rerun or matplotlib here: both are imported where they draw.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from core.events import Event

if TYPE_CHECKING:
    from core.trace import Trace

# Parameters numbered from 0 as in the paper (v̂0, v̂1, v̂2; â0, â1, â2); all else counts joints from 1.
ZERO_BASED = frozenset({"v_hat", "a_hat"})
# The arm's pose: the plant's true joint angles where the trace has them (measured ones may be noisy).
ARM_POSE_SIGNALS = ("q_true", "q")
# The payload mass the plant reports: "m2_actual" (the FMU's output), "m2" in run folders written before.
LOAD_SIGNALS = ("m2_actual", "m2")
UNITS = {
    "q": "rad", "q_desired": "rad", "q_true": "rad", "e": "rad",
    "qdot": "rad/s", "qdot_desired": "rad/s", "qdot_true": "rad/s", "edot": "rad/s",
    "eddot": "rad/s²", "qddot_est": "rad/s²", "qddot_true": "rad/s²",
    "tau": "N m", "tau_d": "N m", "tau_eq": "N m", "tau_au": "N m", "tau_dot": "N m/s",
    **dict.fromkeys(LOAD_SIGNALS, "kg"),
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
    Figure("load", "Load mass m2", PLANT, LOAD_SIGNALS, per_joint=False, unit="kg"),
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
    """The panels of a figure a run can fill: [(panel title, [(signal, component label), ...]), ...],
    one per joint of the widest of its signals."""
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


def controller_color(name: str, k: int) -> tuple[int, int, int]:
    return CONTROLLER_COLORS.get(name, SERIES_COLORS[k % len(SERIES_COLORS)])


TEXT_LOG_LEVEL = {"info": "INFO", "warning": "WARN", "error": "ERROR"}  # an event's severity in rerun


def event_rows(events: Sequence[Event]) -> list[tuple[float, str, str]]:
    """(t in s, text, TextLog level) sorted by time."""
    return sorted((float(e.t_s), e.text, TEXT_LOG_LEVEL[e.severity]) for e in events)
