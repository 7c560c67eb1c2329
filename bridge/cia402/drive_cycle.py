"""The virtual drives' cycle: RPDOs (controlword, target torque clamped to 0x6072), and on each
SYNC the RPDO watchdog (real time: judged once the receive queue is read, see _on_sync), one plant
step over the period and the TPDOs of the OPERATIONAL nodes (those of every SYNC, then the
event-driven ones that are due: drive_events); the SYNC watchdog.

On SYNC k+1 the drives take the torque the RPDOs of period k commanded (per the actuation timing
their RPDO transmission type gives: 255 "immediate", it acts over [t_k, t_k+1]; 1 "next_period",
it acts from t_k+1 on), step the FMU from t_k over one period 0x1006, sample the state at t_k+1
(+ the scenario's measurement noise), quantize it in the codec and send their TPDOs. With 0x1006
= 0 no period is known: time stands still (no step) and no drive enables.

A part of VirtualDrives (bridge.cia402.drive): its state is the drives'."""

from __future__ import annotations

import time

import can

from bridge.cia402 import profile as cia402
from plant_fmu.plant import PlantError

_ENABLED = cia402.State.OPERATION_ENABLED  # torque_enabled
_ENABLE_MASK, _ENABLE_PATTERN = cia402.ENABLE_MASK, cia402.ENABLE_PATTERN  # is_enable_operation
_CST_STATUSWORD, _SW_INTERNAL_LIMIT = cia402.CST_STATUSWORD, cia402.SW_INTERNAL_LIMIT


