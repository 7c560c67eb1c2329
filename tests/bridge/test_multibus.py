"""An arm on several buses (bridge.multibus, bridge.shared_plant, bridge.multibus_inprocess): the
same trace as the direct loop and as one bus, for any protocol; a safe stop on one bus ends every
bus; the load checked per bus; a drive file whose buses do not hold each joint once is refused."""

from __future__ import annotations

import dataclasses
import re
import threading
from pathlib import Path

import numpy as np
import pytest

from bridge.busload import BusLoadError
from bridge.cia402.config import PdoMapping
from bridge.cia402.profile import State
from bridge.drive_config import DriveConfigError, load_drive_config
from bridge.inprocess import InProcessBus
from bridge.multibus import MultiBusMaster
from bridge.multibus_inprocess import MultiBusInProcess, check_bus_loads
from bridge.shared_plant import SharedPlant
from core.events import Event
from core.hardware import JointSample, SafeStop
from core.measurement import Identity
from plant_fmu.plant import PlantError, PlantState
from tests.bridge.conftest import assert_traces_identical, run, run_direct

DRIVES = Path(__file__).resolve().parents[2] / "bridge" / "drives"
ONE_JOINT_EACH = (("a", ["shoulder"]), ("b", ["elbow"]))


def over_buses(tmp_path: Path, source: str = "virtual_two_link.toml", buses=ONE_JOINT_EACH, extra: str = "") -> Path:
    """The shipped single-bus file with its [bus] table replaced by [[buses]] entries (name, joints)."""
    text = (DRIVES / source).read_text().replace('"../cia402/', f'"{DRIVES.parent / "cia402"}/')
    bus = re.search(r"^\[bus\]\n(?:[^\[\n].*\n)*", text, re.M)
    entries = "".join(f'[[buses]]\nname = "{name}"\nbitrate = 1_000_000\njoints = {joints!r}\n{extra}\n'.replace("'", '"')
                      for name, joints in buses)
    path = tmp_path / f"split_{source}"
    path.write_text(text[:bus.start()] + entries + text[bus.end():])
    return path


def test_two_links_on_two_buses_are_identical_to_the_direct_loop_and_to_one_bus(paper, config, tmp_path):
    scenario = paper.with_duration(1.0)
    split = load_drive_config(over_buses(tmp_path))
    expected = run_direct(scenario, split)
    with InProcessBus(scenario, config) as single:
        one_bus = run(scenario, single.master)
    with MultiBusInProcess(scenario, split) as setup:
        actual = run(scenario, setup.master)
        report = setup.master.report()
        drives = setup.bus_drives
    assert actual.trace.length == scenario.n_steps == 1000
    assert_traces_identical(expected, actual)  # q_true, qdot_true, ... included: the diagnostics are the arm's
    assert_traces_identical(one_bus, actual)
    assert list(report["buses"]) == ["a", "b"]
    for name, bus_drives in zip("ab", drives):  # each bus carried its own SYNCs and only its joint's frames
        assert report["buses"][name]["periods"] == scenario.n_steps
        assert bus_drives.report.syncs == scenario.n_steps
        assert bus_drives.report.wire.as_dict() == dict.fromkeys(bus_drives.report.wire.as_dict(), 0)
    assert report["buses"]["a"]["configured_load"]["frames_per_s"] == 4000  # SYNC + 2 TPDOs + 1 RPDO a period


def test_noise_and_next_period_actuation_with_the_drives_in_their_threads(paper_noise, tmp_path):
    """The measurement noise is drawn once per period for the whole arm, as the direct loop draws it."""
    scenario = dataclasses.replace(paper_noise.with_duration(0.5), actuation="next_period")
    split = load_drive_config(over_buses(tmp_path))
    expected = run_direct(scenario, split)
    with MultiBusInProcess(scenario, split, synchronous=False) as setup:
        actual = run(scenario, setup.master)
    assert_traces_identical(expected, actual)
    assert not np.array_equal(actual.trace["q"], actual.trace["q_true"])


def test_a_torque_limit_is_split_over_the_buses_and_clamped_periods_counted_as_directly(paper, tmp_path):
    scenario = dataclasses.replace(paper.with_duration(0.5), torque_limit_nm=(20.0, 8.0))
    split = load_drive_config(over_buses(tmp_path))
    expected = run_direct(scenario, split)
    with MultiBusInProcess(scenario, split) as setup:
        actual = run(scenario, setup.master)
        per_bus = [master.clamped_commands for master in setup.masters]
        clamped = setup.master.clamped_commands
    assert_traces_identical(expected, actual)  # tau_applied included: each bus clamps to its joint's limit
    assert min(per_bus) > 0, "the limits must bite on both buses"
    assert clamped == expected.clamped_commands < sum(per_bus)  # both buses clamping in a period: one period


