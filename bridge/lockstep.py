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
filtering still applied when filters are set.

Periodic frames (send_periodic: canopen's heartbeat producers) are sent in the same spirit: by
whichever send on the channel first finds one due, in its sender's thread (in a run, the master's
SYNC every period), and by a thread of the task's own only when the channel has been quiet for half
a period past the due time. A producer thread of its own would have to win the GIL from the master's
loop and a core on a loaded machine: with the process getting a fraction of a core it went silent
for longer than the heartbeat timeout while the master kept running (issue 10), which the master
cannot tell from a drive gone. Served by the channel's traffic, a live drive's heartbeat is late only
when the senders stall, which the master's heartbeat check allows for (its own stall)."""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import can

_channels: dict[object, list["LockstepBus"]] = {}
_cyclic: dict[object, "_ChannelCyclic"] = {}  # each channel's periodic frames
_channels_lock = threading.Lock()
_Message = can.Message
_new_message = object.__new__
_time = time.time
_log = logging.getLogger(__name__)
_THREAD_LATE_S = 0.001  # a periodic task's thread sends what the channel's traffic has not within this of its due time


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


class _ChannelCyclic:
    """The periodic tasks of one channel and the earliest time one is due (read by every send)."""

    def __init__(self):
        self.tasks: list[_CyclicTask] = []
        self.next_due = math.inf

    def refresh(self) -> None:
        self.next_due = min((task.due for task in self.tasks), default=math.inf)

    def serve(self, now: float) -> None:
        """Every task due at now, sent from the calling (sending) thread; one being sent already is left to it."""
        for task in tuple(self.tasks):
            if task.due <= now:
                task.serve(now)
        self.refresh()


class _CyclicTask(can.broadcastmanager.ModifiableCyclicTaskABC, can.broadcastmanager.RestartableCyclicTaskABC):
    """send_periodic of a LockstepBus (see the module's docstring): messages in turn every period s,
    the first at start. A send the channel's traffic serves late (a stall) is not caught up with a
    burst: the next is due a period later."""

    def __init__(self, bus: "LockstepBus", messages, period: float, duration: float | None,
                 modifier_callback: Callable[[can.Message], None] | None):
        super().__init__(messages, period)
        self._bus, self._modifier = bus, modifier_callback
        self._duration, self._end = duration, math.inf
        self._stopped = threading.Event()
        self._thread: threading.Thread | None = None
        self._index = 0
        self.due = math.inf

    def start(self) -> None:
        self._stopped.clear()
        now = _time()
        self.due, self._end = now, now + self._duration if self._duration else math.inf
        channel = self._bus._cyclic
        with _channels_lock:
            if self not in channel.tasks:
                channel.tasks.append(self)
            channel.refresh()
        if self._thread is None or not self._thread.is_alive():
            self._thread = threading.Thread(target=self._run, name=f"lockstep-periodic-0x{self.arbitration_id:X}",
                                            daemon=True)
            self._thread.start()

    def stop(self) -> None:
        self._stopped.set()
        channel = self._bus._cyclic
        with _channels_lock:
            if self in channel.tasks:
                channel.tasks.remove(self)
            channel.refresh()
        # not joined: the thread may be waiting for a lock its stopper holds (a drive's NMT handled in a
        # send); it sends nothing more and ends at its next wake-up

    def serve(self, now: float) -> None:
        """The next message if it is due at now, from a send on the channel: its slot claimed (the due
        time moved on) before it goes, so that the task's thread, late, does not send it again."""
        due = self.due
        if now < due or self._stopped.is_set():
            return
        bus = self._bus
        if any(lock.locked() for _, lock in (bus._route or bus._make_route())[1]):
            # a receiver of the frame busy: perhaps in this very thread (a frame being handled, a drive's
            # watchdog), which would wait for itself; left to the next send or to the task's thread
            return
        self.due = self._after(due, now)
        self._bus._cyclic.refresh()  # before the send, which checks the channel's due times again
        self._send(now)

    def _run(self) -> None:
        """What the channel's traffic leaves, a little after it was due (a quiet channel: start-up, idle);
        sent first and claimed after, so that this thread stalling (waiting for the GIL behind the
        master's loop) holds up no send of the channel's: that one claims the slot and sends it too."""
        stopped, late_s = self._stopped, min(self.period / 2, _THREAD_LATE_S)
        while not stopped.wait(max(0.0, self.due + late_s - _time())):
            due, now = self.due, _time()
            if now < due + late_s:
                continue
            self._send(now)
            if self.due == due:  # not served meanwhile
                self.due = self._after(due, now)
                self._bus._cyclic.refresh()

    def _after(self, due: float, now: float) -> float:
        return due + self.period if due + self.period > now else now + self.period

    def _send(self, now: float) -> None:
        if now >= self._end:
            self.stop()
            return
        msg = self.messages[self._index]
        self._index = (self._index + 1) % len(self.messages)
        try:
            if self._modifier is not None:
                self._modifier(msg)
            self._bus.send(msg)
        except Exception as error:  # the task ends; a sender whose send served it goes on with its own frame
            self.stop()
            if not self._bus._is_shutdown:  # shut down: its tasks stop just after, as python-can's do
                _log.warning("periodic frame 0x%X on %s stopped: %s", self.arbitration_id, self._bus.channel_info, error)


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
            self._cyclic = _cyclic.setdefault(channel, _ChannelCyclic())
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
        if now >= self._cyclic.next_due:  # a periodic frame is due: it goes first
            self._cyclic.serve(now)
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

    def _send_periodic_internal(self, msgs, period: float, duration: float | None = None, autostart: bool = True,
                                modifier_callback: Callable[[can.Message], None] | None = None) -> _CyclicTask:
        task = _CyclicTask(self, msgs, period, duration, modifier_callback)
        if autostart:
            task.start()
        return task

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
                    del _cyclic[self.channel]
        super().shutdown()  # stops this bus's periodic tasks
