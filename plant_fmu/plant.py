"""The only way the rest of the project touches the plant FMU: set parameters from a mapping,
reset, then step(t, dt, tau) -> PlantState. The joint count, the signals' value references and
units come from the FMU's model description (plant_fmu.signals has the convention).

Loading and instantiation go through FMPy's FMU3Slave / FMU2Slave. The per-step calls go to the
FMU's set, doStep and get functions directly, with every argument a ctypes object built once (the
times' c_double values are rewritten per step; the arrays passed as byref pointers, which ctypes
hands over as they are, where an array argument is converted anew on every call): FMPy's own
helpers build new ctypes arrays on every call, and its functions' argtypes convert each argument
again, together several times the cost of the FMU's own RK4 work."""

from __future__ import annotations

import ctypes
import math
import os
import re
import shutil
import tempfile
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple

import numpy as np
from fmpy import calloc, extract, free
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi3 import FMU3Slave
from fmpy.logging import addLoggerProxy

from .build import build_fmu
from .description_cache import cached_model_description
from .errors import PlantError, PlantParameterError
from .signals import PlantSignals, discover_signals

__all__ = ["PlantError", "PlantFmu", "PlantParameterError", "PlantState"]


class PlantState(NamedTuple):
    t: float  # s
    q: np.ndarray  # rad, one per joint
    qdot: np.ndarray  # rad/s
    qddot: np.ndarray  # rad/s², diagnostics only: a drive does not report it
    tau_d: np.ndarray  # N m, the disturbance torque the plant applied
    extras: dict[str, float]  # the FMU's other outputs by variable name (units: PlantFmu.units)


_new_tuple = tuple.__new__  # PlantState(...) without NamedTuple's Python-level __new__ (a third of a µs)


class PlantMessage(NamedTuple):
    """What the FMU logged that is not an error: its events (category logEvents) and warnings."""

    t_s: float  # s, the end of the step it came in (the start time for a reset)
    severity: str  # "info" (an event) or "warning"
    category: str  # the FMU's log category
    text: str  # the FMU's own words


FMI_OK, FMI_WARNING = 0, 1  # fmi2Status / fmi3Status; Discard and worse: the call did not do its job
EVENT_CATEGORY = "logEvents"


UNZIP_PREFIX = "sofntsm-plant-"  # + owner PID + "-": the FMU's unpacked files, in the temporary folder
NOT_UNPACKED = ("sources/", "documentation/")  # an instance reads neither: unpacked for nothing
_UNZIP_DIR = re.compile(rf"{UNZIP_PREFIX}([0-9]+)-.*")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def remove_stale_unzip_dirs() -> None:
    """A killed process (SIGKILL) leaves its unpacked FMU behind: remove those of processes gone."""
    root = Path(tempfile.gettempdir())
    for folder in root.glob(f"{UNZIP_PREFIX}*-*"):
        match = _UNZIP_DIR.fullmatch(folder.name)
        if match and folder.is_dir() and not _alive(int(match.group(1))):
            shutil.rmtree(folder, ignore_errors=True)


def _raw_function(dll: ctypes.CDLL, name: str):
    """The FMI function name of the FMU's library as a new ctypes object: no argtypes, a status back.
    Called through a PyDLL view of the same library, so the call keeps the GIL: a CDLL call releases
    and re-takes it, and with any other thread alive (a bus's drives, python-can's) that hand-over
    cost more than the few µs the step computes (a lockstep bus run's plant step: 36 µs, 7.9 direct)."""
    function = ctypes.PyDLL(dll._name, handle=dll._handle)[name]
    function.restype = ctypes.c_int
    return function


