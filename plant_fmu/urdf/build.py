"""Build the UrdfArm FMU of a URDF (FMI 3.0 or 2.0 co-simulation): the shared core and glue of
plant_fmu/src, the model of c/ with the arm's dynamics generated for it (aba_codegen.py), the arm
file among the resources; rebuilt only when what goes into it has changed."""

from __future__ import annotations

from pathlib import Path

from .. import build as base
from .. import model_description as base_md
from .aba_codegen import aba_function
from .arm_file import ARM_FILE, arm_file_text
from .model_description import MODEL_IDENTIFIER, fmi2_model_description, fmi3_model_description
from .urdf_reader import Arm, read_urdf
from .variables import variables_def

C_DIR = Path(__file__).parent / "c"
CORE_SOURCES = ["core.c"]  # of plant_fmu/src
MODEL_SOURCES = ["urdf_arm.c"]  # of c/
CORE_HEADERS = ["model.h"]
MODEL_HEADERS = ["model_config.h"]
GENERATED_HEADER = "arm_aba.h"  # the arm's dynamics, included by urdf_arm.c


def default_urdf_fmu_path(urdf: Path, fmi_version: int = 3) -> Path:
    """Beside the two-link FMU in the cache, named after the URDF file."""
    return base.default_fmu_path(fmi_version).with_name(f"{Path(urdf).stem}-fmi{fmi_version}.fmu")


def urdf_fmu_contents(arm: Arm, fmi_version: int = 3) -> dict[str, bytes]:
    """Everything in the FMU of the arm but its binary, by path inside the archive."""
    base._check_version(fmi_version)
    glue = base.FMI_GLUE[fmi_version]
    sources = {name: (base.SOURCE_DIR / name).read_bytes() for name in CORE_SOURCES + CORE_HEADERS + glue}
    sources.update({name: (C_DIR / name).read_bytes() for name in MODEL_SOURCES + MODEL_HEADERS})
    sources["variables.def"] = variables_def().encode()
    sources[GENERATED_HEADER] = aba_function(arm).encode()
    arm_text = arm_file_text(arm).encode()
    token = base_md.instantiation_token({**sources, f"resources/{ARM_FILE}": arm_text})
    files = {f"sources/{name}": content for name, content in sources.items()}
    files["sources/model_token.h"] = f'#define INSTANTIATION_TOKEN "{token}"\n'.encode()
    files[f"resources/{ARM_FILE}"] = arm_text
    for header in base.FMI_HEADERS[fmi_version]:
        files[f"sources/{header}"] = (base._FMPY_C_CODE / header).read_bytes()
    compiled = CORE_SOURCES + MODEL_SOURCES + [name for name in glue if name.endswith(".c")]
    if fmi_version == 3:
        files["modelDescription.xml"] = fmi3_model_description(arm, token).encode()
        build_description = base_md.fmi3_build_description(compiled, base.LINK_LIBRARIES, MODEL_IDENTIFIER)
        files["sources/buildDescription.xml"] = build_description.encode()
    else:
        files["modelDescription.xml"] = fmi2_model_description(arm, token, compiled).encode()
    return files


def build_urdf_fmu(urdf: str | Path, fmi_version: int = 3, output: Path | None = None, force: bool = False) -> Path:
    """Build the FMU of the arm the URDF describes (unless the one at output is up to date); its path.
    A URDF that is no serial arm of revolute and prismatic joints raises UrdfError."""
    output = Path(output) if output else default_urdf_fmu_path(Path(urdf), fmi_version)
    files = urdf_fmu_contents(read_urdf(urdf), fmi_version)
    if not force and base.archive_matches(output, files, base.binary_path_in_fmu(fmi_version, MODEL_IDENTIFIER)):
        return output
    return base.compile_fmu(files, output)
