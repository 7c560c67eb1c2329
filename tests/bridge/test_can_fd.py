"""CAN FD: the frame bits of ISO 11898-1:2015, the six-joint arm's drives on one FD bus at 1 kHz,
the protocol's frames sent as FD frames (python-can is_fd, bitrate_switch) and the run identical to
the direct loop."""

from __future__ import annotations

import dataclasses

import can
import pytest

from bridge.busload import BusLoadError, cycle_load, fd_frame_bits, fd_length, frame_bits
from bridge.drive_config import DriveConfigError, load_drive_config
from bridge.bus import BusSpec
from bridge.multibus_inprocess import MultiBusInProcess, check_bus_loads, in_process_setup
from tests.bridge.conftest import assert_traces_identical, run, run_direct
from tests.bridge.test_multibus import DRIVES


def test_fd_frame_bits_follow_the_fields_of_iso_11898_1_2015():
    # nominal rate: SOF, 11 id bits, RRS, IDE, FDF, res, BRS (17) + CRC delimiter, ACK slot and
    # delimiter, EOF 7, IFS 3 (13) + at most 4 dynamic stuff bits among the first 17
    nominal = 17 + 13 + 4
    # data rate, 8 bytes: ESI + DLC (5), 64 data bits, stuff count (4), CRC-17, 6 fixed stuff bits, and
    # the rest of floor((22 + 64 - 1) / 4) = 21 dynamic stuff bits
    assert fd_frame_bits(8) == (nominal, 5 + 64 + 4 + 17 + 6 + 21 - 4)
    # above 16 bytes CRC-21 with 7 fixed stuff bits; 17 bytes go as 20
    assert fd_length(17) == 20 and fd_length(64) == 64
    assert fd_frame_bits(17) == (nominal, 5 + 160 + 4 + 21 + 7 + (22 + 160 - 1) // 4 - 4)
    with pytest.raises(ValueError):
        fd_length(65)
    # without bit-rate switch all at the nominal rate, a little longer than a classic frame
    assert fd_frame_bits(8, bit_rate_switch=False) == (sum(fd_frame_bits(8)), 0)
    assert sum(fd_frame_bits(8)) > frame_bits(8)


def test_the_load_of_an_fd_cycle_is_its_time_at_both_rates():
    load = cycle_load([8, 4], 1e-3, 1_000_000, fd=True, data_bitrate=5_000_000)
    (n8, d8), (n4, d4) = fd_frame_bits(8), fd_frame_bits(4)
    assert load.busy_s == pytest.approx((n8 + n4) / 1e6 + (d8 + d4) / 5e6)
    assert load.percent == pytest.approx(100 * load.busy_s / 1e-3)
    # FD without a faster data phase is no help
    assert cycle_load([8], 1e-3, 1_000_000, fd=True).percent > cycle_load([8], 1e-3, 1_000_000).percent


def test_six_drives_at_1_khz_fit_one_fd_bus_and_not_a_classic_one():
    fd = load_drive_config(DRIVES / "virtual_six_joint_fd.toml")
    (load,) = check_bus_loads(fd, 0.001)
    assert load.fd and load.frames_per_cycle == 19  # SYNC + 6 x (TPDO1, TPDO2, RPDO1): the classic PDOs
    assert 80 < load.percent < 90
    slow = dataclasses.replace(fd, data_bitrate=2_000_000)
    with pytest.raises(BusLoadError, match=r"bus.max_load_percent: 19 frames .* CAN FD at 1000 kbit/s, data at 2 Mbit/s"):
        check_bus_loads(slow, 0.001)
    classic = dataclasses.replace(fd, fd=False, data_bitrate=fd.bitrate)
    with pytest.raises(BusLoadError, match="201 %"):
        check_bus_loads(classic, 0.001)


def _fd_two_link(tmp_path, data_bitrate: int = 5_000_000):
    text = (DRIVES / "virtual_two_link.toml").read_text().replace('"../cia402/', f'"{DRIVES.parent / "cia402"}/')
    text = text.replace("[bus]\n", f"[bus]\nfd = true\ndata_bitrate = {data_bitrate}\n", 1)
    path = tmp_path / "fd_two_link.toml"
    path.write_text(text)
    return load_drive_config(path)


def test_a_run_over_one_fd_bus_is_identical_to_the_direct_loop(paper, tmp_path):
    scenario = paper.with_duration(0.5)
    config = _fd_two_link(tmp_path)
    expected = run_direct(scenario, config)
    with MultiBusInProcess(scenario, config) as setup:
        actual = run(scenario, setup.master)
        (drives,) = setup.bus_drives
        (report,) = setup.master.report()["buses"].values()
    assert_traces_identical(expected, actual)
    assert drives.report.wire.as_dict() == dict.fromkeys(drives.report.wire.as_dict(), 0)  # no frame refused
    # the load measured is the FD one (the frames counted at the cycle's FD time), not the classic one
    configured, measured = report["configured_load"], report["measured_load"]
    assert configured["data_bitrate"] == 5_000_000 and configured["percent_worst_case"] < 40
    assert measured["percent_worst_case"] == pytest.approx(configured["percent_worst_case"], rel=0.02)


def test_the_frames_on_an_fd_bus_are_fd_frames_with_bit_rate_switch(paper, tmp_path):
    """On python-can's `virtual` as an FD bus (the drives in their thread): what a listener sees."""
    scenario = paper.with_duration(0.1)
    config = _fd_two_link(tmp_path)
    expected = run_direct(scenario, config)
    with MultiBusInProcess(scenario, config, synchronous=False) as setup:
        listener = can.Bus(interface="virtual", channel=setup.specs[0].channel, protocol=can.CanProtocol.CAN_FD)
        try:
            actual = run(scenario, setup.master)
            frames = []
            while (msg := listener.recv(0.0)) is not None:
                frames.append(msg)
        finally:
            listener.shutdown()
        (drives,) = setup.bus_drives
    assert_traces_identical(expected, actual)
    ids = {msg.arbitration_id for msg in frames}
    assert {0x080, 0x181, 0x281, 0x201, 0x182} <= ids  # SYNC, TPDOs, RPDOs: the protocol's frames
    assert all(msg.is_fd and msg.bitrate_switch for msg in frames)
    assert drives.report.wire.as_dict() == dict.fromkeys(drives.report.wire.as_dict(), 0)


def test_an_fd_bus_on_a_named_channel(paper, tmp_path):
    """`sofntsm run --bus virtual:NAME` with an FD drive file: the bus on that channel."""
    scenario = paper.with_duration(0.05)
    config = _fd_two_link(tmp_path)
    spec = BusSpec("virtual", f"fd-test-{tmp_path.name}")
    with in_process_setup(scenario, config, spec=spec) as setup:
        listener = can.Bus(interface="virtual", channel=spec.channel, protocol=can.CanProtocol.CAN_FD)
        try:
            run(scenario, setup.master)
            msg = listener.recv(1.0)
        finally:
            listener.shutdown()
    assert msg is not None and msg.is_fd
    with pytest.raises(DriveConfigError, match=r": bus.fd: no CAN log"):
        in_process_setup(scenario, config, can_log=tmp_path / "fd.log")


def test_no_bit_rate_switch_without_a_faster_data_phase(paper, tmp_path):
    config = _fd_two_link(tmp_path, data_bitrate=1_000_000)
    scenario = paper.with_duration(0.05)
    with MultiBusInProcess(scenario, config, synchronous=False) as setup:
        listener = can.Bus(interface="virtual", channel=setup.specs[0].channel, protocol=can.CanProtocol.CAN_FD)
        try:
            run(scenario, setup.master)
            msg = listener.recv(1.0)
        finally:
            listener.shutdown()
    assert msg.is_fd and not msg.bitrate_switch


@pytest.mark.parametrize("keys, key, problem", [
    ("data_bitrate = 5_000_000\n", "bus.data_bitrate", "is for CAN FD only"),
    ("fd = true\ndata_bitrate = 3_000_000\n", "bus.data_bitrate", "is not a CAN FD data bit rate"),
    ("fd = true\n", None, None),
])
def test_fd_keys_are_checked(tmp_path, keys, key, problem):
    text = (DRIVES / "virtual_two_link.toml").read_text().replace('"../cia402/', f'"{DRIVES.parent / "cia402"}/')
    path = tmp_path / "fd.toml"
    path.write_text(text.replace("[bus]\n", "[bus]\n" + keys, 1))
    if key is None:
        config = load_drive_config(path)
        assert config.fd and config.data_bitrate == config.bitrate == 1_000_000  # FD frames, no bit-rate switch
        return
    with pytest.raises(DriveConfigError) as error:
        load_drive_config(path)
    assert str(error.value).startswith(f"{path}: {key}: ") and problem in str(error.value)
