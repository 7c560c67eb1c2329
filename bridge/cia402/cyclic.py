"""The master's cyclic exchange: lockstep (the SYNC this master just sent, every joint's TPDOs of
it within tpdo_timeout_ms) and real time (the newest SYNC period whose TPDOs are all in, served
from a queue a periodic SYNC task keeps filling); frames outside the cycle go to canopen
(heartbeat, EMCY) or are counted.

Freshness. The SYNCs carry the CiA 301 counter (0x1019 synchronous counter overflow value
SYNC_COUNTER_OVERFLOW: SYNC k carries k mod 240 + 1). TPDOs carry none (CiA 301: a TPDO of
transmission type 1 answers every SYNC, unnumbered), so a TPDO answers the SYNC before it, as it
arrives: in lockstep the master reads what came since the last period before sending its SYNC,
and a TPDO there, or a second one of a joint within a period, answers a SYNC the master did not
send (or is forged): the run stops, as it stops for a SYNC that is not the master's (lockstep:
one that is not its own frame echoed; real time: its own periodic SYNCs come back, and one whose
counter is not the next is not one of them) and for more TPDOs of a joint than SYNCs seen (real
time: after a burst of the master's own SYNCs a drive answers late, which is counted in
late_tpdos, but never more often than SYNCs came). Event-driven TPDOs (the statusword with [pdo]
status = "on_change") answer no SYNC: they are taken whenever they come (event_status).

Frames on the master's own ids (SYNC, its RPDOs, NMT, SDO requests) are its own echoed back
(udp_multicast, receive-own: the same data as one of its last frames on that id), or forged:
counted as forged_own_id, and the run stops for those a drive would act on (a SYNC, an RPDO of
the right length, an SDO download request). A frame with the same data as one of the master's own
last four on that id passes as its echo: a replay of what the master sent, which a drive answering
it twice then gives away.

A part of Cia402Master (bridge.cia402.master): its state is the master's."""

from __future__ import annotations

import time
from collections import deque

import can
import canopen

from bridge.bus import dropped_frames_text
from bridge.cia402 import cob_ids
from bridge.cia402.cob_ids import count_unhandled
from bridge.wire import is_unsupported
from core.hardware import SafeStop

SYNC_COUNTER_OBJECT = 0x1019  # CiA 301: synchronous counter overflow value, UNSIGNED8
SYNC_COUNTER_OVERFLOW = 240  # the largest CiA 301 allows: a replayed SYNC is the furthest from the current one
ECHOES_KEPT = 4  # own frames per id remembered to recognise their echo
# SDO client command specifiers that write to the drive: download segment, initiate download, block download
_SDO_WRITES = (0, 1, 6)


def sync_frames() -> list[can.Message]:
    """The SYNCs of one counter cycle, counters 1..SYNC_COUNTER_OVERFLOW (data as bytes: cheaper on `virtual`)."""
    frames = []
    for counter in range(1, SYNC_COUNTER_OVERFLOW + 1):
        msg = can.Message(arbitration_id=cob_ids.SYNC_ID, is_extended_id=False, dlc=1)
        msg.data = bytes((counter,))
        frames.append(msg)
    return frames


