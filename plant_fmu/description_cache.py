"""The model description of a cached FMU, parsed once per archive content.

FMPy's read_model_description parses the archive's modelDescription.xml and validates it against
the FMI schema (lxml and the XSD: some 10-15 ms of a command's start, mostly importing lxml and
loading the schema). For an FMU in the project's cache folder (plant_fmu.build, plant_fmu.urdf.build:
the FMUs the project builds itself) the parsed description is kept beside it, pickled with the
archive's SHA-256 and FMPy's version, and taken from there while both match; any other FMU is read
as before. The cache is the user's own folder, which holds the FMU binaries that get loaded anyway."""

from __future__ import annotations

import hashlib
import os
import pickle
import tempfile
from pathlib import Path

import fmpy
from fmpy import read_model_description
from fmpy.model_description import ModelDescription

from .build import default_fmu_path

SUFFIX = ".description.pickle"  # beside FILE.fmu: FILE.fmu.description.pickle


def cache_path(fmu_path: Path) -> Path | None:
    """Where the description of the FMU at fmu_path is kept; None for an FMU outside the cache folder."""
    fmu_path = Path(fmu_path).absolute()
    if fmu_path.parent != default_fmu_path().parent.absolute():
        return None
    return fmu_path.with_name(fmu_path.name + SUFFIX)


def cached_model_description(fmu_path: Path) -> ModelDescription:
    """read_model_description(fmu_path), from the cache where the FMU's content and FMPy's version
    match the kept one's; a cache that cannot be read or written is passed over."""
    kept = cache_path(fmu_path)
    if kept is None:
        return read_model_description(fmu_path)
    key = (hashlib.sha256(Path(fmu_path).read_bytes()).hexdigest(), fmpy.__version__)
    try:
        with open(kept, "rb") as file:
            kept_key, description = pickle.load(file)
        if kept_key == key and isinstance(description, ModelDescription):
            return description
    except Exception:  # missing, half-written by a killed process, or of another FMPy: parsed anew
        pass
    description = read_model_description(fmu_path)
    _keep(kept, (key, description))
    return description


def _keep(path: Path, entry) -> None:
    """Written beside and moved into place: a reader sees the old entry or the new one, never half."""
    try:
        descriptor, partial = tempfile.mkstemp(prefix=path.name + ".", dir=path.parent)
        try:
            with os.fdopen(descriptor, "wb") as file:
                pickle.dump(entry, file, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(partial, path)
        except BaseException:
            os.unlink(partial)
            raise
    except OSError:  # a read-only cache: parsed every time, as without one
        pass
