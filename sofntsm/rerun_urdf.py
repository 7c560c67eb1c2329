"""The arm drawn from its URDF in a Rerun recording: the links' visual geometry and the joints' fixed
transforms logged once by rerun's URDF loader (rerun.urdf.UrdfTree, rerun-sdk 0.41), then each joint's
transform at every sample on the sim_time timeline (UrdfJoint.compute_transform_columns, sent
columnar), so that the viewer moves the URDF's model with the trace.

Entities: a run's arm under /arm/ROBOT (ROBOT the URDF's robot name), a comparison's under
/CONTROLLER/ROBOT with its frames named CONTROLLER/LINK; in each, tf_static (the loader's fixed
transforms), tf_root (the URDF's root link placed at the view's origin) and joints/JOINT (per sample)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

VIEW_FRAME = "tf#/"  # the implicit frame of the entity root, which the views are drawn in
MOVING_JOINTS = ("revolute", "continuous", "prismatic")


class UrdfArm(NamedTuple):
    """A URDF to draw and the order of its moving joints in the trace's columns."""

    path: str
    joints: tuple[str, ...]


def urdf_arm(model: Any) -> UrdfArm | None:
    """The nominal model's URDF and joint order (controller.urdf_model.UrdfModel); None for a model
    read from no URDF."""
    path, joints = getattr(model, "path", None), getattr(model, "joint_names", None)
    if path is None or joints is None or Path(path).suffix.lower() != ".urdf":
        return None
    return UrdfArm(str(path), tuple(joints))


def urdf_root(arm: UrdfArm, controller: str = "") -> str:
    """The entity the URDF is logged under: /arm/ROBOT, or /CONTROLLER/ROBOT in a comparison."""
    import xml.etree.ElementTree as ElementTree  # here: a process that only names the arm need not import it

    robot = ElementTree.parse(arm.path).getroot().get("name")
    return f"/{controller or 'arm'}/{robot}"


def send_urdf(rec, rr, t: Any, q: np.ndarray, arm: UrdfArm, controller: str = "") -> None:
    """The URDF's model (static) and its joints at the angles q (rad, or m for a prismatic joint;
    (samples, joints) in arm.joints' order) at the times of the time column t."""
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != len(arm.joints):
        raise ValueError(f"{arm.path}: joint values of shape {q.shape}, expected (samples, {len(arm.joints)})")
    root = urdf_root(arm, controller)
    tree = rr.urdf.UrdfTree.from_file_path(arm.path, controller or "arm",
                                           frame_prefix=f"{controller}/" if controller else None,
                                           static_transform_entity_path=f"{root}/tf_static")
    joints = {joint.name: joint for joint in tree.joints() if joint.joint_type in MOVING_JOINTS}
    if unknown := [name for name in arm.joints if name not in joints]:
        raise ValueError(f"{arm.path}: the trace's joints {unknown} are no moving joints of the URDF")
    tree.log_urdf_to_recording(rec)
    rec.log(f"{root}/tf_root", rr.Transform3D(parent_frame=VIEW_FRAME,
                                              child_frame=(tree.frame_prefix or "") + tree.root_link().name),
            static=True)
    for k, name in enumerate(arm.joints):
        columns = joints[name].compute_transform_columns(q[:, k].tolist(), clamp=False)
        rec.send_columns(f"{root}/joints/{name}", indexes=[t], columns=columns)
