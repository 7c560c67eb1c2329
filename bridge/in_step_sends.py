"""The periodic sends of several buses from one thread, in step: for interfaces whose periodic send
is a thread of python-can's (`virtual`, `udp_multicast`; socketcan's is the kernel's BCM, whose
timers started one after the other are microseconds apart and do not drift).

python-can's thread-based periodic send starts a task's clock when its thread first runs, and
each task's thread is then scheduled on its own: two buses' SYNC tasks started one after the
other, in a process whose other threads hold the GIL (the virtual drives), were 0.6-4 ms apart
here, most of a 1 ms period, and drifted by several ms under load. Here one thread sends period
k's frame of every bus in turn at start + k * period, from the moment every bus has asked for
its task (bridge.multibus starts them together): period k's frames of all buses are
microseconds apart for the whole run. After a stall the thread sends the periods it missed at
once, as python-can's task does (the masters count SYNCs, not wall time)."""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence

import can


class InStepSends:
    """n_buses: how many buses' periodic sends start together (a session: each bus asks once)."""

    def __init__(self, n_buses: int):
        self.n_buses = n_buses
        self._lock = threading.Lock()
        self._waiting: list[_Task] = []  # the tasks asked for this session, until every bus has asked

    def bus(self, inner: can.BusABC) -> can.BusABC:
        """inner, with its send_periodic() one of the tasks sent in step (its shutdown() shuts inner down)."""
        return _InStepBus(inner, self)

    def _add(self, task: "_Task") -> None:
        with self._lock:  # a task stopped before its session began (a start that failed) waits no more
            self._waiting = [t for t in self._waiting if not t.stopped.is_set()] + [task]
            if len(self._waiting) < self.n_buses:
                return
            tasks, self._waiting = self._waiting, []
        periods = {t.period_s for t in tasks}
        if len(periods) != 1:
            raise ValueError(f"periodic sends in step need one period, got {sorted(periods)} s")
        threading.Thread(target=_send_in_step, args=(tasks, periods.pop()), name="in-step-sends", daemon=True).start()


class _Task:
    """One bus's periodic frames (a cycle of them, as python-can sends a sequence); stop() ends them."""

    def __init__(self, bus: can.BusABC, msgs: Sequence[can.Message], period_s: float):
        self.bus, self.msgs, self.period_s = bus, list(msgs), period_s
        self.stopped = threading.Event()

    def send(self, k: int) -> None:
        self.bus.send(self.msgs[k % len(self.msgs)])

    def stop(self) -> None:
        self.stopped.set()


def _send_in_step(tasks: list[_Task], period_s: float) -> None:
    """Period k's frame of every task in turn at start + k * period_s (perf_counter), until all stopped."""
    start, k = time.perf_counter(), 0
    while True:
        running = [task for task in tasks if not task.stopped.is_set()]
        if not running:
            return
        for task in running:
            try:
                task.send(k)
            except can.CanError:
                task.stop()  # as python-can's task ends on a send error; the master's watchdogs see it
        k += 1
        if (wait := start + k * period_s - time.perf_counter()) > 0:
            time.sleep(wait)


class _InStepBus(can.BusABC):
    """A bus whose periodic sends are an InStepSends' tasks; everything else is the inner bus's."""

    def __init__(self, inner: can.BusABC, sends: InStepSends):
        self.wrapped, self._sends = inner, sends
        super().__init__(channel=getattr(inner, "channel", None))
        self.channel_info = getattr(inner, "channel_info", "bus")
        self._can_protocol = getattr(inner, "protocol", can.CanProtocol.CAN_20)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.wrapped.send(msg, timeout)

    def _recv_internal(self, timeout: float | None):
        return self.wrapped.recv(timeout), True  # filtered there

    def _send_periodic_internal(self, msgs, period, duration=None, autostart=True, modifier_callback=None):
        if duration is not None or not autostart or modifier_callback is not None:
            raise NotImplementedError("periodic sends in step: no duration, modifier, or deferred start")
        task = _Task(self.wrapped, [msgs] if isinstance(msgs, can.Message) else msgs, period)
        self._sends._add(task)
        return task

    def set_filters(self, filters=None) -> None:
        self.wrapped.set_filters(filters)

    def shutdown(self) -> None:
        super().shutdown()
        self.wrapped.shutdown()
