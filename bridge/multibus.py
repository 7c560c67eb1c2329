"""An arm on several buses as one HardwareInterface: one bus master per bus (any drive protocol's,
bridge.protocols.BusMaster), composed.

start() brings every bus up in turn, then starts every bus's cyclic clock from one epoch (the
masters' two phases, start_up and start_cyclic), so that in real time the buses' SYNC tasks or
schedules start together. read() serves every bus's period at once (each master's read() in a
thread of its own bus, so each issues its own SYNC and the buses run in step: the loop goes on
when every bus's period is complete) and returns all joints in the arm's order, of one period
(JointSample.t equal): in real time a bus that served an older period than another reads again
until it serves theirs (the periods it read for nobody counted as skipped, in its timing and in
report()["in_step"]), within catch_up_reads reads, else a SafeStop naming it; in lockstep a bus
out of step is a SafeStop at once. write() hands each master its joints' torques. A SafeStop on
any bus stops every bus (each master to its safe state) and is raised naming the bus; run_loop
keeps the trace up to it. report() holds each bus's report under its name; the plant side's
diagnostics and events (where the virtual drives run in this process) are the whole arm's, given
by the caller. Nothing here knows a protocol."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from bridge.protocols import DriveSetupError, begin_cyclic
from core.events import Event
from core.hardware import JointSample, SafeStop


# real time: how often one read() reads a bus behind the others again before it stops the run (a
# real-time read waits for the bus's next complete period: about a period each, or the master's own
# watchdog ends it sooner; buses started together are at most a period apart but under a stall)
CATCH_UP_READS = 20


class MultiBusMaster:
    """masters: one per bus; joints: per bus, the indices (arm order) of its master's joints, in its
    order; names: the buses' names. on_safe_stop: called with the reason before the masters stop
    (the in-process setup fails the shared plant there, so no bus's drives wait for the others).
    catch_up_reads: real time, how often a bus behind may read again in one period."""

    def __init__(self, masters: Sequence, joints: Sequence[Sequence[int]], names: Sequence[str],
                 diagnostics: Callable[[], dict] | None = None, events: Callable[[], list] | None = None,
                 on_safe_stop: Callable[[str], None] | None = None, catch_up_reads: int = CATCH_UP_READS):
        if not len(masters) == len(joints) == len(names):
            raise ValueError("one joint list and one name per master")
        self.masters, self.names = list(masters), list(names)
        self.joints = [np.asarray(j, dtype=int) for j in joints]
        self.n_joints = sum(len(j) for j in self.joints)
        if sorted(np.concatenate(self.joints).tolist()) != list(range(self.n_joints)):
            raise ValueError(f"the buses' joints {[j.tolist() for j in self.joints]} are not each joint once")
        for master, idx, name in zip(self.masters, self.joints, self.names):
            if master.n_joints != len(idx):
                raise ValueError(f"bus {name}: its master has {master.n_joints} joints, {len(idx)} are listed")
        self._diagnostics, self._events, self._on_safe_stop = diagnostics, events, on_safe_stop
        # the first bus is served in the caller's thread, each other in its own
        self._pool = ThreadPoolExecutor(max_workers=max(1, len(self.masters) - 1), thread_name_prefix="bus")
        self.clamped_commands = 0
        self.realtime = any(getattr(m, "mode", "lockstep") == "realtime" for m in self.masters)
        self.catch_up_reads = catch_up_reads
        self.periods_skipped = [0] * len(self.masters)  # real time, per bus: periods it read for nobody
        self._failures = itertools.count(1)  # next() is atomic in CPython: the order buses failed in
        self._q = np.zeros(self.n_joints)
        self._qdot = np.zeros(self.n_joints)

    @property
    def times(self):
        """The first bus's wall-clock period times (real time: its SYNCs pace the loop with the others')."""
        return self.masters[0].times

    def _clamped_by_bus(self) -> list[int]:
        return [getattr(m, "clamped_commands", 0) for m in self.masters]

    def _all(self, call: Callable, *per_bus, buses: Sequence[int] | None = None) -> list:
        """call(master, *args) on every bus (or those listed) at once (each in its thread: a bus's
        drives may wait in the shared plant for the others'); the results in that order. Every bus's
        call ends before the first failure is raised (a SafeStop naming its bus, after every bus stopped)."""
        order = list(range(len(self.masters))) if buses is None else list(buses)
        futures = [self._pool.submit(self._guarded, b, call, self.masters[b], *(a[b] for a in per_bus))
                   for b in order[1:]]
        outcomes = [self._guarded(order[0], call, self.masters[order[0]], *(a[order[0]] for a in per_bus))]
        outcomes += [f.result() for f in futures]
        failed = [(rank, b, error) for b, (_, error, rank) in zip(order, outcomes) if error is not None]
        if failed:  # the first to fail is the cause: the others may have failed of its consequences
            _, b, error = min(failed, key=lambda f: f[0])
            if isinstance(error, SafeStop):
                self._safe_stop(f"bus {self.names[b]}: {error}")
            self._safe_stop_quietly(f"bus {self.names[b]}: {type(error).__name__}: {error}")
            raise error
        return [value for value, _, _ in outcomes]

    def _guarded(self, b: int, call: Callable, *args) -> tuple[object, BaseException | None, int]:
        """(call(*args), None, 0), or (None, what it raised, its place among the failures): raised by _all
        after every bus's call. A failure calls on_safe_stop at once, so that no other bus's drives wait
        for this one meanwhile."""
        try:
            return call(*args), None, 0
        except Exception as error:  # noqa: BLE001 - handed back, raised after every bus's call
            order = next(self._failures)
            if self._on_safe_stop is not None:
                self._on_safe_stop(f"bus {self.names[b]}: {error}")
            return None, error, order

    def _safe_stop(self, reason: str) -> None:
        self._safe_stop_quietly(reason)
        raise SafeStop(reason)

    def _safe_stop_quietly(self, reason: str) -> None:
        if self._on_safe_stop is not None:
            self._on_safe_stop(reason)
        self.stop()

    def start(self, t0: float) -> None:
        """Every bus's start-up, in turn (bringing drives up is not cyclic), then every bus's cyclic
        clock from one epoch (masters without the two phases: start(t0) in turn)."""
        self.clamped_commands = 0  # periods in which some bus's master clamped a command
        self.periods_skipped = [0] * len(self.masters)
        phased = all(hasattr(m, "start_cyclic") for m in self.masters)
        for b, master in enumerate(self.masters):
            self._starting(b, master.start_up if phased else master.start, t0)
        if phased:
            epoch = begin_cyclic("realtime" if self.realtime else "lockstep")
            for b, master in enumerate(self.masters):
                self._starting(b, master.start_cyclic, epoch)

    def _starting(self, b: int, step: Callable[[float], None], at: float) -> None:
        """A start step of bus b; its failure takes every bus to its safe state, named by bus."""
        try:
            step(at)
        except BaseException as error:
            self._safe_stop_quietly(f"bus {self.names[b]}: start-up failed")
            if isinstance(error, DriveSetupError):  # its joint and node, named on their bus
                raise DriveSetupError(f"bus {self.names[b]}: {error}") from None
            raise

    def read(self) -> JointSample:
        if self.realtime:
            samples = self._in_step([list(r) for r in self._all(_read_marked)])
        else:
            samples = self._all(_read)
            t = samples[0].t
            for name, sample in zip(self.names[1:], samples[1:]):
                if sample.t != t:
                    self._safe_stop(f"bus {name} is at t = {sample.t} s, bus {self.names[0]} at t = {t} s: "
                                    "out of step")
        q, qdot = self._q.copy(), self._qdot.copy()  # a new array per period: the loop keeps them
        for idx, sample in zip(self.joints, samples):
            q[idx] = sample.q
            qdot[idx] = sample.qdot
        return JointSample(samples[0].t, q, qdot)

    def _in_step(self, reads: list[list]) -> list[JointSample]:
        """Real time: (sample, times marks) per bus, the buses behind the newest period read again
        until every bus serves that period; a discarded read's period counted as skipped, its times
        taken back (so that the times of the periods served stay one per write)."""
        for reads_again in range(self.catch_up_reads + 1):
            t = max(sample.t for sample, _ in reads)
            behind = [b for b, (sample, _) in enumerate(reads) if sample.t < t]
            if not behind:
                return [sample for sample, _ in reads]
            if reads_again == self.catch_up_reads:
                break
            for b in behind:
                self.periods_skipped[b] += 1
                _take_back(self.masters[b], reads[b][1])
            for b, again in zip(behind, self._all(_read_marked, buses=behind)):
                reads[b] = list(again)
        lagging = ", ".join(f"bus {self.names[b]} at t = {reads[b][0].t:.6f} s" for b in behind)
        self._safe_stop(f"{lagging}, the others at t = {t:.6f} s: not caught up within {self.catch_up_reads} "
                        "reads (its SYNCs, or its drives, behind)")

    def write(self, tau: np.ndarray) -> None:
        tau = np.asarray(tau, dtype=float)
        before = self._clamped_by_bus()
        # at once too: a protocol's drives may step the plant on the command (MIT) rather than on a SYNC
        self._all(_write, [tau[idx] for idx in self.joints])
        if self._clamped_by_bus() != before:  # a period clamped on any bus counts once, as DirectHardware counts
            self.clamped_commands += 1

    def applied(self) -> np.ndarray | None:
        parts = [m.applied() for m in self.masters]
        if any(p is None for p in parts):
            return None
        applied = np.empty(self.n_joints)
        for idx, part in zip(self.joints, parts):
            applied[idx] = part
        return applied

    def diagnostics(self) -> dict:
        return self._diagnostics() if self._diagnostics is not None else {}

    def events(self) -> list[Event]:
        """The plant side's, then each bus's own (its master's), named by bus."""
        events = list(self._events()) if self._events is not None else []
        for name, master in zip(self.names, self.masters):
            events += [Event(e.t_s, f"bus {name}: {e.text}", e.severity) for e in master.events()]
        return events

    def stop(self) -> None:
        """Every bus to its safe state; a failure on one does not keep the others from theirs."""
        first: BaseException | None = None
        for master in self.masters:
            try:
                master.stop()
            except Exception as error:  # noqa: BLE001 - the others still stop; raised after
                first = first or error
        if first is not None:
            raise first

    def close(self) -> None:
        try:
            first: BaseException | None = None
            for master in self.masters:
                try:
                    master.close()
                except Exception as error:  # noqa: BLE001 - the others still close
                    first = first or error
            if first is not None:
                raise first
        finally:
            self._pool.shutdown(wait=True)

    def report(self) -> dict:
        """Each bus's report by name (bridge.statistics); real time: per bus the periods it read and the
        loop did not (catching up with the other buses)."""
        report = {"buses": {name: master.report() for name, master in zip(self.names, self.masters)}}
        if self.realtime:
            report["in_step"] = {"periods_skipped": dict(zip(self.names, self.periods_skipped))}
        return report


def joints_part(values: Sequence, joints: Sequence[int]) -> tuple:
    """A per-joint setting (e.g. torque limits; () for none) of one bus's joints."""
    return tuple(values[j] for j in joints) if values else ()


def compose_masters(config, buses: Sequence, period_s: float, *, actuation: str, mode: str,
                    torque_limit_nm: Sequence[float] = (), startup_timeout_s: float = 10.0) -> MultiBusMaster:
    """The controller side of a [[buses]] drive file over other processes' or real drives: one master
    per bus (its protocol's) over that bus, opened by the caller in the file's order, composed."""
    from bridge import protocols

    protocol, layouts = protocols.for_config(config), config.bus_configs()
    masters = [protocol.master(bus, sub, period_s, actuation=actuation, mode=mode,
                               torque_limit_nm=joints_part(torque_limit_nm, layout.joints),
                               startup_timeout_s=startup_timeout_s, bus_name=layout.name)
               for (layout, sub), bus in zip(layouts, buses, strict=True)]
    return MultiBusMaster(masters, [layout.joints for layout, _ in layouts], [layout.name for layout, _ in layouts])


def _read(master) -> JointSample:
    return master.read()


def _read_marked(master) -> tuple[JointSample, tuple[int, int] | None]:
    """master.read(), with how many period times (SYNC, TPDOs) its times held before it."""
    times = getattr(master, "times", None)
    marks = None if times is None else (len(times.sync), len(times.tpdos_in))
    return master.read(), marks


def _take_back(master, marks: tuple[int, int] | None) -> None:
    """A read whose period nobody served: its period times removed, the period counted as skipped."""
    if marks is not None:
        times = master.times
        del times.sync[marks[0]:]
        del times.tpdos_in[marks[1]:]
        times.skipped_cycles += 1


def _write(master, tau: np.ndarray) -> None:
    master.write(tau)
