"""The arm file (resources/arm.txt of the FMU): the arm as the FMU was built from it. Text, one line
per joint, numbers in full precision (repr). c/urdf_arm.c reads the joint count, damping, friction
and limits from it at instantiation; the frames, inertias and armatures are compiled in as literals
(aba_codegen.py) and here for the record."""

from __future__ import annotations

from .urdf_reader import Arm, ArmJoint

ARM_FILE = "arm.txt"  # c/model_config.h: ARM_FILE
FORMAT_VERSION = 1

_COLUMNS = ("type (R revolute, P prismatic); rotation of the joint frame in the previous body (9, row by row); "
            "its origin (3, m); axis (3); body mass (kg); centre of mass (3, m); inertia about it "
            "(ixx ixy ixz iyy iyz izz, kg m^2); armature; damping; friction; lower; upper")


def _joint_line(joint: ArmJoint) -> str:
    i = joint.inertia
    numbers = [*joint.rotation.ravel(), *joint.origin, *joint.axis, joint.mass, *joint.com,
               i[0, 0], i[0, 1], i[0, 2], i[1, 1], i[1, 2], i[2, 2],
               joint.armature, joint.damping, joint.friction, joint.lower, joint.upper]
    return ("P " if joint.prismatic else "R ") + " ".join(repr(float(x)) for x in numbers)


def arm_file_text(arm: Arm) -> str:
    lines = [f"# the arm of URDF robot {arm.name!r} for the UrdfArm FMU; payload frame: link {arm.flange!r}",
             f"# joint lines: {_COLUMNS}",
             f"sofntsm-urdf-arm {FORMAT_VERSION} {len(arm.joints)}"]
    lines += [f"# {joint.name}\n{_joint_line(joint)}" for joint in arm.joints]
    return "\n".join(lines) + "\n"
