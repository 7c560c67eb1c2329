"""One run of a study, as a worker executes it: the point's scenario file loaded, run on the direct
loop with the worker's plant FMU (one per worker process or thread, kept across its runs), the kept
metrics per joint returned with the safe-stop reason or the error text. It never raises: a point
that fails is a result like any other. A job with a trace file also writes the run's Rerun trace
there (study.traces re-runs the worst points so; the study's own runs carry none)."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path

_local = threading.local()  # the worker's plant FMU


@dataclass(frozen=True)
class Job:
    key: str  # ResolvedPoint.key(controller)
    scenario_file: str
    controller: str
    metrics: tuple[str, ...]
    trace_file: str | None = None  # an .rrd path: record the run's trace there


def _plant(source):
    """The worker's plant of the scenario's kind (core.plant_source); configuring it for a scenario puts
    every parameter the scenario does not set back at its start value (core.plant_setup), so a run sees
    nothing of the runs before it."""
    if getattr(_local, "source", None) != source:
        _drop_plant()
    if getattr(_local, "plant", None) is None:
        _local.plant, _local.source = source.open(), source
    return _local.plant


def _drop_plant() -> None:
    """After a plant error the instance may be unusable: the next run gets a fresh one."""
    plant = getattr(_local, "plant", None)
    _local.plant = None
    if plant is not None:
        try:
            plant.close()
        except Exception:  # noqa: BLE001 - it is being thrown away
            pass


def run_job(job: Job) -> dict:
    """{"metrics": {"iae_joint1": ...}, "safe_stop": reason | None, "error": text | None, "wall_time_s"};
    with a trace file also "trace_file": the .rrd written, None if the run has no period to record,
    and "trace_error": why it could not be written (the run's own result is kept apart from it)."""
    from core.scenario import load_scenario
    from plant_fmu.plant import PlantError
    from sofntsm.run import run_direct

    started = time.perf_counter()
    result = {"metrics": {}, "safe_stop": None, "error": None}
    try:
        scenario = load_scenario(job.scenario_file)
        run = run_direct(scenario, job.controller, plant=_plant(scenario.plant))
        result["safe_stop"] = run.result.safe_stop
        values = run.metrics.to_dict() if run.metrics else {}
        for name in job.metrics:
            for joint, value in values.get(name, {}).items():
                result["metrics"][f"{name}_{joint}"] = value if math.isfinite(value) else math.nan
        if job.trace_file is not None:
            result.update(_write_trace(run, job.trace_file))
    except Exception as error:  # noqa: BLE001 - a failing point is recorded, never ends the study
        if isinstance(error, PlantError):
            _drop_plant()
        result["error"] = f"{type(error).__name__}: {error}"
    result["wall_time_s"] = time.perf_counter() - started
    return result


def _write_trace(run, trace_file: str) -> dict:
    from sofntsm.rerun_log import write_run_rrd

    target = Path(trace_file)
    try:
        written = write_run_rrd(run, target.parent, target.name)
    except Exception as error:  # noqa: BLE001 - the run's metrics stand without its trace
        return {"trace_file": None, "trace_error": f"{type(error).__name__}: {error}"}
    return {"trace_file": None if written is None else str(written), "trace_error": None}
