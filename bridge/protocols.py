"""Drive protocols as plug-ins: one registry from the drive file's `protocol = "NAME"` to a package.

A protocol is a module (usually a package, e.g. bridge/cia402/) holding a `PROTOCOL` object that
implements DriveProtocol below: it reads its part of the drive file, quantizes (its codec), makes
the bus master (the controller side's HardwareInterface) and the virtual drives around a PlantFmu
(the plant side), says which frames one cycle puts on the bus (for the load check) and describes
them as a DBC. The generic bridge (bus, timing, busload, wire, canlog, inprocess, drive_config)
knows no protocol: adding one is a folder and one `register()` (or one line in _BUILT_IN).

Modules are imported when their protocol is first asked for, so that naming a protocol costs
nothing until a bus is used (the CLI imports this module on every start)."""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    import can
    from cantools.database.can import Database

    from bridge.busload import CycleFrame
    from bridge.drive_config import DriveConfig
    from bridge.timing import CycleTimes, Mode
    from core.hardware import WireCodec
    from core.measurement import MeasurementStage
    from core.spec import SpecReader
    from plant_fmu.plant import PlantFmu

# protocol name -> module path (holding PROTOCOL)
_BUILT_IN = {"cia402": "bridge.cia402", "mit": "bridge.mit", "odrive": "bridge.odrive"}
_registry: dict[str, str] = dict(_BUILT_IN)


class DriveSetupError(RuntimeError):
    """Bringing the drives up failed; the message names the joint, its node and the problem."""


class UnknownProtocolError(LookupError):
    """A protocol name no module is registered for."""


class BusMaster(Protocol):
    """The controller side over one bus: a core.hardware.HardwareInterface (n_joints, start, read,
    write, applied, diagnostics, events, stop) that also reports its bus traffic. Its start(t0) is
    two phases, which a composition of buses (bridge.multibus) calls apart: start_up(t0), then
    start_cyclic(epoch) (CyclicStart below holds the order)."""

    times: CycleTimes  # real time: the wall-clock times of each period (bridge.timing)

    def start_up(self, t0: float) -> None:
        """The drives found, configured and enabled; no clock of the cyclic exchange started."""

    def start_cyclic(self, epoch: float) -> None:
        """The cyclic exchange from epoch (time.monotonic() s, begin_cyclic's) on: real time, its
        clock (a SYNC task, a wall-clock schedule) started now, its periods counted from epoch."""

    def report(self) -> dict:
        """Bus load, ignored frames and timing of the run so far (formatted by sofntsm.bus_report)."""

    def close(self) -> None:
        """stop(), then end the session with the drives."""


def begin_cyclic(mode: str) -> float:
    """The step between the start-up and the cyclic exchange, once for all buses: the garbage
    collector frozen (bridge.timing.freeze_collector; in real time after a full collection, which
    takes as long as the heap is big: 650-800 ms in a process that ran the whole test suite, time no
    drive is to answer for; lockstep: no pause), then the epoch the cyclic exchange starts at
    (time.monotonic()), for every master's clocks to start from."""
    from bridge.timing import freeze_collector

    freeze_collector(collect=mode == "realtime")
    return time.monotonic()


class CyclicStart:
    """One bus's start in its two phases, in one place so that no protocol gets their order wrong:
    start_up(t0) (the protocol's), begin_cyclic, start_cyclic(epoch) (the protocol's)."""

    mode: str  # "lockstep" | "realtime"

    def start(self, t0: float) -> None:
        self.start_up(t0)
        self.start_cyclic(begin_cyclic(self.mode))


class PlantSideViews:
    """A bus master's diagnostics() and events(): the plant side's (the callables a master was given
    where the virtual drives run in this process, as `_diagnostics` and `_events`), empty with real drives."""

    _diagnostics: Callable[[], dict] | None = None
    _events: Callable[[], list] | None = None

    def diagnostics(self) -> dict:
        return self._diagnostics() if self._diagnostics is not None else {}

    @property
    def diagnostics_layout(self) -> Callable[[], dict] | None:
        """The run loop's flat-row path (core.loop), where the plant side offers one (diagnostics as
        plant_side_diagnostics gives them): diagnostics()' names and shapes. None: the loop flattens
        diagnostics() instead."""
        return getattr(self._diagnostics, "layout", None)

    @property
    def diagnostics_row(self) -> Callable[[], list] | None:
        """diagnostics()' values, flat, in diagnostics_layout()'s order; None where that is None."""
        return getattr(self._diagnostics, "row", None)

    def events(self) -> list:
        return self._events() if self._events is not None else []