class PlantFmu:
    """One FMU instance, reused through reset. Use as a context manager or call close()."""

    def __init__(self, fmu_path: str | Path | None = None, fmi_version: int = 3, instance_name: str = "plant"):
        self.fmu_path = Path(fmu_path) if fmu_path else build_fmu(fmi_version)
        self.model_description = cached_model_description(self.fmu_path)
        self.fmi_version = int(self.model_description.fmiVersion[0])
        self._variables = {v.name: v for v in self.model_description.modelVariables}
        self.signals: PlantSignals = discover_signals(self.model_description)
        self.n_joints = self.signals.n_joints
        remove_stale_unzip_dirs()
        self._unzipdir = extract(self.fmu_path, unzipdir=tempfile.mkdtemp(prefix=f"{UNZIP_PREFIX}{os.getpid()}-"),
                                 include=lambda name: not name.startswith(NOT_UNPACKED))
        self._messages: list[str] = []  # the FMU's warnings and errors: details of a failure
        self._log: deque[PlantMessage] = deque()  # events and warnings not yet taken (take_messages)
        self._log_t = 0.0  # s, the time logged messages are given: the end of the current call's step
        self._warnings = 0  # warnings logged, to tell whether a warning status came with a message
        self._parameters: dict[str, float | bool] = {}

        common = dict(guid=self.model_description.guid, unzipDirectory=self._unzipdir,
                      modelIdentifier=self.model_description.coSimulation.modelIdentifier,
                      instanceName=instance_name)
        if self.fmi_version == 3:
            self._fmu = FMU3Slave(**common)
            self._log_callback = self._fmi3_logger  # kept referenced: ctypes does not keep it alive
            self._fmu.instantiate(loggingOn=True, logMessage=self._fmi3_logger)  # for logEvents
            prefix, set_real, get_real = "fmi3", "fmi3SetFloat64", "fmi3GetFloat64"
            self._set_parameter_real = self._fmu.setFloat64
        else:
            self._fmu = FMU2Slave(**common)
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(self._fmi2_logger)
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(ctypes.byref(callbacks))  # formats the variadic FMI 2 message in C
            self._callbacks = callbacks
            self._fmu.instantiate(callbacks=callbacks, loggingOn=True)  # for logEvents
            prefix, set_real, get_real = "fmi2", "fmi2SetReal", "fmi2GetReal"
            self._set_parameter_real = self._fmu.setReal

        # fresh function objects (FMPy's keep their argtypes): called with ctypes objects only, which
        # ctypes passes as they are, where argtypes would convert each argument on every call
        self._c_set = _raw_function(self._fmu.dll, set_real)
        self._c_get = _raw_function(self._fmu.dll, get_real)
        self._c_do_step = _raw_function(self._fmu.dll, f"{prefix}DoStep")
        inputs, outputs = self.signals.inputs, self.signals.outputs
        self._n_in = sum(signal.size for signal in inputs)
        self._n_out = sum(signal.size for signal in outputs)
        in_refs = [vr for signal in inputs for vr in signal.value_references]
        out_refs = [vr for signal in outputs for vr in signal.value_references]
        self._in_vr = (ctypes.c_uint * len(in_refs))(*in_refs)
        self._in_values = (ctypes.c_double * self._n_in)()
        self._in = np.ctypeslib.as_array(self._in_values)
        self._out_vr = (ctypes.c_uint * len(out_refs))(*out_refs)
        self._out_values = (ctypes.c_double * self._n_out)()
        self._out = np.ctypeslib.as_array(self._out_values)
        n = self.n_joints
        self._rows = tuple(self._out[k * n:(k + 1) * n] for k in range(4))  # q, qdot, qddot, tau_d: views of _out
        self._extra_slots = tuple((name, 4 * n + k) for k, name in enumerate(self.signals.extras))
        self._ext_applied = False  # nonzero external torques are in the input buffer
        self._flags = [ctypes.c_bool() for _ in range(3)]
        self._last_time = ctypes.c_double()
        self._t_value, self._dt_value = ctypes.c_double(), ctypes.c_double()  # doStep's times, set per step
        # the per-step calls' arguments, fixed: FMI 3 adds the value counts and doStep's out-arguments.
        # Constants as from_param's argument objects, which ctypes passes as they are (a ctypes
        # value is turned into one on every call); the times stay c_double values, rewritten per step.
        size, ref = ctypes.c_size_t.from_param, ctypes.byref
        instance = ctypes.c_void_p.from_param(ctypes.c_void_p(self._fmu.component).value)
        set_args = [instance, ref(self._in_vr), size(len(in_refs)), ref(self._in_values)]
        get_args = [instance, ref(self._out_vr), size(len(out_refs)), ref(self._out_values)]
        step_args = [instance, self._t_value, self._dt_value]
        if self.fmi_version == 3:
            set_args.append(size(self._n_in))
            get_args.append(size(self._n_out))
            step_args += [ctypes.c_bool.from_param(False)] + [ref(f) for f in self._flags]
            step_args.append(ref(self._last_time))
        else:
            step_args.append(ctypes.c_int.from_param(0))  # noSetFMUStatePriorToCurrentPoint: fmi2False (an int)
        self._set_args, self._get_args, self._step_args = tuple(set_args), tuple(get_args), tuple(step_args)
        self._fresh = True  # instantiated and never initialized: reset() need not fmiReset first

    # --- logging -----------------------------------------------------------------------------
    def _fmi3_logger(self, environment, status, category, message):
        self._logged(status, category, message)

    def _fmi2_logger(self, environment, instance_name, status, category, message):
        self._logged(status, category, message)

    def _logged(self, status: int, category: bytes, message: bytes) -> None:
        text = message.decode("utf-8", "replace")
        category_name = category.decode("utf-8", "replace") if category else ""
        if status >= FMI_WARNING:
            self._messages.append(text)
        if status == FMI_WARNING:
            self._warnings += 1
            self._log.append(PlantMessage(self._log_t, "warning", category_name, text))
        elif status == FMI_OK and category_name == EVENT_CATEGORY:
            self._log.append(PlantMessage(self._log_t, "info", category_name, text))

    def take_messages(self) -> list[PlantMessage]:
        """The FMU's events and warnings since the last call (or reset), oldest first. Safe to call
        from another thread than the one stepping."""
        log, taken = self._log, []
        while log:
            taken.append(log.popleft())
        return taken

    def _check(self, status: int, what: str, warnings_before: int) -> None:
        """A warning lets the call's result stand (its message is kept); anything worse raises."""
        if status > FMI_WARNING:
            raise self._failure(what)
        if status == FMI_WARNING and self._warnings == warnings_before:
            self._log.append(PlantMessage(self._log_t, "warning", "", f"{what}: warning, no message from the FMU"))

    def _failure(self, what: str) -> PlantError:
        detail = self._messages[-1] if self._messages else "no message from the FMU"
        self._messages.clear()
        return PlantError(f"{what}: {detail}")

    @property
    def units(self) -> dict[str, str]:
        """Unit of each signal (tau, q, ...) and extra output by name, from the model description."""
        return self.signals.units

    def _state(self, t: float) -> PlantState:
        q, qdot, qddot, tau_d = self._rows
        values, extras = self._out_values, {}  # indexing the ctypes array gives floats, no numpy scalars
        for name, k in self._extra_slots:  # a loop: a comprehension is a function call (Python 3.11)
            extras[name] = values[k]
        return _new_tuple(PlantState, (t, q.copy(), qdot.copy(), qddot.copy(), tau_d.copy(), extras))

    # --- parameters --------------------------------------------------------------------------
    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(n for n, v in self._variables.items() if v.causality == "parameter")

    def _require_parameter(self, name: str):
        v = self._variables.get(name)
        if v is None:
            raise PlantParameterError(name, "no such variable in the FMU (known parameters: "
                                      + ", ".join(self.parameter_names) + ")")
        if v.causality != "parameter":
            raise PlantParameterError(name, f"is an {v.causality}, not a parameter")
        return v

    def set_parameters(self, parameters: Mapping[str, float | bool], replace: bool = False) -> None:
        """Parameters for the next reset(), over those set before (replace: instead of them, every other
        parameter back at its start value); names are checked now, values by the FMU at reset."""
        checked = {}
        for name, value in parameters.items():
            v = self._require_parameter(name)
            if v.type == "Boolean":
                if not isinstance(value, bool):
                    raise PlantParameterError(name, f"must be true or false, got {value!r}")
            elif isinstance(value, bool) or not isinstance(value, (int, float)):
                raise PlantParameterError(name, f"must be a number, got {value!r}")
            checked[name] = value
        if replace:
            self._parameters.clear()
        self._parameters.update(checked)

    # --- simulation --------------------------------------------------------------------------
    def reset(self, start_time: float = 0.0) -> PlantState:
        """Back to the start values, apply the parameters, initialize at start_time (s)."""
        fmu = self._fmu
        self._messages.clear()
        self._log.clear()
        self._log_t = start_time
        try:
            if not self._fresh:
                fmu.reset()
            self._fresh = False
            for name, value in self._parameters.items():
                v = self._variables[name]
                try:
                    if v.type == "Boolean":
                        fmu.setBoolean([v.valueReference], [value])
                    else:
                        self._set_parameter_real([v.valueReference], [float(value)])
                except FMICallException:
                    raise PlantParameterError(name, self._messages[-1] if self._messages else "refused by the FMU") from None
            if self.fmi_version == 2:
                fmu.setupExperiment(startTime=start_time)
                fmu.enterInitializationMode()
            else:
                fmu.enterInitializationMode(startTime=start_time)
            fmu.exitInitializationMode()
        except FMICallException as error:
            raise self._failure(f"initialization failed ({error})") from None
        self._in[:] = 0.0
        self._ext_applied = False
        warnings = self._warnings
        status = self._c_get(*self._get_args)
        if status:
            self._check(status, "reading the initial outputs", warnings)
        return self._state(start_time)

    def step(self, t: float, dt: float, tau, tau_ext=None) -> PlantState:
        """Apply tau (N m per joint, held over the step) and tau_ext (N m, none: zero) from t to
        t + dt (s); the state at t + dt."""
        n, values = self.n_joints, self._in_values
        torques = tau.tolist() if tau.__class__ is np.ndarray else list(tau)
        if len(torques) != n:
            raise PlantError(f"tau at t = {t} s: expected {n} torques (one per joint), got {torques}")
        if tau_ext is not None or self._ext_applied:  # external torques stay zero unless given
            external = [0.0] * n if tau_ext is None else list(tau_ext)
            if len(external) != n:
                raise PlantError(f"tau_ext at t = {t} s: expected {n} torques (one per joint), got {external}")
            torques += external
            self._ext_applied = tau_ext is not None
        values[0:len(torques)] = torques
        self._log_t, warnings = t + dt, self._warnings
        # each call's status on its own: after a warning the next call still runs
        status = self._c_set(*self._set_args)
        if status:
            # the FMU refuses a non-finite input, changing nothing: checked here, off the per-step path
            if not all(map(math.isfinite, torques)):
                self._messages.clear()
                raise PlantError(f"non-finite torque at t = {t} s: tau = {list(tau)}, tau_ext = {tau_ext!r}")
            self._check(status, f"setting the torques at t = {t} s", warnings)
        self._t_value.value, self._dt_value.value = t, dt
        status = self._c_do_step(*self._step_args)
        if status:
            self._check(status, f"step from t = {t} s failed", warnings)
        status = self._c_get(*self._get_args)
        if status:
            self._check(status, f"reading the outputs at t = {t + dt} s", warnings)
        return self._state(t + dt)

    def close(self) -> None:
        if self._fmu is not None:
            self._fmu.freeInstance()
            self._fmu = None
            shutil.rmtree(self._unzipdir, ignore_errors=True)

    def __enter__(self) -> "PlantFmu":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
