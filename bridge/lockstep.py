"""A synchronous bus for in-process lockstep: python-can's BusABC, delivering each frame to the
other buses of its channel in the sender's thread.

A bus with a receiver (set_receiver) has its frames handled by it inside the sender's send();
the others queue them for recv(), as python-can's `virtual` does. With the virtual drives as the
receiver, the drives answer a SYNC inside the master's send and their TPDOs wait in the master's
queue when it reads: no thread hand-over in the cyclic exchange (on this machine a wake-up costs
20-100 us, which at 1 kHz lockstep was most of the period). Lockstep only: in real time the
drives must run beside the master, not inside it."""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable

import can

_channels: dict[object, list["LockstepBus"]] = {}
_channels_lock = threading.Lock()


class LockstepBus(can.BusABC):
    def __init__(self, channel: object = "lockstep", **kwargs):
        super().__init__(channel=channel, **kwargs)
        self.channel = channel
        self.channel_info = f"lockstep bus {channel}"
        self._queue: queue.SimpleQueue[can.Message] = queue.SimpleQueue()
        self._receiver: Callable[[can.Message], None] | None = None
        self._receiver_lock: threading.Lock | None = None
        with _channels_lock:
            self._peers = _channels.setdefault(channel, [])
            self._peers.append(self)

    def set_receiver(self, receiver: Callable[[can.Message], None], lock: threading.Lock) -> None:
        """Frames for this bus go to receiver(msg) in the sender's thread, holding lock (which the
        receiver's own thread holds to touch the same state); the frame is valid during the call."""
        self._receiver, self._receiver_lock = receiver, lock

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._is_shutdown:
            raise can.CanOperationError(f"{self.channel_info} is shut down")
        now = time.time()
        receivers = []
        # a snapshot: another thread may open or shut down a bus of the channel meanwhile
        for peer in tuple(self._peers):  # queued first: a listener sees the frame before the answers to it
            if peer is not self:
                if peer._receiver is None:
                    peer._enqueue(msg, now)
                else:
                    receivers.append(peer)
        for peer in receivers:
            msg.timestamp = now
            with peer._receiver_lock:
                peer._receiver(msg)

    def _enqueue(self, msg: can.Message, timestamp: float) -> None:
        data = msg.data
        if data.__class__ is bytearray:  # the sender may change its bytearray after send
            data = bytearray(data)
        self._queue.put(can.Message(timestamp=timestamp, arbitration_id=msg.arbitration_id,
                                    is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                                    is_error_frame=msg.is_error_frame, channel=self.channel, dlc=msg.dlc,
                                    data=data, is_fd=msg.is_fd, is_rx=True, check=False))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        try:
            return self._queue.get(timeout=timeout), False
        except queue.Empty:
            return None, False

    def shutdown(self) -> None:
        if not self._is_shutdown:
            with _channels_lock:
                self._peers.remove(self)
                if not self._peers:
                    del _channels[self.channel]
        super().shutdown()
