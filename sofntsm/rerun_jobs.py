"""What a recording of CompletedRuns is made from: sofntsm.rerun_log's log_run and log_comparison
arguments, built without importing the recording code, so that a process handing them to the
forked trace writer (sofntsm.trace_writer) pays for none of it."""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from sofntsm.rerun_urdf import urdf_arm

if TYPE_CHECKING:
    from sofntsm.run import CompletedRun


def run_recording(run: "CompletedRun", to: str | os.PathLike) -> dict[str, Any]:
    """log_run's arguments for a CompletedRun recorded to `to`, the arm from the scenario's nominal
    model (see sofntsm.rerun_log.with_arm_poses for a process that cannot take the model)."""
    return dict(trace=_sent(run.result.trace), events=list(run.result.events), to=to,
                scenario=run.scenario.name,
                controller=run.controller, arm=joint_positions(run), urdf=urdf_arm(run.scenario.model),
                wall_series=run.wall_series)


def comparison_recording(runs: Mapping[str, "CompletedRun"], to: str | os.PathLike) -> dict[str, Any]:
    """log_comparison's arguments for the controllers' CompletedRuns of one scenario, each trace as
    run_recording gives it."""
    first = next(iter(runs.values()))
    return dict(runs={name: (_sent(run.result.trace), list(run.result.events)) for name, run in runs.items()},
                to=to, scenario=first.scenario.name, arm=joint_positions(first), urdf=urdf_arm(first.scenario.model))


def _sent(trace):
    """A spilled Trace itself (read in chunks from its file, sofntsm.trace_writer sends its
    descriptor), else its signals (at most the trace's memory budget)."""
    return trace if getattr(trace, "spilled", False) else trace.signals


def joint_positions(run: "CompletedRun"):
    """The nominal model's forward kinematics (sofntsm.rerun_log.JointPositions); None (no arm
    drawn) for a model that has none."""
    return getattr(run.scenario.model, "joint_positions", None)
