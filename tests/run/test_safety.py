"""Safety paths of the direct loop end in a defined safe state: a non-finite torque never reaches
the plant and stops the run with its trace kept; a torque over its limit is clamped and counted."""

from pathlib import Path

import numpy as np
import pytest

from controller.reference import ReferenceSample
from plant_fmu.plant import PlantFmu
from sofntsm.cli import EXIT_SAFE_STOP, main
from core.hardware import DirectHardware
from core.loop import SignalClash, run_loop
from core.measurement import Identity

PAPER = (Path(__file__).parents[2] / "scenarios" / "paper.toml").resolve()


class StillReference:
    n_joints = 2

    def __call__(self, t):
        zero = np.zeros(2)
        return ReferenceSample(np.array([0.2, 2.1]), zero, zero, zero)


class FailingController:
    """Holds a constant torque, then returns NaN from step `fail_at` on."""

    n_joints, period_s = 2, 1e-3

    def __init__(self, fail_at: int):
        self.fail_at, self.k = fail_at, 0

    def reset(self, t0, q0, qdot0):
        self.k = 0

    def step(self, t, q, qdot):
        self.k += 1
        return np.array([np.nan, 1.0]) if self.k > self.fail_at else np.array([20.0, 5.0])

    def signals(self):
        return {}


class RecordingPlant(PlantFmu):
    def __init__(self):
        super().__init__()
        self.torques = []

    def step(self, t, dt, tau, tau_ext=None):
        self.torques.append(np.array(tau, dtype=float))
        return super().step(t, dt, tau, tau_ext)


def test_non_finite_torque_stops_the_run_before_the_plant_sees_it():
    with RecordingPlant() as plant:
        hardware = DirectHardware(plant, 1e-3, Identity())
        result = run_loop(FailingController(fail_at=100), hardware, StillReference(), 1e-3, 1000)
    assert result.safe_stop is not None and "non-finite torque" in result.safe_stop
    assert result.trace.length == 100  # every complete period is kept
    assert len(plant.torques) == 100 and all(np.all(np.isfinite(tau)) for tau in plant.torques)
    assert [(event.text.startswith("safe stop"), event.severity) for event in result.events][-1:] == [(True, "error")]


def test_torque_over_the_limit_is_clamped_counted_and_traced_as_applied():
    with RecordingPlant() as plant:
        hardware = DirectHardware(plant, 1e-3, Identity(), torque_limit_nm=np.array([10.0, 10.0]))
        result = run_loop(FailingController(fail_at=10**9), hardware, StillReference(), 1e-3, 50)
    assert hardware.clamped_commands == 50
    np.testing.assert_array_equal(plant.torques[0], [10.0, 5.0])
    np.testing.assert_array_equal(result.trace["tau_applied"], plant.torques)  # what the plant got, each period
    assert np.all(result.trace["tau"] == [20.0, 5.0])  # the command, as the controller gave it


class ClashingController(FailingController):
    def __init__(self, signal: str):
        super().__init__(fail_at=10**9)
        self.signal = signal

    def signals(self):
        return {"s": np.zeros(2), self.signal: np.ones(2)}


@pytest.mark.parametrize("signal, source", [("tau", "measured"), ("q", "measured"), ("tau_applied", "measured"),
                                            ("q_true", "hardware"),
                                            ("m2_actual", "hardware")])
def test_a_controller_signal_may_not_overwrite_a_measured_or_hardware_one(signal, source):
    with RecordingPlant() as plant:
        hardware = DirectHardware(plant, 1e-3, Identity())
        with pytest.raises(SignalClash, match=rf"trace signal '{signal}': the controller gives one of the {source}"):
            run_loop(ClashingController(signal), hardware, StillReference(), 1e-3, 10)
    assert plant.torques == []  # found at the first period, before any torque reached the plant


def test_distinct_controller_signals_are_recorded_beside_the_others():
    with RecordingPlant() as plant:
        result = run_loop(ClashingController("s_extra"), DirectHardware(plant, 1e-3, Identity()), StillReference(),
                          1e-3, 10)
    assert {"s", "s_extra", "q", "tau", "q_true", "m2_actual"} <= set(result.trace.names())


def nan_torque(monkeypatch) -> None:
    """computed_torque returns NaN torques from its first period: a broken controller (gains within
    their bounds give no such torque any more)."""
    from controller.computed_torque import ComputedTorque

    monkeypatch.setattr(ComputedTorque, "step", lambda self, t, q, qdot: np.full(self.n_joints, np.nan))


def test_cli_run_that_ends_in_a_safe_stop_exits_non_zero_and_keeps_its_trace(tmp_path, capsys, monkeypatch):
    nan_torque(monkeypatch)
    scenario = tmp_path / "unstable.toml"
    scenario.write_text(f'include = "{PAPER}"\n[scenario]\ncontroller = "computed_torque"\n')
    out = tmp_path / "out"
    code = main(["run", str(scenario), "--out", str(out), "--duration", "0.05"])
    err = capsys.readouterr().err
    assert code == EXIT_SAFE_STOP, err
    assert "safe stop" in err
    assert (out / "trace.csv").exists() and (out / "metrics.json").exists()
    assert '"safe_stop": "t = 0.000000 s: the controller returned a non-finite torque' in (out / "metrics.json").read_text()
