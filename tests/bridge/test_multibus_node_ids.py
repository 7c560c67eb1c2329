"""Node ids per bus, as real arms number their drives: the six-joint arm on two CAN FD buses whose
drives are nodes 1-3 on each runs as the direct loop does; an id used twice on one bus is refused
naming the bus (CiA 402, MIT, ODrive); the DBC is one per bus; a start-up failure names its bus."""

from __future__ import annotations

import re
from pathlib import Path

import cantools
import pytest

from bridge import dbc
from bridge.drive_config import DriveConfigError, load_drive_config
from bridge.multibus import MultiBusMaster
from bridge.multibus_inprocess import MultiBusInProcess
from bridge.protocols import DriveSetupError
from core.scenario import load_scenario
from tests.bridge.conftest import assert_traces_identical, run, run_direct

ROOT = Path(__file__).resolve().parents[2]
DRIVES = ROOT / "bridge" / "drives"
TWO_FD_BUSES = '''[[buses]]
name = "arm"
bitrate = 1_000_000
fd = true
data_bitrate = 8_000_000
joints = ["shoulder_yaw", "shoulder_pitch", "elbow"]

[[buses]]
name = "wrist"
bitrate = 1_000_000
fd = true
data_bitrate = 8_000_000
joints = ["wrist_pitch", "wrist_yaw", "wrist_roll"]

'''


def two_buses_nodes_1_to_3(tmp_path: Path) -> Path:
    """The shipped six-joint FD file on two FD buses of three drives, nodes 1, 2, 3 on each."""
    text = (DRIVES / "virtual_six_joint_fd.toml").read_text().replace('"../cia402/', f'"{DRIVES.parent / "cia402"}/')
    bus = re.search(r"^\[bus\]\n(?:[^\[\n].*\n)*", text, re.M)
    text = text[:bus.start()] + TWO_FD_BUSES + text[bus.end():]
    for old, new in (("node_id = 4", "node_id = 1"), ("node_id = 5", "node_id = 2"), ("node_id = 6", "node_id = 3")):
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "six_joint_two_fd_buses.toml"
    path.write_text(text)
    return path


def test_two_buses_both_with_nodes_1_to_3_run_as_the_direct_loop(tmp_path):
    scenario = load_scenario(ROOT / "scenarios" / "six_joint.toml").with_duration(0.3)
    config = load_drive_config(two_buses_nodes_1_to_3(tmp_path))
    assert [sub.node_ids for _, sub in config.bus_configs()] == [(1, 2, 3), (1, 2, 3)]
    expected = run_direct(scenario, config)
    with MultiBusInProcess(scenario, config) as setup:
        actual = run(scenario, setup.master)
        report = setup.master.report()
        drive_reports = setup.drives.report
    assert actual.safe_stop is None and actual.trace.length == scenario.n_steps == 300
    assert_traces_identical(expected, actual)
    assert list(report["buses"]) == ["arm", "wrist"] and list(drive_reports) == ["arm", "wrist"]
    for name in ("arm", "wrist"):  # each bus's three drives answered every SYNC of their own bus only
        assert drive_reports[name]["syncs"] == 300
        assert drive_reports[name]["tpdos_sent"] == 300 * 3 * 2
        assert report["buses"][name]["periods"] == 300


_ID_TWICE = [
    ("virtual_two_link.toml", "node_id = 2", "node_id = 1", "joints[1].node_id", "node id 1"),
    ("mit_two_link.toml", "can_id = 2", "can_id = 1", "joints[1].can_id", "CAN id 1"),
    ("odrive_two_link.toml", "node_id = 2", "node_id = 1", "joints[1].node_id", "node id 1"),
]


def _split(tmp_path: Path, source: str, same_bus: bool) -> Path:
    """The shipped two-link file on [[buses]]: both joints on bus "one", or one each on "one" and "two"."""
    text = (DRIVES / source).read_text()
    text = re.sub(r'"\.\./(\w+)/', lambda m: f'"{DRIVES.parent / m.group(1)}/', text)
    bus = re.search(r"^\[bus\]\n(?:[^\[\n].*\n)*", text, re.M)
    entries = ('[[buses]]\nname = "one"\nbitrate = 1_000_000\njoints = ["shoulder", "elbow"]\n\n' if same_bus else
               '[[buses]]\nname = "one"\nbitrate = 1_000_000\njoints = ["shoulder"]\n\n'
               '[[buses]]\nname = "two"\nbitrate = 1_000_000\njoints = ["elbow"]\n\n')
    path = tmp_path / f"{'same' if same_bus else 'apart'}_{source}"
    path.write_text(text[:bus.start()] + entries + text[bus.end():])
    return path


