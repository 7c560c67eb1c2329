"""A URDF's serial chain of revolute and prismatic joints, as the plant FMU needs it: per moving joint
its frame in the previous body, axis, the inertia of the body it carries (links behind fixed joints
merged in), reflected rotor inertia, damping, friction and limits.

Rotor inertias reflected through the drives (Pinocchio's "armature") are not part of URDF; as in
controller.urdf_model, they are read from the transmissions in Drake's notation
(<actuator><drake:rotor_inertia value="I"/><drake:gear_ratio value="N"/>: armature I N^2)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MAX_JOINTS = 12  # the C model's arrays (c/model_config.h)
MOVING_TYPES = ("revolute", "prismatic")
_DRAKE = "{http://drake.mit.edu}"


class UrdfError(ValueError):
    """The URDF cannot be read as a serial arm: one line naming the file, the element and the problem."""


@dataclass(frozen=True)
class ArmJoint:
    name: str
    prismatic: bool
    rotation: np.ndarray  # 3x3, the joint frame in the previous body's frame (the base for joint 1)
    origin: np.ndarray  # m, the joint frame's origin in the previous body's frame
    axis: np.ndarray  # unit vector in the joint frame
    mass: float  # kg, of the body the joint moves (with every link fixed to it)
    com: np.ndarray  # m, its centre of mass in the joint frame
    inertia: np.ndarray  # kg m^2, 3x3 about the centre of mass, joint-frame axes
    armature: float  # kg m^2 (kg for a prismatic joint): reflected rotor inertia
    damping: float  # N m s/rad (N s/m)
    friction: float  # N m (N): Coulomb friction
    lower: float  # rad (m); -inf where the URDF gives none
    upper: float
    effort: float  # N m (N); inf where the URDF gives none
    velocity: float  # rad/s (m/s); inf where the URDF gives none


@dataclass(frozen=True)
class Arm:
    name: str  # the robot's name
    joints: tuple[ArmJoint, ...]
    flange: str  # the link carried by the last joint: the payload's frame


def _floats(element, attribute: str, count: int, default: str, where: str) -> np.ndarray:
    text = element.get(attribute, default) if element is not None else default
    try:
        values = np.array([float(x) for x in text.split()])
    except ValueError:
        raise UrdfError(f"{where} {attribute}={text!r}: not numbers") from None
    if values.size != count or not np.all(np.isfinite(values)):
        raise UrdfError(f"{where} {attribute}={text!r}: must be {count} finite numbers")
    return values


def _number(element, attribute: str, default: float, where: str) -> float:
    text = element.get(attribute) if element is not None else None
    if text is None:
        return default
    try:
        return float(text)
    except ValueError:
        raise UrdfError(f"{where} {attribute}={text!r}: not a number") from None


def _rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's fixed-axis roll, pitch, yaw: Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _origin(element, where: str) -> tuple[np.ndarray, np.ndarray]:
    origin = element.find("origin") if element is not None else None
    xyz = _floats(origin, "xyz", 3, "0 0 0", f"{where} <origin>")
    return _rpy(*_floats(origin, "rpy", 3, "0 0 0", f"{where} <origin>")), xyz


class _Body:
    """A rigid body made of links: (mass, centre of mass, inertia about it) of each, in the body's frame."""

    def __init__(self) -> None:
        self.parts: list[tuple[float, np.ndarray, np.ndarray]] = []

    def add(self, mass: float, com: np.ndarray, inertia: np.ndarray) -> None:
        self.parts.append((mass, com, inertia))

    def about_com(self) -> tuple[float, np.ndarray, np.ndarray]:
        """The whole body's mass, centre of mass and inertia about it (one link's exactly as given)."""
        if len(self.parts) == 1:
            return self.parts[0]
        mass = sum(m for m, _, _ in self.parts)
        com = sum(m * c for m, c, _ in self.parts) / mass if mass > 0 else np.zeros(3)
        inertia = sum(i + m * ((c - com) @ (c - com) * np.eye(3) - np.outer(c - com, c - com))
                      for m, c, i in self.parts)
        return mass, com, np.zeros((3, 3)) + inertia


def _link_inertia(link, where: str) -> tuple[float, np.ndarray, np.ndarray] | None:
    inertial = link.find("inertial")
    if inertial is None:
        return None
    rotation, com = _origin(inertial, f"{where} <inertial>")
    mass = _number(inertial.find("mass"), "value", 0.0, f"{where} <mass>")
    if not (math.isfinite(mass) and mass >= 0):
        raise UrdfError(f"{where} <mass value>: must be >= 0, got {mass}")
    element = inertial.find("inertia")
    i = {k: _number(element, k, 0.0, f"{where} <inertia>") for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    local = np.array([[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]], [i["ixz"], i["iyz"], i["izz"]]])
    return mass, com, rotation @ local @ rotation.T


def reflected_rotor_inertias(root, where: str) -> dict[str, float]:
    """Joint name -> rotor inertia * gear_ratio^2 (kg m^2) from the URDF's transmissions."""
    inertias: dict[str, float] = {}
    for transmission in root.iter("transmission"):
        joint, actuator = transmission.find("joint"), transmission.find("actuator")
        rotor = actuator.find(_DRAKE + "rotor_inertia") if actuator is not None else None
        if joint is None or rotor is None:
            continue
        ratio = _number(actuator.find(_DRAKE + "gear_ratio"), "value", 1.0, f"{where} <gear_ratio>")
        inertias[joint.get("name")] = _number(rotor, "value", 0.0, f"{where} <rotor_inertia>") * ratio**2
    return inertias


