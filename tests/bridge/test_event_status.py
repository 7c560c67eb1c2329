"""The statusword in an event-driven TPDO ([pdo] status = "on_change"): the drive file's table, the
bus load it saves, the virtual drive's inhibit time and event timer, and the master taking it at
any time, seeing a fault in it at once and stopping when it stops coming."""

from __future__ import annotations

import dataclasses
import re
import time

import can
import numpy as np
import pytest

from bridge import protocols
from bridge.busload import BusLoadError, EventFrame, cycle_load, frame_bits
from bridge.cia402 import cob_ids
from bridge.cia402 import profile as cia402
from bridge.cia402.config import PdoMapping
from bridge.cia402.master import Cia402Master
from bridge.cia402.profile import State
from bridge.drive_config import DEFAULT_DRIVE_CONFIG, load_drive_config
from bridge.inprocess import InProcessBus
from sofntsm.cli import EXIT_BAD_INPUT, main
from tests.bridge.conftest import SCENARIOS, LossyBus, run, with_timing
from tests.bridge.test_faults import SAFE, drop_after
from tests.bridge.test_forged_frames import ForgingBus

ON_CHANGE = PdoMapping("on_change", status_inhibit_ms=10.0, status_event_timer_ms=20)
TWO_BUSES = DEFAULT_DRIVE_CONFIG.parent / "virtual_six_joint_two_buses.toml"


def on_change(config, **pdo):
    return dataclasses.replace(config, pdo=dataclasses.replace(ON_CHANGE, **pdo))


# --- bus load ------------------------------------------------------------------------------------
def test_the_two_bus_arm_at_1_khz_needs_the_hand_counted_load():
    """Per bus and 1 ms period: SYNC (1 byte, 65 bits), three drives' TPDO1 (8 bytes, 135) and RPDO1
    (4 bytes, 95) every period, their status TPDO2 (2 bytes, 75 bits) at most once per 10 ms."""
    config = load_drive_config(TWO_BUSES)
    arm = dataclasses.replace(config, joints=config.joints[:3])
    frames = protocols.for_config(config).cycle_frame_lengths(arm)
    load = cycle_load(frames, 1e-3, 1_000_000)
    hand = 65 + 3 * (135 + 95) + 3 * 75 / 10
    assert load.bits_per_cycle == pytest.approx(hand) == 777.5
    assert load.percent == pytest.approx(77.75)
    assert load.frames_per_s == pytest.approx(7000 + 3 * 100)  # the status TPDOs at 100/s each at worst
    assert load.event_frames == 3
    sync_mapping = dataclasses.replace(arm, pdo=PdoMapping())
    assert cycle_load(protocols.for_config(config).cycle_frame_lengths(sync_mapping), 1e-3,
                      1_000_000).bits_per_cycle == 65 + 3 * (135 + 95 + 95) == 1040


def test_an_event_frame_counts_once_per_its_inhibit_time_or_period():
    assert EventFrame(2, 0.01).per_period(1e-3) == pytest.approx(0.1)
    assert EventFrame(2, 0.0).per_period(1e-3) == 1.0  # no inhibit: as often as every period
    assert EventFrame(2, 1e-3).per_period(4e-3) == 1.0  # a period longer than the inhibit time
    fd = cycle_load([1, 8, EventFrame(2, 0.01)], 1e-3, 1_000_000, fd=True, data_bitrate=5_000_000)
    every = cycle_load([1, 8, 2], 1e-3, 1_000_000, fd=True, data_bitrate=5_000_000)
    once = cycle_load([1, 8], 1e-3, 1_000_000, fd=True, data_bitrate=5_000_000)
    assert fd.busy_s == pytest.approx(once.busy_s + 0.1 * (every.busy_s - once.busy_s))


