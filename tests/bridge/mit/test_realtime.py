"""MIT mode in real time over python-can's `virtual` bus: the master's own wall-clock ticks are the
time base (no SYNC), the drives in their thread answering each command."""

from __future__ import annotations

import numpy as np

from bridge.inprocess import InProcessBus
from tests.bridge.conftest import run


def test_a_real_time_run_is_paced_by_the_masters_clock(paper, mit):
    scenario = paper.with_duration(0.5)
    with InProcessBus(scenario, mit, mode="realtime") as setup:
        result = run(scenario, setup.master)
        report = setup.master.report()
        wire = setup.master.wire.as_dict()
    assert result.safe_stop is None and result.trace.length == scenario.n_steps
    timing = report["timing"]
    assert report["mode"] == "realtime" and report["periods"] == scenario.n_steps
    assert 900 <= timing["sync_period"]["p50_us"] <= 1100  # ticks of 1 ms on the wall clock
    assert 0 < timing["sync_to_rpdos"]["p50_us"] < 1000 and timing["sync_to_tpdos"]["p50_us"] > 0
    assert report["measured_load"]["per"] == "wall-clock second"
    # `virtual` in real time hands the master its own frames (CiA 402's master needs its SYNCs): its
    # commands come back, counted as such, and nothing else
    assert wire == {**{k: 0 for k in wire}, "own_echo": 2 * scenario.n_steps}
    t = result.trace["t"]
    assert np.all(np.diff(t) > 0) and np.allclose(np.round(t / 1e-3) * 1e-3, t)


def test_a_real_time_run_ends_safely_when_a_drive_stops_answering(paper, mit):
    from tests.bridge.mit.conftest import mit_timing
    from tests.bridge.mit.test_faults import released

    scenario = paper.with_duration(2.0)
    with InProcessBus(scenario, mit_timing(mit, reply_timeout_ms=50), mode="realtime") as setup:
        def on_step(k):
            if k == 200:
                setup.drive_thread.stop()

        result = run(scenario, setup.master, on_step=on_step)
        while setup.drives.poll(0.05):  # the drives, back, take what was queued: the master's exits
            pass
        state = released(setup)
    assert "no reply from" in result.safe_stop and 200 <= result.trace.length <= 202
    assert state
