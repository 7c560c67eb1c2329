"""A scenario run end to end: controller, hardware and plant from the scenario, the loop, metrics,
and the run folder (metrics.json, trace.csv) written whole or not at all."""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller.base import Controller
from controller.registry import CONTROLLERS
from plant_fmu.plant import PlantFmu
from core.hardware import DirectHardware, HardwareInterface
from core.plant_setup import configure_plant
from core.events import Event
from core.loop import GridReference, RunResult, run_loop
from core.metrics import RunMetrics, trace_metrics
from core.scenario import Scenario, ScenarioError
from sofntsm.outputs import staged_folder

PAPER_CONTROLLERS = ("sofntsm", "boukattaya", "mobayen")  # the paper's Section 4 comparison


@dataclass
class CompletedRun:
    scenario: Scenario
    controller: str
    result: RunResult
    metrics: RunMetrics | None  # None when the run stopped before two periods
    wall_time_s: float
    clamped_commands: int = 0
    bus_report: dict | None = None  # bus runs: load, ignored frames, timing (bridge.protocols.BusMaster.report)
    wall_series: dict | None = None  # real-time bus runs: {name: (wall time s, values)} for the trace

    @property
    def real_time_factor(self) -> float:
        simulated = self.result.trace.length * self.scenario.period_s
        return simulated / self.wall_time_s if self.wall_time_s > 0 else math.inf


def make_controller(scenario: Scenario, name: str, reference=None) -> Controller:
    """The named controller with the scenario's options (load_scenario has checked they fit)."""
    controller_class, _ = CONTROLLERS[name]
    return controller_class(scenario.model, reference or scenario.reference, scenario.controller_options[name],
                            period_s=scenario.period_s)


def run_with_hardware(scenario: Scenario, controller_name: str, hardware: HardwareInterface,
                      on_step: Callable[[int], None] | None = None) -> CompletedRun:
    reference = GridReference(scenario.reference, 0.0, scenario.period_s, scenario.n_steps)
    controller = make_controller(scenario, controller_name, reference)
    started = time.perf_counter()
    result = run_loop(controller, hardware, reference, scenario.period_s, scenario.n_steps, on_step=on_step)
    wall_time_s = time.perf_counter() - started
    trace = result.trace
    metrics = trace_metrics(trace) if trace.length >= 2 else None
    return CompletedRun(scenario, controller_name, result, metrics, wall_time_s,
                        getattr(hardware, "clamped_commands", 0))


def run_direct(scenario: Scenario, controller_name: str, plant: PlantFmu | None = None,
               on_step: Callable[[int], None] | None = None) -> CompletedRun:
    """The scenario with the plant FMU in-process (the `direct` transport)."""
    own_plant = plant is None
    plant = plant or scenario.plant.open()
    try:
        configure_plant(plant, scenario)
        torque_limit = np.array(scenario.torque_limit_nm) if scenario.torque_limit_nm else None
        hardware = DirectHardware(plant, scenario.period_s, scenario.measurement(), torque_limit, scenario.actuation)
        return run_with_hardware(scenario, controller_name, hardware, on_step)
    finally:
        if own_plant:
            plant.close()


def _finite_or_none(value):
    """JSON has no NaN or infinity: a diverged run's metrics are written as null."""
    if isinstance(value, dict):
        return {key: _finite_or_none(item) for key, item in value.items()}
    return value if not isinstance(value, float) or math.isfinite(value) else None


def run_on_bus(scenario: Scenario, controller_name: str, drive_config=None, mode: str = "lockstep",
               can_log: Path | None = None, spec=None, on_step: Callable[[int], None] | None = None) -> CompletedRun:
    """The scenario with the CiA 402 master and the virtual drives around the plant FMU in this
    process, over `spec` (a bridge BusSpec both can share from one process), by default a python-can
    `virtual` channel of their own (the `virtual` transport)."""
    from bridge.inprocess import resolve_drive_config
    from bridge.multibus_inprocess import in_process_setup

    config = resolve_drive_config(drive_config, scenario.n_joints)  # its joint count before the plant is built
    with scenario.plant.open() as plant, \
            in_process_setup(scenario, config, mode, can_log, spec=spec, plant=plant) as setup:
        run = run_with_hardware(scenario, controller_name, setup.master, on_step)
        add_bus_results(run, setup.master, mode, setup.drives)
    return run


