"""add_bus_results on a real-time run that stopped in its first period: the trace holds no column yet."""

from __future__ import annotations

from types import SimpleNamespace

from bridge.timing import CycleTimes
from core.loop import RunResult
from core.trace import Trace
from sofntsm.run import CompletedRun, add_bus_results


def test_a_real_time_run_stopped_before_its_first_period_keeps_its_report():
    times = CycleTimes(period_s=1e-3)
    times.sync.append(10.0)  # a SYNC went out, no period was served
    master = SimpleNamespace(times=times, report=lambda: {"bus": "virtual"})
    run = CompletedRun(scenario=None, controller="sofntsm", metrics=None, wall_time_s=0.1,
                       result=RunResult(Trace(5), safe_stop="t = 0.000000 s: TPDOs missing"))
    add_bus_results(run, master, "realtime")
    assert run.bus_report == {"bus": "virtual"}
    assert run.result.events == []
    assert run.wall_series is not None