def test_another_protocols_masters_compose_alike(paper, tmp_path):
    """Nothing in the composition is CiA 402's: MIT-mode drives, whose plant steps on the commands."""
    scenario = paper.with_duration(0.5)
    split = load_drive_config(over_buses(tmp_path, "mit_two_link.toml"))
    expected = run_direct(scenario, split)
    with MultiBusInProcess(scenario, split) as setup:
        actual = run(scenario, setup.master)
    assert_traces_identical(expected, actual)


def test_a_safe_stop_on_one_bus_takes_every_bus_to_its_safe_state(paper, tmp_path):
    scenario = paper.with_duration(1.0)
    split = load_drive_config(over_buses(tmp_path))
    with MultiBusInProcess(scenario, split) as setup:
        elbow_drives = setup.bus_drives[1]

        def fault_elbow(k: int) -> None:
            if k == 100:
                with setup._threads[1].lock:
                    elbow_drives._fault(elbow_drives.joints[0], 0x5000, "test: a hardware fault")

        result = run(scenario, setup.master, on_step=fault_elbow)
        states = [drives.states() for drives in setup.bus_drives]
    assert result.safe_stop is not None and "bus b:" in result.safe_stop
    assert 100 <= result.trace.length <= 102  # the trace is kept up to the stop
    assert states[1] == [State.FAULT]
    assert states[0] == [State.SWITCHED_ON]  # bus a's drive: "disable operation", no torque


class _FakeMaster:
    """A bus master of n joints whose q is its joint values, recording what it was given."""

    def __init__(self, values, fail_at: int | None = None):
        self.values, self.fail_at, self.k = np.asarray(values, dtype=float), fail_at, 0
        self.n_joints = len(values)
        self.written, self.stopped = [], 0

    def start(self, t0):
        self.k = 0

    def read(self):
        if self.k == self.fail_at:
            raise SafeStop(f"t = {self.k * 0.001:.6f} s: a drive in fault")
        return JointSample(self.k * 0.001, self.values.copy(), -self.values)

    def write(self, tau):
        self.written.append(np.array(tau))
        self.k += 1

    def applied(self):
        return self.written[-1] / 2

    def events(self):
        return [Event(0.0, "something", "info")]

    def stop(self):
        self.stopped += 1

    def close(self):
        self.stop()


def test_the_composition_keeps_the_arms_joint_order_and_stops_every_bus_on_one_safe_stop():
    """Joints 0 and 2 on one bus, 1 on the other; the second bus stops at its third period."""
    masters = [_FakeMaster([10.0, 12.0]), _FakeMaster([11.0], fail_at=2)]
    reasons = []
    composed = MultiBusMaster(masters, [(0, 2), (1,)], ["x", "y"], on_safe_stop=reasons.append)
    composed.start(0.0)
    sample = composed.read()
    assert sample.q.tolist() == [10.0, 11.0, 12.0] and sample.qdot.tolist() == [-10.0, -11.0, -12.0]
    composed.write(np.array([1.0, 2.0, 3.0]))
    assert masters[0].written[-1].tolist() == [1.0, 3.0] and masters[1].written[-1].tolist() == [2.0]
    assert composed.applied().tolist() == [0.5, 1.0, 1.5]
    assert [e.text for e in composed.events()] == ["bus x: something", "bus y: something"]
    composed.read(), composed.write(np.zeros(3))
    with pytest.raises(SafeStop, match=r"^bus y: t = 0.002000 s: a drive in fault$"):
        composed.read()
    assert reasons and reasons[0].startswith("bus y:")  # the shared plant told at once
    assert [m.stopped for m in masters] == [1, 1]  # every bus to its safe state
    composed.close()


class _CountingPlant:
    """A stand-in FMU: counts steps, its state the torques it was given."""

    n_joints = 3

    def __init__(self):
        self.steps = []

    def reset(self, start_time=0.0):
        return self._state(start_time, np.zeros(3))

    def step(self, t, dt, tau, tau_ext=None):
        self.steps.append((t, dt, np.array(tau)))
        return self._state(t + dt, np.array(tau))

    def take_messages(self):
        return []

    @staticmethod
    def _state(t, q):
        return PlantState(t, q, q * 10, q * 0, q * 0, {})


