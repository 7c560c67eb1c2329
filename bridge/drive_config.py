"""Drive configuration files (TOML): what is drive-specific about one setup.

Node id per joint, the scaling to counts, velocity units and per-mille torque, direction, gear
ratio, rated and max torque, the bitrate, and the timeouts of the watchdogs on both sides. Pointing
a scenario at other drives is a change of this file, not of code. Every problem is one
DriveConfigError naming the file, the key and the problem."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from core.spec import InputFileError, SpecError, SpecReader, read_toml

DEFAULT_DRIVE_CONFIG = Path(__file__).parent / "drives" / "virtual_two_link.toml"
TOP_LEVEL_KEYS = ("description", "eds", "bus", "timing", "joints")
INT16_MAX = 32767
UINT32_MAX = 0xFFFFFFFF
STANDARD_BITRATES = (10_000, 20_000, 50_000, 125_000, 250_000, 500_000, 800_000, 1_000_000)


class DriveConfigError(InputFileError):
    """A drive configuration that cannot be used: file, key and problem, on one line."""


@dataclass(frozen=True)
class JointDrive:
    name: str
    node_id: int  # CANopen node id, 1..127
    counts_per_rad: float  # position actual 0x6064 per joint rad (encoder counts per rev x gear / 2 pi)
    velocity_units_per_rad_s: float  # velocity actual 0x606C per joint rad/s
    direction: int  # +1, or -1 when the drive counts against the joint's positive sense
    gear_ratio: float  # motor turns per joint turn; joint torque = motor torque x gear ratio
    rated_torque_mnm: int  # 0x6076, motor side, mN m
    max_torque_permille: int  # 0x6072, per mille of rated torque

    @property
    def rated_joint_torque_nm(self) -> float:
        return self.rated_torque_mnm / 1000.0 * self.gear_ratio


@dataclass(frozen=True)
class Timing:
    heartbeat_producer_ms: int  # 0x1017 written to each drive
    heartbeat_timeout_ms: int  # master: a drive's last heartbeat older than this = lost
    tpdo_timeout_ms: int  # master, lockstep: all TPDOs of a SYNC within this wall-clock time
    tpdo_missing_periods: int  # master, real time: a joint's TPDOs absent this many periods
    sync_missing_periods: int  # drive, real time: no SYNC for this many periods -> fault
    lockstep_sync_timeout_ms: int  # drive, lockstep: no SYNC for this long (wall clock) -> fault
    rpdo_missing_periods: int  # drive: this many SYNCs in a row without its RPDO -> fault
    sdo_timeout_ms: int  # master: one SDO response


@dataclass(frozen=True)
class DriveConfig:
    path: Path
    description: str
    eds_path: Path
    bitrate: int  # bit/s
    max_bus_load_percent: float  # refuse a configuration whose worst-case load exceeds this
    timing: Timing
    joints: tuple[JointDrive, ...]

    @property
    def node_ids(self) -> tuple[int, ...]:
        return tuple(j.node_id for j in self.joints)

    def check_joint_count(self, n_joints: int) -> None:
        if len(self.joints) != n_joints:
            raise DriveConfigError(self.path, "joints",
                                   f"configures {len(self.joints)} drives, the plant has {n_joints} joints")


def load_drive_config(path: str | Path | None = None) -> DriveConfig:
    """Read and check a drive configuration file (the shipped virtual two-link one by default)."""
    path = Path(path) if path is not None else DEFAULT_DRIVE_CONFIG
    data = read_toml(path, DriveConfigError)
    try:
        return _build(path, data)
    except SpecError as error:
        raise DriveConfigError(path, error.key, error.message) from None


def _build(path: Path, data: dict) -> DriveConfig:
    root = SpecReader(data, "")
    root.allow_keys(*TOP_LEVEL_KEYS)
    eds_name = root.string("eds")
    eds_path = (path.parent / eds_name).resolve()
    if not eds_path.is_file():
        raise SpecError("eds", f"no such file: {eds_path}")

    bus = root.table("bus")
    bus.allow_keys("bitrate", "max_load_percent")
    bitrate = bus.integer("bitrate")
    if bitrate not in STANDARD_BITRATES:
        raise SpecError("bus.bitrate", f"{bitrate} is not a CAN bitrate (one of {', '.join(map(str, STANDARD_BITRATES))})")
    max_load = bus.number("max_load_percent", 100.0, positive=True)
    if max_load > 100:
        raise SpecError("bus.max_load_percent", f"must be <= 100, got {max_load}")

    timing_spec = root.table("timing")
    names = ("heartbeat_producer_ms", "heartbeat_timeout_ms", "tpdo_timeout_ms", "tpdo_missing_periods",
             "sync_missing_periods", "lockstep_sync_timeout_ms", "rpdo_missing_periods", "sdo_timeout_ms")
    timing_spec.allow_keys(*names)
    values = {}
    for name in names:
        value = timing_spec.integer(name)
        if value < 1:
            raise SpecError(f"timing.{name}", f"must be >= 1, got {value}")
        values[name] = value
    if values["heartbeat_producer_ms"] > 0xFFFF:
        raise SpecError("timing.heartbeat_producer_ms", "must fit 0x1017 (UNSIGNED16, <= 65535)")
    if values["heartbeat_timeout_ms"] <= values["heartbeat_producer_ms"]:
        raise SpecError("timing.heartbeat_timeout_ms",
                        f"must exceed heartbeat_producer_ms ({values['heartbeat_producer_ms']}), "
                        f"got {values['heartbeat_timeout_ms']}")
    timing = Timing(**values)

    joints = []
    seen: dict[int, str] = {}
    for entry in root.tables("joints"):
        entry.allow_keys("name", "node_id", "counts_per_rad", "velocity_units_per_rad_s", "direction", "gear_ratio",
                         "rated_torque_mnm", "max_torque_permille")
        name = entry.string("name", f"joint{len(joints) + 1}")
        node_id = entry.integer("node_id")
        if not 1 <= node_id <= 127:
            raise SpecError(f"{entry.key}.node_id", f"must be 1..127, got {node_id}")
        if node_id in seen:
            raise SpecError(f"{entry.key}.node_id", f"node id {node_id} is already joint {seen[node_id]!r}")
        seen[node_id] = name
        direction = entry.integer("direction", 1)
        if direction not in (1, -1):
            raise SpecError(f"{entry.key}.direction", f"must be 1 or -1, got {direction}")
        rated = entry.integer("rated_torque_mnm")
        if not 1 <= rated <= UINT32_MAX:
            raise SpecError(f"{entry.key}.rated_torque_mnm", f"must be 1..{UINT32_MAX} (0x6076, UNSIGNED32), got {rated}")
        max_torque = entry.integer("max_torque_permille")
        if not 1 <= max_torque <= INT16_MAX:
            raise SpecError(f"{entry.key}.max_torque_permille",
                            f"must be 1..{INT16_MAX} (a target torque 0x6071 is INTEGER16), got {max_torque}")
        joints.append(JointDrive(
            name=name, node_id=node_id,
            counts_per_rad=entry.number("counts_per_rad", positive=True),
            velocity_units_per_rad_s=entry.number("velocity_units_per_rad_s", positive=True),
            direction=direction,
            gear_ratio=entry.number("gear_ratio", positive=True),
            rated_torque_mnm=rated, max_torque_permille=max_torque))
    return DriveConfig(path=path, description=root.string("description", ""), eds_path=eds_path, bitrate=bitrate,
                       max_bus_load_percent=max_load, timing=timing, joints=tuple(joints))
