"""An FMU 3 instance of a URDF arm through FMPy's own calls (not the project's wrapper), with its
variables by name."""

from contextlib import contextmanager

from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave


@contextmanager
def fmi3_instance(path, tmp_path):
    """(instance, value reference by name) of the instantiated FMU; freed on exit."""
    description = read_model_description(path)
    fmu = FMU3Slave(guid=description.guid, unzipDirectory=extract(path, tmp_path / "unzipped"),
                    modelIdentifier=description.coSimulation.modelIdentifier, instanceName="check")
    fmu.instantiate()
    try:
        yield fmu, {v.name: v.valueReference for v in description.modelVariables}
    finally:
        fmu.freeInstance()
