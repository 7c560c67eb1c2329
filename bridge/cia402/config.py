"""The CiA 402 part of a drive file: the EDS, the watchdog timings, and per joint its node id and
the scaling to counts, velocity units and per-mille torque (direction, gear ratio, rated and max
torque). Errors are SpecErrors naming the key (bridge.drive_config adds the file)."""

from __future__ import annotations

import contextlib
import functools
import io
import locale
import logging
import pickle
import stat
import struct
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Annotated, Any, Literal

from msgspec import Meta

from bridge.drive_config import DriveConfig, NodeIdsPerBus
from core.spec import SpecError, SpecReader

CONFIG_KEYS = ("eds", "timing", "pdo")
INT16_MAX = 32767
UINT32_MAX = 0xFFFFFFFF


def _bounded(kind: type, ge: float, le: float, unit: str, text: str) -> Any:
    return Annotated[kind, Meta(ge=ge, le=le, description=text, extra={"unit": unit})]


@dataclass(frozen=True)
class JointDrive:
    """One [[joints]] entry of a CiA 402 drive file; its fields' types and bounds are the file's."""

    name: Annotated[str, Meta(description="the joint's name, distinct")]
    node_id: _bounded(int, 1, 127, "", "CANopen node id")
    counts_per_rad: _bounded(float, 1e-3, 1e12, "counts/rad",
                             "position actual 0x6064 per joint rad (encoder counts per rev x gear / 2 pi)")
    velocity_units_per_rad_s: _bounded(float, 1e-3, 1e12, "units/(rad/s)", "velocity actual 0x606C per joint rad/s")
    gear_ratio: _bounded(float, 1e-3, 1e4, "", "motor turns per joint turn; joint torque = motor torque x gear ratio")
    rated_torque_mnm: _bounded(int, 1, UINT32_MAX, "mN m", "0x6076 (UNSIGNED32), motor side")
    max_torque_permille: _bounded(int, 1, INT16_MAX, "per mille",
                                  "0x6072, of rated torque (a target torque 0x6071 is INTEGER16)")
    direction: Annotated[Literal[1, -1], Meta(description="+1, or -1 when the drive counts against the joint's "
                                                          "positive sense")] = 1
    # what the master accepts from the drive's TPDOs (bridge.cia402.plausibility); a value outside
    # stops the run. The defaults are far from anything the paper's runs reach (|q| <= 2.2 rad,
    # |qdot| <= 2.2 rad/s, a position step off velocity x period by <= 0.16 rad with its noise)
    position_min_rad: _bounded(float, -1e6, 1e6, "rad", "master: a position actual below this stops the run") = -6.283185307179586
    position_max_rad: _bounded(float, -1e6, 1e6, "rad", "master: a position actual above this stops the run") = 6.283185307179586
    max_velocity_rad_s: _bounded(float, 1e-6, 1e6, "rad/s", "master: a velocity actual beyond +- this stops the run") = 50.0
    position_jump_margin_rad: _bounded(float, 1e-9, 1e6, "rad", "master: a position step off the mean velocity "
                                       "x period by more than this stops the run") = 1.0

    @property
    def rated_joint_torque_nm(self) -> float:
        return self.rated_torque_mnm / 1000.0 * self.gear_ratio


@dataclass(frozen=True)
class Timing:
    """The [timing] table: watchdogs and time-outs, each at least 1 and at most a minute (or 1000 periods)."""

    heartbeat_producer_ms: _bounded(int, 1, 60_000, "ms", "0x1017 (UNSIGNED16) written to each drive")
    heartbeat_timeout_ms: _bounded(int, 1, 60_000, "ms", "master: a drive's last heartbeat older than this = lost")
    tpdo_timeout_ms: _bounded(int, 1, 60_000, "ms", "master, lockstep: all TPDOs of a SYNC within this wall-clock time")
    tpdo_missing_periods: _bounded(int, 1, 1000, "periods", "master, real time: a joint's TPDOs absent this many periods")
    sync_missing_periods: _bounded(int, 1, 1000, "periods", "drive, real time: no SYNC for this many periods -> fault")
    lockstep_sync_timeout_ms: _bounded(int, 1, 60_000, "ms", "drive, lockstep: no SYNC for this long (wall clock) -> fault")
    rpdo_missing_periods: _bounded(int, 1, 1000, "periods", "drive: this many SYNCs in a row without its RPDO -> fault")
    sdo_timeout_ms: _bounded(int, 1, 60_000, "ms", "master: one SDO response")


