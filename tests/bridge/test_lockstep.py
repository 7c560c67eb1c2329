"""The synchronous lockstep bus: a receiver handles a frame inside the sender's send(), in its
thread; the other buses of the channel queue a copy, as `virtual` does."""

from __future__ import annotations

import gc
import threading
import uuid
from pathlib import Path

import can
import pytest

from bridge.inprocess import InProcessBus
from bridge.lockstep import LockstepBus
from tests.bridge.conftest import run

DRIVES = Path(__file__).resolve().parents[2] / "bridge" / "drives"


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


def test_a_queued_frame_is_the_frame_sent_in_every_field():
    channel = uuid.uuid4().hex
    sender, peer = LockstepBus(channel), LockstepBus(channel)
    try:
        for sent in (can.Message(arbitration_id=0x181, data=b"\x01\x02\x03", is_extended_id=False),
                     can.Message(arbitration_id=0x1ABCDEF, data=bytearray(b"\x07"), is_extended_id=True),
                     can.Message(arbitration_id=0x701, is_remote_frame=True, dlc=1, is_extended_id=False),
                     can.Message(arbitration_id=0x123, data=bytes(12), is_fd=True, bitrate_switch=True,
                                 error_state_indicator=True, is_extended_id=False)):
            sender.send(sent)
            got = peer.recv(0.0)
            assert got is not sent and got.is_rx and got.channel == channel
            assert got.equals(sent, timestamp_delta=None, check_channel=False, check_direction=False)
            assert str(got)  # every slot is set (python-can's formatting reads them all)
    finally:
        sender.shutdown()
        peer.shutdown()


def test_routes_follow_the_channel_receivers_and_filters():
    channel = uuid.uuid4().hex
    sender, first = LockstepBus(channel), LockstepBus(channel)
    frame = can.Message(arbitration_id=0x181, data=b"\x01", is_extended_id=False)
    handled = []
    try:
        sender.send(frame)
        late = LockstepBus(channel)  # opened after the sender's route was worked out
        sender.send(frame)
        assert [first.recv(0.0), first.recv(0.0), first.recv(0.0)].count(None) == 1
        assert late.recv(0.0) is not None and late.recv(0.0) is None
        first.set_receiver(handled.append, threading.Lock())
        sender.send(frame)
        assert len(handled) == 1 and first.recv(0.0) is None
        first.set_receiver(None, None)  # back to queueing
        sender.send(frame)
        assert len(handled) == 1 and first.recv(0.0) is not None
        while late.recv(0.0) is not None:
            pass
        late.shutdown()
        sender.send(frame)  # no longer delivered to the bus shut down
        assert late.recv(0.0) is None
        first.set_filters([{"can_id": 0x200, "can_mask": 0x7FF, "extended": False}])
        sender.send(frame)
        sender.send(can.Message(arbitration_id=0x200, data=b"\x02", is_extended_id=False))
        got = first.recv(0.1)
        assert got.arbitration_id == 0x200 and first.recv(0.0) is None  # python-can's filter applied
    finally:
        for bus in (sender, first, late):
            bus.shutdown()


@pytest.mark.parametrize("drive_file", ["virtual_two_link.toml", "mit_two_link.toml", "odrive_two_link.toml"])
def test_a_lockstep_run_keeps_the_set_up_out_of_the_collector(paper, drive_file):
    """A full collection scans every object of the process, the bus set-up's (canopen's object
    dictionaries) too: one landing in a lockstep run cost it tens of ms. The master freezes them
    at start (without collecting first: no pause) and releases them at stop."""
    scenario = paper.with_duration(0.02)
    frozen = []

    def count(k):  # once: gc.get_freeze_count() walks the frozen objects
        if k == 5:
            frozen.append(gc.get_freeze_count())

    with InProcessBus(scenario, DRIVES / drive_file) as setup:
        result = run(scenario, setup.master, on_step=count)
    assert result.safe_stop is None, result.safe_stop
    assert frozen[0] > 10_000  # the modules, functions and set-up of the whole process
    assert gc.get_freeze_count() == 0


def test_listening_hands_frames_over_in_the_senders_thread_in_order_then_queues_again():
    channel = uuid.uuid4().hex
    sender, bus = LockstepBus(channel), LockstepBus(channel)
    seen = []
    try:
        sender.send(can.Message(arbitration_id=0x701, data=b"\x00", is_extended_id=False))  # queued before
        with bus.listening(lambda msg: seen.append((msg.arbitration_id, bytes(msg.data), threading.current_thread()))):
            assert seen == [(0x701, b"\x00", threading.current_thread())]  # what was queued, first
            payload = bytearray(b"\x05")
            sender.send(can.Message(arbitration_id=0x581, data=payload, is_extended_id=False))
            payload[0] = 0xFF  # the sender reuses its buffer: the listener got a copy
            worker = threading.Thread(target=sender.send,
                                      args=(can.Message(arbitration_id=0x702, data=b"\x7f", is_extended_id=False),))
            worker.start()
            worker.join()
            assert bus.recv(0.0) is None  # nothing queued while listening
        assert [(cob, data) for cob, data, _ in seen] == [(0x701, b"\x00"), (0x581, b"\x05"), (0x702, b"\x7f")]
        assert seen[2][2] is worker  # in the sender's thread: no hand-over
        sender.send(can.Message(arbitration_id=0x182, data=b"\x01", is_extended_id=False))
        assert len(seen) == 3 and bus.recv(0.0).arbitration_id == 0x182  # queued again after the block
    finally:
        sender.shutdown()
        bus.shutdown()


def test_cia402_start_up_on_the_lockstep_bus_needs_no_notifier_thread(paper, config, monkeypatch):
    """canopen gets the drives' SDO answers inside the request's send: no thread hand-over per answer."""
    import bridge.cia402.master

    def no_notifier(*args, **kwargs):
        raise AssertionError("a can.Notifier on the lockstep bus")

    monkeypatch.setattr(bridge.cia402.master.can, "Notifier", no_notifier)
    scenario = paper.with_duration(0.01)
    with InProcessBus(scenario, config) as setup:
        result = run(scenario, setup.master)
    assert result.safe_stop is None and result.trace.length == scenario.n_steps
