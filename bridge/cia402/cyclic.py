"""The master's cyclic exchange: lockstep (the SYNC this master just sent, every joint's TPDOs of
it within tpdo_timeout_ms) and real time (the newest SYNC period whose TPDOs are all in, served
from a queue a periodic SYNC task keeps filling); frames outside the cycle go to canopen
(heartbeat, EMCY) or are counted.

A part of Cia402Master (bridge.cia402.master): its state is the master's."""

from __future__ import annotations

import time

import canopen
import can

from bridge.cia402 import cob_ids
from bridge.cia402.cob_ids import count_unhandled
from bridge.wire import is_unsupported
from core.hardware import SafeStop


class CyclicExchange:
    def _collect_lockstep(self) -> None:
        """Frames until every joint's TPDOs of this SYNC are in, within tpdo_timeout_ms (wall clock)."""
        pending = set(self._expected)
        timeout_s = self.config.timing.tpdo_timeout_ms / 1e3
        deadline = time.monotonic() + timeout_s
        recv, table = self.bus.recv, self._tpdo_table
        while pending:
            msg = recv(min(0.05, max(0.0, deadline - time.monotonic())))
            if msg is None:
                self._check_heartbeats(self._t())
                if time.monotonic() >= deadline:
                    raise SafeStop(self._missing_text(pending, f"within {timeout_s * 1e3:g} ms of SYNC"))
                continue
            self.traffic.count(msg.dlc)
            entry = table.get(msg.arbitration_id)
            if entry is None or is_unsupported(msg):
                self._other(msg)
                self._check_heartbeats(self._t())  # heartbeats keep coming while TPDOs may not
                continue
            j, layout = entry
            if msg.dlc != layout.length:
                self.wire.wrong_length += 1
                continue
            self._store(msg.arbitration_id, layout.unpack(msg.data))
            pending.discard(msg.arbitration_id)
            if not pending:
                self.times.tpdos_in.append(msg.timestamp)

    def _store(self, cob_id: int, values: tuple) -> None:
        self._last_values[cob_id] = values

    def _collect_realtime(self) -> None:
        """Serve the newest SYNC period whose TPDOs are all in; periods left behind count as missed.
        A joint whose TPDOs stop for tpdo_missing_periods periods of wall-clock time is lost (wall
        clock, not SYNCs counted: python-can's thread-based periodic send catches up after a stall
        with a burst of SYNCs). That is judged only with the receive queue empty, so that a stall of
        this thread is not blamed on a drive whose TPDOs wait in the queue (or when the queue has not
        emptied for that long either: a master that cannot keep up is no safer)."""
        limit_s = self.config.timing.tpdo_missing_periods * self.period_s
        drained = time.monotonic()
        while True:
            msg = self.bus.recv(0.0)
            if msg is None or time.monotonic() - drained > limit_s:
                self._check_tpdos_coming(limit_s)
            if msg is None:  # everything that has arrived is read
                drained = time.monotonic()
                if self._complete_for is not None and self._complete_for > self._served:
                    break  # serve the newest complete period
                self._check_heartbeats(self._t())
                msg = self.bus.recv(min(0.01, limit_s))
                if msg is None:
                    continue
            self.traffic.count(msg.dlc)
            cob = msg.arbitration_id
            if cob == cob_ids.SYNC_ID and not is_unsupported(msg) and msg.dlc <= 1:
                self._sync_index += 1
                self._sync_time = msg.timestamp
                self.times.sync_seen.append(msg.timestamp)
                self._pending_rt = set(self._expected)
                self._rt_values = {}
                continue
            entry = self._tpdo_table.get(cob)
            if entry is None or is_unsupported(msg):
                self._other(msg)
                continue
            j, layout = entry
            if msg.dlc != layout.length:
                self.wire.wrong_length += 1
                continue
            self._tpdo_seen[cob] = time.monotonic()
            # a TPDO answers the newest SYNC before it, as on the wire; a second one in a period is a
            # drive answering an earlier SYNC late (SYNCs bunched): the newer value replaces the older
            self._rt_values[cob] = layout.unpack(msg.data)
            if cob in self._pending_rt:
                self._pending_rt.discard(cob)
                if not self._pending_rt:
                    self._period_complete(msg.timestamp)
            else:
                self.times.late_tpdos += 1
                if self._complete_for == self._sync_index:
                    self._complete_values[cob] = self._rt_values[cob]
        skipped = self._complete_for - self._served - 1
        if self._served >= 0 and skipped > 0:
            self.times.skipped_cycles += skipped
        self._served = self._complete_for
        self._k = self._served
        self._last_values = self._complete_values
        self.times.sync.append(self._complete_times[0])
        self.times.tpdos_in.append(self._complete_times[1])

    def _check_tpdos_coming(self, limit_s: float) -> None:
        now = time.monotonic()
        for cob, seen in self._tpdo_seen.items():
            if now - seen > limit_s:
                raise SafeStop(self._missing_text({cob}, f"for {(now - seen) * 1e3:.0f} ms "
                                                  f"({self.config.timing.tpdo_missing_periods} periods allowed)"))

    def _period_complete(self, timestamp: float) -> None:
        self._complete_for = self._sync_index
        self._complete_values = dict(self._rt_values)
        self._complete_times = (self._sync_time, timestamp)

    def _other(self, msg: can.Message) -> None:
        """Everything but this period's TPDOs: heartbeats and EMCY to canopen, the rest counted."""
        if is_unsupported(msg):
            self.wire.unsupported_frame += 1
            return
        cob = msg.arbitration_id
        if cob in self._own_ids:  # our own frame back (udp_multicast, receive-own): not traffic twice
            self.wire.own_echo += 1
            self.traffic.uncount(msg.dlc)
            return
        if cob in self._heartbeat_ids:
            if msg.dlc != 1:
                self.wire.wrong_length += 1
                return
            if msg.data[0] & 0x7F not in canopen.nmt.NMT_STATES:  # canopen would keep it, then trip over it
                self.wire.malformed += 1
                return
            self.network.notify(cob, msg.data, msg.timestamp)  # canopen's heartbeat consumer
        elif cob in self._emcy_ids:
            if msg.dlc != 8:
                self.wire.wrong_length += 1
                return
            self.network.notify(cob, msg.data, msg.timestamp)  # canopen's EMCY consumer
        elif cob in self._tpdo_table:
            self.wire.malformed += 1  # a TPDO in a frame type we do not take (extended id or remote)
        else:
            count_unhandled(self.wire, cob, self._node_ids, self._own_ids)
