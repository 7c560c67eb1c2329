"""The virtual drives' event-driven TPDOs (CiA 301 transmission types 254 and 255; here the
statusword's with [pdo] status = "on_change"), with the inhibit time 0x18xx:03 (100 us) and the
event timer 0x18xx:05 (ms) the master configured over SDO.

An event TPDO is evaluated after each SYNC's cyclic TPDOs and when a drive's state changes (a
controlword over SDO or RPDO, a fault, a fault reset) and is sent on entering OPERATIONAL (CiA 301).
It goes when its data differ from what it last sent, or the event timer has passed since then
without change, but never sooner than the inhibit time after the last one: a change within the
inhibit time goes at the first evaluation after it. The internal-limit bit 11 of the statusword
changes with an RPDO: it is seen at the next SYNC's evaluation.

Time: in lockstep the drive's clock is the SYNC periods served (the sum of 0x1006 per SYNC, whole
us: deterministic, and a change between SYNCs is at the last SYNC's time); in real time the wall
clock (monotonic).

A part of VirtualDrives (bridge.cia402.drive): its state is the drives'."""

from __future__ import annotations

import time
from collections.abc import Callable

import can


class EventTpdo:
    """One event-driven TPDO of a node: how it is packed, its timing (us), what it last sent when."""

    def __init__(self, pack: Callable, values: Callable, msg: can.Message, sent, pdo_map):
        self.pack, self.values, self.msg, self.sent = pack, values, msg, sent
        self.inhibit_us = (pdo_map.inhibit_time or 0) * 100  # 0x18xx:03, 100 us units
        self.timer_us = (pdo_map.event_timer or 0) * 1000  # 0x18xx:05, ms; 0: no repeat
        self.last_payload: bytes | None = None
        self.last_us: float | None = None  # None: nothing sent yet (made anew on entering OPERATIONAL)


class DriveEvents:
    def _event_clock_us(self) -> float:
        return self._sync_us if self.mode == "lockstep" else time.monotonic() * 1e6

    def _process_data(self, jt) -> tuple:
        """The process data (drive_nmt.PROCESS_DATA order) as it is now."""
        j = jt.index
        counts, units = self._wire_state
        return counts[j], units[j], self._statusword(jt), self._applied[j]

    def _send_events(self, jt) -> None:
        """Send those of jt's event TPDOs that are due (module docstring)."""
        if not jt.operational:  # CiA 301: no PDOs outside OPERATIONAL
            return
        now = self._event_clock_us()
        data = self._process_data(jt)
        for event in jt.event_tpdos:
            payload = event.pack(*event.values(data))
            last = event.last_us
            if last is not None:
                elapsed = now - last
                if elapsed < event.inhibit_us:
                    continue
                if payload == event.last_payload and not (event.timer_us and elapsed >= event.timer_us):
                    continue
            event.last_payload, event.last_us = payload, now
            event.msg.data = payload
            event.sent.append(payload)  # before the send: an echo cannot come back sooner
            self.bus.send(event.msg)
            self.report.tpdos_sent += 1

    def _state_changed(self, jt) -> None:
        """A drive's state changed between SYNCs: its event TPDOs, where due."""
        if jt.event_tpdos:
            self._send_events(jt)

    def _events_after_sync(self) -> None:
        """After a SYNC's cyclic TPDOs: every event TPDO due."""
        for jt in self._event_joints:
            self._send_events(jt)
