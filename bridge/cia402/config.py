"""The CiA 402 part of a drive file: the EDS, the watchdog timings, and per joint its node id and
the scaling to counts, velocity units and per-mille torque (direction, gear ratio, rated and max
torque). Errors are SpecErrors naming the key (bridge.drive_config adds the file)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from bridge.drive_config import DriveConfig
from core.spec import SpecError, SpecReader

CONFIG_KEYS = ("eds", "timing")
JOINT_KEYS = ("node_id", "counts_per_rad", "velocity_units_per_rad_s", "direction", "gear_ratio",
              "rated_torque_mnm", "max_torque_permille")
TIMING_KEYS = ("heartbeat_producer_ms", "heartbeat_timeout_ms", "tpdo_timeout_ms", "tpdo_missing_periods",
               "sync_missing_periods", "lockstep_sync_timeout_ms", "rpdo_missing_periods", "sdo_timeout_ms")
INT16_MAX = 32767
UINT32_MAX = 0xFFFFFFFF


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
class Cia402Config(DriveConfig):
    eds_path: Path
    timing: Timing

    @property
    def node_ids(self) -> tuple[int, ...]:
        return tuple(j.node_id for j in self.joints)


def read_config(common: dict, root: SpecReader, joint_entries: Sequence[tuple[str, SpecReader]]) -> Cia402Config:
    path: Path = common["path"]
    eds_path = (path.parent / root.string("eds")).resolve()
    if not eds_path.is_file():
        raise SpecError("eds", f"no such file: {eds_path}")
    return Cia402Config(**common, joints=_joints(joint_entries), eds_path=eds_path, timing=_timing(root.table("timing")))


def _timing(spec: SpecReader) -> Timing:
    spec.allow_keys(*TIMING_KEYS)
    values = {}
    for name in TIMING_KEYS:
        value = spec.integer(name)
        if value < 1:
            raise SpecError(f"timing.{name}", f"must be >= 1, got {value}")
        values[name] = value
    if values["heartbeat_producer_ms"] > 0xFFFF:
        raise SpecError("timing.heartbeat_producer_ms", "must fit 0x1017 (UNSIGNED16, <= 65535)")
    if values["heartbeat_timeout_ms"] <= values["heartbeat_producer_ms"]:
        raise SpecError("timing.heartbeat_timeout_ms",
                        f"must exceed heartbeat_producer_ms ({values['heartbeat_producer_ms']}), "
                        f"got {values['heartbeat_timeout_ms']}")
    return Timing(**values)


def _joints(entries: Sequence[tuple[str, SpecReader]]) -> tuple[JointDrive, ...]:
    joints = []
    seen: dict[int, str] = {}
    for name, entry in entries:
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
    return tuple(joints)
