"""The virtual drives' NMT side (CiA 301): each node follows its own NMT state. A node entering
OPERATIONAL reads the PDO maps the master configured; one leaving it loses power (SWITCH ON
DISABLED, zero torque). The simulation (one plant FMU for all joints) starts, the plant reset to
0x2000 of the node that starts it, when the first node enters OPERATIONAL, and stops when none is
left: SYNCs are served while any node is OPERATIONAL, each node sending its TPDOs only while it is.

A part of VirtualDrives (bridge.cia402.drive): its state is the drives'."""

from __future__ import annotations

import logging
import operator
from collections.abc import Callable

import can
from canopen.nmt import COMMAND_TO_STATE, NMT_STATES

from bridge.cia402 import cob_ids
from bridge.cia402 import profile as cia402
from bridge.cia402.drive_events import EventTpdo
from bridge.cia402.pdo import PdoLayout, PdoLayoutError
from bridge.cia402.profile import EMCY_SOFTWARE, State
from plant_fmu.plant import PlantError

log = logging.getLogger("bridge.cia402.drive")

_STATE_CODE = {name: code for code, name in NMT_STATES.items()}  # heartbeat byte by state
# TPDO-mappable process data: position in the tuple the SYNC's TPDOs are packed from
PROCESS_DATA = {cia402.POSITION_ACTUAL: 0, cia402.VELOCITY_ACTUAL: 1, cia402.STATUSWORD: 2, cia402.TORQUE_ACTUAL: 3}


def _values_of(sources: tuple) -> Callable[[tuple], tuple]:
    """The function giving a TPDO's values from the period's process data (PROCESS_DATA order), its
    sources as _read_pdo_maps gives them: an index into the process data, or ("od", constant)."""
    if all(source.__class__ is int for source in sources):
        if len(sources) == 1:
            (only,) = sources
            return lambda data: (data[only],)
        return operator.itemgetter(*sources)
    return lambda data: [data[s] if s.__class__ is int else s[1] for s in sources]


class DriveNmt:
    def _on_nmt(self, msg: can.Message) -> None:
        if msg.dlc != 2:
            self.report.wire.wrong_length += 1
            return
        command, target = msg.data[0], msg.data[1]
        if command not in COMMAND_TO_STATE:
            self.report.wire.malformed += 1
            return
        self.report.nmt += 1
        if target != 0 and target not in self._node_index:
            return  # for another node on the bus
        before = {jt.node.id: jt.node.nmt.state for jt in self.joints}
        self.network.notify(msg.arbitration_id, msg.data, msg.timestamp)  # canopen's NMT slaves
        for jt in self.joints:
            old, new = before[jt.node.id], jt.node.nmt.state
            if new == "INITIALISING":  # reset node / communication: boot again
                jt.node.nmt.send_command(0x81)
                jt.node.nmt.send_command(0x80)
                new = jt.node.nmt.state
            if new != old:
                self._record_heartbeat(jt)
            if new == "OPERATIONAL" and old != "OPERATIONAL":
                first = not any(other.operational for other in self.joints)
                self._read_pdo_maps(jt)
                if first:  # a session starts (a failed plant reset is not retried within it)
                    self._start_simulation(jt)
                self._send_events(jt)  # CiA 301: event-driven TPDOs go on entering OPERATIONAL
            elif old == "OPERATIONAL" and new != "OPERATIONAL":
                self._leave_operational(jt)
        self._running = self._running and any(jt.operational for jt in self.joints)
        self._rebuild_tables()

    def _record_heartbeat(self, jt) -> None:
        """The heartbeat payload of the node's present state, for telling its echo from a forgery."""
        self.sent.record(cob_ids.HEARTBEAT_BASE + jt.node.id, bytes([_STATE_CODE[jt.node.nmt.state]]))

    def _read_pdo_maps(self, jt) -> None:
        """The PDO maps as the master configured them over SDO (canopen reads them locally)."""
        node = jt.node
        node.tpdo.read()
        node.rpdo.read()
        jt.operational = True
        jt.tpdos, jt.event_tpdos = [], []
        for m in node.tpdo.map.values():
            if m.enabled and m.map:
                try:
                    layout = PdoLayout(m)
                except PdoLayoutError as error:  # not sent; the master will miss it and stop
                    log.warning("node %d: %s", node.id, error)
                    continue
                # per mapped object: where its value comes from at each SYNC (PROCESS_DATA), or a
                # constant read from the object dictionary now
                sources = tuple(PROCESS_DATA.get(index, ("od", self._od_value(node, index, sub)))
                                for index, sub in layout.objects)
                frame = can.Message(arbitration_id=m.cob_id, is_extended_id=False, data=bytes(layout.length))
                entry = (layout.pack, _values_of(sources), frame, self.sent.queue(m.cob_id))
                if m.trans_type in cia402.EVENT_TRANSMISSIONS:  # on change, inhibit time, event timer
                    jt.event_tpdos.append(EventTpdo(*entry, m))
                else:  # every SYNC (the synchronous types are all taken as 1)
                    jt.tpdos.append(entry)
        jt.rpdo = None
        for m in node.rpdo.map.values():
            if not (m.enabled and m.map):
                continue
            try:  # an RPDO without controlword and target torque cannot drive: enabling is refused
                layout = PdoLayout(m)
                jt.rpdo_controlword = layout.position(cia402.CONTROLWORD)
                jt.rpdo_target = layout.position(cia402.TARGET_TORQUE)
            except PdoLayoutError:
                continue
            jt.rpdo = layout
            jt.immediate = cia402.ACTUATION_BY_RPDO_TRANSMISSION.get(m.trans_type, "next_period") == "immediate"
        jt.rpdo_missed, jt.rpdo_seen, jt.enabled_at_sync = 0, False, False
        self._max_torque[jt.index] = self._od_value(node, cia402.MAX_TORQUE)
        self._was_operational = True

    def _leave_operational(self, jt) -> None:
        jt.operational = False
        if jt.machine.state in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE, State.SWITCHED_ON,
                                State.READY_TO_SWITCH_ON):
            jt.machine.state = State.SWITCH_ON_DISABLED  # no process data, no power
        self._zero(jt)
        self._arm_sync_watchdog()

    def _start_simulation(self, jt) -> None:
        """Reset the plant to 0x2000 of the node jt (the first to enter OPERATIONAL), at SYNC index -1:
        the next SYNC samples t0. The period is the node's 0x1006 (0: time stands still)."""
        t0 = float(self._od_value(jt.node, cia402.SIMULATION_START_TIME))
        try:
            self._state = self.plant.reset(t0)
        except PlantError as error:  # e.g. a start time 0x2000 the FMU refuses: no simulation, no torque
            log.warning("plant reset at t0 = %r s failed: %s", t0, error)
            for other in self.joints:
                self._fault(other, EMCY_SOFTWARE, f"plant FMU reset failed: {error}")
            return
        self.measurement.reset()
        self._k = -1
        self._set_period(t0, self._od_value(jt.node, cia402.CYCLE_PERIOD))
        for other in self.joints:
            self._zero(other)
        self._plant_failed = None
        self._running = True
        self._arm_sync_watchdog()

    def _set_period(self, t_now: float, cycle_us: int) -> None:
        """From SYNC index k on, t_k = t_now + (k - k_now) dt, never accumulated; dt from 0x1006 (us)."""
        self._t_base, self._k_base = t_now, max(self._k, 0)
        self._cycle_us = cycle_us
        self._dt = cycle_us / 1e6  # exact for whole us
