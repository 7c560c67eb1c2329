"""Build the TwoLinkArm FMU (FMI 3.0 co-simulation and model exchange, or 2.0 co-simulation) from the
C sources with FMPy's CMake build support, and rebuild it only when what goes into it has changed.
compile_fmu and archive_matches do the same for any FMU's files (plant_fmu.urdf builds its FMUs with
them)."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import zipfile
import zlib
from pathlib import Path

import fmpy
from fmpy.build import create_cmake_settings

from . import model_description as md
from .variables import SOURCE_DIR

MODEL_SOURCES = ["core.c", "two_link_arm.c"]
# linked into the binary (and named in FMI 3's buildDescription.xml): the C math library, for sin,
# sincos and fmax; Windows' C runtime has them built in
LINK_LIBRARIES = ["m"]
MODEL_HEADERS = ["model.h", "model_config.h", "variables.def"]
FMI_HEADERS = {
    3: ["fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"],
    2: ["fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"],
}
# the FMI glue of each version (model independent): its sources and its own header
FMI_GLUE = {3: ["fmi3Functions.c", "fmi3ModelExchange.c", "fmi3_glue.h"], 2: ["fmi2Functions.c"]}
_FMPY_C_CODE = Path(fmpy.__file__).parent / "c-code"  # the standard FMI headers and FMPy's CMakeLists


class FmuBuildError(RuntimeError):
    """The FMU could not be built; the message carries the compiler's output."""


def default_fmu_path(fmi_version: int = 3) -> Path:
    cache = Path(os.environ.get("SOFNTSM_CACHE_DIR") or Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "sofntsm-hil")
    return cache / "fmu" / f"{md.MODEL_IDENTIFIER}-fmi{fmi_version}.fmu"


def _check_version(fmi_version: int) -> None:
    if fmi_version not in FMI_HEADERS:
        raise ValueError(f"FMI version must be 2 or 3, got {fmi_version!r}")


def fmu_contents(fmi_version: int = 3) -> dict[str, bytes]:
    """Everything in the FMU but its binary, by path inside the archive."""
    _check_version(fmi_version)
    glue = FMI_GLUE[fmi_version]
    model_files = {name: (SOURCE_DIR / name).read_bytes() for name in MODEL_SOURCES + MODEL_HEADERS + glue}
    token = md.instantiation_token(model_files)
    files = {f"sources/{name}": content for name, content in model_files.items()}
    files["sources/model_token.h"] = f'#define INSTANTIATION_TOKEN "{token}"\n'.encode()
    for header in FMI_HEADERS[fmi_version]:
        files[f"sources/{header}"] = (_FMPY_C_CODE / header).read_bytes()
    compiled = MODEL_SOURCES + [name for name in glue if name.endswith(".c")]
    if fmi_version == 3:
        files["modelDescription.xml"] = md.fmi3_model_description(token).encode()
        files["sources/buildDescription.xml"] = md.fmi3_build_description(compiled, LINK_LIBRARIES).encode()
    else:
        files["modelDescription.xml"] = md.fmi2_model_description(token, compiled).encode()
    return files


def binary_path_in_fmu(fmi_version: int, model_identifier: str = md.MODEL_IDENTIFIER) -> str:
    platform = fmpy.platform_tuple if fmi_version == 3 else fmpy.platform
    return f"binaries/{platform}/{model_identifier}{fmpy.sharedLibraryExtension}"


def archive_matches(fmu_path: Path, files: dict[str, bytes], binary: str) -> bool:
    """True when the FMU at fmu_path holds exactly these files and the binary (a path inside it).
    A file is compared by its size and CRC-32 in the archive's directory, not decompressed: every
    run checks its FMU so, and a source edited since the build changes them."""
    try:
        with zipfile.ZipFile(fmu_path) as archive:
            infos = {info.filename: info for info in archive.infolist()}
            if binary not in infos:
                return False
            for name, content in files.items():
                info = infos.get(name)
                if info is None or info.file_size != len(content) or info.CRC != zlib.crc32(content):
                    return False
            return True
    except (OSError, zipfile.BadZipFile):
        return False


def is_up_to_date(fmu_path: Path, fmi_version: int = 3) -> bool:
    """True when the FMU at fmu_path holds exactly today's sources and a binary for this platform."""
    _check_version(fmi_version)
    return archive_matches(fmu_path, fmu_contents(fmi_version), binary_path_in_fmu(fmi_version))


def build_fmu(fmi_version: int = 3, output: Path | None = None, force: bool = False) -> Path:
    """Build the FMU (unless the one at `output` is up to date) and return its path.

    The archive is written to a temporary file and moved into place, so a failed build leaves any
    previous FMU untouched."""
    output = Path(output) if output else default_fmu_path(fmi_version)
    if not force and is_up_to_date(output, fmi_version):
        return output
    return compile_fmu(fmu_contents(fmi_version), output)


def compile_fmu(files: dict[str, bytes], output: Path) -> Path:
    """Compile the sources among files (paths inside the FMU) into the FMU at output, with them.

    The archive is written to a temporary file and moved into place, so a failed build leaves any
    previous FMU untouched."""
    if shutil.which("cmake") is None:
        raise FmuBuildError("cmake is not installed: building the FMU needs cmake and a C compiler")
    output = Path(output)
    with tempfile.TemporaryDirectory(prefix="sofntsm-fmu-") as tmp:
        unzipdir, build_dir = Path(tmp) / "fmu", Path(tmp) / "build"
        for name, content in files.items():
            (unzipdir / name).parent.mkdir(parents=True, exist_ok=True)
            (unzipdir / name).write_bytes(content)
        build_dir.mkdir()
        # FMPy's CMakeLists links no libraries; CMake appends these to every link line of the target
        libraries = "" if fmpy.system == "windows" else " ".join(f"-l{name}" for name in LINK_LIBRARIES)
        create_cmake_settings(unzipdir, build_dir, all_warnings=True,
                              cmake_options={"CMAKE_C_STANDARD_LIBRARIES:STRING": libraries})
        for command in (["cmake", "-S", str(_FMPY_C_CODE), "-B", str(build_dir)],
                        ["cmake", "--build", str(build_dir), "--target", "install", "--config", "Release"]):
            result = subprocess.run(command, capture_output=True, text=True)
            if result.returncode != 0:
                raise FmuBuildError(f"{' '.join(command)} failed:\n{result.stdout}\n{result.stderr}")
        output.parent.mkdir(parents=True, exist_ok=True)
        partial = output.with_name(output.name + ".partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
            for path in sorted(unzipdir.rglob("*")):
                if path.is_file():
                    archive.write(path, path.relative_to(unzipdir).as_posix())
        os.replace(partial, output)
    return output

