"""A plant that fails or diverges ends the run in its safe state with the trace kept (exit 3), the
same in the direct loop as over the bus."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.hardware import DirectHardware
from core.loop import run_loop
from core.measurement import Identity
from plant_fmu.plant import PlantError, PlantFmu
from tests.run.test_safety import StillReference

PAPER = (Path(__file__).parents[2] / "scenarios" / "paper.toml").resolve()
EXIT_SAFE_STOP = 3


class HoldingController:
    n_joints, period_s = 2, 1e-3

    def reset(self, t0, q0, qdot0):
        pass

    def step(self, t, q, qdot):
        return np.array([1.0, 0.5])

    def signals(self):
        return {}


class FailingPlant(PlantFmu):
    """Fails its step number `fail_at` (from 0) as a diverged FMU does."""

    def __init__(self, fail_at: int):
        super().__init__()
        self.fail_at, self.steps = fail_at, 0

    def step(self, t, dt, tau, tau_ext=None):
        self.steps += 1
        if self.steps > self.fail_at:
            raise PlantError(f"step from t = {t} s failed: the state became non-finite (test)")
        return super().step(t, dt, tau, tau_ext)


def test_a_plant_failure_in_the_direct_loop_is_a_safe_stop_with_the_trace_kept():
    with FailingPlant(fail_at=7) as plant:
        hardware = DirectHardware(plant, 1e-3, Identity())
        result = run_loop(HoldingController(), hardware, StillReference(), 1e-3, 100)
    assert result.safe_stop is not None
    assert "the plant FMU failed" in result.safe_stop and "became non-finite (test)" in result.safe_stop
    assert result.trace.length == 7  # the periods whose plant step completed
    assert np.allclose(result.trace["t"], np.arange(7) * 1e-3)
    assert [event.severity for event in result.events if "safe stop" in event.text] == ["error"]


# within the FMU's declared bounds, non-finite in the first step (before a drive's plausibility checks):
# an arm of micrograms and micrometres without rotor inertia, and its link 2 so under 1e6 N m
@pytest.mark.parametrize("plant_line", ["m1 = 1e-6\nm2 = 1e-6\nl1 = 1e-6\nl2 = 1e-6\nJ1 = 0.0\nJ2 = 0.0",
                                        "m2 = 1e-6\nl2 = 1e-6\nJ2 = 0.0\nd2_offset = 1e6"])
@pytest.mark.parametrize("bus", ["direct", "virtual"])
def test_a_diverging_plant_safe_stops_with_its_trace_on_both_transports(tmp_path, bus, plant_line):
    scenario = tmp_path / "diverging.toml"
    scenario.write_text(f'include = "{PAPER}"\n[scenario]\nname = "diverging"\nduration_s = 0.05\n'
                        f"[plant]\n{plant_line}\n")
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", "sofntsm.cli", "run", str(scenario), "--bus", bus,
                             "--out", str(out), "--rerun", "none"], capture_output=True, text=True, timeout=120)
    assert result.returncode == EXIT_SAFE_STOP, result.stderr
    assert "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith("sofntsm run: safe stop: ")
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["safe_stop"] and ("plant FMU failed" in summary["safe_stop"])
    assert (out / "trace.csv").exists() and (out / "trace.npz").exists()
