"""The kernel's count of frames dropped from a full receive queue (bridge.bus.receive_drops), read with
SO_MEMINFO: the same socket call for a SocketCAN bus (tested on the virtual CAN interface in the
SocketCAN suite) as for the loopback UDP socket standing in for one here."""

from __future__ import annotations

import socket

import can

from bridge.bus import dropped_frames_text, enlarge_receive_buffer, receive_drops


class SocketBus:
    """A stand-in with a kernel socket where python-can's socketcan bus keeps its own (.socket)."""

    def __init__(self, sock: socket.socket):
        self.socket = sock


def test_a_full_receive_queue_is_counted_and_said():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as receiver, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
        receiver.bind(("127.0.0.1", 0))
        receiver.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # a few datagrams
        bus = SocketBus(receiver)
        assert receive_drops(bus) == 0 and dropped_frames_text(bus) is None
        for _ in range(200):
            sender.sendto(bytes(64), receiver.getsockname())
        drops = receive_drops(bus)
        assert 100 < drops < 200
        assert dropped_frames_text(bus) == (f"the kernel dropped {drops} frames for this side's socket: its receive "
                                            "queue was full (the process did not read in time: a stall)")


def test_a_larger_buffer_is_granted_and_a_bus_without_a_socket_has_no_count():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        before = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        assert enlarge_receive_buffer(SocketBus(sock), 4 * before) > before
    with can.Bus(interface="virtual", channel="test-receive-drops") as bus:  # python-can's queue, no kernel socket
        assert receive_drops(bus) is None and dropped_frames_text(bus) is None
        assert enlarge_receive_buffer(bus, 1 << 20) is None


class WithSocket:
    """A bus as it is, with a kernel socket to ask for drops (a master's socketcan bus, here on `virtual`)."""

    def __init__(self, bus, sock: socket.socket):
        self._bus, self.socket = bus, sock

    def __getattr__(self, name):
        return getattr(self._bus, name)


def test_a_sync_counter_gap_after_the_kernel_dropped_frames_says_so(paper, config):
    """SYNCs missing after the master's queue overflowed are lost, not another producer's: the safe stop says
    which (the gap without drops: tests/bridge/test_forged_frames.py)."""
    from bridge.inprocess import InProcessBus
    from tests.bridge.conftest import run, with_timing

    scenario = paper.with_duration(0.5)
    tolerant = with_timing(config, tpdo_missing_periods=500, sync_missing_periods=500, rpdo_missing_periods=500)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as receiver, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
        receiver.bind(("127.0.0.1", 0))
        receiver.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        with InProcessBus(scenario, tolerant, mode="realtime",
                          wrap_master_bus=lambda bus: WithSocket(bus, receiver)) as setup:
            injector = setup.open_peer()
            try:
                def on_step(k):
                    if k == 100:  # the queue overflows, a SYNC out of turn follows
                        for _ in range(200):
                            sender.sendto(bytes(64), receiver.getsockname())
                        injector.send(can.Message(arbitration_id=0x080, data=b"\xf0", is_extended_id=False))

                result = run(scenario, setup.master, on_step=on_step)
            finally:
                injector.shutdown()
    assert result.safe_stop is not None and "a SYNC with counter 240 on" in result.safe_stop, result.safe_stop
    assert "SYNCs lost: the kernel dropped" in result.safe_stop and "another SYNC producer" not in result.safe_stop
