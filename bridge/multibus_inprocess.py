"""An arm on several buses in one process: per bus of the drive file's [[buses]], its virtual drives
(of its joints, around a view of the one plant FMU: bridge.shared_plant) and its master, composed
into one HardwareInterface (bridge.multibus). The multi-bus counterpart of bridge.inprocess.

Lockstep runs each bus on a synchronous bus of its own (bridge.lockstep); channels="file" (the
drive file's channels, e.g. socketcan:vcan0 and socketcan:vcan1) opens each bus with python-can and
serves its drives in a thread reading it. Real time runs each bus on python-can's `virtual` (or
its file channel), the drives in their threads: every bus's start-up first, then their SYNC tasks
(schedules) started together (bridge.multibus), the shared plant stepping once per period."""

from __future__ import annotations

import dataclasses
import re
import uuid
from pathlib import Path
from typing import TYPE_CHECKING

from bridge import protocols
from bridge.bus import BusSpec, classic_view, fd_frames, open_bus
from bridge.busload import CycleLoad, check_bus_load, cycle_load
from bridge.canlog import CanLogRecorder
from bridge.drive_config import DriveConfig, DriveConfigError
from bridge.inprocess import DriveThread, InProcessBus, resolve_drive_config
from bridge.lockstep import LockstepBus
from bridge.multibus import MultiBusMaster, joints_part
from bridge.shared_plant import DEFAULT_WAIT_S, SharedPlant
from bridge.timing import Mode
from core.hardware import plant_diagnostics, plant_events
from core.plant_setup import configure_plant
from core.scenario import Scenario

if TYPE_CHECKING:
    from bridge.in_step_sends import InStepSends
from plant_fmu.plant import PlantFmu


class MultiBusInProcess:
    """.master is the composed HardwareInterface, .buses the buses' layouts, .bus_drives each bus's
    virtual drives (tests: their counters), .shared the plant behind them.

    channels: "private" (a channel of their own per bus, named after the setup) or "file" (each bus
    on its [[buses]] channel, which then every bus must have); spec: the one bus of a [bus] file on
    this channel instead. synchronous: as InProcessBus's. can_log: a candump .log file per bus,
    FILE-BUS.log (can_log_of_bus; classic buses only)."""

    def __init__(self, scenario: Scenario, drive_config: DriveConfig | str | Path | None = None,
                 mode: Mode = "lockstep", plant: PlantFmu | None = None, channels: str = "private",
                 synchronous: bool | None = None, wait_s: float = DEFAULT_WAIT_S, spec: BusSpec | None = None,
                 can_log: str | Path | None = None):
        self.config = resolve_drive_config(drive_config, scenario.n_joints)
        self.protocol = protocols.for_config(self.config)
        if channels not in ("private", "file"):
            raise ValueError(f"channels must be 'private' or 'file', got {channels!r}")
        if spec is not None and self.config.buses:
            raise DriveConfigError(self.config.path, "buses", f"several buses, one bus spec {spec}: give each bus "
                                   "its channel in the file")
        private = channels == "private" and spec is None
        if synchronous is None:
            synchronous = mode == "lockstep" and private
        if synchronous and (mode != "lockstep" or not private):
            raise ValueError("the synchronous bus is for lockstep in one process on private channels")
        self.synchronous = synchronous
        per_bus = self.config.bus_configs()
        self.buses = [layout for layout, _ in per_bus]
        self.loads = check_bus_loads(self.config, scenario.period_s)
        if channels == "file":
            unnamed = [layout.name for layout in self.buses if not layout.channel]
            if unnamed:
                raise DriveConfigError(self.config.path, "buses", f"{', '.join(unnamed)}: no channel to open")
        tag = uuid.uuid4().hex
        self.specs = [spec] if spec is not None else [
            BusSpec.parse(layout.channel) if channels == "file" else BusSpec("virtual", f"sofntsm-{tag}-{b}")
            for b, layout in enumerate(self.buses)]
        self._owns_plant = plant is None
        self.plant = plant or scenario.plant.open()
        self.bus_drives, self.masters, self._threads, self._buses, self.recorders = [], [], [], [], []
        self.master: MultiBusMaster | None = None
        try:
            configure_plant(self.plant, scenario)
            self.shared = SharedPlant(self.plant, scenario.measurement(), [layout.joints for layout in self.buses],
                                      [layout.name for layout in self.buses], wait_s)
            in_step = in_step_sends(mode, self.specs)
            for b, ((layout, config), spec) in enumerate(zip(per_bus, self.specs)):
                if can_log:  # opened first, as bridge.inprocess opens its recorder
                    listener = LockstepBus(spec.channel) if synchronous else None
                    self.recorders.append(CanLogRecorder(spec, can_log_of_bus(Path(can_log), layout.name)
                                                         if self.config.buses else can_log, bus=listener))
                # real time on `virtual`: the master sees its own periodic SYNCs (bridge.inprocess)
                master_bus = self._open(spec, config,
                                        receive_own_messages=mode == "realtime" and spec.interface == "virtual")
                if in_step is not None:
                    master_bus = self._buses[-1] = in_step.bus(master_bus)
                drive_bus = self._open(spec, config)
                drives = self.protocol.virtual_drives(drive_bus, self.shared.view(b), config,
                                                      self.shared.measurement_view(b), mode)
                self.bus_drives.append(drives)
                self.masters.append(self.protocol.master(
                    master_bus, config, scenario.period_s, actuation=scenario.actuation, mode=mode,
                    torque_limit_nm=joints_part(scenario.torque_limit_nm, layout.joints), bus_name=layout.name))
                # a synchronous bus hands its frames to the drives as sent: FD ones as the classic frames they carry
                thread = DriveThread(_ClassicFrames(drives) if config.fd else drives,
                                     getattr(drive_bus, "wrapped", drive_bus))
                self._threads.append(thread)
                thread.start()
            # lockstep: the trace gets the plant's true state, as the direct loop gives it (bridge.inprocess)
            self.master = MultiBusMaster(self.masters, [layout.joints for layout in self.buses],
                                         [layout.name for layout in self.buses],
                                         diagnostics=self._diagnostics if mode == "lockstep" else None,
                                         events=lambda: plant_events(self.shared.take_messages()),
                                         on_safe_stop=self.shared.fail)
        except BaseException:
            self.close()
            raise

    def _diagnostics(self) -> dict:
        state = self.shared.state
        return plant_diagnostics(state) if state is not None else {}

    def _open(self, spec: BusSpec, config: DriveConfig, **kwargs):
        """The bus one side uses; a CAN FD bus's frames go as FD frames (bridge.bus.fd_frames)."""
        if self.synchronous:
            bus = LockstepBus(spec.channel)
            if config.fd:
                bus = fd_frames(bus, config.data_bitrate > config.bitrate)
        else:
            bus = open_bus(spec, config.bitrate, fd=config.fd, data_bitrate=config.data_bitrate, **kwargs)
        self._buses.append(bus)
        return bus

    @property
    def drives(self) -> "BusDriveReports":
        return BusDriveReports(self)

    def close(self) -> None:
        try:
            if self.master is not None:
                self.master.close()
            else:
                for master in self.masters:
                    master.close()
        finally:
            for thread in self._threads:
                thread.stop()
            for drives in self.bus_drives:
                drives.close()
            for bus in self._buses:
                bus.shutdown()
            for recorder in self.recorders:
                recorder.close()
            if self._owns_plant:
                self.plant.close()

    def __enter__(self) -> "MultiBusInProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _ClassicFrames:
    """Virtual drives handed each frame by a synchronous bus as its classic view (bridge.bus)."""

    def __init__(self, drives):
        self._drives = drives

    def handle(self, msg) -> None:
        self._drives.handle(classic_view(msg))

    def __getattr__(self, name: str):
        return getattr(self._drives, name)


