"""The synchronous lockstep bus: a receiver handles a frame inside the sender's send(), in its
thread; the other buses of the channel queue a copy, as `virtual` does."""

from __future__ import annotations

import threading
import uuid

import can

from bridge.lockstep import LockstepBus


def test_a_receiver_answers_inside_send_and_queued_frames_are_copies():
    channel = uuid.uuid4().hex
    master, drive, listener = LockstepBus(channel), LockstepBus(channel), LockstepBus(channel)
    seen = []
    reply = can.Message(arbitration_id=0x181, data=bytearray(b"\x01\x02"), is_extended_id=False)

    def answer(msg):
        seen.append((msg.arbitration_id, threading.current_thread()))
        drive.send(reply)

    drive.set_receiver(answer, threading.Lock())
    try:
        master.send(can.Message(arbitration_id=0x80, is_extended_id=False))
        assert seen == [(0x80, threading.current_thread())]
        reply.data[0] = 0xFF  # the sender reuses its frame: what was queued stays as sent
        got = master.recv(0.0)
        assert got.arbitration_id == 0x181 and bytes(got.data) == b"\x01\x02" and got.is_rx
        assert master.recv(0.0) is None  # its own frame does not come back
        assert [m.arbitration_id for m in iter(lambda: listener.recv(0.0), None)] == [0x80, 0x181]
    finally:
        for bus in (master, drive, listener):
            bus.shutdown()