def test_a_refused_load_with_event_frames_says_what_it_counted(config, paper):
    slow = dataclasses.replace(on_change(config), bitrate=500_000)
    with pytest.raises(BusLoadError) as error:
        Cia402Master(None, slow, paper.period_s)
    bits = 65 + 2 * (135 + 95) + 2 * frame_bits(2) / 10
    assert str(error.value).startswith(
        f"{config.path}: bus.max_load_percent: 7 frames, 2 of them event-driven (0.2 at their worst-case rate) "
        f"per 1 ms period need {bits:g} bits (worst-case bit stuffing), {bits / 5:.0f} % of 500 kbit/s")


# --- the drive file ------------------------------------------------------------------------------
def _drive_file(tmp_path, pdo: str, eds: str | None = None):
    text = DEFAULT_DRIVE_CONFIG.read_text().replace('eds = "../cia402/data/virtual_cia402_drive.eds"',
                                                    f'eds = "{eds or cia402.EDS_PATH}"')
    path = tmp_path / "drives.toml"
    path.write_text(text.replace("[timing]", f"[pdo]\n{pdo}\n\n[timing]", 1))
    return path


@pytest.mark.parametrize("pdo, key, problem", [
    ('status = "on_change"\nstatus_inhibit_ms = 10', "pdo.status_event_timer_ms", "missing: status = \"on_change\""),
    ('status = "on_change"\nstatus_event_timer_ms = 100', "pdo.status_inhibit_ms", "missing"),
    ('status = "on_change"\nstatus_inhibit_ms = 10\nstatus_event_timer_ms = 0', "pdo.status_event_timer_ms",
     "must be >= 1"),
    ('status = "on_change"\nstatus_inhibit_ms = 10\nstatus_event_timer_ms = 10', "pdo.status_event_timer_ms",
     "must exceed status_inhibit_ms (10)"),
    ('status = "on_change"\nstatus_inhibit_ms = 0.25\nstatus_event_timer_ms = 100', "pdo.status_inhibit_ms",
     "must be a multiple of 0.1 ms"),
    ('status = "sync"\nstatus_event_timer_ms = 100', "pdo.status_event_timer_ms", 'only with status = "on_change"'),
    ('status = "sometimes"', "pdo.status", ""),
    ('statusword = "on_change"', "pdo.statusword", "unknown key"),
])
def test_a_bad_pdo_table_is_one_line_naming_file_and_key(tmp_path, capsys, pdo, key, problem):
    drives = _drive_file(tmp_path, pdo)
    code = main(["run", str(SCENARIOS / "paper.toml"), "--drives", str(drives), "--duration", "0.01",
                 "--rerun", "none", "--out", str(tmp_path / "out")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == EXIT_BAD_INPUT and len(lines) == 1, lines
    assert lines[0].startswith(f"sofntsm run: {drives}: {key}: {problem}"), lines[0]


def test_on_change_with_an_eds_without_the_event_timer_is_a_drive_file_error(tmp_path, capsys):
    eds = tmp_path / "drive.eds"
    sections = re.split(r"(?m)^(?=\[)", cia402.EDS_PATH.read_text())
    eds.write_text("".join(s for s in sections if not s.startswith("[1801sub5]")))
    drives = _drive_file(tmp_path, 'status = "on_change"\nstatus_inhibit_ms = 10\nstatus_event_timer_ms = 100',
                         eds=str(eds))
    code = main(["run", str(SCENARIOS / "paper.toml"), "--drives", str(drives), "--duration", "0.01",
                 "--rerun", "none", "--out", str(tmp_path / "out")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == EXIT_BAD_INPUT and lines == [
        f"sofntsm run: {drives}: pdo.status: on_change needs 0x1801:05 (event timer) writable, which the EDS "
        f"{eds} does not declare"]
    assert load_drive_config(_drive_file(tmp_path, 'status = "sync"', eds=str(eds))).pdo == PdoMapping()


# --- the drive's timing, the master's taking -----------------------------------------------------
@pytest.mark.parametrize("inhibit_ms, timer_ms, per_joint", [
    # the drive sends its statusword on entering OPERATIONAL (taken by the start-up), then the enable
    # sequence's changes within the inhibit time: the first at SYNC k with (k + 1) ms >= the inhibit
    # time (its clock counts the SYNC periods), then one per event timer; SYNCs 0..199
    (10.0, 20, 10),  # SYNC 9, 29, 49, ..., 189
    (5.0, 50, 4),  # SYNC 4, 54, 104, 154
])
def test_the_drive_sends_its_status_by_the_configured_timing_and_the_master_takes_it(
        paper, config, inhibit_ms, timer_ms, per_joint):
    scenario = paper.with_duration(0.2)
    setup_config = on_change(config, status_inhibit_ms=inhibit_ms, status_event_timer_ms=timer_ms)
    with InProcessBus(scenario, setup_config) as setup:
        result = run(scenario, setup.master)
        report = setup.master.report()
        record = setup.drives.joints[1].node.sdo[0x1801]  # node 2's, as the master wrote it
        sdo = (record[2].raw, record[3].raw, record[5].raw)
    assert result.safe_stop is None and result.trace.length == 200
    assert sdo == (255, round(inhibit_ms * 10), timer_ms)  # configured over SDO through canopen's PdoMap
    frames = report["frames_received"]
    # TPDO1 only is awaited per SYNC; every status TPDO came after its SYNC's TPDO1s, in the next
    # period's drain before its SYNC: taken, not an "extra TPDO"
    assert frames["handled"]["tpdo"] == 2 * 200
    assert frames["handled"]["event_tpdo"] == 2 * per_joint
    assert frames["rejected"]["extra_tpdo"] == 0


def test_the_default_mapping_writes_no_inhibit_time_nor_event_timer(paper, config):
    """status = "sync" (the default) is today's configuration: statusword + torque actual in TPDO2 on
    every SYNC, and no SDO write to 0x1801:03 or :05."""
    writes = []

    class Recording(ForgingBus):
        def send(self, msg, timeout=None):
            if msg.arbitration_id == cob_ids.SDO_RX_BASE + 2 and msg.data[0] >> 5 == 1:
                writes.append((msg.data[2] << 8 | msg.data[1], msg.data[3]))
            super().send(msg, timeout)

    with InProcessBus(paper.with_duration(0.01), config,
                      wrap_master_bus=lambda bus: Recording(bus, lambda msg, n: [])) as setup:
        run(paper.with_duration(0.01), setup.master)
        assert [v.index for v in setup.master.nodes[1].tpdo[2].map] == [cia402.STATUSWORD, cia402.TORQUE_ACTUAL]
    assert (0x1801, 2) in writes and (0x1801, 3) not in writes and (0x1801, 5) not in writes


# --- faults and loss -----------------------------------------------------------------------------
@pytest.mark.parametrize("timer_ms, periods", [
    (100, 33),  # the last status TPDO at SYNC 9 (the enable's): the fault's goes at once
    (20, 40),  # the last at SYNC 29 (the event timer's): the fault's waits for the inhibit time, to SYNC 39
])
def test_a_fault_mid_run_is_seen_as_soon_as_the_inhibit_time_allows(paper, config, timer_ms, periods):
    """As test_faults' RPDO loss: node 2 faults at SYNC 33 (EMCY 0x8250) and sends its status TPDO
    after its EMCY as soon as its inhibit time (10 ms) allows: at once, and the master stops in the
    same period as with the statusword on every SYNC; or at SYNC 39, after that SYNC's TPDO1s, and
    the master stops before SYNC 40. The trace is kept up to there and is the other run's."""
    scenario = paper.with_duration(0.5)
    results = {}
    for name, setup_config in (("sync", config), ("on_change", on_change(config, status_event_timer_ms=timer_ms))):
        lossy = lambda bus: LossyBus(bus, drop_after(0x202, 30))  # noqa: E731
        with InProcessBus(scenario, with_timing(setup_config, rpdo_missing_periods=3), wrap_master_bus=lossy) as s:
            results[name] = run(scenario, s.master)
            states, torque = s.drives.states(), s.drives.applied_torque_nm()
            faults = [(f.joint, f.code, f.sync_index) for f in s.drives.report.faults]
        assert states == [State.SWITCHED_ON, State.FAULT] and np.array_equal(torque, [0.0, 0.0]), name
        assert faults == [(1, cia402.EMCY_RPDO_TIMEOUT, 33)], name
    result, sync = results["on_change"], results["sync"]
    assert sync.trace.length == 33 and result.trace.length == periods
    assert "joint 'elbow' (node 2) reports a fault (statusword 0x" in result.safe_stop
    assert "EMCY 0x8250 (RPDO timeout)" in result.safe_stop
    for name in ("t", "q", "qdot", "tau"):
        assert np.array_equal(result.trace[name][:33], sync.trace[name]), name


def test_a_status_tpdo_that_stops_coming_stops_the_run_after_three_event_timers(paper, config):
    """Node 2's status TPDOs are lost from its fourth on (TPDO1 keeps coming): the last taken was sent
    at SYNC 29 (see the timing test), after that SYNC's TPDO1s, and taken in period 30; 3 x 20 ms =
    60 periods after that the run stops, naming the joint, its node and how long."""
    scenario = paper.with_duration(0.5)
    lossy = lambda bus: LossyBus(bus, drop_after(0x282, 3))  # noqa: E731  the start-up's, SYNC 9's, SYNC 29's
    with InProcessBus(scenario, on_change(config), wrap_drive_bus=lossy) as setup:
        result = run(scenario, setup.master)
        states = setup.drives.states()
    assert result.safe_stop is not None
    assert ("no status TxPDO2_node2 (0x282) of joint 'elbow' (node 2) for 61 periods (61 ms of simulated time): "
            "its event timer 0x1801:05 is 20 ms, 3 of them allowed") in result.safe_stop, result.safe_stop
    assert result.trace.length == 30 + 61  # periods 0..90 served, the check of period 91 stops
    assert states == SAFE


def test_real_time_the_status_tpdos_are_taken_as_they_come(paper, config):
    """Real time, event timer 100 ms: each drive's statusword again every 100 ms of wall clock, taken
    between the periods' TPDO1s, none an "extra TPDO"; the run ends normally (the other watchdogs
    wide: a loaded machine stalls threads for tens of ms)."""
    scenario = paper.with_duration(1.0)
    timing = with_timing(on_change(config, status_event_timer_ms=100), tpdo_missing_periods=500,
                         sync_missing_periods=500, rpdo_missing_periods=500)
    with InProcessBus(scenario, timing, mode="realtime") as setup:
        started = time.monotonic()
        result = run(scenario, setup.master)
        elapsed = time.monotonic() - started
        frames = setup.master.report()["frames_received"]
    assert result.safe_stop is None, result.safe_stop
    assert frames["rejected"]["extra_tpdo"] == 0
    # per drive one per 100 ms of the run, the enable's change within its inhibit time aside
    assert 2 * 8 <= frames["handled"]["event_tpdo"] <= 2 * (elapsed / 0.1 + 2)


def test_real_time_a_status_tpdo_that_stops_coming_stops_the_run_by_the_wall_clock(paper, config):
    scenario = paper.with_duration(3.0)
    # the other watchdogs wide: the status TPDO's liveness (3 x 100 ms) is what this shows
    timing = with_timing(on_change(config, status_event_timer_ms=100), tpdo_missing_periods=500,
                         sync_missing_periods=500, rpdo_missing_periods=500)
    lossy = lambda bus: LossyBus(bus, drop_after(0x282, 2))  # noqa: E731
    with InProcessBus(scenario, timing, mode="realtime", wrap_drive_bus=lossy) as setup:
        started = time.monotonic()
        result = run(scenario, setup.master)
        elapsed = time.monotonic() - started
    assert result.safe_stop is not None
    assert re.search(r"no status TxPDO2_node2 \(0x282\) of joint 'elbow' \(node 2\) for (\d+) ms: its event timer "
                     r"0x1801:05 is 100 ms, 3 of them allowed", result.safe_stop), result.safe_stop
    assert 0.3 < elapsed < 0.3 + 0.2 + 1.5  # the bound, the inhibit-deferred first one, margin for a loaded machine


def _status_frame(node: int, statusword: int) -> can.Message:
    return can.Message(arbitration_id=cob_ids.TPDO_BASE[2] + node, data=statusword.to_bytes(2, "little"),
                       is_extended_id=False)


def test_a_duplicated_status_tpdo_is_counted_and_taken(paper, config):
    """Each of node 2's status TPDOs sent twice (a replay): indistinguishable from the event timer's
    repeat, each is taken and counted; the run is the clean one."""
    scenario = paper.with_duration(0.2)
    with InProcessBus(scenario, on_change(config)) as setup:
        clean = run(scenario, setup.master)
        clean_count = setup.master.report()["frames_received"]["handled"]["event_tpdo"]

    def twice(msg, n):
        return [can.Message(arbitration_id=msg.arbitration_id, data=bytes(msg.data), is_extended_id=False)] \
            if msg.arbitration_id == 0x282 else []

    with InProcessBus(scenario, on_change(config), wrap_drive_bus=lambda bus: ForgingBus(bus, twice)) as setup:
        result = run(scenario, setup.master)
        count = setup.master.report()["frames_received"]["handled"]["event_tpdo"]
    assert result.safe_stop is None
    assert count == clean_count + clean_count // 2 > clean_count  # node 2's half doubled
    for name in ("t", "q", "qdot", "tau"):
        assert np.array_equal(result.trace[name], clean.trace[name]), name


def test_a_forged_status_tpdo_that_is_not_operation_enabled_stops_the_run(paper, config):
    """A status TPDO of node 2 saying "switched on" among period 50's TPDOs: the run stops as it comes."""
    scenario = paper.with_duration(0.2)
    switched_on = cia402.CST_STATUSWORD[State.SWITCHED_ON]

    def forge(msg, n):
        return [_status_frame(2, switched_on)] if msg.arbitration_id == 0x181 and n == 50 else []

    with InProcessBus(scenario, on_change(config), wrap_drive_bus=lambda bus: ForgingBus(bus, forge)) as setup:
        result = run(scenario, setup.master)
        states = setup.drives.states()
    assert result.safe_stop is not None and result.trace.length == 50
    assert (f"joint 'elbow' (node 2) left operation enabled: it is in 'switched on' (statusword "
            f"0x{switched_on:04X})") in result.safe_stop
    assert states == SAFE


def test_the_dbc_describes_the_status_tpdo_as_mapped():
    config = load_drive_config(TWO_BUSES)
    database = protocols.for_config(config).database(config)
    status = database.get_message_by_name("TPDO2_elbow")
    assert status.length == 2 and [s.name for s in status.signals] == ["elbow_statusword"]
    assert "event-driven (transmission type 255)" in status.comment and "event timer 100 ms" in status.comment
    assert database.decode_message(status.frame_id, (0x1237).to_bytes(2, "little")) == {"elbow_statusword": 0x1237}
    every_sync = protocols.for_config(config).database(dataclasses.replace(config, pdo=PdoMapping()))
    tpdo2 = every_sync.get_message_by_name("TPDO2_elbow")
    assert tpdo2.length == 4 and [s.name for s in tpdo2.signals] == ["elbow_statusword", "elbow_torque_actual"]
    assert tpdo2.comment is None
