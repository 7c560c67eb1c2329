"""A SocketCAN socket's receive queue on vcan0: the kernel drops what does not fit while its reader
stalls and counts it (bridge.bus.receive_drops: what a master or a CAN log says when frames are
missing); a larger buffer (bridge.bus.enlarge_receive_buffer, as the CAN log asks for) keeps them all."""

from __future__ import annotations

import can
import pytest

from bridge.bus import enlarge_receive_buffer, receive_drops

pytestmark = pytest.mark.vcan

FRAMES = 2000  # several times what the kernel's default buffer holds
ID = 0x7A5


def _flood(channel: str, reader: can.BusABC) -> int:
    """FRAMES frames sent while the reader does not read; returns how many it then reads."""
    with can.Bus(interface="socketcan", channel=channel) as sender:
        for i in range(FRAMES):
            sender.send(can.Message(arbitration_id=ID, is_extended_id=False, data=i.to_bytes(2, "little")), timeout=5.0)
    received = 0
    while reader.recv(0.5) is not None:
        received += 1
    return received


def _queue_run(channel: str, buffer_bytes: int | None) -> tuple[int, int, int]:
    """(frames read, frames the kernel says it dropped, receive buffer granted) of a flood."""
    with can.Bus(interface="socketcan", channel=channel,
                 can_filters=[{"can_id": ID, "can_mask": 0x7FF, "extended": False}]) as reader:
        assert receive_drops(reader) == 0
        granted = enlarge_receive_buffer(reader, buffer_bytes) if buffer_bytes else None
        received = _flood(channel, reader)
        return received, receive_drops(reader), granted


def test_the_kernel_counts_the_frames_a_full_queue_dropped_and_a_larger_buffer_keeps_them(vcan_channel):
    received, drops, _ = _queue_run(vcan_channel, None)
    assert 0 < received < FRAMES and received + drops == FRAMES, (received, drops)
    more, more_drops, granted = _queue_run(vcan_channel, 16 << 20)
    assert more + more_drops == FRAMES and more > received, (more, more_drops, granted)
    if granted >= 16 << 20:  # SO_RCVBUFFORCE permitted (root; the guest): room for them all
        assert (more, more_drops) == (FRAMES, 0), f"{granted} bytes granted"