STATUS_SYNC, STATUS_ON_CHANGE = "sync", "on_change"
INHIBIT_UNIT_MS = 0.1  # CiA 301: the inhibit time 0x18xx:03 counts 100 us


@dataclass(frozen=True)
class PdoMapping:
    """The [pdo] table (optional): how the statusword travels. "sync": TPDO2 = statusword + torque
    actual on every SYNC (transmission type 1), as TPDO1. "on_change": TPDO2 = the statusword alone,
    event-driven (CiA 301 transmission type 255): sent when it changes, no sooner than the inhibit
    time after the one before, and again after the event timer without change (its liveness: the
    master stops the run when none came for three event timers, bridge.cia402.event_status)."""

    status: Annotated[Literal["sync", "on_change"], Meta(description="TPDO2 (statusword): on every SYNC with the "
                                                         "torque actual, or event-driven alone")] = STATUS_SYNC
    status_inhibit_ms: _bounded(float, 0.0, 1000.0, "ms", "on_change, required: 0x1801:03 inhibit time, the "
                                "least time between two status TPDOs (a multiple of 0.1 ms)") | None = None
    status_event_timer_ms: _bounded(int, 1, 60_000, "ms", "on_change, required: 0x1801:05 event timer, the status "
                                    "TPDO again after this without change (its liveness: none for 3 of these "
                                    "stops the run); above the inhibit time") | None = None

    @property
    def on_change(self) -> bool:
        return self.status == STATUS_ON_CHANGE

    @property
    def inhibit_100us(self) -> int:
        """0x1801:03 as written to the drive (UNSIGNED16, 100 us)."""
        return round((self.status_inhibit_ms or 0.0) / INHIBIT_UNIT_MS)


@dataclass(frozen=True)
class Cia402Config(DriveConfig):
    eds_path: Path
    timing: Timing
    pdo: PdoMapping = PdoMapping()

    @property
    def node_ids(self) -> tuple[int, ...]:
        return tuple(j.node_id for j in self.joints)


def read_config(common: dict, root: SpecReader, joint_entries: Sequence[tuple[str, SpecReader]]) -> Cia402Config:
    path: Path = common["path"]
    eds_path = (path.parent / root.string("eds")).resolve()
    joints = _joints(joint_entries, NodeIdsPerBus(common))
    check_eds(eds_path, joints[0].node_id if joints else 1)
    pdo = _pdo(root.table("pdo")) if root.has("pdo") else PdoMapping()
    if pdo.on_change:
        check_eds_event_status(eds_path, joints[0].node_id if joints else 1)
    return Cia402Config(**common, joints=joints, eds_path=eds_path, timing=_timing(root.table("timing")), pdo=pdo)


MAX_EDS_BYTES = 16 * 2**20  # an EDS is text of some 10 kB
DEVICE_TYPE = 0x1000  # CiA 301: the start-up reads it first (402 in its low word)


@contextlib.contextmanager
def _canopen_warnings():
    """What canopen's loggers warn of meanwhile (a list of messages), kept from stderr."""
    messages: list[str] = []
    handler = logging.Handler(logging.WARNING)
    handler.emit = lambda record: messages.append(record.getMessage())
    logger = logging.getLogger("canopen")
    propagate, logger.propagate = logger.propagate, False
    logger.addHandler(handler)
    try:
        yield messages
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate


