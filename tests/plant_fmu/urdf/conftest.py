"""URDF plant FMUs built once per session, and the Pinocchio model each is checked against."""

from pathlib import Path

import numpy as np
import pytest

from controller.urdf_model import reflected_rotor_inertias
from plant_fmu.urdf.build import build_urdf_fmu

MODELS = Path(__file__).parent / "models"
SHIPPED = Path(__file__).parents[3] / "controller" / "models"
MIXED_ARM = MODELS / "mixed_arm.urdf"
SIX_JOINT_ARM = SHIPPED / "six_joint_arm.urdf"
TWO_LINK_URDF = SHIPPED / "two_link_paper.urdf"


def pinocchio_model(urdf: Path):
    """Pinocchio's model of the URDF with the transmissions' rotor inertias as armature."""
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(urdf))
    armature = np.zeros(model.nv)
    for name, inertia in reflected_rotor_inertias(urdf).items():
        armature[model.joints[model.getJointId(name)].idx_v] = inertia
    model.armature = armature
    return model


@pytest.fixture(scope="session")
def urdf_fmu(tmp_path_factory):
    """build(urdf, fmi_version) -> the FMU's path, each built once."""
    built = {}
    folder = tmp_path_factory.mktemp("urdf_fmus")

    def build(urdf: Path, fmi_version: int = 3) -> Path:
        key = (Path(urdf), fmi_version)
        if key not in built:
            built[key] = build_urdf_fmu(urdf, fmi_version, folder / f"{Path(urdf).stem}-fmi{fmi_version}.fmu")
        return built[key]

    return build
