"""What `sofntsm tune` writes from its trials: the rows of trials.parquet, the choice among the Pareto
front, gains.toml and pareto.md.

The chosen trial is the front's compromise: each objective scaled to [0, 1] over the front (its best
value on the front 0, its worst 1), the trial nearest the point where all are 0 (Euclidean; the
lower trial number on a tie). With one objective it is the best trial. gains.toml is a scenario
file: an `include` of the study's base scenario and the chosen values of the axes under
`controllers.NAME` as a `[controllers.NAME]` table, so `sofntsm run OUT/gains.toml` runs the base
with the tuned gains, and the table can be copied into any scenario file."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np

from core.scenario import Scenario, load_scenario, scenario_tables
from sofntsm.study.points import copy_override, set_value, write_point_file
from sofntsm.study.study_file import Study

GAINS = "gains"  # OUT/gains.toml
STATES = {"COMPLETE": "complete", "FAIL": "failed", "RUNNING": "running"}


def trial_rows(study: Study, trials) -> list[dict]:
    """One row per Optuna trial (FrozenTrial), by number: trial, the parameters, state, error and
    the objectives (NaN unless complete)."""
    rows = []
    for trial in sorted(trials, key=lambda t: t.number):
        complete = trial.state.name == "COMPLETE"
        row = {"trial": trial.number, **{axis.key: trial.params.get(axis.key, math.nan) for axis in study.axes},
               "state": STATES.get(trial.state.name, trial.state.name.lower()), "error": trial.user_attrs.get("error")}
        values = trial.values if complete else [math.nan] * len(study.metrics)
        row.update(zip(study.metrics, (float(value) for value in values)))
        rows.append(row)
    return rows


def choose(study: Study, rows: list[dict], pareto: list[int]) -> int | None:
    """The compromise of the front (see the module's docstring); None if the front is empty."""
    if not pareto:
        return None
    front = np.array([[row[name] for name in study.metrics] for row in rows if row["trial"] in pareto])
    numbers = [row["trial"] for row in rows if row["trial"] in pareto]
    low, high = front.min(axis=0), front.max(axis=0)
    span = np.where(high > low, high - low, 1.0)
    distance = np.linalg.norm((front - low) / span, axis=1)
    return min(zip(distance, numbers))[1]


def write_gains(study: Study, controller: str, base: Scenario, rows: list[dict], chosen: int, out_dir: Path) -> Path:
    """OUT/gains.toml with the chosen trial's controller values, checked by loading it as a scenario."""
    row = next(row for row in rows if row["trial"] == chosen)
    resolved = copy.deepcopy(scenario_tables(base.path))
    override: dict = {}
    for i, axis in enumerate(study.axes):
        if axis.path[:2] != ("controllers", controller):
            continue  # not a gain of the controller: a tuned plant or model value stays in trials.parquet
        value = [row[axis.key]] * base.model.n_joints if axis.per_joint else row[axis.key]
        set_value(resolved, axis.path, value, study.path, f"axes[{i}].key")
        copy_override(resolved, override, axis.path)
    target = write_point_file(Path(out_dir), base.path, GAINS, override)
    load_scenario(target)
    return target


def pareto_markdown(study: Study, rows: list[dict], pareto: list[int], chosen: int | None, gains: Path | None,
                    out_dir: Path) -> str:
    header = ["trial", *(axis.key for axis in study.axes), *(f"{name} (sum over joints)" for name in study.metrics)]
    failed = sum(row["state"] != "complete" for row in rows)
    lines = [f"# Tuning {study.name}: the Pareto front ({len(pareto)} of {len(rows)} trials, {failed} failed)", "",
             "| " + " | ".join(header) + " |", "|" + "---:|" * len(header)]
    for row in rows:
        if row["trial"] in pareto:
            mark = " (chosen)" if row["trial"] == chosen else ""
            cells = [f"{row['trial']}{mark}", *(f"{row[axis.key]:.5g}" for axis in study.axes),
                     *(f"{row[name]:.5g}" for name in study.metrics)]
            lines.append("| " + " | ".join(cells) + " |")
    if chosen is None:
        lines += ["", "No trial completed: no gains chosen."]
    else:
        lines += ["", f"Chosen: trial {chosen}, the front's compromise (each objective scaled to [0, 1] over the "
                      f"front, the trial nearest 0 in all); its gains: `{gains.relative_to(out_dir)}` "
                      f"(`sofntsm run {gains}`)."]
    return "\n".join(lines) + "\n"
