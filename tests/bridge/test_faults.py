"""Every fault ends in a defined safe state, with a clear message and the trace up to that point."""

from __future__ import annotations

import time
import uuid

import can
import numpy as np
import pytest

from bridge.cia402 import cob_ids
from bridge.cia402 import profile as cia402
from bridge.bus import BusSpec, open_bus
from bridge.cia402.profile import State
from bridge.inprocess import InProcessBus
from bridge.protocols import DriveSetupError
from plant_fmu.plant import PlantError, PlantFmu
from tests.bridge.conftest import LossyBus, run, with_timing

SAFE = [State.SWITCHED_ON, State.SWITCHED_ON]  # "disable operation" from the master's safe stop


def drain(bus, seconds: float = 0.3) -> list[can.Message]:
    """What the sniffer bus has received (heartbeats keep coming: bounded by time)."""
    frames, deadline = [], time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0 and (msg := bus.recv(min(left, 0.05))) is not None:
        frames.append(msg)
    return frames


def drop_after(cob_id: int, n_ok: int):
    return lambda msg, n: msg.arbitration_id == cob_id and n >= n_ok


def test_missing_tpdo_stops_the_run_safely(paper, config):
    scenario = paper.with_duration(0.5)
    fast = with_timing(config, tpdo_timeout_ms=100)
    with InProcessBus(scenario, fast, wrap_drive_bus=lambda bus: LossyBus(bus, drop_after(0x282, 40))) as setup:
        started = time.monotonic()
        result = run(scenario, setup.master)
        elapsed = time.monotonic() - started
        states, torque = setup.drives.states(), setup.drives.applied_torque_nm()
    assert result.safe_stop is not None
    assert "no TxPDO2_node2 (0x282) of joint 'elbow' (node 2) within 100 ms of SYNC" in result.safe_stop
    assert result.trace.length == 40  # every period before the lost TPDO, none after
    assert np.all(np.isfinite(result.trace["q"]))
    assert states == SAFE and np.array_equal(torque, [0.0, 0.0])
    assert elapsed < 0.5 + 0.1 + 1.0  # the run plus one timeout, with margin for a loaded machine


def test_lost_heartbeat_stops_the_run_safely(paper, config):
    scenario = paper.with_duration(5.0)
    fast = with_timing(config, heartbeat_producer_ms=20, heartbeat_timeout_ms=200)
    with InProcessBus(scenario, fast) as setup:
        silenced = {}

        def on_step(k):
            if k == 100:
                setup.drives.joints[1].node.nmt.stop_heartbeat()  # node 2 still answers PDOs
                silenced["at"] = time.monotonic()

        result = run(scenario, setup.master, on_step=on_step)
        stopped = time.monotonic()
        states = setup.drives.states()
    assert result.safe_stop is not None and "heartbeat of joint 'elbow' (node 2) lost" in result.safe_stop
    assert 100 < result.trace.length < scenario.n_steps
    assert stopped - silenced["at"] < 0.2 + 0.02 + 0.5  # the timeout, a heartbeat period, margin
    assert states == SAFE


def test_drive_fault_from_missing_rpdos_stops_the_run_safely(paper, config):
    """The master's RPDOs to node 2 are lost from period 30 on: the drive's watchdog faults it after
    rpdo_missing_periods SYNCs (zero torque, EMCY 0x8250); the master sees the fault bit and stops."""
    scenario = paper.with_duration(0.5)
    setup_config = with_timing(config, rpdo_missing_periods=3)
    with InProcessBus(scenario, setup_config, wrap_master_bus=lambda bus: LossyBus(bus, drop_after(0x202, 30))) as s:
        result = run(scenario, s.master)
        faults, states, torque = s.drives.report.faults, s.drives.states(), s.drives.applied_torque_nm()
    # RPDO 30 missing at SYNC 31, 32, 33: node 2 faults at SYNC 33 and reports it in its TPDO
    assert result.trace.length == 33
    assert "joint 'elbow' (node 2) reports a fault (statusword 0x" in result.safe_stop
    assert "EMCY 0x8250 (RPDO timeout)" in result.safe_stop
    assert [(f.joint, f.code, f.sync_index) for f in faults] == [(1, cia402.EMCY_RPDO_TIMEOUT, 33)]
    assert states == [State.SWITCHED_ON, State.FAULT]  # node 1 disabled by the master, node 2 in fault
    assert np.array_equal(torque, [0.0, 0.0])


