"""What happened in a run, at which simulated time, and how serious it is."""

from __future__ import annotations

from typing import Literal, NamedTuple

Severity = Literal["info", "warning", "error"]


class Event(NamedTuple):
    """Something that happened in a run: at simulated time t_s (s), what, and how serious
    ("info": the load change; "warning": a deadline miss; "error": the safe stop)."""

    t_s: float
    text: str
    severity: Severity = "info"
