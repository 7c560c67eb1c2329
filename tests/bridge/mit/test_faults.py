"""MIT mode's faults end in the safe state (exit motor mode: no torque), with a message naming the joint."""

from __future__ import annotations

import threading
import time
import uuid

import can
import numpy as np
import pytest

from bridge.bus import BusSpec, open_bus
from bridge.inprocess import InProcessBus
from bridge.mit import codec as wire
from bridge.mit.master import MitMaster
from bridge.protocols import DriveSetupError
from core.loop import GridReference, run_loop
from plant_fmu.plant import PlantError, PlantFmu
from sofntsm.run import make_controller
from tests.bridge.conftest import LossyBus, assert_traces_identical, run, run_direct
from tests.bridge.mit.conftest import mit_timing


def reply_of(drive_id: int, after: int):
    """LossyBus predicate: drop the replies of one drive after its first `after` (enter motor mode's included)."""
    seen = [0]

    def drop(msg, n):
        if msg.arbitration_id != 0 or msg.data[0] != drive_id:
            return False
        seen[0] += 1
        return seen[0] > after

    return drop


def drain(bus) -> list[can.Message]:
    frames = []
    while (msg := bus.recv(0.0)) is not None:
        frames.append(msg)
    return frames


def released(setup) -> bool:
    return setup.drives.motor == [False, False] and np.array_equal(setup.drives.applied_torque_nm(), [0.0, 0.0])


def test_missing_replies_stop_the_run_safely(paper, mit):
    scenario = paper.with_duration(0.5)
    fast = mit_timing(mit, reply_timeout_ms=100)
    with InProcessBus(scenario, fast, wrap_drive_bus=lambda bus: LossyBus(bus, reply_of(2, 41))) as setup:
        started = time.monotonic()
        result = run(scenario, setup.master)
        elapsed = time.monotonic() - started
        state = released(setup)
    assert "no reply from joint 'elbow' (CAN id 2) within 100 ms of its command" in result.safe_stop
    assert result.trace.length == 41  # the replies to enter and to 40 commands: 41 periods read
    assert state  # the master's "exit motor mode" reached both drives
    assert elapsed < 0.5 + 0.1 + 1.0


def test_a_silent_drive_stops_the_run_within_the_reply_timeout(paper, mit):
    scenario = paper.with_duration(2.0)
    fast = mit_timing(mit, reply_timeout_ms=100)
    with InProcessBus(scenario, fast, synchronous=False) as setup:
        silenced = {}

        def on_step(k):
            if k == 100:
                setup.drive_thread.stop()  # the drives' process gone: nothing answers
                silenced["at"] = time.monotonic()

        result = run(scenario, setup.master, on_step=on_step)
        stopped = time.monotonic()
    assert "no reply from joint 'shoulder' (CAN id 1), joint 'elbow' (CAN id 2) within 100 ms" in result.safe_stop
    assert 100 <= result.trace.length <= 102  # replies already queued may still be read
    assert stopped - silenced["at"] < 0.1 + 0.01 + 0.5


def test_the_optional_command_watchdog_faults_the_drives_and_the_master_sees_it(paper, mit):
    """command_timeout_ms: the master pauses longer; the drives go to zero torque, leave motor mode and
    answer no more, and the master's next period stops on the missing replies."""
    scenario = paper.with_duration(1.0)
    guarded = mit_timing(mit, command_timeout_ms=50, reply_timeout_ms=100)
    with InProcessBus(scenario, guarded) as setup:
        master = setup.master
        master.start(0.0)
        for _ in range(10):
            master.read()
            master.write(np.array([5.0, -5.0]))
        time.sleep(0.2)  # the drives' watchdog thread runs every 5 ms
        faults = [(f.joint, f.period) for f in setup.drives.report.faults]
        state = released(setup)
        master.read()  # the replies to the last command before the pause
        master.write(np.array([5.0, -5.0]))
        with pytest.raises(Exception, match="no reply from joint 'shoulder'.*out of motor mode"):
            master.read()
    assert faults == [(0, 10), (1, 10)] and state


def test_without_the_watchdog_a_drive_keeps_its_torque(paper, mit):
    """What most firmwares do (command_timeout_ms = 0): the master gone, the last torque stays."""
    with InProcessBus(paper.with_duration(1.0), mit) as setup:
        master = setup.master
        master.start(0.0)
        master.read()
        master.write(np.array([5.0, -5.0]))
        time.sleep(0.1)
        assert setup.drives.motor == [True, True] and setup.drives.report.faults == []
        assert np.all(np.abs(setup.drives.applied_torque_nm() - [5.0, -5.0]) < 0.13)


