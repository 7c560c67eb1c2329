"""A communication step needing more than the documented 1e6 RK4 sub-steps (step size / max_step) is
refused at once with an error naming max_step, so no doStep can run (nearly) forever: max_step = 1e-300
used to hang the plant in a loop that ignored SIGTERM."""

import subprocess
import sys
import textwrap

import pytest

from plant_fmu.plant import PlantError, PlantFmu

MAX_SUBSTEPS = 1_000_000  # README and variables.def: at most this many sub-steps per communication step


def test_tiny_max_step_is_an_error_not_a_hang(any_fmu):
    """Run in a child with a timeout: a regression would hang, and the child can be killed."""
    _, path = any_fmu
    script = textwrap.dedent(f"""
        import time
        from plant_fmu.plant import PlantError, PlantFmu
        with PlantFmu({str(path)!r}) as plant:
            plant.set_parameters({{"max_step": 1e-300}})
            plant.reset()
            start = time.perf_counter()
            try:
                plant.step(0.0, 1e-3, (1.0, 2.0))
            except PlantError as error:
                print(f"{{time.perf_counter() - start:.6f}} {{error}}")
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    elapsed, message = result.stdout.split(" ", 1)
    assert float(elapsed) < 0.1  # s: refused before integrating anything
    assert "max_step = 1e-300 s" in message and "raise max_step" in message


# max_step such that a 1 ms step needs exactly MAX_SUBSTEPS sub-steps (allowed, ~0.5 s), or one more
@pytest.mark.parametrize("steps_per_max_step, refused", [(MAX_SUBSTEPS - 1e-3, False), (MAX_SUBSTEPS + 0.5, True)])
def test_the_limit_is_the_documented_one(fmu3, steps_per_max_step, refused):
    dt = 1e-3  # s
    with PlantFmu(fmu3) as plant:
        plant.set_parameters({"max_step": dt / steps_per_max_step})
        plant.reset()
        if refused:
            with pytest.raises(PlantError, match=f"more than the {MAX_SUBSTEPS} allowed"):
                plant.step(0.0, dt, (0.0, 0.0))
        else:
            assert plant.step(0.0, dt, (0.0, 0.0)).t == dt


def test_refused_step_leaves_the_plant_where_it_was(fmu3):
    with PlantFmu(fmu3) as plant:
        plant.set_parameters({"max_step": 1e-12})
        before = plant.reset()
        with pytest.raises(PlantError, match="max_step"):
            plant.step(0.0, 1e-3, (1.0, 2.0))
        # the same instance takes a step that fits the limit from the same time and state
        after = plant.step(0.0, 1e-6, (1.0, 2.0))
    assert after.t == 1e-6 and abs(after.q[0] - before.q[0]) < 1e-9
