"""Forged or corrupted frames (CAN has no authentication): the master stops in its safe state rather
than run on with data it cannot trust, says why, and counts every frame it saw once."""

from __future__ import annotations

import os
import struct
import subprocess
import time

import can
import numpy as np
import pytest

from bridge.inprocess import InProcessBus
from tests.bridge.conftest import run, with_timing
from tests.bridge.test_faults import SAFE

TPDO1 = struct.Struct("<ii")  # position actual counts, velocity actual units (profile.TPDO_LAYOUT)


class ForgingBus:
    """A bus whose send() passes every frame and, where forge(msg, n) gives frames (n: frames of that
    id sent so far), sends those after it (or instead of it, for replace=True)."""

    def __init__(self, bus, forge, replace: bool = False):
        self._bus, self._forge, self._replace, self._sent = bus, forge, replace, {}

    def send(self, msg, timeout=None):
        n = self._sent.get(msg.arbitration_id, 0)
        self._sent[msg.arbitration_id] = n + 1
        forged = self._forge(msg, n)
        if not (forged and self._replace):
            self._bus.send(msg, timeout)
        for frame in forged:
            self._bus.send(frame, timeout)

    def __getattr__(self, name):
        return getattr(self._bus, name)


def with_position(msg, counts: int, velocity: int | None = None) -> can.Message:
    _, units = TPDO1.unpack(msg.data)
    data = TPDO1.pack(counts, units if velocity is None else velocity)
    return can.Message(arbitration_id=msg.arbitration_id, data=data, is_extended_id=False)


def settled_states(drives, seconds: float = 1.0):
    """The drives' states once the master's safe-stop RPDOs are handled (real time: by their thread)."""
    deadline = time.monotonic() + seconds
    while drives.states() != SAFE and time.monotonic() < deadline:
        time.sleep(0.01)
    return drives.states()


def clean_run(scenario, config):
    with InProcessBus(scenario, config) as setup:
        return run(scenario, setup.master)


def assert_safe_and_consistent(setup, result, clean, reason: str):
    """Stopped for `reason`, the drives disabled at zero torque, the trace kept and the same as the
    clean run's up to the stop: no period ran on the forged data."""
    assert result.safe_stop is not None and reason in result.safe_stop, result.safe_stop
    assert setup.drives.states() == SAFE and np.array_equal(setup.drives.applied_torque_nm(), [0.0, 0.0])
    n = result.trace.length
    assert 0 < n < clean.trace.length
    for name in ("t", "q", "qdot", "tau"):
        assert np.array_equal(result.trace[name], clean.trace[name][:n]), name
    assert result.events[-1].severity == "error" and reason in result.events[-1].text


def test_a_forged_tpdo_right_after_the_genuine_one_stops_the_run(paper, config):
    """The issue's attack: a copy of node 2's TPDO1 with position 0x7FFFFFFF after the genuine one,
    ten times. The first is a second TPDO of the joint in one period: the run stops there."""
    scenario = paper.with_duration(0.2)
    clean = clean_run(scenario, config)

    def forge(msg, n):
        return [with_position(msg, 0x7FFFFFFF)] if msg.arbitration_id == 0x182 and 50 <= n < 60 else []

    with InProcessBus(scenario, config, wrap_drive_bus=lambda bus: ForgingBus(bus, forge)) as setup:
        result = run(scenario, setup.master)
        assert_safe_and_consistent(setup, result, clean, "TxPDO1_node2 (0x182) of joint 'elbow' (node 2) came "
                                                         "twice in one period")
        assert setup.master.report()["frames_received"]["rejected"]["extra_tpdo"] == 1
    assert result.trace.length == 50
    assert np.all(np.abs(result.trace["q"]) < 3.0)  # the arm went nowhere near the forged 21475 rad