def test_forged_and_malformed_frames_are_counted_and_change_nothing(paper, mit):
    scenario = paper.with_duration(0.3)
    expected = run_direct(scenario, mit)
    with InProcessBus(scenario, mit) as setup:
        injector = setup.open_peer()
        try:
            def on_step(k):
                if k == 50:
                    injector.send(can.Message(arbitration_id=0x123, data=b"\x01", is_extended_id=False))
                    injector.send(can.Message(arbitration_id=0, data=bytes(5), is_extended_id=False))
                    injector.send(can.Message(arbitration_id=0, data=wire.pack_reply(9, 1, 1, 1), is_extended_id=False))
                    injector.send(can.Message(arbitration_id=1, data=bytes(4), is_extended_id=False))
                    injector.send(can.Message(arbitration_id=0x1ABCDEF, data=bytes(8), is_extended_id=True))

            actual = run(scenario, setup.master, on_step=on_step)
            master_wire, drive_wire = setup.master.wire.as_dict(), setup.drives.report.wire.as_dict()
        finally:
            injector.shutdown()
    assert_traces_identical(expected, actual)
    # the short frame on a command id is none of the master's own commands: forged on its id
    assert master_wire == {"unknown_id": 1, "unexpected_node": 1, "wrong_length": 1, "malformed": 0,
                           "unsupported_frame": 1, "own_echo": 0, "forged_own_id": 1}
    # frames on the master's id "from" motors 0 and 9, which these drives do not host: other drives' replies
    assert drive_wire == {"unknown_id": 1, "unexpected_node": 2, "wrong_length": 1, "malformed": 0,
                          "unsupported_frame": 1, "own_echo": 0, "forged_own_id": 0}


@pytest.mark.parametrize("position, expected", [(0x9000, "implausible"), (0xFFFF, "out of range")])
def test_a_forged_reply_is_refused(paper, mit, position, expected):
    """A reply for the elbow injected after its real one of period 101: the master takes it as period
    102's and stops there."""
    scenario = paper.with_duration(0.5)
    with InProcessBus(scenario, mit) as setup:
        injector = setup.open_peer()
        try:
            def on_step(k):
                if k == 100:
                    injector.send(can.Message(arbitration_id=0, data=wire.pack_reply(2, position, 0x800, 0x800),
                                              is_extended_id=False))

            result = run(scenario, setup.master, on_step=on_step)
            malformed = setup.master.wire.malformed
            state = released(setup)
        finally:
            injector.shutdown()
    assert "joint 'elbow' (CAN id 2) reports" in result.safe_stop and expected in result.safe_stop
    assert result.trace.length == 102 and malformed == 0 and state


def test_a_non_finite_torque_never_reaches_the_wire(paper, mit):
    class NanAfter:
        def __init__(self, inner, k):
            self.inner, self.k, self.n = inner, k, 0

        def __getattr__(self, name):
            return getattr(self.inner, name)

        def step(self, t, q, qdot):
            self.n += 1
            tau = self.inner.step(t, q, qdot)
            return np.array([tau[0], np.inf]) if self.n > self.k else tau

    scenario = paper.with_duration(0.2)
    with InProcessBus(scenario, mit) as setup:
        sniffer = setup.open_peer()
        try:
            reference = GridReference(scenario.reference, 0.0, scenario.period_s, scenario.n_steps)
            controller = NanAfter(make_controller(scenario, "sofntsm", reference), 10)
            result = run_loop(controller, setup.master, reference, scenario.period_s, scenario.n_steps)
            frames = drain(sniffer)
            state = released(setup)
        finally:
            sniffer.shutdown()
    assert "non-finite torque" in result.safe_stop and result.trace.length == 10
    for can_id in (1, 2):
        sent = [bytes(m.data) for m in frames if m.arbitration_id == can_id]
        # enter, 10 commands, then only exit
        assert len(sent) == 12 and sent[0] == wire.ENTER_MOTOR_MODE and sent[-1] == wire.EXIT_MOTOR_MODE
        assert not set(sent[1:-1]) & set(wire.SPECIAL)
    assert state


