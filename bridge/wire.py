"""What arrives on the wire that a side does not expect: counted by kind and ignored, never a crash.
(Which ids a side expects is its protocol's business: e.g. bridge.cia402.cob_ids.count_unhandled.)"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass

import can


@dataclass
class WireCounters:
    """Frames ignored, by why. own_echo: this side's own frames coming back (udp_multicast, receive-own)."""

    unknown_id: int = 0  # no service this side takes
    unexpected_node: int = 0  # a service this side takes, from or to a node id it does not have
    wrong_length: int = 0  # a known frame with the wrong number of data bytes
    malformed: int = 0  # right id and length, content refused (bad NMT command, SDO garbage, ...)
    unsupported_frame: int = 0  # extended id, remote, error or CAN FD frame
    own_echo: int = 0
    forged_own_id: int = 0  # on an id only this side sends, not its own echo: another sender or a forger

    @property
    def ignored(self) -> int:
        return (self.unknown_id + self.unexpected_node + self.wrong_length + self.malformed + self.unsupported_frame
                + self.forged_own_id)

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


def is_unsupported(msg: can.Message) -> bool:
    return msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd


class SentFrames:
    """The last few payloads a side sent per CAN id: a frame coming back on one of its ids with one
    of them is an echo (udp_multicast, receive-own); any other is forged_own_id. (A replay of a
    recent frame looks like an echo: nothing on CAN tells them apart.)"""

    def __init__(self, depth: int = 8):
        self._depth = depth
        self._recent: dict[int, deque[bytes]] = {}

    def queue(self, cob_id: int) -> deque[bytes]:
        """The payload queue of one id (the hot path appends to it directly)."""
        recent = self._recent.get(cob_id)
        if recent is None:
            recent = self._recent[cob_id] = deque(maxlen=self._depth)
        return recent

    def record(self, cob_id: int, data) -> None:
        self.queue(cob_id).append(bytes(data))

    def is_echo(self, cob_id: int, data) -> bool:
        recent = self._recent.get(cob_id)
        return recent is not None and bytes(data) in recent
