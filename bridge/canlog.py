"""CAN logs of a run in candump format (`candump -L`: "(timestamp) channel id#data").

A listen-only bus on the same channel, the way candump listens: it sees the frames of both sides
(other python-can `virtual` buses of the channel, other sockets on a SocketCAN interface, the
kernel's BCM SYNCs). python-can's Logger picks its CanutilsLogWriter for a `.log` file name; the
Notifier thread writes as frames come."""

from __future__ import annotations

import logging
from pathlib import Path

import can

from bridge.bus import BusSpec, dropped_frames_text, enlarge_receive_buffer, open_bus

log = logging.getLogger(__name__)
# the log's socket is read by a thread of the run's process: a queue this large (socketcan, where
# the process may) outlasts a stall of that process of seconds; the kernel's default holds a few hundred frames
RECEIVE_BUFFER_BYTES = 16 << 20


class CanLogRecorder:
    def __init__(self, spec: BusSpec, path: str | Path, bus: can.BusABC | None = None):
        """bus: the listening bus to use (opened for the spec by default; the recorder shuts it down)."""
        self.path = Path(path)
        if self.path.suffix != ".log":
            raise ValueError(f"CAN log {self.path}: the candump format needs a .log file name")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.bus = bus if bus is not None else open_bus(spec)
        enlarge_receive_buffer(self.bus, RECEIVE_BUFFER_BYTES)
        self.writer = can.Logger(str(self.path))  # -> can.CanutilsLogWriter
        # the writer's method, not the writer: Notifier.stop() would close the file before the rest is written
        self.notifier = can.Notifier(self.bus, [self.writer.on_message_received], timeout=0.05)

    def close(self) -> None:
        self.notifier.stop(2.0)
        # the Notifier leaves what is still queued: write it too, so the log ends where the run did
        while (msg := self.bus.recv(0.0)) is not None:
            self.writer.on_message_received(msg)
        if (lost := dropped_frames_text(self.bus)) is not None:
            log.warning("CAN log %s is incomplete: %s", self.path, lost)
        self.writer.stop()
        self.bus.shutdown()

    def __enter__(self) -> "CanLogRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
