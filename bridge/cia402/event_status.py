"""The master's event-driven status TPDOs ([pdo] status = "on_change", bridge.cia402.config.PdoMapping):
each drive sends its statusword when it changes (no sooner than its inhibit time 0x1801:03 after
the one before) and again after its event timer 0x1801:05 without change.

Such a TPDO answers no SYNC: it is taken whenever it comes (before a SYNC, among a SYNC's TPDOs,
in real time), never an "extra TPDO". Its statusword is the joint's newest, which each period's
checks use (bridge.cia402.watchdogs; the first is the one the enable sequence read over SDO). One
that is not "operation enabled" stops the run as it comes: a fault is seen as soon as the drive's
inhibit time lets it send it (its EMCY comes first), and no later frame can hide it. A copy of a
status TPDO (a forged one, a replay) that says "operation enabled" is indistinguishable from the
event timer's repeat: it is counted (frames_handled["event_tpdo"]) and taken.

Liveness: a joint whose status TPDO has not come for STATUS_TIMERS_ALLOWED event timers stops the
run, naming joint, node and how long. In lockstep counted in SYNC periods, as the drive counts its
event timer there: deterministic, and a stall of the process (both sides stop together) is no
silence. In real time by the wall clock, judged as the cyclic TPDOs' absence is (bridge.cia402.cyclic:
only with the receive queue empty, so that a stall of this thread is not blamed on the drive).

A part of Cia402Master (bridge.cia402.master): its state is the master's."""

from __future__ import annotations

import math
import time

import can

from bridge.cia402 import profile as cia402
from core.hardware import SafeStop

STATUS_TIMERS_ALLOWED = 3  # event timers without a status TPDO before the joint is taken for lost
_ENABLED_MASK, _ENABLED_PATTERN = cia402.OPERATION_ENABLED_MASK, cia402.OPERATION_ENABLED_PATTERN


class EventStatus:
    def _start_event_tpdos(self) -> None:
        """At the start of the cyclic exchange: each status TPDO's values as the enable sequence read
        the statusword, and its liveness clocks from now."""
        self._status_values: dict[int, tuple] = {}  # cob_id -> the newest unpacked status TPDO
        self._status_at: dict[int, int] = {}  # cob_id -> where the statusword is in it
        for cob, (j, layout) in self._event_tpdos.items():
            at = self._status_at[cob] = layout.position(cia402.STATUSWORD)
            self._status_values[cob] = tuple(self._enabled_statusword[j] if i == at else 0
                                             for i in range(len(layout.objects)))
        self._status_k = dict.fromkeys(self._event_tpdos, self._k)  # lockstep: the period it last came in
        self._status_seen = dict.fromkeys(self._event_tpdos, time.monotonic())  # real time
        timer_s = (self.config.pdo.status_event_timer_ms or 0) / 1e3
        self._status_allowed_s = STATUS_TIMERS_ALLOWED * timer_s
        self._status_allowed_periods = (math.ceil(self._status_allowed_s / self.period_s - 1e-9)
                                        if self._event_tpdos and self.mode == "lockstep" else None)

    def _event_tpdo(self, msg: can.Message) -> None:
        cob = msg.arbitration_id
        j, layout = self._event_tpdos[cob]
        if msg.dlc != layout.length:
            self.wire.wrong_length += 1
            return
        self.frames_handled["event_tpdo"] += 1
        values = self._status_values[cob] = layout.unpack(msg.data)
        self._status_k[cob] = self._k
        self._status_seen[cob] = time.monotonic()
        statusword = values[self._status_at[cob]]
        if statusword & _ENABLED_MASK != _ENABLED_PATTERN:
            self._statusword[j] = statusword
            self._not_enabled(self._t(), j, statusword)

    def _check_status_periods(self, t: float) -> None:
        """Lockstep: every joint's status TPDO within its allowed periods."""
        allowed = self._status_allowed_periods
        for cob, k in self._status_k.items():
            if self._k - k > allowed:
                self._status_lost(t, cob, f"for {self._k - k} periods ({(self._k - k) * self.period_s * 1e3:g} ms "
                                          f"of simulated time)")

    def _check_status_wall(self, now: float) -> None:
        """Real time: every joint's status TPDO within its allowed wall-clock time."""
        for cob, seen in self._status_seen.items():
            if now - seen > self._status_allowed_s:
                self._status_lost(self._t(), cob, f"for {(now - seen) * 1e3:.0f} ms")

    def _status_lost(self, t: float, cob: int, how_long: str):
        j, layout = self._event_tpdos[cob]
        timer = self.config.pdo.status_event_timer_ms
        raise SafeStop(f"t = {t:.6f} s: no status {layout.name} (0x{cob:03X}) of {self._who(j)} {how_long}: "
                       f"its event timer 0x1801:05 is {timer} ms, {STATUS_TIMERS_ALLOWED} of them allowed "
                       "(the drive stopped reporting its statusword)")