def test_a_plant_failure_faults_every_drive(paper, mit):
    class FailingPlant(PlantFmu):
        steps = 0

        def step(self, t, dt, tau, tau_ext=(0.0, 0.0)):
            FailingPlant.steps += 1
            if FailingPlant.steps > 20:
                raise PlantError("step from t = 0.02 s failed: test")
            return super().step(t, dt, tau, tau_ext)

    scenario = paper.with_duration(0.2)
    fast = mit_timing(mit, reply_timeout_ms=100)
    with FailingPlant() as plant, InProcessBus(scenario, fast, plant=plant) as setup:
        result = run(scenario, setup.master)
        faults = [(f.joint, "plant FMU failed" in f.text) for f in setup.drives.report.faults]
    assert faults == [(0, True), (1, True)]
    assert "no reply from joint 'shoulder' (CAN id 1), joint 'elbow' (CAN id 2)" in result.safe_stop
    assert result.trace.length == 21


def test_no_drive_on_the_bus_fails_start_up_clearly(paper, mit):
    bus = open_bus(BusSpec("virtual", f"empty-{uuid.uuid4().hex}"))
    try:
        master = MitMaster(bus, mit, paper.period_s, startup_timeout_s=0.3, bus_name="virtual:empty")
        with pytest.raises(DriveSetupError, match=r"joint 'shoulder' \(CAN id 1\), joint 'elbow' \(CAN id 2\) did not "
                                                  r"answer \"enter motor mode\" on virtual:empty within 0.3 s"):
            master.start(0.0)
        sent = drain(bus)
    finally:
        bus.shutdown()
    assert sent == []  # `virtual` does not echo; the exits went out (to nobody)


def test_a_second_run_on_the_same_master_starts_afresh(paper, mit):
    scenario = paper.with_duration(0.2)
    with InProcessBus(scenario, mit) as setup:
        first = run(scenario, setup.master)
        second = run(scenario, setup.master)
    assert_traces_identical(first, second)


def test_what_mit_mode_cannot_do_is_refused_clearly(paper, mit, tmp_path):
    from bridge.drive_config import DriveConfigError
    import dataclasses

    bus = open_bus(BusSpec("virtual", f"refuse-{uuid.uuid4().hex}"))
    try:
        with pytest.raises(ValueError, match="actuation must be 'immediate'"):
            MitMaster(bus, mit, paper.period_s, actuation="next_period")
        with pytest.raises(DriveConfigError, match=r"simulation.period_s: is 0.001 s, the scenario's period is 0.002"):
            MitMaster(bus, mit, 0.002)
        with pytest.raises(DriveSetupError, match="starts at t = 0 s"):
            MitMaster(bus, mit, paper.period_s).start(1.0)
        six = dataclasses.replace(mit, joints=tuple(dataclasses.replace(mit.joints[0], name=f"j{i}", can_id=i + 1)
                                                    for i in range(6)))
        from bridge.busload import BusLoadError
        with pytest.raises(BusLoadError, match="12 frames per 1 ms period need 1500 bits"):
            MitMaster(bus, six, paper.period_s)
    finally:
        bus.shutdown()


def test_drives_that_answer_late_at_start_up_are_asked_again_and_their_extra_answers_dropped(paper, mit):
    """The first "enter motor mode" takes the drives 1.3 s (a slow plant reset): the master asks
    again; the answers to the second "enter" come 0.3 s after those to the first, and must not pass
    for the first period's state."""
    class SlowPlant(PlantFmu):
        def reset(self, *args, **kwargs):
            if threading.current_thread().name == "virtual-drives":  # not when the set-up configures it
                time.sleep(1.3)
            return super().reset(*args, **kwargs)

    class LateSecondAnswers:
        def __init__(self, bus):
            self._bus, self.replies = bus, 0

        def send(self, msg, timeout=None):
            if msg.arbitration_id == 0:
                self.replies += 1
                if self.replies in (3, 4):
                    time.sleep(0.15)
            self._bus.send(msg, timeout)

        def __getattr__(self, name):
            return getattr(self._bus, name)

    scenario = paper.with_duration(0.2)
    expected = run_direct(scenario, mit)
    with SlowPlant() as plant, InProcessBus(scenario, mit, synchronous=False, plant=plant,
                                            wrap_drive_bus=LateSecondAnswers) as setup:
        actual = run(scenario, setup.master)
        replies = setup.drives.report.replies_sent
    assert_traces_identical(expected, actual)
    assert replies >= 4 + 2 * (scenario.n_steps - 1)  # "enter" answered twice per drive (the drives' thread
    # may not have taken the last commands yet)
