"""An arm on several buses as one HardwareInterface: one bus master per bus (any drive protocol's,
bridge.protocols.BusMaster), composed.

read() serves every bus's period at once (each master's read() in a thread of its own bus, so each
issues its own SYNC and the buses run in step: the loop goes on when every bus's period is
complete) and returns all joints in the arm's order; write() hands each master its joints'
torques. A SafeStop on any bus stops every bus (each master to its safe state) and is raised
naming the bus; run_loop keeps the trace up to it. report() holds each bus's report under its
name; the plant side's diagnostics and events (where the virtual drives run in this process) are
the whole arm's, given by the caller. Nothing here knows a protocol."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from bridge.protocols import DriveSetupError
from core.events import Event
from core.hardware import JointSample, SafeStop


class MultiBusMaster:
    """masters: one per bus; joints: per bus, the indices (arm order) of its master's joints, in its
    order; names: the buses' names. on_safe_stop: called with the reason before the masters stop
    (the in-process setup fails the shared plant there, so no bus's drives wait for the others)."""

    def __init__(self, masters: Sequence, joints: Sequence[Sequence[int]], names: Sequence[str],
                 diagnostics: Callable[[], dict] | None = None, events: Callable[[], list] | None = None,
                 on_safe_stop: Callable[[str], None] | None = None):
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
        self._failures = itertools.count(1)  # next() is atomic in CPython: the order buses failed in
        self._q = np.zeros(self.n_joints)
        self._qdot = np.zeros(self.n_joints)

    @property
    def times(self):
        """The first bus's wall-clock period times (real time: its SYNCs pace the loop with the others')."""
        return self.masters[0].times

    def _clamped_by_bus(self) -> list[int]:
        return [getattr(m, "clamped_commands", 0) for m in self.masters]

    def _all(self, call: Callable, *per_bus) -> list:
        """call(master, *args) on every bus at once (each in its thread: a bus's drives may wait in the
        shared plant for the others'); the results in bus order. Every bus's call ends before the first
        failure is raised (a SafeStop naming its bus, after every bus stopped)."""
        futures = [self._pool.submit(self._guarded, b, call, m, *(a[b] for a in per_bus))
                   for b, m in enumerate(self.masters[1:], start=1)]
        outcomes = [self._guarded(0, call, self.masters[0], *(a[0] for a in per_bus))]
        outcomes += [f.result() for f in futures]
        failed = [(order, b, error) for b, (_, error, order) in enumerate(outcomes) if error is not None]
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
        self.clamped_commands = 0  # periods in which some bus's master clamped a command
        for b, master in enumerate(self.masters):  # in turn: bringing drives up is not cyclic
            try:
                master.start(t0)
            except BaseException as error:
                self._safe_stop_quietly(f"bus {self.names[b]}: start-up failed")
                if isinstance(error, DriveSetupError):  # its joint and node, named on their bus
                    raise DriveSetupError(f"bus {self.names[b]}: {error}") from None
                raise

    def read(self) -> JointSample:
        samples = self._all(_read)
        t = samples[0].t
        for name, sample in zip(self.names[1:], samples[1:]):
            if sample.t != t:
                self._safe_stop(f"bus {name} is at t = {sample.t} s, bus {self.names[0]} at t = {t} s: out of step")
        q, qdot = self._q.copy(), self._qdot.copy()  # a new array per period: the loop keeps them
        for idx, sample in zip(self.joints, samples):
            q[idx] = sample.q
            qdot[idx] = sample.qdot
        return JointSample(t, q, qdot)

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
        """Each bus's report by name (bridge.statistics), and the number of buses."""
        return {"buses": {name: master.report() for name, master in zip(self.names, self.masters)}}


def _read(master) -> JointSample:
    return master.read()


def _write(master, tau: np.ndarray) -> None:
    master.write(tau)