@pytest.mark.parametrize("forged, reason", [
    (lambda msg: with_position(msg, 0x7FFFFFFF), "position actual 2147483647 counts = -21474.8 rad is outside"),
    (lambda msg: with_position(msg, TPDO1.unpack(msg.data)[0] + 150_000), "position actual jumped from"),
    (lambda msg: with_position(msg, TPDO1.unpack(msg.data)[0], velocity=600_000), "is beyond +-max_velocity_rad_s"),
])
def test_a_corrupted_tpdo_with_implausible_values_stops_the_run(paper, config, forged, reason):
    """The genuine TPDO1 of node 2 replaced (one frame, the right id and length): a position outside
    the joint's range, a jump of 1.5 rad its velocity does not explain, a velocity beyond the
    joint's: the run stops in the period that read it, before its torque is computed."""
    scenario = paper.with_duration(0.2)
    clean = clean_run(scenario, config)

    def forge(msg, n):
        return [forged(msg)] if msg.arbitration_id == 0x182 and n == 50 else []

    with InProcessBus(scenario, config, wrap_drive_bus=lambda bus: ForgingBus(bus, forge, replace=True)) as setup:
        result = run(scenario, setup.master)
        assert_safe_and_consistent(setup, result, clean, reason)
        assert "joint 'elbow' (node 2) TPDOs not plausible" in result.safe_stop
        assert setup.master.report()["implausible_periods"] == 1
    assert result.trace.length == 50


def test_the_paper_runs_are_far_inside_the_plausibility_margins(paper_noise, config):
    """The measurement-noise case, the one nearest the margins (0.16 rad steps its velocity does not
    explain, against 1 rad allowed), runs over the bus to the end."""
    scenario = paper_noise.with_duration(2.0)
    with InProcessBus(scenario, config) as setup:
        result = run(scenario, setup.master)
    assert result.safe_stop is None


@pytest.mark.parametrize("extra", [1, 19])
def test_extra_syncs_stop_the_run_instead_of_delaying_it(paper, config, extra):
    """A burst of SYNCs the master did not send: each drive answers them all (their plant runs on),
    so every later TPDO would be stale. The master sees the first as not its own: safe stop."""
    scenario = paper.with_duration(0.2)
    clean = clean_run(scenario, config)
    with InProcessBus(scenario, config) as setup:
        injector = setup.open_peer()
        try:
            def on_step(k):
                if k == 60:
                    for _ in range(extra):
                        injector.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))

            result = run(scenario, setup.master, on_step=on_step)
        finally:
            injector.shutdown()
        assert_safe_and_consistent(setup, result, clean, "a SYNC on")
        assert "that this master did not send (data none)" in result.safe_stop
        assert setup.master.report()["frames_received"]["rejected"]["foreign_sync"] == 1
    assert result.trace.length == 61  # the periods up to the burst, not one after


def test_a_replayed_sync_is_given_away_by_the_drives_answering_it(paper, config):
    """A copy of the master's last SYNC (its counter too) passes as its echo; the drives answer it,
    and their second set of TPDOs in the period stops the run."""
    scenario = paper.with_duration(0.2)
    clean = clean_run(scenario, config)
    with InProcessBus(scenario, config) as setup:
        injector = setup.open_peer()
        try:
            def on_step(k):
                if k == 60:  # the master's SYNC of period 60 carried counter 61
                    injector.send(can.Message(arbitration_id=0x080, data=bytes([61]), is_extended_id=False))

            result = run(scenario, setup.master, on_step=on_step)
        finally:
            injector.shutdown()
        assert_safe_and_consistent(setup, result, clean, "came after its period's TPDOs were all in")


