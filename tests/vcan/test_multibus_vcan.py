"""Several buses and CAN FD over SocketCAN: the two-link arm one joint per bus on vcan0 and vcan1,
and on one CAN FD bus vcan0 (mtu 72), in lockstep with the drives in their threads reading their
sockets, each identical to the direct loop with the same codec; the frames on the wire as the kernel
carries them (classic on both buses; FD with bit-rate switch)."""

from __future__ import annotations

from pathlib import Path

import can
import pytest

from bridge.drive_config import load_drive_config
from bridge.multibus_inprocess import MultiBusInProcess
from core.scenario import load_scenario
from tests.bridge.conftest import assert_traces_identical, run, run_direct
from tests.vcan.conftest import vcan_unusable_reason

pytestmark = pytest.mark.vcan

ROOT = Path(__file__).resolve().parents[2]
SECONDS = 0.2  # Python under QEMU TCG is slow


def _drive_file(tmp_path: Path, buses: str) -> Path:
    """The shipped two-link file with these buses, and a heartbeat time-out for Python under TCG."""
    text = (ROOT / "bridge" / "drives" / "virtual_two_link.toml").read_text()
    text = text.replace('eds = "../', f'eds = "{ROOT}/bridge/')
    text = text.replace("heartbeat_timeout_ms = 350", "heartbeat_timeout_ms = 3000")
    start = text.index("[bus]\n")
    end = text.index("[timing]")
    path = tmp_path / "drives.toml"
    path.write_text(text[:start] + buses + text[end:])
    return path


class _Listener:
    """Every frame on a channel, read as it comes (a socket's buffer holds only a few hundred)."""

    def __init__(self, channel: str, fd: bool = False):
        self.bus = can.Bus(interface="socketcan", channel=channel, fd=fd)
        self.reader = can.BufferedReader()
        self.notifier = can.Notifier(self.bus, [self.reader], timeout=0.05)

    def frames(self) -> list[can.Message]:
        self.notifier.stop(5.0)
        frames = []
        while (msg := self.reader.get_message(0.0)) is not None:
            frames.append(msg)
        return frames

    def close(self) -> None:
        self.notifier.stop(5.0)
        self.bus.shutdown()


def test_two_buses_on_vcan0_and_vcan1_are_identical_to_the_direct_loop(tmp_path):
    reason = vcan_unusable_reason("vcan1")
    assert reason is None, f"the two-bus test needs vcan1 too (scripts/vcan_guest.sh makes it): {reason}"
    scenario = load_scenario(ROOT / "scenarios" / "paper.toml").with_duration(SECONDS)
    config = load_drive_config(_drive_file(tmp_path, '''
[[buses]]
name = "shoulder bus"
channel = "socketcan:vcan0"
bitrate = 1_000_000
joints = ["shoulder"]

[[buses]]
name = "elbow bus"
channel = "socketcan:vcan1"
bitrate = 1_000_000
joints = ["elbow"]

'''))
    expected = run_direct(scenario, config)
    listeners = [_Listener("vcan0"), _Listener("vcan1")]
    try:
        with MultiBusInProcess(scenario, config, channels="file") as setup:
            actual = run(scenario, setup.master)
            report = setup.master.report()
            syncs = [drives.report.syncs for drives in setup.bus_drives]
        frames = [listener.frames() for listener in listeners]
    finally:
        for listener in listeners:
            listener.close()
    assert_traces_identical(expected, actual)
    assert list(report["buses"]) == ["shoulder bus", "elbow bus"]
    assert syncs == [scenario.n_steps] * 2  # one SYNC per bus and period
    for bus_frames, node in zip(frames, (1, 2)):  # each bus its own node's PDOs, none of the other's
        ids = [msg.arbitration_id for msg in bus_frames]
        assert ids.count(0x080) >= scenario.n_steps
        assert {0x180 + node, 0x280 + node, 0x200 + node} <= set(ids)
        assert not {0x180 + 3 - node, 0x200 + 3 - node} & set(ids)


def test_one_can_fd_bus_on_vcan0_is_identical_to_the_direct_loop(tmp_path):
    mtu = int(Path("/sys/class/net/vcan0/mtu").read_text())
    assert mtu == 72, f"CAN FD needs vcan0 with mtu 72 (`ip link set dev vcan0 mtu 72`), it has {mtu}"
    scenario = load_scenario(ROOT / "scenarios" / "paper.toml").with_duration(SECONDS)
    config = load_drive_config(_drive_file(tmp_path, '''
[[buses]]
name = "fd"
channel = "socketcan:vcan0"
bitrate = 1_000_000
fd = true
data_bitrate = 8_000_000
joints = ["shoulder", "elbow"]

'''))
    expected = run_direct(scenario, config)
    listener = _Listener("vcan0", fd=True)
    try:
        with MultiBusInProcess(scenario, config, channels="file") as setup:
            actual = run(scenario, setup.master)
            (drives,) = setup.bus_drives
        frames = listener.frames()
    finally:
        listener.close()
    assert_traces_identical(expected, actual)
    # no frame refused (unsupported_frame: an FD frame the link layer did not hand over as classic);
    # own_echo: the drives' heartbeats, which the kernel's BCM sends, come back to their socket
    wire = drives.report.wire.as_dict()
    assert {kind: count for kind, count in wire.items() if kind != "own_echo"} == dict.fromkeys(set(wire) - {"own_echo"}, 0)
    cyclic = [msg for msg in frames if msg.arbitration_id in (0x080, 0x181, 0x182, 0x281, 0x282, 0x201, 0x202)]
    assert len(cyclic) >= 7 * scenario.n_steps
    assert all(msg.is_fd and msg.bitrate_switch for msg in frames)
