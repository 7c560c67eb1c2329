"""Master and virtual drives in one process over python-can's `virtual` bus (drives in a thread):
the embedded default `sofntsm run --bus virtual` uses, and what the tests and benchmarks drive."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from bridge.bus import BusSpec, open_bus
from bridge.canlog import CanLogRecorder
from bridge.drive import VirtualDrives
from bridge.drive_config import DriveConfig, load_drive_config
from bridge.master import Cia402Master
from bridge.timing import Mode
from plant_fmu.plant import PlantFmu
from core.plant_setup import configure_plant
from core.scenario import Scenario


def resolve_drive_config(drive_config: DriveConfig | str | Path | None, n_joints: int) -> DriveConfig:
    config = drive_config if isinstance(drive_config, DriveConfig) else load_drive_config(drive_config)
    config.check_joint_count(n_joints)
    return config


class InProcessBus:
    """The virtual drives (thread) and the master on one bus, by default a `virtual` channel of their
    own (spec: another bus both can share from one process, e.g. udp_multicast in a namespace).

    .master is the HardwareInterface; .drives the plant side (for tests: its counters, states).
    can_log: a candump .log file of every frame. diagnostics (lockstep only): the trace gets the
    plant's true state from the drives, as the direct loop gives it. inline (lockstep; default
    there): in the cyclic phase the master's thread runs the drives between its sends and its
    receives (bridge.drive.VirtualDrives.pump); False keeps them in their thread throughout.
    wrap_drive_bus / wrap_master_bus (tests): a function of the opened bus returning the bus to use."""

    def __init__(self, scenario: Scenario, drive_config: DriveConfig | str | Path | None = None,
                 mode: Mode = "lockstep", can_log: str | Path | None = None, plant: PlantFmu | None = None,
                 spec: BusSpec | None = None, inline: bool | None = None, wrap_drive_bus=None, wrap_master_bus=None):
        self.config = resolve_drive_config(drive_config, scenario.n_joints)
        self.spec = spec or BusSpec("virtual", f"sofntsm-{uuid.uuid4().hex}")
        if inline is None:  # inline needs a bus that delivers at send time: `virtual`
            inline = mode == "lockstep" and self.spec.interface == "virtual"
        self._owns_plant = plant is None
        self.plant = plant or PlantFmu()
        self.recorder = self.drives = self.master = None
        self._buses = []
        try:
            configure_plant(self.plant, scenario)  # the plant's joint count against the scenario's too
            self.recorder = CanLogRecorder(self.spec, can_log) if can_log else None
            # real time: the master sees its own (periodic) SYNCs, the time base of its periods; its bus
            # is opened first so that `virtual` queues the SYNC for it before it does for the drives
            self.master_bus = self._open(
                self.spec, receive_own_messages=mode == "realtime" and self.spec.interface == "virtual")
            self.drive_bus = self._open(self.spec)
            if wrap_master_bus is not None:  # tests: a bus that loses or alters frames
                self.master_bus = wrap_master_bus(self.master_bus)
            if wrap_drive_bus is not None:
                self.drive_bus = wrap_drive_bus(self.drive_bus)
            self.drives = VirtualDrives(self.drive_bus, self.plant, self.config, scenario.measurement(), mode)
            self.master = Cia402Master(self.master_bus, self.config, scenario.period_s, scenario.actuation, mode,
                                       torque_limit_nm=scenario.torque_limit_nm,
                                       diagnostics=self.drives.diagnostics if mode == "lockstep" else None,
                                       events=self.drives.events,
                                       bus_name=str(self.spec),
                                       inline_drives=self.drives if inline else None)
            self.drives.start_thread()
        except BaseException:
            self.close()
            raise

    def _open(self, spec: BusSpec, **kwargs):
        bus = open_bus(spec, **kwargs)
        self._buses.append(bus)
        return bus

    def close(self) -> None:
        try:
            if self.master is not None:
                self.master.close()
        finally:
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
                         mode: Mode = "lockstep", can_log: str | Path | None = None) -> Iterator[Cia402Master]:
    """The bus master as a HardwareInterface, the virtual drives running around the plant FMU."""
    with InProcessBus(scenario, drive_config, mode, can_log) as setup:
        yield setup.master