@pytest.mark.parametrize("frame, reason", [
    (dict(arbitration_id=0x202, data=struct.pack("<Hh", 0x0F, 3000)), "an RPDO (0x202)"),
    # SDO expedited download of 0x6072 (max torque) = 32767 to node 1
    (dict(arbitration_id=0x601, data=bytes([0x2B, 0x72, 0x60, 0x00, 0xFF, 0x7F, 0, 0])),
     "an SDO download request to node 1"),
])
def test_a_command_the_master_did_not_send_stops_the_run(paper, config, frame, reason):
    scenario = paper.with_duration(0.2)
    clean = clean_run(scenario, config)
    with InProcessBus(scenario, config) as setup:
        injector = setup.open_peer()
        try:
            def on_step(k):
                if k == 60:
                    injector.send(can.Message(is_extended_id=False, **frame))

            result = run(scenario, setup.master, on_step=on_step)
        finally:
            injector.shutdown()
        assert_safe_and_consistent(setup, result, clean, reason)
        assert setup.master.report()["frames_received"]["rejected"]["foreign_command"] == 1


def test_real_time_a_sync_without_the_masters_counter_stops_the_run(paper, config):
    scenario = paper.with_duration(0.5)
    tolerant = with_timing(config, tpdo_missing_periods=500, sync_missing_periods=500, rpdo_missing_periods=500)
    with InProcessBus(scenario, tolerant, mode="realtime") as setup:
        injector = setup.open_peer()
        try:
            def on_step(k):
                if k == 100:
                    injector.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))

            result = run(scenario, setup.master, on_step=on_step)
        finally:
            injector.shutdown()
        states = settled_states(setup.drives)
    assert result.safe_stop is not None and "a SYNC with no counter on" in result.safe_stop, result.safe_stop
    assert "this master's next carries" in result.safe_stop
    assert 100 <= result.trace.length < scenario.n_steps and states == SAFE


def test_real_time_more_tpdos_than_syncs_stop_the_run(paper, config):
    scenario = paper.with_duration(0.5)
    tolerant = with_timing(config, tpdo_missing_periods=500, sync_missing_periods=500, rpdo_missing_periods=500)

    def forge(msg, n):
        return [with_position(msg, TPDO1.unpack(msg.data)[0])] if msg.arbitration_id == 0x181 and n == 100 else []

    with InProcessBus(scenario, tolerant, mode="realtime", wrap_drive_bus=lambda bus: ForgingBus(bus, forge)) as setup:
        result = run(scenario, setup.master)
        states = settled_states(setup.drives)
    assert result.safe_stop is not None and "TxPDO1_node1 (0x181) of joint 'shoulder' (node 1) came more often " \
                                            "than SYNCs came" in result.safe_stop, result.safe_stop
    assert states == SAFE


class CountingBus:
    """Counts the frames recv() hands out."""

    def __init__(self, bus):
        self._bus, self.received = bus, 0

    def recv(self, timeout=None):
        msg = self._bus.recv(timeout)
        self.received += msg is not None
        return msg

    def __getattr__(self, name):
        return getattr(self._bus, name)


def test_every_frame_the_master_receives_is_counted_once(paper, config):
    """Genuine frames, garbage and forged frames on the master's own ids that no drive acts on:
    handled + ignored + own echo + rejected = received, as counted at the bus."""
    scenario = paper.with_duration(0.2)
    buses = []
    with InProcessBus(scenario, config, wrap_master_bus=lambda bus: buses.append(CountingBus(bus)) or buses[0]) as setup:
        injector = setup.open_peer()
        counted_at = {}
        try:
            def on_step(k):
                if k == 0:
                    counted_at["start"] = buses[0].received - setup.master.traffic.received
                if k == 50:
                    for cob, data in ((0x080, b"\x01\x02"), (0x201, bytes(3)), (0x000, b"\x01"), (0x7E0, b""),
                                      (0x185, bytes(8)), (0x181, bytes(2)), (0x602, b"\x40" + bytes(7))):
                        injector.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))

            result = run(scenario, setup.master, on_step=on_step)
            received = buses[0].received - counted_at["start"]
            report = setup.master.report()
        finally:
            injector.shutdown()
    assert result.safe_stop is None
    frames = report["frames_received"]
    assert frames["total"] == received
    assert sum(frames["handled"].values()) + frames["ignored"] + frames["own_echo"] + \
        sum(frames["rejected"].values()) == received
    assert frames["handled"]["tpdo"] == 4 * scenario.n_steps
    assert report["ignored_frames"]["forged_own_id"] == 4  # the SYNC, RPDO, NMT and SDO request above
    assert report["ignored_frames"]["own_echo"] == 0


