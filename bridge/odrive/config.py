"""The ODrive part of a drive file: [timing] (the period both sides agree on, heartbeats, time-outs,
the axis watchdog) and per joint its node id, gear ratio, direction, the drive's torque limit and
the plausibility bounds of its encoder estimates. Errors are SpecErrors naming the key
(bridge.drive_config adds the file)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Annotated, Any, Literal

from msgspec import Meta

from bridge.drive_config import DriveConfig, NodeIdsPerBus
from bridge.odrive.cansimple import NODE_ID_MAX
from core.spec import SpecError, SpecReader

CONFIG_KEYS = ("timing",)


def _bounded(kind: type, ge: float, le: float, unit: str, text: str) -> Any:
    return Annotated[kind, Meta(ge=ge, le=le, description=text, extra={"unit": unit})]


@dataclass(frozen=True)
class OdriveJoint:
    """One [[joints]] entry of an ODrive drive file (one axis); its fields' types and bounds are the file's."""

    name: Annotated[str, Meta(description="the joint's name, distinct")]
    node_id: _bounded(int, 0, NODE_ID_MAX, "", "<axis>.config.can.node_id (CANSimple: 0..63)")
    gear_ratio: _bounded(float, 1e-3, 1e4, "", "motor turns per joint turn; joint torque = motor torque x gear ratio")
    torque_limit_nm: _bounded(float, 1e-3, 1e4, "N m",
                              "motor side: <axis>.config.torque_soft_min/max; the drive clamps Input_Torque to it")
    position_limit_rad: _bounded(float, 1e-3, 1e6, "rad",
                                 "joint: an encoder estimate beyond +-this is implausible (safe stop)")
    velocity_limit_rad_s: _bounded(float, 1e-3, 1e6, "rad/s",
                                   "joint: an encoder velocity beyond +-this is implausible (safe stop)")
    direction: Annotated[Literal[1, -1], Meta(description="+1, or -1 when the motor turns against the joint's "
                                                          "positive sense")] = 1


@dataclass(frozen=True)
class OdriveTiming:
    """The [timing] table."""

    period_us: _bounded(int, 1, 1_000_000, "us",
                        "the control period: CANSimple carries none, so the master refuses a scenario period "
                        "other than this and the virtual drives step the plant by it")
    heartbeat_msg_rate_ms: _bounded(int, 1, 60_000, "ms", "<axis>.config.can.heartbeat_msg_rate_ms (drive)")
    heartbeat_timeout_ms: _bounded(int, 1, 60_000, "ms", "master: a drive's last heartbeat older than this = lost")
    reply_timeout_ms: _bounded(int, 1, 60_000, "ms",
                               "master: every joint's Get_Encoder_Estimates reply within this (wall clock)")
    watchdog_timeout_ms: _bounded(int, 1, 60_000, "ms",
                                  "<axis>.config.watchdog_timeout: no frame to the axis for this long in closed "
                                  "loop -> WATCHDOG_TIMER_EXPIRED, IDLE, zero torque")
    max_position_mismatch_rad: _bounded(float, 1e-9, 1e3, "rad",
                                        "master: abs(q_k - q_k-1 - dt (v_k + v_k-1) / 2) above this = implausible "
                                        "estimate (safe stop); admit the scenario's measurement noise")


@dataclass(frozen=True)
class OdriveConfig(DriveConfig):
    timing: OdriveTiming

    @property
    def node_ids(self) -> tuple[int, ...]:
        return tuple(j.node_id for j in self.joints)

    @property
    def period_s(self) -> float:
        return self.timing.period_us / 1e6


def read_config(common: dict, root: SpecReader, joint_entries: Sequence[tuple[str, SpecReader]]) -> OdriveConfig:
    timing = root.table("timing").convert(OdriveTiming)
    if timing.heartbeat_timeout_ms <= timing.heartbeat_msg_rate_ms:
        raise SpecError("timing.heartbeat_timeout_ms", f"must exceed heartbeat_msg_rate_ms "
                        f"({timing.heartbeat_msg_rate_ms}), got {timing.heartbeat_timeout_ms}")
    joints, node_ids = [], NodeIdsPerBus(common)
    for name, entry in joint_entries:
        joint = entry.convert(OdriveJoint, name=name)
        node_ids.add(f"{entry.key}.node_id", len(joints), name, joint.node_id)
        joints.append(joint)
    return OdriveConfig(**common, joints=tuple(joints), timing=timing)


JOINT_KEYS = tuple(f.name for f in fields(OdriveJoint) if f.name != "name")
