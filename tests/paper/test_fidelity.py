"""docs/paper_fidelity.md is what scripts/paper_fidelity.py writes now, and the reference motions it
argues with are the motions they claim to be."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from controller.mobayen import MobayenOptions
from controller.sofntsm import SofntsmOptions
from core.scenario import load_scenario

ROOT = Path(__file__).parents[2]


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def motions():
    return _script("paper_motions")


@pytest.fixture(scope="module")
def paper():
    return load_scenario(ROOT / "scenarios" / "paper.toml")


def test_the_shipped_document_is_what_the_script_writes_now():
    """The whole document regenerated (about 20 s of runs, the 0.1 ms reading the most): nothing cached."""
    fidelity = _script("paper_fidelity")
    assert fidelity.DOC.read_text() == fidelity.generate(), "rerun scripts/paper_fidelity.py"


def _derivative(motion, values):
    return np.gradient(values, motion.t, axis=0)


def test_the_sigma_zero_motion_keeps_sigma_at_zero_from_the_stated_initial_state(motions, paper):
    o = SofntsmOptions()
    motion = motions.sofntsm_sliding_motion(paper)
    e0, edot0 = motions.initial_error(paper)
    np.testing.assert_allclose(motion.e[0], e0, atol=1e-12)
    np.testing.assert_allclose(motion.edot[0], edot0, atol=1e-12)
    alpha, k1, k2, r = np.array(o.alpha), np.array(o.k1), np.array(o.k2), o.q / o.p
    s = motion.edot + alpha * motion.e
    sigma = _derivative(motion, s) + k1 * s + k2 * np.sign(s) * np.abs(s) ** r  # eq. (8), first case of (9)
    assert np.max(np.abs(sigma[5:-5])) < 1e-3 * np.max(np.abs(s))
    np.testing.assert_allclose(_derivative(motion, motion.e)[5:-5], motion.edot[5:-5], atol=1e-6)
    assert abs(motion.edot[-1]).max() < 1e-6 and np.all(np.abs(s[motion.t > 1.0]) < 1e-12)  # s = 0 in finite time


def test_the_linear_surface_and_mobayen_surface_motions(motions, paper):
    e0, edot0 = motions.initial_error(paper)
    linear = motions.sofntsm_linear_surface_motion(paper)
    np.testing.assert_allclose(linear.iae(), np.abs(e0) / np.array(SofntsmOptions().alpha), rtol=1e-6)
    o = MobayenOptions()
    surface = motions.mobayen_surface_motion(paper)
    r0 = edot0 + o.lam * e0
    rho = surface.edot + o.lam * surface.e - r0 * np.exp(-o.upsilon * surface.t)[:, None]
    assert np.max(np.abs(rho)) < 1e-12  # on the surface s = H rho = 0 throughout
    np.testing.assert_allclose(_derivative(surface, surface.edot)[5:-5], surface.eddot[5:-5], rtol=1e-3, atol=1e-3)


def test_the_isv_of_exact_tracking_is_the_torque_that_moves_the_fmu_along_the_reference(motions, paper):
    """Fed open loop to the plant FMU started on the reference, the torque the ISV integrates keeps the
    arm on it: the torque (model, disturbance, payload step) is the plant's."""
    from plant_fmu.plant import PlantFmu

    t_end, dt = 2.5, motions.GRID_S
    scenario = paper.with_duration(t_end)
    ref = scenario.reference.sample_many(np.array([0.0]))
    parameters = dict(scenario.plant_parameters, q1_start=ref.q[0, 0], q2_start=ref.q[0, 1],
                      qdot1_start=ref.qd[0, 0], qdot2_start=ref.qd[0, 1], max_step=dt)
    torques = motions.tracking_torques(scenario, motions.exact_tracking_motion(scenario), payload_step=True)
    with PlantFmu() as plant:
        plant.set_parameters(parameters)
        plant.reset(0.0)
        t = np.arange(round(t_end / dt)) * dt
        for k, t_k in enumerate(t):
            state = plant.step(t_k, dt, 0.5 * (torques[k] + torques[k + 1]))
    q_ref = scenario.reference.sample_many(np.array([t_end])).q[0]
    assert np.max(np.abs(state.q - q_ref)) < 1e-3
    wrong = dict(parameters, load_change=False)
    with PlantFmu() as plant:  # the same torque without the payload step drifts off: the test sees the load
        plant.set_parameters(wrong)
        plant.reset(0.0)
        for k, t_k in enumerate(t):
            state = plant.step(t_k, dt, 0.5 * (torques[k] + torques[k + 1]))
    assert np.max(np.abs(state.q - q_ref)) > 1e-2


def test_every_table_of_the_document_keeps_its_columns():
    """A "|" left unescaped in a quoted formula or a reason would split a cell."""
    import re

    widths, tables = [], []
    for line in (ROOT / "docs" / "paper_fidelity.md").read_text().splitlines() + [""]:
        if line.startswith("|"):
            widths.append(len(re.findall(r"(?<!\\)\|", line)))
        elif widths:
            tables.append(widths)
            widths = []
    assert len(tables) >= 6
    for table in tables:
        assert len(set(table)) == 1, table