class _RowDiagnostics:
    """Virtual drives' diagnostics() as a callable, with their diagnostics_layout() and diagnostics_row()."""

    def __init__(self, drives: VirtualDrives):
        self._diagnostics, self.layout, self.row = drives.diagnostics, drives.diagnostics_layout, drives.diagnostics_row

    def __call__(self) -> dict:
        return self._diagnostics()


def plant_side_diagnostics(drives: VirtualDrives) -> Callable[[], dict]:
    """What a master takes as diagnostics from virtual drives in this process: their diagnostics(),
    with the run loop's flat-row path where they offer it (diagnostics_layout, diagnostics_row)."""
    return _RowDiagnostics(drives) if hasattr(drives, "diagnostics_row") else drives.diagnostics


class VirtualDrives(Protocol):
    """The plant side: virtual drives of all joints around one PlantFmu, on one bus."""

    report: object  # what the drives counted (frames, faults, ...), as the protocol defines it
    all_released: bool  # the master has opened and ended its session

    def boot(self) -> None:
        """Power-on: whatever the drives send before a master talks to them."""

    def poll(self, timeout_s: float) -> bool:
        """Handle at most one frame from the bus, waiting up to timeout_s; run the watchdogs. True if
        a frame from another node (a master) came, not one of the drives' own frames echoed back."""

    def handle(self, msg: can.Message) -> None:
        """Handle one frame (a synchronous bus calls this in the sender's thread)."""

    def check_watchdogs(self) -> None:
        """The time-outs that fire without a frame (e.g. a SYNC gone missing)."""

    def diagnostics(self) -> dict:
        """The plant's true state at the last sampling instant (DirectHardware.diagnostics' keys).
        Optional beside it, the run loop's cheaper form: diagnostics_layout() and diagnostics_row(),
        as DirectHardware has them (plant_side_diagnostics hands them to the master)."""

    def events(self) -> list:
        """The plant's events (core.events.Event) since the last call."""

    def close(self) -> None: ...


class DriveProtocol(Protocol):
    name: str
    config_keys: tuple[str, ...]  # top-level drive-file keys of the protocol's own part
    joint_keys: tuple[str, ...]  # keys of a [[joints]] entry besides `name`
    file_records: tuple[tuple[str, type], ...]  # (table, typed record) of its part, for docs/file_reference.md

    def read_config(self, common: dict, root: SpecReader, joints: Sequence[tuple[str, SpecReader]]) -> DriveConfig:
        """The drive file's protocol part (SpecError naming the key): a DriveConfig (or subclass) with
        the generic fields `common` holds and the protocol's own."""

    def codec(self, config: DriveConfig, torque_limit_nm: Sequence[float] = ()) -> WireCodec:
        """The quantization the bus applies, for the direct loop to apply the same."""

    def master(self, bus: can.BusABC, config: DriveConfig, period_s: float, *, actuation: str, mode: Mode,
               torque_limit_nm: Sequence[float] = (), diagnostics: Callable[[], dict] | None = None,
               events: Callable[[], list] | None = None, startup_timeout_s: float = 10.0,
               bus_name: str = "") -> BusMaster:
        """diagnostics, events: the plant side's, where it is in this process (the virtual drives);
        None with real drives."""

    def virtual_drives(self, bus: can.BusABC, plant: PlantFmu, config: DriveConfig, measurement: MeasurementStage,
                       mode: Mode) -> VirtualDrives: ...

    def cycle_frame_lengths(self, config: DriveConfig) -> list[CycleFrame]:
        """Each frame one control period puts on the bus: its data bytes, or an event-driven frame
        (bridge.busload.EventFrame) at its worst-case rate."""

    def database(self, config: DriveConfig) -> Database:
        """A cantools database of the setup's frames (python -m bridge.dbc writes it as a DBC)."""


def register(name: str, module_path: str) -> None:
    """Make `protocol = "name"` in a drive file select module_path's PROTOCOL (imported on first use)."""
    _registry[name] = module_path


def names() -> list[str]:
    return sorted(_registry)


def get(name: str) -> DriveProtocol:
    try:
        module_path = _registry[name]
    except KeyError:
        raise UnknownProtocolError(f"unknown drive protocol {name!r} (known: {', '.join(names())})") from None
    protocol = importlib.import_module(module_path).PROTOCOL
    if protocol.name != name:
        raise UnknownProtocolError(f"module {module_path} holds protocol {protocol.name!r}, registered as {name!r}")
    return protocol


def for_config(config: DriveConfig) -> DriveProtocol:
    return get(config.protocol)