def read_urdf(path: str | Path) -> Arm:
    """The serial arm of the URDF at path, its joints from the root link outwards."""
    path = Path(path)
    try:
        root = ElementTree.parse(path).getroot()
    except (OSError, ElementTree.ParseError) as error:
        raise UrdfError(f"{path}: cannot read it as XML ({error})") from None
    links = {link.get("name"): link for link in root.findall("link")}
    joints = root.findall("joint")
    children: dict[str, list] = {}
    child_links = set()
    for joint in joints:
        where = f"{path}: joint {joint.get('name')!r}"
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None or child.get("link") not in links or parent.get("link") not in links:
            raise UrdfError(f"{where}: <parent link> and <child link> must name links of the URDF")
        children.setdefault(parent.get("link"), []).append(joint)
        child_links.add(child.get("link"))
    roots = [name for name in links if name not in child_links]
    if len(roots) != 1:
        raise UrdfError(f"{path}: a serial arm has one root link (no joint's child), found {roots}")
    armature = reflected_rotor_inertias(root, str(path))

    moving: list[dict] = []  # the ArmJoint fields of each moving joint, its body filled in as links are met

    def visit(link_name: str, body: _Body | None, rotation: np.ndarray, origin: np.ndarray) -> bool:
        """Adds the link (its pose in the body given) and what hangs from it; True if it has moving joints."""
        where = f"{path}: link {link_name!r}"
        inertia = _link_inertia(links[link_name], where)
        if inertia is not None and body is not None:  # links fixed to the base carry nothing to simulate
            mass, com, inertia_com = inertia
            body.add(mass, rotation @ com + origin, rotation @ inertia_com @ rotation.T)
        branches = []
        for joint in children.get(link_name, []):
            name, kind = joint.get("name"), joint.get("type")
            where = f"{path}: joint {name!r}"
            joint_rotation, joint_origin = _origin(joint, where)
            rotation_j, origin_j = rotation @ joint_rotation, rotation @ joint_origin + origin
            child = joint.find("child").get("link")
            if kind == "fixed":
                branch_has_moving = visit(child, body, rotation_j, origin_j)
            elif kind in MOVING_TYPES:
                if joint.find("mimic") is not None:
                    raise UrdfError(f"{where}: <mimic> joints are not supported")
                axis = _floats(joint.find("axis"), "xyz", 3, "1 0 0", f"{where} <axis>")
                if np.linalg.norm(axis) == 0:
                    raise UrdfError(f"{where} <axis> xyz: must not be zero")
                limit, dynamics = joint.find("limit"), joint.find("dynamics")
                fields = dict(name=name, prismatic=kind == "prismatic", rotation=rotation_j, origin=origin_j,
                              axis=axis / np.linalg.norm(axis), armature=armature.get(name, 0.0),
                              damping=_number(dynamics, "damping", 0.0, f"{where} <dynamics>"),
                              friction=_number(dynamics, "friction", 0.0, f"{where} <dynamics>"),
                              lower=_number(limit, "lower", -math.inf, f"{where} <limit>"),
                              upper=_number(limit, "upper", math.inf, f"{where} <limit>"),
                              effort=_number(limit, "effort", math.inf, f"{where} <limit>"),
                              velocity=_number(limit, "velocity", math.inf, f"{where} <limit>"),
                              flange=child, body=_Body())
                for key in ("armature", "damping", "friction"):
                    if not fields[key] >= 0:
                        raise UrdfError(f"{where}: {key} must be >= 0, got {fields[key]}")
                if not fields["lower"] <= fields["upper"]:
                    raise UrdfError(f"{where} <limit>: lower {fields['lower']} is above upper {fields['upper']}")
                moving.append(fields)
                visit(child, fields["body"], np.eye(3), np.zeros(3))
                branch_has_moving = True
            else:
                raise UrdfError(f"{where}: type {kind!r} is not supported (revolute, prismatic or fixed)")
            if branch_has_moving:
                branches.append(name)
        if len(branches) > 1:
            raise UrdfError(f"{path}: link {link_name!r} branches into joints {branches}, each with moving "
                            "joints behind it: only serial arms are supported")
        return bool(branches)

    visit(roots[0], None, np.eye(3), np.zeros(3))
    if not 1 <= len(moving) <= MAX_JOINTS:
        raise UrdfError(f"{path}: has {len(moving)} revolute or prismatic joints; the plant FMU takes 1..{MAX_JOINTS}")
    flange = moving[-1]["flange"]
    arm_joints = []
    for fields in moving:
        mass, com, inertia = fields.pop("body").about_com()
        fields.pop("flange")
        arm_joints.append(ArmJoint(mass=mass, com=com, inertia=inertia, **fields))
    unknown = set(armature) - {j.name for j in arm_joints}
    if unknown:
        raise UrdfError(f"{path}: a transmission's rotor inertia names no revolute or prismatic joint: {sorted(unknown)}")
    return Arm(root.get("name", path.stem), tuple(arm_joints), flange)
