"""Two OS processes exchange frames over SocketCAN vcan0 and every frame must come back intact.

The peer (pingpong_peer.py, a separate process) echoes each request on its reply id. The test sends
requests one at a time (standard and extended ids, DLC 0-8), waits for each answer and checks id,
id format and payload of every answer, that no answer is missing and that nothing extra arrives.
The second test makes the peer corrupt chosen frames and requires the checker to report exactly
those, so the first test cannot pass by checking nothing.
"""

from __future__ import annotations

import queue
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import can
import pytest

pytestmark = pytest.mark.vcan

PEER = Path(__file__).with_name("pingpong_peer.py")
READY_TIMEOUT = 120.0  # the peer's `import can` alone takes 5-7 s under QEMU TCG
REPLY_FILTERS = [
    {"can_id": 0x500, "can_mask": 0x700, "extended": False},
    {"can_id": 0x01010000, "can_mask": 0x1FFF0000, "extended": True},
]


def make_requests(n: int) -> list[can.Message]:
    """Every 4th request has an extended id; DLC cycles through 0..8; payloads differ per frame."""
    frames = []
    for i in range(n):
        extended = i % 4 == 3
        frames.append(
            can.Message(
                arbitration_id=(0x10000 | i) if extended else (0x100 | (i & 0xFF)),
                is_extended_id=extended,
                data=bytes((17 * i + 31 * j + 1) & 0xFF for j in range(i % 9)),
            )
        )
    return frames


def expected_reply_id(request: can.Message) -> int:
    return request.arbitration_id + (0x1000000 if request.is_extended_id else 0x400)


@dataclass(frozen=True)
class Mismatch:
    index: int  # request index, or -1 for an unexpected extra frame
    kind: str  # "missing" | "id" | "payload" | "extra"
    detail: str


def find_mismatches(
    requests: list[can.Message], replies: list[can.Message | None], extra: list[can.Message]
) -> list[Mismatch]:
    """Compare each reply with what the request demands; report every difference."""
    out = []
    for i, request in enumerate(requests):
        reply = replies[i] if i < len(replies) else None
        if reply is None:
            out.append(Mismatch(i, "missing", f"no reply to {request}"))
            continue
        want_id = expected_reply_id(request)
        if reply.arbitration_id != want_id or reply.is_extended_id != request.is_extended_id:
            out.append(
                Mismatch(
                    i,
                    "id",
                    f"reply id {reply.arbitration_id:#x} (extended={reply.is_extended_id}), "
                    f"want {want_id:#x} (extended={request.is_extended_id})",
                )
            )
        if reply.is_error_frame or reply.is_remote_frame or bytes(reply.data) != bytes(request.data):
            out.append(Mismatch(i, "payload", f"reply data {bytes(reply.data).hex()}, want {bytes(request.data).hex()}"))
    out.extend(Mismatch(-1, "extra", f"unexpected frame {m}") for m in extra)
    return out


class Peer:
    """The echo peer as a child process; kill()ed (own child, by PID) if it outlives the test."""

    def __init__(self, channel: str, count: int, *options: str):
        self.proc = subprocess.Popen(
            [sys.executable, str(PEER), "--channel", channel, "--count", str(count), *options],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self._lines: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        for line in self.proc.stdout:
            self._lines.put(line.rstrip("\n"))
        self._lines.put(None)

    def wait_ready(self) -> None:
        try:
            line = self._lines.get(timeout=READY_TIMEOUT)
        except queue.Empty:
            pytest.fail(f"peer not READY within {READY_TIMEOUT} s")
        if line != "READY":
            self.proc.wait(timeout=30)
            pytest.fail(f"peer did not start (rc={self.proc.returncode}): {line!r} {self.proc.stderr.read()}")

    def finish(self, timeout: float = 30.0) -> tuple[int, str]:
        self.proc.wait(timeout=timeout)
        return self.proc.returncode, self.proc.stderr.read()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def ping_pong(channel: str, requests: list[can.Message], *peer_options: str, reply_timeout: float):
    """Run the peer, send each request and wait for its reply. Returns (replies, extra, peer_rc, peer_err)."""
    peer = Peer(channel, len(requests), *peer_options)
    try:
        with can.Bus(interface="socketcan", channel=channel, can_filters=REPLY_FILTERS) as bus:
            peer.wait_ready()
            replies = []
            for request in requests:
                bus.send(request, timeout=5.0)
                replies.append(bus.recv(timeout=reply_timeout))
            rc, err = peer.finish()
            extra = []
            while (m := bus.recv(timeout=0.2)) is not None:
                extra.append(m)
        return replies, extra, rc, err
    finally:
        peer.kill()


N_FRAMES = 200


def test_every_frame_comes_back(vcan_channel):
    requests = make_requests(N_FRAMES)
    replies, extra, rc, err = ping_pong(vcan_channel, requests, reply_timeout=5.0)
    mismatches = find_mismatches(requests, replies, extra)
    assert mismatches == [], "\n".join(f"{m.index}: {m.kind}: {m.detail}" for m in mismatches[:20])
    assert (rc, err) == (0, "")
    assert len(replies) == N_FRAMES


def test_checker_reports_corrupted_frames(vcan_channel):
    """The peer flips a payload byte of frame 5, answers frame 11 (extended) on a wrong id and drops 14."""
    requests = make_requests(24)
    assert len(requests[5].data) > 0 and requests[11].is_extended_id
    replies, extra, rc, err = ping_pong(
        vcan_channel,
        requests,
        "--flip-byte", "5", "--wrong-id", "11", "--drop", "14",
        reply_timeout=5.0,  # the dropped frame waits it out once; a reply later than this would count as missing
    )  # fmt: skip
    assert (rc, err) == (0, "")
    found = [(m.index, m.kind) for m in find_mismatches(requests, replies, extra)]
    assert found == [(5, "payload"), (11, "id"), (14, "missing")]
