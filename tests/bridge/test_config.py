"""Bad input is refused before anything runs, with the file, the key and the problem."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from bridge.bus import BusConfigError, BusSpec, open_bus
from bridge.drive_config import DEFAULT_DRIVE_CONFIG, DriveConfigError, load_drive_config
from bridge.timing import PeriodError, period_us

SHIPPED = DEFAULT_DRIVE_CONFIG.read_text()


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "drives.toml"
    path.write_text(text.replace('eds = "../', f'eds = "{DEFAULT_DRIVE_CONFIG.parent.parent}/'))
    return path


def edited(old: str, new: str, count: int = 1) -> str:
    assert old in SHIPPED, old
    return SHIPPED.replace(old, new, count)


def test_the_shipped_configuration_loads(config):
    assert config.node_ids == (1, 2) and config.bitrate == 1_000_000
    assert [j.direction for j in config.joints] == [1, -1]
    assert config.joints[0].rated_joint_torque_nm == 30.0


@pytest.mark.parametrize("text, key, problem", [
    (edited("node_id = 2", "node_id = 1"), "joints[1].node_id", "node id 1 is already joint 'shoulder'"),
    (edited("node_id = 1", "node_id = 128"), "joints[0].node_id", "must be <= 127, got 128"),
    (edited("direction = -1", "direction = 2"), "joints[1].direction", "must be 1 or -1, got 2"),
    (edited("max_torque_permille = 10000", "max_torque_permille = 40000"), "joints[0].max_torque_permille",
     "must be <= 32767, got 40000"),
    (edited("rated_torque_mnm = 3000", "rated_torque_mnm = 2.5"), "joints[0].rated_torque_mnm",
     "expected an integer, got a number"),
    (edited("counts_per_rad = 100_000", "counts_per_rad = -5"), "joints[0].counts_per_rad", "must be >= 0.001, got -5"),
    (edited("gear_ratio = 10.0", "gear_ratio = \"ten\""), "joints[0].gear_ratio", "expected a number, got a string"),
    (edited("bitrate = 1_000_000", "bitrate = 1_000_001"), "bus.bitrate", "1000001 is not a CAN bitrate"),
    (edited("heartbeat_timeout_ms = 350", "heartbeat_timeout_ms = 50"), "timing.heartbeat_timeout_ms",
     "must exceed heartbeat_producer_ms (100), got 50"),
    (edited("rpdo_missing_periods = 20 ", "rpdo_missing_periods = 0 "), "timing.rpdo_missing_periods",
     "must be >= 1, got 0"),
    (edited("[bus]\n", "[bus]\nspeed = 3\n"), "bus.speed", "unknown key"),
    (edited("node_id = 1\n", ""), "joints[0].node_id", "missing"),
    (edited('virtual_cia402_drive.eds"', 'nothing.eds"'), "eds", "no such file"),
    (edited('protocol = "cia402"', 'protocol = "canfd402"'), "protocol", "'canfd402' is not one of: cia402"),
    (edited('protocol = "cia402"', ''), "protocol", "missing"),
    (edited('[[joints]]\nname = "elbow"', '[[joints]]\nname = "shoulder"'), "joints[1].name",
     "joint name 'shoulder' is used twice"),
])
def test_bad_drive_configuration_names_file_key_and_problem(tmp_path, text, key, problem):
    path = write(tmp_path, text)
    with pytest.raises(DriveConfigError) as error:
        load_drive_config(path)
    assert error.value.key == key and error.value.path == path
    assert problem in error.value.problem
    assert str(error.value).startswith(f"{path}: {key}: ")
    assert isinstance(error.value, ValueError)


def test_unreadable_drive_configuration(tmp_path):
    with pytest.raises(DriveConfigError, match="no such file"):
        load_drive_config(tmp_path / "missing.toml")
    with pytest.raises(DriveConfigError, match="not valid TOML"):
        load_drive_config(write(tmp_path, "[bus\n"))


def test_joint_count_must_match_the_plant(config):
    one = dataclasses.replace(config, joints=config.joints[:1])
    with pytest.raises(DriveConfigError, match=re.escape(f"{config.path}: joints: configures 1 drives, "
                                                         "the plant has 2 joints")):
        one.check_joint_count(2)


@pytest.mark.parametrize("text, problem", [
    ("pcan-usb:1", "unknown python-can interface 'pcan-usb'"),
    ("nosuch", "unknown python-can interface"),
])
def test_bad_bus_specification(text, problem):
    with pytest.raises(BusConfigError, match=problem):
        BusSpec.parse(text)


def test_bus_specifications():
    assert BusSpec.parse("socketcan:vcan0") == BusSpec("socketcan", "vcan0")
    assert BusSpec.parse("virtual") == BusSpec("virtual", "sofntsm")
    assert BusSpec.parse("udp_multicast:ff15:7079:7468:6f6e:6465:6d6f:6d63:6173").channel.count(":") == 7


def test_udp_multicast_is_refused_outside_a_private_network_namespace(monkeypatch):
    import bridge.bus

    monkeypatch.setattr(bridge.bus, "non_loopback_interfaces", lambda: ["eth0"])
    with pytest.raises(BusConfigError, match="udp_multicast would send IP multicast out of eth0; run it only in "
                                             "a private network namespace"):
        open_bus(BusSpec("udp_multicast", "239.74.163.2"))


def test_non_loopback_interfaces_are_found():
    from bridge.bus import non_loopback_interfaces

    assert non_loopback_interfaces(["lo", "eth0", "vcan0"]) == ["eth0", "vcan0"]
    assert non_loopback_interfaces(["lo"]) == []  # inside `unshare -n`
    assert "lo" not in non_loopback_interfaces()  # this host's own


@pytest.mark.parametrize("period_s", [0.0015, 0.001, 0.004, 1e-4])
def test_whole_microsecond_periods(period_s):
    assert period_us(period_s) / 1e6 == period_s


@pytest.mark.parametrize("period_s", [1e-3 / 3, 2.5e-7, 0.0])
def test_other_periods_are_refused(period_s, config):
    with pytest.raises(PeriodError, match="not a whole number of microseconds"):
        period_us(period_s)
