"""The virtual drives as a plain CANopen master (canopen's RemoteNode, SDO and raw frames) sees
them: the cycle period 0x1006, an exception inside a drive, each node's own NMT state, the fault
reset, the CST statusword, max torque written mid-run, and every frame counted once."""

from __future__ import annotations

import random
import struct
import time

import pytest
from canopen.sdo import SdoAbortedError

from bridge.cia402 import profile as cia402
from bridge.cia402.profile import State
from plant_fmu.plant import PlantFmu
from tests.bridge.conftest import with_timing
from tests.bridge.drive_rig import DriveRig

CYCLE_US = 10_000
ABORT_DEVICE_STATE, ABORT_TOO_HIGH = 0x08000022, 0x06090031


def configure(nodes, cycle_us: int | None = CYCLE_US, max_torque: int | None = None) -> None:
    """What a master writes in PRE-OPERATIONAL (the EDS's default PDO maps are kept)."""
    for node in nodes:
        node.nmt.state = "PRE-OPERATIONAL"
        node.sdo[cia402.MODES_OF_OPERATION].raw = cia402.MODE_CST
        if cycle_us is not None:
            node.sdo[cia402.CYCLE_PERIOD].raw = cycle_us
        if max_torque is not None:
            node.sdo[cia402.MAX_TORQUE].raw = max_torque


def enable(node) -> None:
    for cw in (cia402.CW_SHUTDOWN, cia402.CW_SWITCH_ON, cia402.CW_ENABLE_OPERATION):
        node.sdo[cia402.CONTROLWORD].raw = cw


def rpdo(rig, node_id: int, cw: int = cia402.CW_ENABLE_OPERATION, target: int = 0) -> None:
    rig.send(0x200 + node_id, struct.pack("<Hh", cw, target))


def of(frames, cob_id: int) -> list:
    return [m for m in frames if m.arbitration_id == cob_id]


def statuswords(frames) -> list[int]:
    return [struct.unpack_from("<H", m.data)[0] for m in frames]


def emcy_codes(frames) -> list[int]:
    return [struct.unpack_from("<H", m.data)[0] for m in frames]


@pytest.fixture
def scenario(paper):
    return paper.with_duration(1.0)


def test_without_a_cycle_period_time_stands_still_and_enabling_faults(scenario, config):
    """0x1006 = 0 (the EDS default): SYNCs sample the same state (no step with dt = 0, no plant
    fault); enabling is refused (SDO abort) and the drive faults with EMCY 0x6320."""
    with DriveRig(scenario, config) as rig:
        node = rig.remote(0)
        configure([node], cycle_us=None)
        node.nmt.state = "OPERATIONAL"
        rig.sync(5)
        tpdo1 = of(rig.received(), 0x181)
        with pytest.raises(SdoAbortedError) as refused:
            enable(node)
        rig.sync()
        frames = rig.received()
        emcy, tpdo2 = of(frames, 0x81), of(frames, 0x281)
        with rig.lock:
            faults, states = list(rig.drives.report.faults), rig.drives.states()
    assert len(tpdo1) == 5 and len({bytes(m.data) for m in tpdo1}) == 1  # the state at t0, five times
    assert refused.value.code == ABORT_DEVICE_STATE
    assert [(f.joint, f.code) for f in faults] == [(0, cia402.EMCY_PARAMETER)]
    assert "0x1006 is 0" in faults[0].text
    assert emcy_codes(emcy) == [cia402.EMCY_PARAMETER]
    assert states[0] is State.FAULT and statuswords(tpdo2[-1:])[0] & cia402.SW_FAULT


def test_cycle_period_written_after_nmt_start_in_real_time(scenario, config):
    """0x1006 written while OPERATIONAL is taken (the drive thread lives on); once a drive is enabled
    another period is refused with abort 0x08000022, the same one accepted."""
    with DriveRig(scenario, config, mode="realtime") as rig:
        node = rig.remote(0)
        configure([node], cycle_us=None)
        node.nmt.state = "OPERATIONAL"
        rig.sync(2)
        node.sdo[cia402.CYCLE_PERIOD].raw = CYCLE_US
        enable(node)
        for _ in range(20):
            rpdo(rig, 1, target=500)
            rig.sync()
            time.sleep(CYCLE_US / 1e6)
        with pytest.raises(SdoAbortedError) as refused:
            node.sdo[cia402.CYCLE_PERIOD].raw = CYCLE_US // 2
        node.sdo[cia402.CYCLE_PERIOD].raw = CYCLE_US
        positions = [struct.unpack_from("<i", m.data)[0] for m in of(rig.received(), 0x181)]
        alive = rig.thread._thread.is_alive()
        with rig.lock:
            faults, states = list(rig.drives.report.faults), rig.drives.states()
    assert refused.value.code == ABORT_DEVICE_STATE
    assert alive and faults == [] and states[0] is State.OPERATION_ENABLED
    assert positions[-1] != positions[0]  # the plant steps with the torque


