"""A synchronous bus for in-process lockstep: python-can's BusABC, delivering each frame to the
other buses of its channel in the sender's thread.

A bus with a receiver (set_receiver) has its frames handled by it inside the sender's send();
the others queue them for recv(), as python-can's `virtual` does. With the virtual drives as the
receiver, the drives answer a SYNC inside the master's send and their TPDOs wait in the master's
queue when it reads: no thread hand-over in the cyclic exchange (on this machine a wake-up costs
20-100 us, which at 1 kHz lockstep was most of the period). Lockstep only: in real time the
drives must run beside the master, not inside it.

The hot path (every frame of a run, several per period): send() walks a route worked out once per
change of the channel (a bus opened or shut down, a receiver set), and recv() takes the queue
directly rather than through BusABC.recv (its per-frame log call and filter loop), python-can's
filtering still applied when filters are set."""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import can

_channels: dict[object, list["LockstepBus"]] = {}
_channels_lock = threading.Lock()
_Message = can.Message
_new_message = object.__new__
_time = time.time


def _received_copy(msg: can.Message, data, timestamp: float, channel) -> can.Message:
    """What a queueing bus receives: the frame as sent, its data shared (bytes: immutable) or copied
    (bytearray). Every slot of can.Message set here, without Message.__init__'s checks and its
    copy of bytes into a new bytearray (a third of the cost of a frame on this bus)."""
    copy = _new_message(_Message)
    copy.timestamp, copy.arbitration_id, copy.is_extended_id = timestamp, msg.arbitration_id, msg.is_extended_id
    copy.is_remote_frame, copy.is_error_frame, copy.channel = msg.is_remote_frame, msg.is_error_frame, channel
    copy.dlc, copy.data, copy.is_fd, copy.is_rx = msg.dlc, data, msg.is_fd, True
    copy.bitrate_switch, copy.error_state_indicator = msg.bitrate_switch, msg.error_state_indicator
    return copy


class LockstepBus(can.BusABC):
    def __init__(self, channel: object = "lockstep", **kwargs):
        super().__init__(channel=channel, **kwargs)
        self.channel = channel
        self.channel_info = f"lockstep bus {channel}"
        self._queue: queue.SimpleQueue[can.Message] = queue.SimpleQueue()
        self._receiver: Callable[[can.Message], None] | None = None
        self._receiver_lock: threading.Lock | None = None
        # ((queue's put, channel) of the peers that queue, (receiver, lock) of those that handle): None
        # until the next send
        self._route: tuple[tuple, tuple] | None = None
        with _channels_lock:
            self._peers = _channels.setdefault(channel, [])
            self._peers.append(self)
            self._reroute()

    def set_receiver(self, receiver: Callable[[can.Message], None] | None, lock: threading.Lock | None) -> None:
        """Frames for this bus go to receiver(msg) in the sender's thread, holding lock (which the
        receiver's own thread holds to touch the same state); the frame is valid during the call.
        receiver None: they queue for recv() again."""
        with _channels_lock:
            self._receiver, self._receiver_lock = receiver, lock
            self._reroute()

    @contextmanager
    def listening(self, on_frame: Callable[[can.Message], None]) -> Iterator[None]:
        """Within the block, frames for this bus go to on_frame(msg) in the sender's thread, as a
        can.Notifier would hand them over in its own thread but without the thread hand-over (two
        per request and answer: most of a start-up over SDO): each a copy, as recv() would give it,
        in the order its sender sent it (those queued before, or by a sender that had not seen the
        change yet, go first). After the block they queue again for recv()."""
        lock = threading.Lock()

        def deliver(msg: can.Message) -> None:
            self._drain_to(on_frame)
            data = msg.data
            on_frame(_received_copy(msg, bytearray(data) if data.__class__ is bytearray else data,
                                    msg.timestamp, self.channel))

        with lock:
            self.set_receiver(deliver, lock)
            self._drain_to(on_frame)
        try:
            yield
        finally:
            self.set_receiver(None, None)
            with lock:
                self._drain_to(on_frame)

    def _drain_to(self, on_frame: Callable[[can.Message], None]) -> None:
        while not self._queue.empty():
            on_frame(self._queue.get_nowait())

    def _reroute(self) -> None:
        """The channel changed: every bus works out its route again at its next send (holding _channels_lock)."""
        for peer in self._peers:
            peer._route = None

    def _make_route(self) -> tuple[tuple, tuple]:
        with _channels_lock:
            others = [peer for peer in self._peers if peer is not self]
            route = (tuple((peer._queue.put, peer.channel) for peer in others if peer._receiver is None),
                     tuple((peer._receiver, peer._receiver_lock) for peer in others if peer._receiver is not None))
            self._route = route
        return route

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._is_shutdown:
            raise can.CanOperationError(f"{self.channel_info} is shut down")
        now = _time()
        queued, receivers = self._route or self._make_route()
        if queued:  # queued first: a listener sees the frame before the answers to it
            data = msg.data
            if data.__class__ is bytearray:  # the sender may change its bytearray after send
                data = bytearray(data)
            for put, channel in queued:
                put(_received_copy(msg, data, now, channel))
        for receiver, lock in receivers:
            msg.timestamp = now
            with lock:
                receiver(msg)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """As BusABC.recv: the next frame, waiting up to timeout s (None: for ever)."""
        if self._filters is not None:
            return super().recv(timeout)
        try:
            if timeout is not None and timeout <= 0.0:
                return self._queue.get_nowait() if not self._queue.empty() else None
            return self._queue.get(timeout=timeout)
        except queue.Empty:
            return None

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        try:
            return self._queue.get(timeout=max(timeout, 0.0) if timeout is not None else None), False
        except queue.Empty:
            return None, False

    def shutdown(self) -> None:
        if not self._is_shutdown:
            with _channels_lock:
                self._peers.remove(self)
                self._reroute()
                if not self._peers:
                    del _channels[self.channel]
        super().shutdown()
