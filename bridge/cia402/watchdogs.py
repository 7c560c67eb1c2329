"""The master's watchdogs: each period's statuswords (a fault, or a drive out of operation
enabled, stops the run with the EMCY that came) and values (bridge.cia402.plausibility), the
heartbeats (lost, or reporting a state other than OPERATIONAL), and the texts that name what is
missing.

A part of Cia402Master (bridge.cia402.master): its state is the master's."""

from __future__ import annotations

import time

import canopen

from bridge.cia402 import profile as cia402
from bridge.cia402.profile import state_from_statusword
from core.hardware import SafeStop

_EMCY_TEXT = {cia402.EMCY_RPDO_TIMEOUT: "RPDO timeout", cia402.EMCY_COMMUNICATION: "SYNC lost",
              0x6100: "internal software (plant FMU failed)"}
_NMT_OPERATIONAL = 5
_SW_INTERNAL_LIMIT = cia402.SW_INTERNAL_LIMIT
_ENABLED_MASK, _ENABLED_PATTERN = cia402.OPERATION_ENABLED_MASK, cia402.OPERATION_ENABLED_PATTERN


class Watchdogs:
    def _check_drives(self, t: float) -> None:
        values = self._last_values
        statuses = self._status_values or values  # event-driven status TPDOs: the newest of each
        counts, units, statuswords = self._counts, self._units, self._statusword
        limited = False
        for j, (pc, pi, vc, vi, sc, si) in enumerate(self._pick_state):
            counts[j] = values[pc][pi]
            units[j] = values[vc][vi]
            statusword = statuswords[j] = statuses[sc][si]
            if statusword & _SW_INTERNAL_LIMIT:
                limited = True
            if statusword & _ENABLED_MASK != _ENABLED_PATTERN:  # not is_operation_enabled(statusword)
                self._not_enabled(t, j, statusword)
        if limited:
            self.clamped_commands += 1
        implausible = self._plausibility.check(self._k, self._counts, self._units)
        if implausible is not None:
            j, text = implausible
            self.implausible_periods += 1
            raise SafeStop(f"t = {t:.6f} s: {self._who(j)} TPDOs not plausible: {text} (a forged or corrupted frame?)")
        if self._status_allowed_periods is not None:
            self._check_status_periods(t)
        self._check_heartbeats(t)

    def _not_enabled(self, t: float, j: int, statusword: int):
        """Raises: joint j's drive is in fault, or out of operation enabled."""
        if statusword & cia402.SW_FAULT:
            raise SafeStop(f"t = {t:.6f} s: {self._who(j)} reports a fault (statusword 0x{statusword:04X})"
                           f"{self._emcy_text(j)}")
        state = state_from_statusword(statusword)
        raise SafeStop(f"t = {t:.6f} s: {self._who(j)} left operation enabled: it is in {state.value!r} "
                       f"(statusword 0x{statusword:04X})")

    def _check_heartbeats(self, t: float) -> None:
        now = time.time()
        since = now - self._hb_checked
        if since < 0.002:
            return  # heartbeats come every tens of ms: a check per 2 ms of wall clock is plenty
        timeout = self.config.timing.heartbeat_timeout_ms / 1e3
        self._hb_checked = now
        if since > self._hb_slack_s:
            # this thread did not run for longer than a live drive's heartbeat may be late (the process
            # was descheduled: a loaded machine, or in-process drives' producer threads stalled with
            # it): the silence since is not the drive's. The window restarts; a drive really gone is
            # found one timeout later.
            self._hb_reference = now
            self.master_stalls += 1
            return
        for j, node in enumerate(self.nodes):
            last = max(node.nmt.timestamp or 0.0, self._hb_reference)
            if now - last > timeout:
                raise SafeStop(f"t = {t:.6f} s: heartbeat of {self._who(j)} lost: none for "
                               f"{(now - last) * 1e3:.0f} ms (timeout {timeout * 1e3:g} ms)")
            # a heartbeat sent before the drive took the NMT start says PRE-OPERATIONAL: the state
            # counts once the drive has reported OPERATIONAL (within the heartbeat timeout)
            state = self._heartbeat_state[j]
            if self._reported_operational[j] and state != _NMT_OPERATIONAL:
                raise SafeStop(f"t = {t:.6f} s: {self._who(j)} heartbeat reports NMT state "
                               f"{canopen.nmt.NMT_STATES.get(state, state)}, not OPERATIONAL")
            if not self._reported_operational[j] and now - self._hb_reference > timeout:
                raise SafeStop(f"t = {t:.6f} s: {self._who(j)} heartbeat has not reported OPERATIONAL "
                               f"within {timeout * 1e3:g} ms of NMT start (last: "
                               f"{canopen.nmt.NMT_STATES.get(state, state)})")

    def _on_heartbeat(self, j: int, state: int) -> None:
        self._heartbeat_state[j] = state
        if state == _NMT_OPERATIONAL:
            self._reported_operational[j] = True

    def _emcy_text(self, j: int) -> str:
        log = self.nodes[j].emcy.log
        if not log:
            return ""
        code = log[-1].code
        return f", EMCY 0x{code:04X} ({_EMCY_TEXT.get(code, log[-1].get_desc())})"

    def _missing_text(self, pending, when: str) -> str:
        missing = []
        for cob in sorted(pending):
            j, layout = self._tpdo_table[cob]
            missing.append(f"{layout.name} (0x{cob:03X}) of {self._who(j)}")
        return f"t = {self._t():.6f} s: no {', '.join(missing)} {when}"