def test_an_exception_inside_the_drives_ends_in_fault_with_emcy(scenario, config):
    class BrokenPlant(PlantFmu):
        steps = 0

        def step(self, t, dt, tau, tau_ext=(0.0, 0.0)):
            BrokenPlant.steps += 1
            if BrokenPlant.steps == 5:
                raise ZeroDivisionError("division by zero")  # not a PlantError: a bug
            return super().step(t, dt, tau, tau_ext)

    with BrokenPlant() as plant, DriveRig(scenario, config, mode="realtime", plant=plant) as rig:
        nodes = [rig.remote(0), rig.remote(1)]
        configure(nodes)
        for node in nodes:
            node.nmt.state = "OPERATIONAL"
            enable(node)
        for _ in range(10):
            rpdo(rig, 1)
            rpdo(rig, 2)
            rig.sync()
            time.sleep(0.005)
        frames = rig.received()
        alive = rig.thread._thread.is_alive()
        with rig.lock:
            report, states = rig.drives.report, rig.drives.states()
            faults, errors = [(f.joint, f.code) for f in report.faults], report.internal_errors
    emcy = [(m.arbitration_id, code) for m, code in
            zip((m for m in frames if m.arbitration_id in (0x81, 0x82)),
                emcy_codes(m for m in frames if m.arbitration_id in (0x81, 0x82)))]
    assert alive and errors == 1
    assert states == [State.FAULT, State.FAULT] and faults == [(0, 0x6100), (1, 0x6100)]
    assert sorted(emcy) == [(0x81, 0x6100), (0x82, 0x6100)]
    assert "ZeroDivisionError" in report.faults[0].text
    # the drives go on answering SYNC, in fault
    last = [m for m in frames if m.arbitration_id == 0x282][-1]
    assert statuswords([last])[0] & cia402.SW_FAULT


def test_each_node_follows_its_own_nmt_state(scenario, config):
    """Only node 1 started: SYNC is served for it alone; node 2 joins when it is started."""
    with DriveRig(scenario, config) as rig:
        nodes = [rig.remote(0), rig.remote(1)]
        configure(nodes)
        nodes[0].nmt.state = "OPERATIONAL"
        rpdo(rig, 2)  # to a node still PRE-OPERATIONAL: not processed
        rig.sync(3)
        first = rig.received()
        nodes[1].nmt.state = "OPERATIONAL"
        rig.sync(2)
        second = rig.received()
        with rig.lock:
            report = rig.drives.report
            syncs, not_operational = report.syncs, report.wire.not_operational
    ids = [m.arbitration_id for m in first]
    assert ids.count(0x181) == ids.count(0x281) == 3 and 0x182 not in ids and 0x282 not in ids
    ids = [m.arbitration_id for m in second]
    assert all(ids.count(cob) == 2 for cob in (0x181, 0x281, 0x182, 0x282))
    assert syncs == 5 and not_operational == 1


def test_fault_reset_sends_the_error_reset_emcy_and_clears_0x1001(scenario, config):
    with DriveRig(scenario, with_timing(config, rpdo_missing_periods=2)) as rig:
        node = rig.remote(0)
        configure([node])
        node.nmt.state = "OPERATIONAL"
        enable(node)
        rig.sync(4)  # no RPDOs: the RPDO watchdog faults the drive
        register_in_fault = node.sdo[0x1001].raw
        node.sdo[cia402.CONTROLWORD].raw = 0
        node.sdo[cia402.CONTROLWORD].raw = cia402.CW_FAULT_RESET
        register_after = node.sdo[0x1001].raw
        emcy = of(rig.received(), 0x81)
        with rig.lock:
            states, resets = rig.drives.states(), rig.drives.report.fault_resets
    assert register_in_fault == cia402.ERROR_REGISTER_COMMUNICATION and register_after == 0
    assert [(struct.unpack_from("<H", m.data)[0], m.data[2]) for m in emcy] == [(cia402.EMCY_RPDO_TIMEOUT, 0x11),
                                                                                 (0x0000, 0)]
    assert states[0] is State.SWITCH_ON_DISABLED and resets == 1


def test_cst_statusword_says_the_drive_follows_the_target_torque(scenario, config):
    """CiA 402 CST: statusword bit 12 = 1 in OPERATION ENABLED (target torque used), else 0."""
    with DriveRig(scenario, config) as rig:
        node = rig.remote(0)
        configure([node])
        node.nmt.state = "OPERATIONAL"
        node.sdo[cia402.CONTROLWORD].raw = cia402.CW_SHUTDOWN
        node.sdo[cia402.CONTROLWORD].raw = cia402.CW_SWITCH_ON
        switched_on = node.sdo[cia402.STATUSWORD].raw
        node.sdo[cia402.CONTROLWORD].raw = cia402.CW_ENABLE_OPERATION
        rpdo(rig, 1)
        rig.sync()
        enabled = statuswords(of(rig.received(), 0x281))[-1]
    assert switched_on == 0x0233
    assert enabled == 0x1237


