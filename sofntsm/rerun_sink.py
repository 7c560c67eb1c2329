"""Where a Rerun recording goes: an .rrd file (written beside its place and moved there when
complete, so never half-written), a spawned local viewer, or a running viewer's gRPC URL."""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import rerun as rr

APPLICATION_ID = "sofntsm"
SPAWN = "spawn"  # `to` value: start a local viewer (loopback) and stream to it


def is_viewer(to: str | os.PathLike) -> bool:
    """Whether a recording target is a viewer (SPAWN or a gRPC URL) rather than an .rrd path."""
    return isinstance(to, str) and (to == SPAWN or to.startswith(("rerun://", "rerun+http://", "rerun+https://")))


def partial_path(path: Path) -> Path:
    """Where an .rrd is written until it is complete (then moved to path)."""
    return path.with_name(path.name + ".partial")


class Sink:
    """One recording's target (see the module's docstring)."""

    def __init__(self, to: str | os.PathLike):
        self.to = to
        self.path = None if is_viewer(to) else Path(to)
        self.partial = None if self.path is None else partial_path(self.path)

    def open(self, rr: Any, recording_name: str) -> "rr.RecordingStream":
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()))
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            rec.save(self.partial)
        elif self.to == SPAWN:
            rec.spawn()  # starts `rerun`, streamed to over 127.0.0.1:9876
        else:
            rec.connect_grpc(self.to)
        rec.send_recording_name(recording_name)
        return rec

    def close(self, rec: "rr.RecordingStream") -> Path | None:
        rec.flush()
        rec.disconnect()
        if self.path is not None:
            os.replace(self.partial, self.path)
        return self.path

    def abort(self, rec: "rr.RecordingStream") -> None:
        rec.disconnect()
        if self.partial is not None:
            self.partial.unlink(missing_ok=True)

    def start(self, rr: Any, recording_name: str, blueprint: Callable[[], Any],
              log: Callable[["rr.RecordingStream"], None]) -> Callable[[], Path | None]:
        """Open, log(rec), send the blueprint; returns what closes the recording. Between the two,
        rerun encodes and writes on its own threads, so the caller may do other work meanwhile. A
        failure leaves no file behind. The blueprint is built after the data is sent, for the same reason."""
        rec = self.open(rr, recording_name)
        try:
            log(rec)
            rec.send_blueprint(blueprint(), make_active=True, make_default=True)
        except BaseException:
            self.abort(rec)
            raise

        def finish() -> Path | None:
            try:
                return self.close(rec)
            except BaseException:
                self.abort(rec)
                raise

        return finish