def object_dictionary(eds_path: Path, node_id: int):
    """A canopen ObjectDictionary of the EDS for node node_id, of the caller's own (a node may change
    it): each content of the file is parsed once per node id, and each call unpickles that parse
    (some 0.2 ms, a parse some 4 ms: a bus run needs the EDS of each node for its check, the master
    and the virtual drives)."""
    return pickle.loads(_parsed_eds(eds_path, node_id)[0])


def _parsed_eds(eds_path: Path, node_id: int) -> tuple[bytes, tuple[str, ...]]:
    """(the pickled ObjectDictionary, what canopen warned of while parsing); canopen's exceptions pass.
    Keyed by the file's bytes, not its modification time (a file rewritten within the clock's tick
    keeps its time)."""
    return _parse_eds(str(eds_path), Path(eds_path).read_bytes(), node_id)


@functools.lru_cache(maxsize=16)
def _parse_eds(eds_path: str, content: bytes, node_id: int) -> tuple[bytes, tuple[str, ...]]:
    import canopen

    # as canopen's open(eds_path) would read it: the locale's encoding, universal newlines
    source = io.StringIO(content.decode(locale.getpreferredencoding(False)), newline=None)
    source.name = eds_path  # canopen tells the format by the name's suffix
    with _canopen_warnings() as warnings:
        od = canopen.import_od(source, node_id)
    return pickle.dumps(od), tuple(warnings)