def test_max_torque_may_be_lowered_but_not_raised_while_enabled(scenario, config):
    """The run is enabled with 0x6072 = 500: a write of 32767 (above the drive file's 3000) is too
    high at any time, one of 1000 is refused while enabled (abort 0x08000022); lowering to 200 takes
    effect at once; once disabled, raising is accepted."""
    with DriveRig(scenario, config) as rig:
        node = rig.remote(0)
        configure([node], max_torque=500)
        node.nmt.state = "OPERATIONAL"
        enable(node)
        aborts = []
        for value in (32767, 1000):
            with pytest.raises(SdoAbortedError) as refused:
                node.sdo[cia402.MAX_TORQUE].raw = value
            aborts.append(refused.value.code)
        limit_while_enabled = node.sdo[cia402.MAX_TORQUE].raw
        node.sdo[cia402.MAX_TORQUE].raw = 200
        rpdo(rig, 1, target=400)
        rig.sync(3)  # SYNC 1 samples t0; RPDO1's transmission type 1: the torque acts from SYNC 2 to 3
        torque = [struct.unpack_from("<Hh", m.data) for m in of(rig.received(), 0x281)][-1]
        node.sdo[cia402.CONTROLWORD].raw = cia402.CW_DISABLE_OPERATION
        node.sdo[cia402.MAX_TORQUE].raw = 1000
        limit_disabled = node.sdo[cia402.MAX_TORQUE].raw
    assert aborts == [ABORT_TOO_HIGH, ABORT_DEVICE_STATE] and limit_while_enabled == 500
    assert torque[1] == 200 and torque[0] & cia402.SW_INTERNAL_LIMIT  # clamped to the lowered limit
    assert limit_disabled == 1000


def test_every_frame_is_counted_once(scenario, config):
    """Garbage on every id while the drives run, plus frames on their RPDO2-4 ids, a TPDO of theirs
    sent back as it was (an echo) and altered (forged): the report counts each frame once."""
    rng = random.Random(11)
    with DriveRig(scenario, config) as rig:
        nodes = [rig.remote(0), rig.remote(1)]
        configure(nodes)
        for node in nodes:
            node.nmt.state = "OPERATIONAL"
            enable(node)
        rig.sync()
        tpdo = of(rig.received(), 0x181)[-1]
        rig.send(0x181, bytes(tpdo.data))  # as a bus that echoes would
        rig.send(0x181, bytes(8))  # not what it sent
        for cob in (0x301, 0x401, 0x501, 0x302):
            rig.send(cob, bytes(4))
        for _ in range(300):
            rig.send(rng.randrange(0x800), bytes(rng.randrange(256) for _ in range(rng.randint(0, 8))))
            rpdo(rig, 1)
            rpdo(rig, 2)
            rig.sync()
        sent = rig.bus.sent
        with rig.lock:
            report = rig.drives.report
            counts = report.as_dict()
    assert report.frames == sent  # the lockstep bus hands every frame sent to the drives
    assert report.counted == report.frames
    assert counts["wire"]["own_echo"] >= 1 and counts["wire"]["forged_own_id"] >= 1
    assert counts["wire"]["unknown_id"] >= 4
    assert counts["ignored"] == report.wire.ignored and counts["taken"] == report.taken


def test_own_frames_coming_back_are_echoes_others_on_their_ids_forged(scenario, config):
    """What a bus that delivers a sender's frames to itself gives back (boot-up, EMCY, SDO answer as
    sent) is own_echo; the same ids with other data are forged, in the ignored total."""
    with DriveRig(scenario, config) as rig:
        node = rig.remote(0)
        configure([node], cycle_us=None)
        node.nmt.state = "OPERATIONAL"
        with pytest.raises(SdoAbortedError):
            enable(node)  # faults: an EMCY of node 1
        own = [m for m in rig.received() if m.arbitration_id in (0x701, 0x81, 0x581)]
        for msg in own:
            rig.send(msg.arbitration_id, bytes(msg.data))
        rig.send(0x701, bytes([0x04]))  # a "STOPPED" heartbeat: it never was
        rig.send(0x81, bytes(8))
        rig.send(0x581, b"\x80" + bytes(7))
        with rig.lock:
            wire, report = rig.drives.report.wire, rig.drives.report
            echoes, forged, ignored, counted, frames = wire.own_echo, wire.forged_own_id, wire.ignored, report.counted, report.frames
    assert {m.arbitration_id for m in own} == {0x701, 0x81, 0x581}
    assert echoes == len(own) and forged == 3 and ignored >= 3
    assert counted == frames


def test_max_torque_at_power_on_is_within_the_drive_file(scenario, config):
    """A drive file whose max torque is below the EDS default (1000 per mille): the drive powers on
    with the drive file's value, and a master that never writes 0x6072 runs clamped to it."""
    import dataclasses

    low = dataclasses.replace(config, joints=(dataclasses.replace(config.joints[0], max_torque_permille=400),
                                              config.joints[1]))
    with DriveRig(scenario, low) as rig:
        node = rig.remote(0)
        configure([node])
        power_on = node.sdo[cia402.MAX_TORQUE].raw
        node.nmt.state = "OPERATIONAL"
        enable(node)
        rpdo(rig, 1, target=900)
        rig.sync(3)
        torque = struct.unpack_from("<Hh", of(rig.received(), 0x281)[-1].data)[1]
    assert power_on == 400 and torque == 400