def test_the_shared_plant_steps_once_per_period_with_every_bus_torques():
    plant = _CountingPlant()
    shared = SharedPlant(plant, Identity(), [(0, 2), (1,)], ["x", "y"], wait_s=5.0)
    views = [shared.view(0), shared.view(1)]
    assert views[0].reset(0.0).q.tolist() == [0, 0] and views[1].reset(0.0).q.tolist() == [0]
    states = {}
    other = threading.Thread(target=lambda: states.setdefault("y", views[1].step(0.0, 0.001, [2.0])))
    other.start()
    states["x"] = views[0].step(0.0, 0.001, [1.0, 3.0])
    other.join()
    assert len(plant.steps) == 1 and plant.steps[0][2].tolist() == [1.0, 2.0, 3.0]
    assert states["x"].q.tolist() == [1.0, 3.0] and states["y"].q.tolist() == [2.0]
    assert shared.measurement_view(1)(0.001, None, None)[1].tolist() == [20.0]


def test_a_bus_that_does_not_step_stops_the_plant_for_every_bus():
    shared = SharedPlant(_CountingPlant(), Identity(), [(0, 2), (1,)], ["arm", "wrist"], wait_s=0.05)
    views = [shared.view(0), shared.view(1)]
    views[0].reset(0.0), views[1].reset(0.0)
    with pytest.raises(PlantError, match="wrist did not step from t = 0.0 s within 0.05 s of arm"):
        views[0].step(0.0, 0.001, [1.0, 3.0])
    with pytest.raises(PlantError, match="wrist did not step"):  # no bus runs on against a stopped plant
        views[1].step(0.0, 0.001, [2.0])
    views[0].reset(0.0)  # a new session starts afresh
    assert shared._failed is None


def test_the_load_is_checked_per_bus():
    three = load_drive_config(DRIVES / "virtual_six_joint_three_buses.toml")
    assert [load.percent for load in check_bus_loads(three, 0.001)] == pytest.approx([71.5] * 3)
    two = dataclasses.replace(load_drive_config(DRIVES / "virtual_six_joint_two_buses.toml"), pdo=PdoMapping())
    with pytest.raises(BusLoadError) as error:  # the statusword on every SYNC: test_six_joint_buses has on_change
        check_bus_loads(two, 0.001)
    assert str(error.value).startswith(f"{two.path}: buses[0].max_load_percent: bus arm: 10 frames per 1 ms period "
                                       "need 1040 bits")
    assert [load.percent for load in check_bus_loads(two, 0.00104)] == pytest.approx([100.0, 100.0])
    one = dataclasses.replace(two, buses=())  # all six on one classic bus: twice what it carries
    with pytest.raises(BusLoadError, match=r": bus.max_load_percent: 19 frames per 1 ms period need 2015 bits .* 201 %"):
        check_bus_loads(one, 0.001)


_BAD = [
    ([("a", ["shoulder", "elbow"]), ("b", ["elbow"])], "", "buses[1].joints", "joint 'elbow' is already on buses[0]"),
    ([("a", ["shoulder"])], "", "buses", "joint 'elbow' is on no bus"),
    ([("a", ["shoulder"]), ("b", ["elbow"])], 'channel = "socketcan:can0"\n', "buses[1].channel",
     "'socketcan:can0' is already the channel of buses[0]"),
    ([("a", ["shoulder"]), ("b", ["wrist"])], "", "buses[1].joints", "no [[joints]] entry is named 'wrist'"),
    ([("a", ["shoulder"]), ("a", ["elbow"])], "", "buses[1].name", "bus name 'a' is already buses[0]'s"),
    ([("a", ["shoulder"]), ("b", ["elbow"])], "data_bitrate = 5_000_000\n", "buses[0].data_bitrate",
     "is for CAN FD only"),
]


@pytest.mark.parametrize("buses, extra, key, problem", _BAD, ids=[case[2] + ":" + case[3][:20] for case in _BAD])
def test_a_bad_bus_list_is_one_line_naming_file_and_key(tmp_path, buses, extra, key, problem):
    path = over_buses(tmp_path, buses=buses, extra=extra)
    with pytest.raises(DriveConfigError) as error:
        load_drive_config(path)
    message = str(error.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: {key}: ") and problem in message, message


def test_bus_and_buses_together_are_refused(tmp_path):
    path = over_buses(tmp_path)
    path.write_text(path.read_text().replace("[timing]", "[bus]\nbitrate = 1_000_000\n\n[timing]"))
    with pytest.raises(DriveConfigError, match=r": buses: give either \[bus\] \(one bus\) or \[\[buses\]\]"):
        load_drive_config(path)