class CyclicExchange:
    def _configure_sync_counter(self, node: canopen.RemoteNode) -> None:
        """0x1019 on a drive that has it, so that it expects the 1-byte SYNC; CiA 301 allows the write
        only while the cycle period 0x1006 is 0, hence 0, the counter, then the period back."""
        if SYNC_COUNTER_OBJECT in node.object_dictionary:
            period = node.sdo[0x1006].raw
            node.sdo[0x1006].raw = 0
            node.sdo[SYNC_COUNTER_OBJECT].raw = SYNC_COUNTER_OVERFLOW
            node.sdo[0x1006].raw = period

    def _start_sync_task(self) -> None:
        """Real time: the SYNCs of a counter cycle, sent in turn one per period by python-can's periodic
        send (the kernel's BCM on socketcan cycles through them; canopen's SyncProducer sends no counter)."""
        self._sync_task = self.bus.send_periodic(sync_frames(), self.period_s)

    def _lockstep_sync(self) -> None:
        """What came since the last period's TPDOs were all in, then this period's SYNC."""
        recv = self.bus.recv
        while (msg := recv(0.0)) is not None:
            self.traffic.received_by_length[msg.dlc] += 1
            entry = self._tpdo_table.get(msg.arbitration_id)
            if entry is None or is_unsupported(msg):
                self._other(msg)
            elif msg.dlc != entry[1].length:
                self.wire.wrong_length += 1
            else:
                self._extra_tpdo(msg.arbitration_id, "after its period's TPDOs were all in")
        self.times.sync.append(time.time())
        self._send(self._sync_msgs[self._k % SYNC_COUNTER_OVERFLOW])

    def _collect_lockstep(self) -> None:
        """Frames until every joint's TPDOs of this SYNC are in, within tpdo_timeout_ms (wall clock).
        On the synchronous bus they are queued by the time the SYNC's send returns: the clock is read
        once, and again only when the queue runs empty."""
        pending = set(self._expected)
        deadline = time.monotonic() + self._tpdo_timeout_s
        recv, layouts, values = self.bus.recv, self._tpdo_unpack, self._last_values
        received = self.traffic.received_by_length
        while pending:
            msg = recv(0.0)
            if msg is None:
                msg = recv(min(0.05, max(0.0, deadline - time.monotonic())))
                if msg is None:
                    self._check_heartbeats(self._t())
                    if time.monotonic() >= deadline:
                        timeout_ms = self.config.timing.tpdo_timeout_ms
                        raise SafeStop(self._missing_text(pending, f"within {timeout_ms:g} ms of SYNC"))
                    continue
            received[msg.dlc] += 1  # the frame counted once, whatever comes of it
            cob = msg.arbitration_id
            layout = layouts.get(cob)
            if layout is None or msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd:
                self._other(msg)
                self._check_heartbeats(self._t())  # heartbeats keep coming while TPDOs may not
                continue
            length, unpack = layout
            if msg.dlc != length:
                self.wire.wrong_length += 1
                continue
            try:
                pending.remove(cob)
            except KeyError:
                self._extra_tpdo(cob, "twice in one period")
            values[cob] = unpack(msg.data)
        self.times.tpdos_in.append(msg.timestamp)  # of the TPDO that completed the period
        self.frames_handled["tpdo"] += self._n_tpdos

    def _collect_realtime(self) -> None:
        """Serve the newest SYNC period whose TPDOs are all in; periods left behind count as missed.
        A joint whose TPDOs stop for tpdo_missing_periods periods of wall-clock time is lost (wall
        clock, not SYNCs counted: python-can's thread-based periodic send catches up after a stall
        with a burst of SYNCs). That is judged only with the receive queue empty, so that a stall of
        this thread is not blamed on a drive whose TPDOs wait in the queue (or when the queue has not
        emptied for that long either: a master that cannot keep up is no safer)."""
        limit_s = self.config.timing.tpdo_missing_periods * self.period_s
        drained = time.monotonic()
        answered = self._answered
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
            self.traffic.count_received(msg.dlc)
            cob = msg.arbitration_id
            if cob == cob_ids.SYNC_ID and not is_unsupported(msg) and msg.dlc <= 1:
                self._own_sync(msg)
                continue
            entry = self._tpdo_table.get(cob)
            if entry is None or is_unsupported(msg):
                self._other(msg)
                continue
            j, layout = entry
            if msg.dlc != layout.length:
                self.wire.wrong_length += 1
                continue
            answered[cob] += 1
            if answered[cob] > self._sync_index + 1:
                self._extra_tpdo(cob, f"more often than SYNCs came ({self._sync_index + 1})")
            self.frames_handled["tpdo"] += 1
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

    def _own_sync(self, msg: can.Message) -> None:
        """Real time: one of this master's periodic SYNCs back, if it carries the next counter."""
        expected = self._sync_index + 1
        if msg.dlc != 1 or msg.data[0] != expected % SYNC_COUNTER_OVERFLOW + 1:
            self.rejected_frames["foreign_sync"] += 1
            seen = f"counter {msg.data[0]}" if msg.dlc else "no counter"
            cause = dropped_frames_text(self.bus)  # SYNCs lost in this master's full queue, or not its SYNC
            raise SafeStop(f"t = {self._t():.6f} s: a SYNC with {seen} on {self.bus_name}, this master's next "
                           f"carries {expected % SYNC_COUNTER_OVERFLOW + 1}: " + (
                               f"SYNCs lost: {cause}" if cause else
                               "another SYNC producer or a forged frame (the drives answer it as their period)"))
        self.frames_handled["sync"] += 1
        self._sync_index = expected
        self._sync_time = msg.timestamp
        self.times.sync_seen.append(msg.timestamp)
        self._pending_rt = set(self._expected)
        self._rt_values = {}

    def _extra_tpdo(self, cob: int, when: str):
        j, layout = self._tpdo_table[cob]
        self.rejected_frames["extra_tpdo"] += 1
        raise SafeStop(f"t = {self._t():.6f} s: {layout.name} (0x{cob:03X}) of {self._who(j)} came {when}: "
                       "it answers a SYNC this master did not send, or it is forged")

    def _check_tpdos_coming(self, limit_s: float) -> None:
        now = time.monotonic()
        for cob, seen in self._tpdo_seen.items():
            if now - seen > limit_s:
                raise SafeStop(self._missing_text({cob}, f"for {(now - seen) * 1e3:.0f} ms "
                                                  f"({self.config.timing.tpdo_missing_periods} periods allowed)"))
        if self._status_seen:
            self._check_status_wall(now)

    def _period_complete(self, timestamp: float) -> None:
        self._complete_for = self._sync_index
        self._complete_values = dict(self._rt_values)
        self._complete_times = (self._sync_time, timestamp)

    def _other(self, msg: can.Message) -> None:
        """Everything but this period's TPDOs: heartbeats and EMCY to canopen, event-driven TPDOs to
        event_status, the rest counted."""
        if is_unsupported(msg):
            self.wire.unsupported_frame += 1
            return
        cob = msg.arbitration_id
        if cob in self._own_ids:
            sent = self._unechoed[cob]
            if msg.data in sent:  # our own frame back (udp_multicast, receive-own): not traffic twice
                sent.remove(msg.data)
                self.wire.own_echo += 1
                self.traffic.uncount(msg.dlc)
            else:
                self._forged_own(msg)
            return
        if cob in self._heartbeat_ids:
            if msg.dlc != 1:
                self.wire.wrong_length += 1
                return
            if msg.data[0] & 0x7F not in canopen.nmt.NMT_STATES:  # canopen would keep it, then trip over it
                self.wire.malformed += 1
                return
            self.frames_handled["heartbeat"] += 1
            self.network.notify(cob, msg.data, msg.timestamp)  # canopen's heartbeat consumer
        elif cob in self._emcy_ids:
            if msg.dlc != 8:
                self.wire.wrong_length += 1
                return
            self.frames_handled["emcy"] += 1
            self.network.notify(cob, msg.data, msg.timestamp)  # canopen's EMCY consumer
        elif cob in self._event_tpdos:
            self._event_tpdo(msg)  # taken whenever it comes: it answers no SYNC
        elif cob in self._tpdo_table:
            self.wire.malformed += 1  # a TPDO in a frame type we do not take (extended id or remote)
        else:
            count_unhandled(self.wire, cob, self._node_ids, self._own_ids)

    def _forged_own(self, msg: can.Message) -> None:
        """A frame on one of this master's ids that it did not send: counted; the run stops for one a
        drive would act on (NMT is left to the heartbeat and statusword checks: they see its effect)."""
        cob, dlc = msg.arbitration_id, msg.dlc
        if cob == cob_ids.SYNC_ID and dlc <= 1:
            what = "a SYNC"
        elif cob in self._rpdo_lengths and dlc == self._rpdo_lengths[cob]:
            what = f"an RPDO (0x{cob:03X})"
        elif cob - cob_ids.SDO_RX_BASE in self._node_ids and dlc == 8 and msg.data[0] >> 5 in _SDO_WRITES:
            what = f"an SDO download request to node {cob - cob_ids.SDO_RX_BASE}"
        else:
            self.wire.forged_own_id += 1
            return
        self.rejected_frames["foreign_sync" if cob == cob_ids.SYNC_ID else "foreign_command"] += 1
        raise SafeStop(f"t = {self._t():.6f} s: {what} on {self.bus_name} that this master did not send "
                       f"(data {msg.data.hex() or 'none'}): another master or a forged frame")