class BusDriveReports:
    """The virtual drives' reports by bus name (what sofntsm.run.add_bus_results files as "drives")."""

    def __init__(self, setup: MultiBusInProcess):
        self.report = {layout.name: _plain(drives.report) for layout, drives in zip(setup.buses, setup.bus_drives)}


def can_log_of_bus(path: Path, name: str) -> Path:
    """A [[buses]] run's CAN log of one bus: FILE-BUSNAME.log (what is not a letter, digit, - or _ as _)."""
    return path.with_name(f"{path.stem}-{re.sub(r'[^A-Za-z0-9_-]', '_', name)}{path.suffix}")


def in_step_sends(mode: Mode, specs) -> "InStepSends | None":
    """Real time on several buses whose periodic sends are python-can's threads (not socketcan's
    kernel timers): one thread sending every bus's periodic frames in step (bridge.in_step_sends)."""
    if mode != "realtime" or len(specs) < 2 or all(spec.interface == "socketcan" for spec in specs):
        return None
    from bridge.in_step_sends import InStepSends

    return InStepSends(len(specs))


def check_bus_loads(config: DriveConfig, period_s: float) -> list[CycleLoad]:
    """Each bus's cyclic load (its protocol's frames of its joints), refused per bus (BusLoadError
    naming the file and the bus's key) where it exceeds the bus's max_load_percent."""
    protocol, loads = protocols.for_config(config), []
    for b, (layout, sub) in enumerate(config.bus_configs()):
        load = cycle_load(protocol.cycle_frame_lengths(sub), period_s, sub.bitrate, fd=sub.fd,
                          data_bitrate=sub.data_bitrate)
        if config.buses:
            check_bus_load(load, layout.max_load_percent, f"{config.path}", f"buses[{b}]", layout.name)
        else:
            check_bus_load(load, layout.max_load_percent, f"{config.path}")
        loads.append(load)
    return loads


def _plain(report):
    return dataclasses.asdict(report) if dataclasses.is_dataclass(report) else report


def in_process_setup(scenario: Scenario, drive_config: DriveConfig | str | Path | None = None,
                     mode: Mode = "lockstep", can_log: str | Path | None = None, spec: BusSpec | None = None,
                     plant: PlantFmu | None = None):
    """The in-process setup the drive file asks for: InProcessBus for one classic bus, MultiBusInProcess
    for [[buses]] (on channels of their own) or one CAN FD bus (on its own channel, or spec's), around
    `plant` (the caller's, left open) or a two-link plant FMU of their own."""
    config = resolve_drive_config(drive_config, scenario.n_joints)
    if not config.buses and not config.fd:
        return InProcessBus(scenario, config, mode, can_log, plant=plant, spec=spec)
    fd = [f"buses[{b}]" for b, (_, sub) in enumerate(config.bus_configs()) if sub.fd] if config.buses else ["bus"]
    if can_log and fd:  # bridge.canlog records classic frames
        raise DriveConfigError(config.path, f"{fd[0]}.fd", "no CAN log (--can-log) of a CAN FD bus")
    return MultiBusInProcess(scenario, config, mode, plant=plant, spec=spec, can_log=can_log)
