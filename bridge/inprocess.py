"""Master and virtual drives in one process: the embedded default `sofntsm run --bus virtual` uses,
and what the tests and benchmarks drive. The drive file's protocol (bridge.protocols) makes both.

Lockstep runs on a synchronous bus (bridge.lockstep): the drives answer inside the master's send.
Real time, or a spec naming another bus (e.g. udp_multicast in a namespace), runs the drives in a
thread of their own reading their bus."""

from __future__ import annotations

import threading
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from bridge import protocols
from bridge.bus import BusSpec, open_bus
from bridge.canlog import CanLogRecorder
from bridge.drive_config import DriveConfig, load_drive_config
from bridge.lockstep import LockstepBus
from bridge.protocols import BusMaster, VirtualDrives, plant_side_diagnostics
from bridge.timing import Mode
from plant_fmu.plant import PlantFmu
from core.plant_setup import configure_plant
from core.scenario import Scenario


def resolve_drive_config(drive_config: DriveConfig | str | Path | None, n_joints: int) -> DriveConfig:
    config = drive_config if isinstance(drive_config, DriveConfig) else load_drive_config(drive_config)
    config.check_joint_count(n_joints)
    return config


class DriveThread:
    """Serves in-process virtual drives: a thread polling their bus; on a LockstepBus their frames
    come in the sender's thread instead, and the thread only runs their watchdogs (both under one
    lock, so a frame and a watchdog never run at once)."""

    def __init__(self, drives: VirtualDrives, bus, tick_s: float = 0.005):
        self.drives, self.tick_s = drives, tick_s
        self.lock = threading.Lock()
        self.synchronous = isinstance(bus, LockstepBus)
        if self.synchronous:
            bus.set_receiver(drives.handle, self.lock)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        with self.lock:
            self.drives.boot()
        self._thread = threading.Thread(target=self._loop, name="virtual-drives", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            if self.synchronous:
                self._stop.wait(self.tick_s)
                with self.lock:
                    self.drives.check_watchdogs()
            else:
                self.drives.poll(self.tick_s)

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            try:
                thread.join(timeout_s)
            except RuntimeError:  # start() cut short by a signal before the thread ran: it ends on _stop if it runs
                pass


class InProcessBus:
    """The virtual drives and the master on one bus, by default a channel of their own: a
    LockstepBus in lockstep, python-can's `virtual` in real time (spec: another bus both can share
    from one process, e.g. udp_multicast in a namespace).

    .master is the HardwareInterface; .drives the plant side (for tests: its counters, states).
    can_log: a candump .log file of every frame. diagnostics (lockstep only): the trace gets the
    plant's true state from the drives, as the direct loop gives it. synchronous (lockstep; default
    there when no spec is given): the LockstepBus; False: `virtual`, the drives in their thread.
    wrap_drive_bus / wrap_master_bus (tests): a function of the opened bus returning the bus to use."""

    def __init__(self, scenario: Scenario, drive_config: DriveConfig | str | Path | None = None,
                 mode: Mode = "lockstep", can_log: str | Path | None = None, plant: PlantFmu | None = None,
                 spec: BusSpec | None = None, synchronous: bool | None = None, wrap_drive_bus=None,
                 wrap_master_bus=None):
        self.config = resolve_drive_config(drive_config, scenario.n_joints)
        self.protocol = protocols.for_config(self.config)
        if synchronous is None:
            synchronous = mode == "lockstep" and spec is None
        if synchronous and (mode != "lockstep" or spec is not None):
            raise ValueError("the synchronous bus is for lockstep in one process: in real time the drives run "
                             "on their own, and a named bus delivers as it does")
        self.spec = spec or BusSpec("virtual", f"sofntsm-{uuid.uuid4().hex}")
        self.synchronous = synchronous
        self._owns_plant = plant is None
        self.plant = plant or scenario.plant.open()
        self.recorder = self.drives = self.master = self.drive_thread = None
        self._buses = []
        try:
            configure_plant(self.plant, scenario)  # the plant's joint count against the scenario's too
            if can_log:
                self.recorder = CanLogRecorder(self.spec, can_log, bus=LockstepBus(self.spec.channel) if synchronous else None)
            # real time: the master sees its own (periodic) SYNCs, the time base of its periods; its bus
            # is opened first so that `virtual` queues the SYNC for it before it does for the drives
            self.master_bus = self._open(
                self.spec, receive_own_messages=mode == "realtime" and self.spec.interface == "virtual")
            self.drive_bus = self._open(self.spec)
            if wrap_master_bus is not None:  # tests: a bus that loses or alters frames
                self.master_bus = wrap_master_bus(self.master_bus)
            if wrap_drive_bus is not None:
                self.drive_bus = wrap_drive_bus(self.drive_bus)
            self.drives = self.protocol.virtual_drives(self.drive_bus, self.plant, self.config,
                                                       scenario.measurement(), mode)
            self.master: BusMaster = self.protocol.master(
                self.master_bus, self.config, scenario.period_s, actuation=scenario.actuation, mode=mode,
                torque_limit_nm=scenario.torque_limit_nm,
                diagnostics=plant_side_diagnostics(self.drives) if mode == "lockstep" else None,
                events=self.drives.events,
                bus_name=str(self.spec))
            self.drive_thread = DriveThread(self.drives, self._buses[-1])
            self.drive_thread.start()
        except BaseException:
            self.close()
            raise

    def open_peer(self):
        """Another bus on this setup's channel (tests: to listen or inject); the caller shuts it down."""
        return LockstepBus(self.spec.channel) if self.synchronous else open_bus(self.spec)

    def _open(self, spec: BusSpec, **kwargs):
        bus = LockstepBus(spec.channel) if self.synchronous else open_bus(spec, **kwargs)
        self._buses.append(bus)
        return bus

    def close(self) -> None:
        try:
            if self.master is not None:
                self.master.close()
        finally:
            if self.drive_thread is not None:
                self.drive_thread.stop()
            if self.drives is not None:
                self.drives.close()
            for bus in self._buses:
                bus.shutdown()
            if self.recorder is not None:
                self.recorder.close()
            if self._owns_plant:
                self.plant.close()

    def __enter__(self) -> "InProcessBus":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@contextmanager
def virtual_bus_hardware(scenario: Scenario, drive_config: DriveConfig | str | Path | None = None,
                         mode: Mode = "lockstep", can_log: str | Path | None = None) -> Iterator[BusMaster]:
    """The bus master as a HardwareInterface, the virtual drives running around the plant FMU."""
    with InProcessBus(scenario, drive_config, mode, can_log) as setup:
        yield setup.master