def test_missing_sync_faults_the_drives(paper, config):
    """The master stops sending SYNC while the drives are enabled: after lockstep_sync_timeout_ms
    every drive faults (EMCY 0x8100, zero torque); a master that comes back sees the fault."""
    scenario = paper.with_duration(1.0)
    setup_config = with_timing(config, lockstep_sync_timeout_ms=100)
    with InProcessBus(scenario, setup_config, synchronous=False) as setup:
        sniffer = setup.open_peer()
        try:
            master = setup.master
            master.start(0.0)
            for _ in range(10):
                master.read()
                master.write(np.array([1.0, -1.0]))
            deadline = time.monotonic() + 2.0
            while setup.drives.states() != [State.FAULT, State.FAULT] and time.monotonic() < deadline:
                time.sleep(0.01)
            states, torque = setup.drives.states(), setup.drives.applied_torque_nm()
            emcy = [(msg.arbitration_id, int.from_bytes(msg.data[:2], "little"))
                    for msg in drain(sniffer) if msg.arbitration_id in (0x81, 0x82)]
            with pytest.raises(Exception) as stop:
                master.read()
        finally:
            sniffer.shutdown()
    assert states == [State.FAULT, State.FAULT]
    assert np.array_equal(torque, [0.0, 0.0])
    assert sorted(emcy) == [(0x81, 0x8100), (0x82, 0x8100)]
    assert "reports a fault" in str(stop.value) and "EMCY 0x8100 (SYNC lost)" in str(stop.value)


def test_start_resets_a_fault_and_runs_again(paper, config):
    scenario = paper.with_duration(0.2)
    setup_config = with_timing(config, rpdo_missing_periods=2)
    with InProcessBus(scenario, setup_config) as setup:
        master = setup.master
        master.start(0.0)
        master.read()
        for _ in range(3):  # SYNCs without RPDOs: the watchdog faults both drives
            master.bus.send(can.Message(arbitration_id=0x80, is_extended_id=False))
        assert setup.drives.states() == [State.FAULT, State.FAULT]
        result = run(scenario, master)  # start(): fault reset (bit 7), then the enable sequence
    assert result.safe_stop is None and result.trace.length == scenario.n_steps


def test_non_finite_torque_never_reaches_the_wire(paper, config):
    class NanAfter:
        def __init__(self, inner, k):
            self.inner, self.k, self.n = inner, k, 0

        def __getattr__(self, name):
            return getattr(self.inner, name)

        def step(self, t, q, qdot):
            tau = self.inner.step(t, q, qdot)
            self.n += 1
            return np.array([np.nan, tau[1]]) if self.n > self.k else tau

    from core.loop import GridReference, run_loop
    from sofntsm.run import make_controller

    scenario = paper.with_duration(0.2)
    with InProcessBus(scenario, config) as setup:
        sniffer = setup.open_peer()
        try:
            reference = GridReference(scenario.reference, 0.0, scenario.period_s, scenario.n_steps)
            controller = NanAfter(make_controller(scenario, "sofntsm", reference), 10)
            result = run_loop(controller, setup.master, reference, scenario.period_s, scenario.n_steps)
            states = setup.drives.states()
            rpdos = [(msg.arbitration_id, int.from_bytes(msg.data[:2], "little"),
                      int.from_bytes(msg.data[2:4], "little", signed=True))
                     for msg in drain(sniffer) if msg.arbitration_id in (0x201, 0x202)]
        finally:
            sniffer.shutdown()
    assert "non-finite torque" in result.safe_stop and result.trace.length == 10
    # 10 commanded periods per node, then only the safe stop: disable operation, zero torque
    for cob in (0x201, 0x202):
        frames = [f for f in rpdos if f[0] == cob]
        assert [f[1] for f in frames[:10]] == [cia402.CW_ENABLE_OPERATION] * 10
        assert frames[10:] == [(cob, cia402.CW_DISABLE_OPERATION, 0)]
    assert states == SAFE