@pytest.mark.parametrize("source, old, new, key, what", _ID_TWICE, ids=[case[0] for case in _ID_TWICE])
def test_an_id_is_unique_per_bus_and_one_used_twice_on_a_bus_is_named_with_its_bus(tmp_path, source, old, new,
                                                                                   key, what):
    for same_bus in (False, True):
        path = _split(tmp_path, source, same_bus)
        text = path.read_text()
        assert old in text
        path.write_text(text.replace(old, new, 1))
        if not same_bus:  # the same id on two buses: each bus has its own
            config = load_drive_config(path)
            assert [sub.node_ids for _, sub in config.bus_configs()] == [(1,), (1,)]
            continue
        with pytest.raises(DriveConfigError) as error:
            load_drive_config(path)
        assert str(error.value) == f"{path}: {key}: {what} is already joint 'shoulder' on bus 'one'"


def test_a_dbc_per_bus_each_with_its_own_nodes(tmp_path):
    path = two_buses_nodes_1_to_3(tmp_path)
    assert dbc.main([str(path), str(tmp_path / "arm.dbc")]) == 0
    databases = {name: cantools.database.load_file(tmp_path / f"arm_{name}.dbc") for name in ("arm", "wrist")}
    assert not (tmp_path / "arm.dbc").exists()
    for name, joints in (("arm", ("shoulder_yaw", "shoulder_pitch", "elbow")),
                         ("wrist", ("wrist_pitch", "wrist_yaw", "wrist_roll"))):
        for node, joint in enumerate(joints, start=1):  # TPDO1 of node n is 0x180 + n on each bus, its joint's
            message = databases[name].get_message_by_frame_id(0x180 + node)
            assert message.name == f"TPDO1_{joint}"


def test_bus_names_that_give_one_dbc_file_name_are_refused(tmp_path):
    path = two_buses_nodes_1_to_3(tmp_path)
    path.write_text(path.read_text().replace('name = "arm"', 'name = "wr ist"').replace('name = "wrist"', 'name = "wr-ist"'))
    assert dbc.main([str(path), str(tmp_path / "x.dbc")]) == 0  # apart: wr_ist and wr-ist
    path.write_text(path.read_text().replace('name = "wr-ist"', 'name = "wr_ist"'))
    with pytest.raises(DriveConfigError, match=r": buses: two bus names give one DBC file name"):
        dbc.main([str(path), str(tmp_path / "x.dbc")])


def test_two_buses_both_of_node_1_give_a_can_log_each_of_its_own_bus(paper, tmp_path):
    from bridge.multibus_inprocess import in_process_setup
    from tests.bridge.test_multibus import over_buses

    path = over_buses(tmp_path)
    path.write_text(path.read_text().replace("node_id = 2", "node_id = 1"))
    scenario = paper.with_duration(0.2)
    config = load_drive_config(path)
    expected = run_direct(scenario, config)
    with in_process_setup(scenario, config, can_log=tmp_path / "can.log") as setup:
        actual = run(scenario, setup.master)
    assert_traces_identical(expected, actual)
    assert not (tmp_path / "can.log").exists()
    logs = {name: (tmp_path / f"can-{name}.log").read_text().splitlines() for name in ("a", "b")}
    for name, lines in logs.items():  # each bus's SYNCs and node 1's PDOs, of its own channel alone
        channels = {line.split()[1] for line in lines}
        assert len(channels) == 1
        assert sum(" 080#" in line for line in lines) == scenario.n_steps
        assert sum(" 181#" in line for line in lines) == scenario.n_steps
    assert logs["a"][0].split()[1] != logs["b"][0].split()[1]


class _NoDrives:
    n_joints = 1
    stopped = 0

    def start(self, t0):
        raise DriveSetupError("joint 'elbow' (node 1) does not answer SDO")

    def stop(self):
        self.stopped += 1


class _Up(_NoDrives):
    def start(self, t0):
        pass


def test_a_start_up_failure_names_its_bus_and_stops_every_bus():
    masters = [_Up(), _NoDrives()]
    composed = MultiBusMaster(masters, [(0,), (1,)], ["arm", "wrist"])
    with pytest.raises(DriveSetupError, match=r"^bus wrist: joint 'elbow' \(node 1\) does not answer SDO$"):
        composed.start(0.0)
    assert [m.stopped for m in masters] == [1, 1]
    composed._pool.shutdown()