def add_bus_results(run: CompletedRun, master, mode: str, drives=None) -> None:
    """What a bus run adds to its run: the master's report (bus.json's top level, as the master saw
    the bus), with the virtual drives' report as its "drives" section where they ran in this process
    (what the drives counted: frames, clamps, faults), and, in real time, the timing series and a
    deadline-miss event per late period."""
    run.bus_report = master.report()
    if drives is not None:
        run.bus_report["drives"] = _plain(drives.report)
    if mode == "realtime":
        run.wall_series = timing_series(master.times)
        trace = run.result.trace  # empty (nothing declared) when the run stopped in its first period
        t_s = trace["t"] if "t" in trace else np.empty(0)
        run.result.events.extend(deadline_miss_events(master.times, t_s))
        run.result.events.sort(key=lambda event: event.t_s)


def _plain(report):
    """A protocol's drive report (a dataclass, bridge.protocols.VirtualDrives.report) as JSON data."""
    return dataclasses.asdict(report) if dataclasses.is_dataclass(report) else report


def deadline_miss_events(times, t_s: np.ndarray) -> list[Event]:
    """Real-time periods whose torque went out after the next SYNC was due, as (t_k in s, text)."""
    n = min(len(times.sync), len(times.rpdos_out), len(t_s))
    late_s = np.asarray(times.rpdos_out[:n]) - np.asarray(times.sync[:n])
    return [Event(float(t_s[k]), f"deadline miss: torque sent {late_s[k] * 1e6:.0f} us after its SYNC "
                                 f"(period {times.period_s * 1e6:.0f} us)", "warning")
            for k in np.flatnonzero(late_s > times.period_s)]


def timing_series(times) -> dict:
    """A real-time run's timing on the wall clock (s from the first SYNC): period jitter, frame latency."""
    sync = np.asarray(times.sync)
    if len(sync) < 2:
        return {}
    n = min(len(sync), len(times.tpdos_in), len(times.rpdos_out))
    seen = np.asarray(times.sync_seen)
    return {
        "sync_period_us": (seen[1:] - sync[0], np.diff(seen) * 1e6),
        "sync_to_tpdos_us": (sync[:n] - sync[0], (np.asarray(times.tpdos_in[:n]) - sync[:n]) * 1e6),
        "sync_to_rpdos_us": (sync[:n] - sync[0], (np.asarray(times.rpdos_out[:n]) - sync[:n]) * 1e6),
    }


def run_summary(run: CompletedRun) -> dict:
    return {
        "scenario": run.scenario.name,
        "scenario_file": str(run.scenario.path),
        "controller": run.controller,
        "period_s": run.scenario.period_s,
        "duration_s": run.result.trace.length * run.scenario.period_s,
        "safe_stop": run.result.safe_stop,
        "clamped_commands": run.clamped_commands,
        "events": [event._asdict() for event in run.result.events],
        "wall_time_s": run.wall_time_s,
        "metrics": _finite_or_none(run.metrics.to_dict()) if run.metrics else None,
        "isv_signal": run.metrics.isv_signal if run.metrics else None,  # the torque ISV integrates
        "bus": run.bus_report,
    }


def write_bus_json(run: CompletedRun, folder: Path) -> None:
    """bus.json of a bus run (load, ignored frames, timing); an extra writer for write_run_dir."""
    if run.bus_report is not None:
        (Path(folder) / "bus.json").write_text(json.dumps(run.bus_report, indent=2) + "\n")


def write_run_dir(run: CompletedRun, out_dir: Path,
                  extra_writers: tuple[Callable[[CompletedRun, Path], Callable[[], object] | None], ...] = (),
                  force: bool = False) -> Path:
    """metrics.json, trace.csv (and whatever extra_writers add, e.g. trace.rrd) into out_dir, built in
    a temporary folder beside it and moved into place, so a failure never leaves a half-written run
    folder. An existing out_dir is replaced only if sofntsm wrote it or it is empty, unless force
    (sofntsm.outputs.check_out_dir; OutputError otherwise). Each extra writer is called with (run,
    folder) before the CSV is written; what it returns, if anything, is called after: a writer may go
    on in the background (rerun's encoder threads, a child process) while the CSV is formatted."""
    with staged_folder(out_dir, "sofntsm run", force) as staging:
        (staging / "metrics.json").write_text(json.dumps(run_summary(run), indent=2, allow_nan=False) + "\n")
        finishers = [writer(run, staging) for writer in extra_writers]
        run.result.trace.write_csv(staging / "trace.csv")
        run.result.trace.write_npz(staging / "trace.npz")
        for finish in finishers:
            if finish is not None:
                finish()
    return Path(out_dir)