def check_eds(eds_path: Path, node_id: int) -> None:
    """The EDS is a regular file canopen reads, with every object the master configures and the PDOs
    carry (profile), those of a PDO of a type a frame can pack; else SpecError on `eds`, naming the EDS.
    Checked when the drive file is read, so that no start-up meets a broken object dictionary."""
    from canopen.objectdictionary import ODVariable

    from bridge.cia402 import profile

    try:
        info = eds_path.stat()
    except FileNotFoundError:
        raise SpecError("eds", f"no such file: {eds_path}") from None
    except OSError as error:
        raise SpecError("eds", f"{eds_path}: cannot be read: {error.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        raise SpecError("eds", f"{eds_path}: is not a regular file (a folder, FIFO or device)")
    if info.st_size > MAX_EDS_BYTES:
        raise SpecError("eds", f"{eds_path}: is {info.st_size} bytes, more than an EDS may be ({MAX_EDS_BYTES})")
    try:
        pickled, warnings = _parsed_eds(eds_path, node_id)
    except Exception as error:  # canopen's parser raises what configparser, int() and its own checks raise
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise SpecError("eds", f"{eds_path}: not a readable EDS ({type(error).__name__}: {first})") from None
    od = pickle.loads(pickled)
    if warnings:  # e.g. no [DeviceInfo]: the file is no EDS, though canopen reads on
        raise SpecError("eds", f"{eds_path}: not a valid EDS ({warnings[0]})")
    pdo_objects = {index for layout in (profile.TPDO_LAYOUT, profile.RPDO_LAYOUT) for objects in layout.values()
                   for index in objects}
    pdo_records = {base + number - 1 for layout, bases in ((profile.TPDO_LAYOUT, (0x1800, 0x1A00)),
                                                           (profile.RPDO_LAYOUT, (0x1400, 0x1600)))
                   for number in layout for base in bases}
    needed = {DEVICE_TYPE, profile.CYCLE_PERIOD, profile.HEARTBEAT_PRODUCER, profile.CONTROLWORD,
              profile.STATUSWORD, profile.MODES_OF_OPERATION, profile.MODES_OF_OPERATION_DISPLAY,
              profile.MAX_TORQUE, profile.RATED_TORQUE} | pdo_objects | pdo_records
    missing = sorted(index for index in needed if index not in od)
    if missing:
        raise SpecError("eds", f"{eds_path}: has no object {', '.join(f'0x{i:04X}' for i in missing)} "
                               "(a CiA 402 drive in CST needs them)")
    for index in sorted(pdo_objects):
        variable = od[index]
        code = ODVariable.STRUCT_TYPES.get(getattr(variable, "data_type", None))
        if not isinstance(variable, ODVariable) or not isinstance(code, struct.Struct):
            raise SpecError("eds", f"{eds_path}: object 0x{index:04X} is not a plain number a PDO can carry")


def check_eds_event_status(eds_path: Path, node_id: int) -> None:
    """status = "on_change" needs the status TPDO's inhibit time and event timer (0x1801:03, :05)
    writable in the EDS: canopen's PdoMap.save() skips an entry it cannot write, and the drive would
    then send its statusword by its own timing (or never). Else SpecError on pdo.status."""
    from canopen.objectdictionary import ODRecord

    from bridge.cia402 import profile

    record = profile.TPDO_COMMUNICATION + profile.STATUS_TPDO - 1
    communication = object_dictionary(eds_path, node_id).get(record)  # check_eds found it there
    for subindex, name in ((profile.COM_INHIBIT_TIME, "inhibit time"), (profile.COM_EVENT_TIMER, "event timer")):
        entry = communication.get(subindex) if isinstance(communication, ODRecord) else None
        if entry is None or not entry.writable:
            raise SpecError("pdo.status", f"on_change needs 0x{record:04X}:{subindex:02X} ({name}) writable, "
                                          f"which the EDS {eds_path} does not declare")


def _pdo(spec: SpecReader) -> PdoMapping:
    pdo = spec.convert(PdoMapping)
    given = [name for name in ("status_inhibit_ms", "status_event_timer_ms") if getattr(pdo, name) is not None]
    if not pdo.on_change:
        if given:
            raise SpecError(f"pdo.{given[0]}", f'only with status = "{STATUS_ON_CHANGE}"')
        return pdo
    for name in ("status_inhibit_ms", "status_event_timer_ms"):
        if getattr(pdo, name) is None:
            raise SpecError(f"pdo.{name}", f'missing: status = "{STATUS_ON_CHANGE}" needs it'
                            + (" (the event timer is the status TPDO's liveness)" if "timer" in name else ""))
    if abs(pdo.status_inhibit_ms / INHIBIT_UNIT_MS - pdo.inhibit_100us) > 1e-6:
        raise SpecError("pdo.status_inhibit_ms", f"must be a multiple of 0.1 ms (0x1801:03 counts 100 us), "
                                                 f"got {pdo.status_inhibit_ms:g}")
    if pdo.status_event_timer_ms <= pdo.status_inhibit_ms:
        raise SpecError("pdo.status_event_timer_ms", f"must exceed status_inhibit_ms ({pdo.status_inhibit_ms:g}), "
                                                     f"got {pdo.status_event_timer_ms}")
    return pdo


def _timing(spec: SpecReader) -> Timing:
    timing = spec.convert(Timing)
    if timing.heartbeat_producer_ms > 0xFFFF:
        raise SpecError("timing.heartbeat_producer_ms", "must fit 0x1017 (UNSIGNED16, <= 65535)")
    if timing.heartbeat_timeout_ms <= timing.heartbeat_producer_ms:
        raise SpecError("timing.heartbeat_timeout_ms",
                        f"must exceed heartbeat_producer_ms ({timing.heartbeat_producer_ms}), "
                        f"got {timing.heartbeat_timeout_ms}")
    return timing


def _joints(entries: Sequence[tuple[str, SpecReader]], node_ids: NodeIdsPerBus) -> tuple[JointDrive, ...]:
    joints = []
    for name, entry in entries:
        joint = entry.convert(JointDrive, name=name)
        node_ids.add(f"{entry.key}.node_id", len(joints), name, joint.node_id)
        if joint.position_min_rad >= joint.position_max_rad:
            raise SpecError(f"{entry.key}.position_max_rad", f"must exceed position_min_rad ({joint.position_min_rad}), "
                                                            f"got {joint.position_max_rad}")
        joints.append(joint)
    return tuple(joints)


JOINT_KEYS = tuple(f.name for f in fields(JointDrive) if f.name != "name")
