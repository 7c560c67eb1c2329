"""Real-time mode: SYNC from python-can's periodic send, the drives integrating as SYNCs come,
the jitter, deadline misses and latencies reported."""

from __future__ import annotations

import gc
import time

import numpy as np
import pytest

from bridge.inprocess import InProcessBus
from bridge.cia402.master import Cia402Master
from tests.bridge.conftest import LossyBus, run, with_timing
from tests.bridge.test_faults import SAFE, drop_after


def test_real_time_run_reports_its_timing(paper, config):
    scenario = paper.with_duration(0.3)
    # a shared 2-core machine stalls Python threads for tens of ms now and then: wide watchdogs
    tolerant = with_timing(config, tpdo_missing_periods=500, sync_missing_periods=500, rpdo_missing_periods=500)
    with InProcessBus(scenario, tolerant, mode="realtime") as setup:
        result = run(scenario, setup.master)
        report = setup.master.report()
        syncs_seen = len(setup.master.times.sync_seen)
    assert result.safe_stop is None and result.trace.length == scenario.n_steps
    timing = report["timing"]
    assert report["periods"] >= scenario.n_steps - 1 and syncs_seen >= scenario.n_steps
    assert 900 <= timing["sync_period"]["p50_us"] <= 1100  # paced by the wall clock at 1 kHz
    for name in ("sync_jitter", "sync_to_tpdos", "sync_to_rpdos"):
        stats = timing[name]
        assert 0 <= stats["p50_us"] <= stats["p99_us"] <= stats["max_us"]
    assert timing["deadline_misses"] >= timing["skipped_periods"] >= 0
    assert report["measured_load"]["per"] == "wall-clock second"
    # the trace's time is the SYNCs': whole periods, increasing
    t = result.trace["t"]
    assert np.all(np.diff(t) > 0) and np.allclose(np.round(t / 1e-3) * 1e-3, t)


def test_the_synchronous_bus_needs_lockstep(paper, config):
    with pytest.raises(ValueError, match="the synchronous bus is for lockstep"):
        InProcessBus(paper, config, mode="realtime", synchronous=True)


def test_real_time_missing_tpdo_stops_the_run_safely(paper, config):
    scenario = paper.with_duration(2.0)
    # the drives' own watchdogs wide: the master's TPDO timeout is what this shows
    # 100 periods: a shared CI machine stalls a thread for tens of ms now and then
    timing = with_timing(config, tpdo_missing_periods=100, sync_missing_periods=500, rpdo_missing_periods=500)
    lossy = lambda bus: LossyBus(bus, drop_after(0x282, 100))  # noqa: E731
    with InProcessBus(scenario, timing, mode="realtime", wrap_drive_bus=lossy) as setup:
        started = time.monotonic()
        result = run(scenario, setup.master)
        elapsed = time.monotonic() - started
        deadline = time.monotonic() + 1.0  # the drives' thread takes the safe-stop RPDOs as they come
        while setup.drives.states() != SAFE and time.monotonic() < deadline:
            time.sleep(0.005)
        states, torque = setup.drives.states(), setup.drives.applied_torque_nm()
    assert result.safe_stop is not None
    assert "no TxPDO2_node2 (0x282) of joint 'elbow' (node 2) for" in result.safe_stop
    assert "(100 periods allowed)" in result.safe_stop
    assert 0 < result.trace.length <= 100  # periods served before the TPDO went missing (fewer if some were skipped)
    assert elapsed < 0.1 + 0.1 + 1.0  # 100 periods, the timeout, margin for a loaded machine
    assert states == SAFE and np.array_equal(torque, [0.0, 0.0])


def test_a_stall_of_the_master_is_not_blamed_on_the_drives(paper, config):
    """The master's thread stops for four times the TPDO timeout while the drives keep answering
    every SYNC: the TPDOs wait in its queue, so no drive is lost; the periods it missed are
    reported as skipped."""
    scenario = paper.with_duration(0.5)
    timing = with_timing(config, tpdo_missing_periods=150, sync_missing_periods=2000, rpdo_missing_periods=2000)
    with InProcessBus(scenario, timing, mode="realtime") as setup:
        def stall(k):
            if k == 100:
                time.sleep(0.6)

        result = run(scenario, setup.master, on_step=stall)
        skipped = setup.master.times.skipped_cycles
    assert result.safe_stop is None, result.safe_stop
    assert skipped >= 550  # about 600 SYNCs went by during the stall


def test_the_real_time_section_runs_with_the_collector_frozen(paper, config):
    """A full garbage collection of the loaded project lasts many periods: what exists before the
    cyclic exchange is frozen out of its reach for the run, and collectable again after it."""
    scenario = paper.with_duration(0.05)
    frozen = []

    def count(k):  # once: gc.get_freeze_count() walks the frozen objects (milliseconds)
        if k == 10:
            frozen.append(gc.get_freeze_count())

    # what is tested is the collector, not the timing: watchdogs wide enough for a loaded machine
    timing = with_timing(config, tpdo_missing_periods=1000, sync_missing_periods=2000, rpdo_missing_periods=2000)
    with InProcessBus(scenario, timing, mode="realtime") as setup:
        result = run(scenario, setup.master, on_step=count)
    assert result.safe_stop is None, result.safe_stop
    assert frozen[0] > 10_000  # the modules, functions and set-up of the whole process
    assert gc.get_freeze_count() == 0
