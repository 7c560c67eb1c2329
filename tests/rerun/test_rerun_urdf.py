"""The arm drawn from its URDF (sofntsm.rerun_urdf): the links' geometry and fixed transforms once, each
joint's transform per sample from the trace's actual pose, in the trace's joint order; in a comparison
one model per controller with frames of its own, in the arm view. Read back with rerun's RrdReader."""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest

from sofntsm.rerun_log import log_comparison, log_run
from sofntsm.rerun_urdf import UrdfArm, urdf_arm
from tests.rerun.rrd import blueprint_views, entity_paths, entity_rows, static_components
from tests.rerun.test_rerun_log import SIX_JOINT_URDF, expected_ns, six_joint_trace

pytest.importorskip("pinocchio", reason="pinocchio not importable: pip install sofntsm-hil[urdf]")

ROOT = "/arm/six_joint_arm"


@pytest.fixture(scope="module")
def model():
    from controller.urdf_model import UrdfModel

    return UrdfModel(SIX_JOINT_URDF)


def urdf_joints() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each revolute joint's (origin xyz, axis) as the file gives them (all its origins have rpy 0)."""
    joints = {}
    for joint in ElementTree.parse(SIX_JOINT_URDF).getroot().findall("joint"):
        assert joint.find("origin").get("rpy", "0 0 0") == "0 0 0"
        joints[joint.get("name")] = (np.array(joint.find("origin").get("xyz").split(), dtype=float),
                                     np.array(joint.find("axis").get("xyz").split(), dtype=float))
    return joints


def test_the_urdf_moves_with_the_actual_pose_joint_by_joint(tmp_path, model):
    trace = six_joint_trace()
    arm = urdf_arm(model)
    assert arm == UrdfArm(str(SIX_JOINT_URDF), model.joint_names) and len(arm.joints) == 6
    path = log_run(trace, to=tmp_path / "six.rrd", arm=model.joint_positions, urdf=arm)

    entities = entity_paths(path)
    links = [f"{ROOT}/visual_geometries/{link}/visual_0" for link in
             ("shoulder", "upper_arm", "forearm", "wrist_1", "wrist_2", "flange")]
    assert set(links) <= entities
    assert static_components(path, links[1])["Cylinders3D:lengths"] == [pytest.approx(0.45)]
    fixed = static_components(path, f"{ROOT}/tf_static")
    assert "Transform3D:child_frame" in fixed
    root = static_components(path, f"{ROOT}/tf_root")
    assert root["Transform3D:parent_frame"] == ["tf#/"] and root["Transform3D:child_frame"] == ["base_link"]

    for k, (name, (origin, axis)) in enumerate(urdf_joints().items()):
        assert model.joint_names[k] == name
        rows = entity_rows(path, f"{ROOT}/joints/{name}")
        assert rows["sim_time"] == expected_ns(trace["t"]).tolist()
        angle = trace["q_true"][:, k]  # the actual pose: the plant's, not the measured q
        expected = np.column_stack([np.outer(np.sin(angle / 2), axis), np.cos(angle / 2)])
        quaternions = np.array([row[0] for row in rows["Transform3D:quaternion"]])
        same_rotation = np.minimum(np.abs(quaternions - expected).max(axis=1), np.abs(quaternions + expected).max(axis=1))
        assert same_rotation.max() < 1e-6
        np.testing.assert_allclose([row[0] for row in rows["Transform3D:translation"]],
                                   np.tile(origin, (trace.length, 1)), atol=1e-7)
        parent = [row[0] for row in rows["Transform3D:parent_frame"]]
        assert set(parent) == {ElementTree.parse(SIX_JOINT_URDF).getroot().find(
            f"joint[@name='{name}']/parent").get("link")}
    arm_views = [view for view in blueprint_views(path) if view["class"] == "3D"]
    assert len(arm_views) == 1 and "/arm/**" in arm_views[0]["contents"]


def test_a_comparison_draws_one_urdf_per_controller_with_its_own_frames(tmp_path, model):
    traces = {"sofntsm": six_joint_trace(), "mobayen": six_joint_trace(n=30)}
    path = log_comparison({name: (trace, []) for name, trace in traces.items()}, tmp_path / "c.rrd",
                          arm=model.joint_positions, urdf=urdf_arm(model))
    for name, trace in traces.items():
        rows = entity_rows(path, f"/{name}/six_joint_arm/joints/elbow")
        assert len(rows["sim_time"]) == trace.length
        assert {row[0] for row in rows["Transform3D:child_frame"]} == {f"{name}/forearm"}
    (arm_view,) = [view for view in blueprint_views(path) if view["class"] == "3D"]
    assert {"/sofntsm/six_joint_arm/**", "/mobayen/six_joint_arm/**"} <= set(arm_view["contents"])


def test_joint_values_of_the_wrong_width_are_refused(tmp_path, model):
    trace = six_joint_trace()
    wrong = UrdfArm(str(SIX_JOINT_URDF), model.joint_names[:5])
    with pytest.raises(ValueError, match=r"joint values of shape \(40, 6\), expected \(samples, 5\)"):
        log_run(trace, to=tmp_path / "w.rrd", arm=model.joint_positions, urdf=wrong)