def test_a_stall_of_the_whole_process_is_not_taken_for_a_lost_heartbeat(paper, config):
    """The cause of the fuzz runs' "heartbeat of joint 'elbow' (node 2) lost: none for 488 ms": the
    process descheduled for about 450 ms (a loaded machine) stalls the in-process drives' heartbeat
    producers with the master; the master, back first, measured the stall against the drive. It now
    restarts the window after a pause of its own (counted), and a drive that is gone is still found."""
    scenario = paper.with_duration(1.0)
    with InProcessBus(scenario, config) as setup:
        def on_step(k):
            if k == 300:
                pid = os.getpid()
                stopper = subprocess.Popen(["sh", "-c", f"kill -STOP {pid}; sleep 0.45; kill -CONT {pid}"])
                time.sleep(0.4)  # stopped meanwhile: back with the sleep over, as the producers are
                stopper.wait(10)  # (on a slow machine the stop may come later: within this period still)

        result = run(scenario, setup.master, on_step=on_step)
        stalls = setup.master.master_stalls
    assert result.safe_stop is None, result.safe_stop
    assert stalls >= 1


class FilterRecorder:
    """Stands in for a socketcan bus (bridge.bus.filter_to_ids installs kernel filters only there):
    records the filters set, passes everything else to the bus it wraps."""

    def __init__(self, bus):
        self._bus, self.filters = bus, None

    def set_filters(self, filters=None):
        self.filters = filters

    def __getattr__(self, name):
        return getattr(self._bus, name)


def test_on_socketcan_the_master_filters_to_the_ids_it_uses(paper, config, monkeypatch):
    """Its own ids (to count what others send on them), the drives' TPDOs, heartbeats, EMCYs and SDO
    responses of nodes 1 and 2: nothing else wakes it. On other buses no filters (python-can would
    filter in Python, per frame)."""
    import can.interfaces.socketcan

    scenario = paper.with_duration(0.05)
    with InProcessBus(scenario, config) as plain:
        run(scenario, plain.master)
        assert plain.master.report()["kernel_filters"] is None
    monkeypatch.setattr(can.interfaces.socketcan, "SocketcanBus", FilterRecorder)
    buses = []
    with InProcessBus(scenario, config, wrap_master_bus=lambda bus: buses.append(FilterRecorder(bus)) or buses[0]) as setup:
        result = run(scenario, setup.master)
        report = setup.master.report()
    ids = {0x000, 0x080, 0x201, 0x202, 0x601, 0x602, 0x181, 0x182, 0x281, 0x282, 0x701, 0x702, 0x081, 0x082,
           0x581, 0x582}
    assert result.safe_stop is None
    assert buses[0].filters == [{"can_id": cob, "can_mask": 0x7FF, "extended": False} for cob in sorted(ids)]
    assert report["kernel_filters"] == buses[0].filters



def test_the_collection_before_a_real_time_run_is_not_counted_against_the_drives(paper, config, monkeypatch):
    # a process that has run much before (the whole test suite) has a big heap: the full collection at
    # the start of a real-time run took 650-800 ms there, and the first TPDOs' allowance ran out during it
    import gc

    monkeypatch.setattr(gc, "collect", lambda *args: time.sleep(0.8))
    scenario = paper.with_duration(0.2)
    tolerant = with_timing(config, tpdo_missing_periods=500, sync_missing_periods=500, rpdo_missing_periods=500)
    with InProcessBus(scenario, tolerant, mode="realtime") as setup:
        result = run(scenario, setup.master)
    assert result.safe_stop is None and result.trace.length == scenario.n_steps
