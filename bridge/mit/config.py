"""The MIT-mode part of a drive file: the id the drives reply on, the master's and the virtual
drives' time-outs, the plausibility bound on replies, the virtual drives' simulation step, and per
joint its CAN id, direction, the model's field limits (P_MAX, V_MAX, T_MAX, KP_MAX, KD_MAX) and an
optional impedance (kp, kd and targets; off by default: pure torque control, kp = kd = 0). Errors
are SpecErrors naming the key (bridge.drive_config adds the file)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Annotated, Any, Literal

from msgspec import Meta

from bridge.drive_config import DriveConfig, NodeIdsPerBus
from core.spec import SpecError, SpecReader

CONFIG_KEYS = ("master_id", "timing", "plausibility", "simulation")
STANDARD_ID_MAX = 0x7FF


def _bounded(kind: type, unit: str, text: str, **bounds) -> Any:
    return Annotated[kind, Meta(**bounds, description=text, extra={"unit": unit})]


@dataclass(frozen=True)
class Impedance:
    """[joints.impedance]: the drive's own spring and damper, tau = kp (p - q) + kd (v - qdot) + tau_ff,
    computed by the drive from its own encoder; absent: kp = kd = 0, the controller's torque alone."""

    kp: _bounded(float, "N m/rad", "stiffness, at most the joint's kp_max", ge=0)
    kd: _bounded(float, "N m s/rad", "damping, at most the joint's kd_max", ge=0)
    position_rad: _bounded(float, "rad", "position target p, within +-p_max_rad", ge=-1e3, le=1e3) = 0.0
    velocity_rad_s: _bounded(float, "rad/s", "velocity target v, within +-v_max_rad_s", ge=-1e4, le=1e4) = 0.0


@dataclass(frozen=True)
class MitJoint:
    """One [[joints]] entry of an MIT-mode drive file; the limits are the drive model's (its manual's table)."""

    name: Annotated[str, Meta(description="the joint's name, distinct")]
    can_id: _bounded(int, "", "the drive's CAN id: its commands' id, its replies' first byte", ge=1, le=0xFF)
    p_max_rad: _bounded(float, "rad", "P_MAX: position fields span -P_MAX..P_MAX (16 bit)", gt=0, le=1e3)
    v_max_rad_s: _bounded(float, "rad/s", "V_MAX: velocity fields span -V_MAX..V_MAX (12 bit)", gt=0, le=1e4)
    t_max_nm: _bounded(float, "N m", "T_MAX: torque fields span -T_MAX..T_MAX (12 bit)", gt=0, le=1e5)
    kp_max: _bounded(float, "N m/rad", "KP_MAX: kp spans 0..KP_MAX (12 bit)", gt=0, le=1e5)
    kd_max: _bounded(float, "N m s/rad", "KD_MAX: kd spans 0..KD_MAX (12 bit)", gt=0, le=1e4)
    direction: Annotated[Literal[1, -1], Meta(description="+1, or -1 when the drive counts against the joint's "
                                                          "positive sense")] = 1
    impedance: Annotated[Impedance | None, Meta(description="the drive's own impedance ([joints.impedance]); "
                                                            "absent: off")] = None


@dataclass(frozen=True)
class Timing:
    """[timing]: the master's reply time-out and the virtual drives' optional command watchdog."""

    reply_timeout_ms: _bounded(int, "ms", "master: every joint's reply to its command within this (wall clock)",
                               ge=1, le=60_000)
    command_timeout_ms: _bounded(int, "ms", "virtual drive: no command for this long in motor mode -> zero torque, "
                                            "out of motor mode, no more replies (0: none, as most firmwares)",
                                 ge=0, le=60_000) = 0


@dataclass(frozen=True)
class Plausibility:
    """[plausibility]: what a reply may say, beyond its field range."""

    max_jump_rad: _bounded(float, "rad", "master: a reply's position may differ from the last one advanced by the "
                                         "mean velocity over the period by at most this (measurement noise "
                                         "included) plus two position steps", gt=0, le=1e3)


@dataclass(frozen=True)
class Simulation:
    """[simulation]: what only the virtual drives use (a real MIT drive carries no time)."""

    period_s: _bounded(float, "s", "the plant step per period of commands; the master refuses a scenario "
                                   "period that differs", gt=0, le=10)


@dataclass(frozen=True)
class MitConfig(DriveConfig):
    master_id: int
    timing: Timing
    plausibility: Plausibility
    simulation: Simulation

    @property
    def node_ids(self) -> tuple[int, ...]:
        return tuple(j.can_id for j in self.joints)


def read_config(common: dict, root: SpecReader, joint_entries: Sequence[tuple[str, SpecReader]]) -> MitConfig:
    master_id = root.integer("master_id", 0, nonnegative=True)
    if master_id > STANDARD_ID_MAX:
        raise SpecError("master_id", f"must be an 11-bit CAN id (<= 0x7FF), got {master_id}")
    joints = _joints(joint_entries, master_id, NodeIdsPerBus(common, "CAN id"))
    return MitConfig(**common, joints=joints, master_id=master_id, timing=root.table("timing").convert(Timing),
                     plausibility=root.table("plausibility").convert(Plausibility),
                     simulation=root.table("simulation").convert(Simulation))


def _joints(entries: Sequence[tuple[str, SpecReader]], master_id: int, can_ids: NodeIdsPerBus) -> tuple[MitJoint, ...]:
    joints = []
    for name, entry in entries:
        joint = entry.convert(MitJoint, name=name)
        can_ids.add(f"{entry.key}.can_id", len(joints), name, joint.can_id)
        if joint.can_id == master_id:
            raise SpecError(f"{entry.key}.can_id", f"CAN id {joint.can_id} is the master_id the drives reply on")
        if (imp := joint.impedance) is not None:
            for key, value, limit in (("kp", imp.kp, joint.kp_max), ("kd", imp.kd, joint.kd_max),
                                      ("position_rad", abs(imp.position_rad), joint.p_max_rad),
                                      ("velocity_rad_s", abs(imp.velocity_rad_s), joint.v_max_rad_s)):
                if value > limit:
                    raise SpecError(f"{entry.key}.impedance.{key}", f"{value:g} is beyond the field's limit {limit:g}")
        joints.append(joint)
    return tuple(joints)


JOINT_KEYS = tuple(f.name for f in fields(MitJoint) if f.name != "name")
