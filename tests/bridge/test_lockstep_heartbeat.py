"""In lockstep the in-process drives' heartbeats go out with the channel's traffic (bridge.lockstep's
periodic tasks), not only from a producer thread of their own: a producer thread that cannot run
(waiting for the GIL behind the master's loop, or for a core on a loaded machine: issue 10's "heartbeat
lost: 354 ms (timeout 350 ms)") no longer makes a live drive look lost, and a drive whose heartbeat
stops is still found."""

from __future__ import annotations

import threading
import time

import can
import pytest

from bridge.inprocess import InProcessBus
from bridge.lockstep import LockstepBus
from tests.bridge.conftest import run, with_timing

STALL_S = 0.5  # longer than the heartbeat timeout (350 ms) by itself


@pytest.fixture
def stalled_producer_threads(monkeypatch):
    """Every heartbeat sent from a thread other than the master's waits STALL_S first, as a producer
    thread that gets neither the GIL nor a core for that long; the senders' threads are counted."""
    send, senders = LockstepBus.send, {"master": 0, "other": 0}

    def stalling_send(self, msg: can.Message, timeout: float | None = None) -> None:
        if 0x701 <= msg.arbitration_id <= 0x77F:
            if threading.current_thread() is threading.main_thread():
                senders["master"] += 1
            else:
                senders["other"] += 1
                time.sleep(STALL_S)
        send(self, msg, timeout)

    monkeypatch.setattr(LockstepBus, "send", stalling_send)
    return senders


def slowly(k: int) -> None:
    time.sleep(0.0005)  # the run lasts longer than a heartbeat timeout in wall-clock time


def test_a_live_drive_whose_producer_thread_stalls_is_not_lost(paper, config, stalled_producer_threads):
    scenario = paper.with_duration(2.0)  # some 1.5-3 s of wall clock with the sleeps
    with InProcessBus(scenario, config) as setup:
        started = time.monotonic()
        result = run(scenario, setup.master, on_step=slowly)
        elapsed = time.monotonic() - started
        handled = setup.master.report()["frames_received"]["handled"]["heartbeat"]
    assert result.safe_stop is None, result.safe_stop
    assert elapsed > 1.0  # several heartbeat timeouts
    assert stalled_producer_threads["master"] >= 2 * 10  # two drives, a heartbeat per 100 ms of the run
    assert handled >= 2 * 10  # the master took them in the run


def test_a_drive_whose_heartbeat_stops_is_still_lost(paper, config, stalled_producer_threads):
    scenario = paper.with_duration(5.0)
    fast = with_timing(config, heartbeat_producer_ms=20, heartbeat_timeout_ms=200)
    with InProcessBus(scenario, fast) as setup:
        silenced = {}

        def on_step(k):
            slowly(k)
            if k == 300:
                setup.drives.joints[1].node.nmt.stop_heartbeat()  # node 2 still answers PDOs
                silenced["at"] = time.monotonic()

        result = run(scenario, setup.master, on_step=on_step)
        stopped = time.monotonic()
    assert result.safe_stop is not None and "heartbeat of joint 'elbow' (node 2) lost" in result.safe_stop
    assert 300 < result.trace.length < scenario.n_steps
    assert stopped - silenced["at"] < 0.2 + 0.02 + 0.5  # the timeout, a heartbeat period, margin