class DriveCycle:
    def _on_rpdo(self, jt, msg: can.Message) -> None:
        rpdo = jt.rpdo
        if msg.dlc != rpdo.length:
            self.report.wire.wrong_length += 1
            return
        self.report.rpdos_taken += 1
        values = rpdo.unpack(msg.data)
        cw, machine = values[jt.rpdo_controlword], jt.machine
        if machine.state is _ENABLED and cw & _ENABLE_MASK == _ENABLE_PATTERN:
            machine.on_controlword(cw)  # the cyclic case of _apply_controlword: no transition
        else:
            self._apply_controlword(jt, cw)
        jt.rpdo_seen = True
        if self.mode == "lockstep":
            jt.last_rpdo = self._last_sync
        else:
            jt.last_rpdo, jt.rpdo_overdue = time.monotonic(), 0
        if machine.state is not _ENABLED:  # not torque_enabled
            self._zero(jt)
            return
        target, limit = values[jt.rpdo_target], self._max_torque[jt.index]
        clamped = min(max(target, -limit), limit)  # the codec's limit_torque, for one joint
        jt.limited = clamped != target
        if jt.limited:
            self.report.clamped[jt.index] += 1
        jt.target = clamped

    def _judge_overdue_rpdos(self) -> None:
        """Real time, with nothing left in the receive queue: a drive whose RPDO is still overdue
        (none came since the SYNC that found it missing) faults."""
        self._rpdo_overdue = False
        for jt in self.joints:
            if jt.rpdo_overdue and jt.machine.state is _ENABLED:
                self._fault(jt, cia402.EMCY_RPDO_TIMEOUT, f"no RPDO for {jt.rpdo_overdue} periods")
            jt.rpdo_overdue = 0

    def _t_at(self, k: int) -> float:
        return self._t_base + (k - self._k_base) * self._dt  # never accumulated

    def _on_sync(self, msg: can.Message) -> None:
        if msg.dlc > 1:  # SYNC carries no data or a 1-byte counter
            self.report.wire.wrong_length += 1
            return
        self._last_sync = time.monotonic()
        if not self._running:  # no node OPERATIONAL
            self.report.wire.not_operational += 1
            return
        self.report.syncs += 1
        joints = self.joints
        k = self._k = self._k + 1  # this SYNC's index: it samples t_k; the step before ends there
        self._sync_us += self._cycle_us
        if k > 0:
            limit = self.config.timing.rpdo_missing_periods
            lockstep = self.mode == "lockstep"
            for jt in joints:  # RPDO watchdog: one per period while enabled
                if jt.enabled_at_sync and jt.machine.state is _ENABLED:
                    if lockstep:  # periods are SYNCs
                        jt.rpdo_missed = 0 if jt.rpdo_seen else jt.rpdo_missed + 1
                        if jt.rpdo_missed >= limit:
                            self._fault(jt, cia402.EMCY_RPDO_TIMEOUT, f"no RPDO for {jt.rpdo_missed} periods")
                    else:  # periods of wall clock (> 0 while enabled): SYNCs may come in bursts after a stall
                        jt.rpdo_missed = int((self._last_sync - jt.last_rpdo) / self._dt)
                        if jt.rpdo_missed >= 2 * limit:  # the queue not read empty for that long either:
                            # a drive that cannot keep up is no safer
                            self._fault(jt, cia402.EMCY_RPDO_TIMEOUT, f"no RPDO for {jt.rpdo_missed} periods")
                        elif jt.rpdo_missed >= limit and not jt.rpdo_overdue:
                            # judged once what waits in the queue is read (poll): after a stall of
                            # this process the RPDO may wait right behind this SYNC
                            jt.rpdo_overdue = jt.rpdo_missed
                            self._rpdo_overdue = True
                jt.rpdo_seen = False
            if self._plant_failed is None and self._dt > 0:
                self._advance()
        changed = False
        for jt in joints:
            enabled = jt.machine.state is _ENABLED  # torque_enabled
            if enabled != jt.enabled_at_sync:
                changed = True
                if enabled:
                    jt.last_rpdo = self._last_sync  # the RPDO watchdog starts with the first SYNC enabled
                jt.enabled_at_sync = enabled
        if changed:
            self._arm_sync_watchdog()
        self._send_tpdos()  # after a plant failure too: the statusword tells the master
        if self._event_joints:
            self._events_after_sync()

    def _advance(self) -> None:
        """Step the FMU over [t_k-1, t_k] (k: this SYNC) with the torque the actuation timing gives."""
        pending, applied = self._pending, self._applied
        for jt in self.joints:
            j = jt.index
            if jt.machine.state is not _ENABLED:  # no torque, none pending
                applied[j] = pending[j] = 0
            elif jt.immediate:
                applied[j] = jt.target
            else:
                applied[j], pending[j] = pending[j], jt.target
        try:
            self._state = self.plant.step(self._t_at(self._k - 1), self._dt, self.codec.torque_from_wire(applied))
        except PlantError as error:
            self._plant_failed = str(error)
            for jt in self.joints:
                self._fault(jt, cia402.EMCY_SOFTWARE, f"plant FMU failed: {error}")

    def _send_tpdos(self) -> None:
        state = self._state
        q, qdot = self.measurement(self._t_at(self._k), state.q, state.qdot)
        counts, units = self._wire_state = self.codec.state_to_wire(q, qdot)
        send, applied, report = self.bus.send, self._applied, self.report
        for jt in self.joints:
            if not jt.operational:  # CiA 301: no PDOs outside OPERATIONAL
                continue
            j = jt.index
            # the process data; the statusword as _statusword(jt) gives it
            statusword = _CST_STATUSWORD[jt.machine.state]
            data = (counts[j], units[j], statusword | _SW_INTERNAL_LIMIT if jt.limited else statusword, applied[j])
            for pack, values, msg, sent in jt.tpdos:
                msg.data = payload = pack(*values(data))  # bytes: `virtual` deep-copies a bytearray slowly
                sent.append(payload)  # before the send: an echo cannot come back sooner
                send(msg)
            report.tpdos_sent += len(jt.tpdos)

    def _statusword(self, jt) -> int:
        return jt.machine.statusword(jt.limited, follows_target=True)  # this drive runs CST only

    # --- the SYNC watchdog -------------------------------------------------------------------------
    def _arm_sync_watchdog(self) -> None:
        # from the first SYNC a drive sees enabled: enabling all drives may take longer than the timeout
        self._sync_armed = any(jt.machine.torque_enabled and jt.enabled_at_sync for jt in self.joints)
        timing = self.config.timing
        if self.mode == "realtime" and self._dt > 0:
            self._sync_timeout_s = timing.sync_missing_periods * self._dt
        else:
            self._sync_timeout_s = timing.lockstep_sync_timeout_ms / 1e3

    def _sync_lost(self) -> None:
        for jt in self.joints:
            if jt.machine.torque_enabled:
                self._fault(jt, cia402.EMCY_COMMUNICATION, "SYNC lost")