def test_plant_failure_faults_every_drive(paper, config):
    class FailingPlant(PlantFmu):
        steps = 0

        def step(self, t, dt, tau, tau_ext=(0.0, 0.0)):
            FailingPlant.steps += 1
            if FailingPlant.steps > 20:
                raise PlantError("step from t = 0.02 s failed: test")
            return super().step(t, dt, tau, tau_ext)

    scenario = paper.with_duration(0.2)
    with FailingPlant() as plant, InProcessBus(scenario, config, plant=plant) as setup:
        result = run(scenario, setup.master)
        faults = [(f.joint, f.code) for f in setup.drives.report.faults]
    assert faults == [(0, 0x6100), (1, 0x6100)]
    assert "reports a fault" in result.safe_stop and "EMCY 0x6100" in result.safe_stop
    assert result.trace.length == 21


def test_no_drive_on_the_bus_fails_start_up_clearly(paper, config):
    from bridge.cia402.master import Cia402Master

    bus = open_bus(BusSpec("virtual", f"empty-{uuid.uuid4().hex}"))
    try:
        master = Cia402Master(bus, config, paper.period_s, startup_timeout_s=0.3, bus_name="virtual:empty")
        with pytest.raises(DriveSetupError, match=r"joint 'shoulder' \(node 1\) does not answer SDO on "
                                                  r"virtual:empty within 0.3 s"):
            master.start(0.0)
    finally:
        bus.shutdown()


def test_rated_torque_mismatch_fails_start_up_clearly(paper, config):
    import dataclasses

    joints = (dataclasses.replace(config.joints[0], rated_torque_mnm=2000), config.joints[1])
    master_config = dataclasses.replace(config, joints=joints)
    with InProcessBus(paper, config) as setup:
        from bridge.cia402.master import Cia402Master

        master = Cia402Master(setup.master_bus, master_config, paper.period_s)
        with pytest.raises(DriveSetupError, match="rated torque 0x6076 is 3000 mN m, the drive configuration"):
            master.start(0.0)
        states = setup.drives.states()
    assert State.OPERATION_ENABLED not in states


def test_a_drive_leaving_operational_is_seen_in_its_heartbeat(paper, config):
    """NMT "enter pre-operational" to node 2 from elsewhere on the bus: its heartbeat says so before
    the (long) TPDO timeout expires, and the run stops on that."""
    scenario = paper.with_duration(5.0)
    setup_config = with_timing(config, heartbeat_producer_ms=20, heartbeat_timeout_ms=250, tpdo_timeout_ms=3000)
    with InProcessBus(scenario, setup_config) as setup:
        injector = setup.open_peer()
        try:
            sent = {}

            def on_step(k):  # once the drives have been heartbeating OPERATIONAL for a while
                if not sent and time.monotonic() - started > 0.3:
                    injector.send(can.Message(arbitration_id=0, data=bytes([0x80, 2]), is_extended_id=False))
                    sent["k"] = k

            started = time.monotonic()
            result = run(scenario, setup.master, on_step=on_step)
            elapsed = time.monotonic() - started
        finally:
            injector.shutdown()
    assert "joint 'elbow' (node 2) heartbeat reports NMT state PRE-OPERATIONAL, not OPERATIONAL" in result.safe_stop
    assert sent["k"] < result.trace.length < scenario.n_steps and elapsed < 0.3 + 1.5


def test_a_start_time_the_plant_refuses_leaves_the_drives_in_fault(paper, config):
    """0x2000 = NaN: the FMU refuses to initialize; the drives fault (EMCY 0x6100) and refuse to
    enable, so start() fails clearly and nothing runs."""
    with InProcessBus(paper, config) as setup:
        with pytest.raises(DriveSetupError, match=r"joint 'shoulder' \(node 1\) refused controlword 0x0F"):
            setup.master.start(float("nan"))
        faults = [(f.joint, f.code) for f in setup.drives.report.faults]
        states = setup.drives.states()
    assert faults == [(0, 0x6100), (1, 0x6100)]
    assert State.OPERATION_ENABLED not in states
