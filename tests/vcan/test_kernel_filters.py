"""On SocketCAN the master's bus lets through only the ids it uses (bridge.bus.filter_to_ids): the
kernel drops the rest before Python sees them."""

from __future__ import annotations

import time

import can
import pytest

from bridge.bus import filter_to_ids

pytestmark = pytest.mark.vcan


def test_the_kernel_drops_frames_outside_the_filters(vcan_channel):
    with can.Bus(interface="socketcan", channel=vcan_channel) as master, \
            can.Bus(interface="socketcan", channel=vcan_channel) as other:
        filters = filter_to_ids(master, {0x080, 0x181})
        assert filters == [{"can_id": 0x080, "can_mask": 0x7FF, "extended": False},
                           {"can_id": 0x181, "can_mask": 0x7FF, "extended": False}]
        for cob, extended in ((0x185, False), (0x7E0, False), (0x181, True), (0x181, False), (0x080, False)):
            other.send(can.Message(arbitration_id=cob, is_extended_id=extended, data=bytes(8 if cob != 0x080 else 1)))
        seen, deadline = [], time.monotonic() + 2.0
        while (left := deadline - time.monotonic()) > 0 and (msg := master.recv(min(left, 0.2))) is not None:
            seen.append((msg.arbitration_id, msg.is_extended_id))
    assert seen == [(0x181, False), (0x080, False)]
