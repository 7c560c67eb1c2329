"""The paper's Section 4 against the plant FMU on the direct loop: what the issue says must hold."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from controller.two_link import TwoLinkArm
from sofntsm.run import run_direct, run_on_bus
from core.scenario import load_scenario

SCENARIOS = Path(__file__).parents[2] / "scenarios"


@pytest.fixture(scope="module")
def paper():
    return load_scenario(SCENARIOS / "paper.toml")


@pytest.fixture(scope="module")
def sofntsm_run(paper):
    return run_direct(paper, "sofntsm")


@pytest.fixture(scope="module")
def boukattaya_run(paper):
    return run_direct(paper, "boukattaya")


def tracking_error(run):
    trace = run.result.trace
    return trace["t"], trace["q_true"] - trace["q_desired"]


def test_sofntsm_converges_and_holds_through_the_load_change(sofntsm_run):
    t, e = tracking_error(sofntsm_run)
    assert sofntsm_run.result.safe_stop is None
    assert t[-1] == pytest.approx(5.0 - 1e-3)
    assert np.abs(e[t >= 1.5]).max() < 1e-3
    # the load change really happened inside the window checked above
    m2 = sofntsm_run.result.trace["m2_actual"]
    assert m2[t < 2.0].max() == 1.5 and m2[t >= 2.0].min() == 2.0
    assert any("load change" in text for _, text, _ in sofntsm_run.result.events)


def test_the_load_change_is_one_event_from_the_fmu_at_2_s_direct_and_over_the_bus(sofntsm_run, paper):
    bus_run = run_on_bus(paper, "sofntsm")
    for run in (sofntsm_run, bus_run):
        loads = [event for event in run.result.events if event.text.startswith("load change")]
        assert len(loads) == 1, run.result.events
        assert loads[0].t_s == pytest.approx(2.0) and loads[0].severity == "info"
        assert loads[0].text == "load change, m2 = 2 kg"  # the FMU's own message, its time prefix dropped
    trace = sofntsm_run.result.trace
    assert "m2" not in trace and "m2_actual" in trace  # under the FMU's variable name


def test_sofntsm_torque_is_continuous_while_boukattaya_chatters(sofntsm_run, boukattaya_run):
    smooth = sofntsm_run.metrics.joints
    chattering = boukattaya_run.metrics.joints
    for j in range(2):
        assert chattering[j].chattering_nm_per_s >= 10 * smooth[j].chattering_nm_per_s
    # continuity: after the first instants, SOFNTSM's torque changes by a bounded amount per period
    t, tau = sofntsm_run.result.trace["t"], sofntsm_run.result.trace["tau"]
    steps = np.abs(np.diff(tau[t >= 0.5], axis=0))
    assert steps.max() < 0.5  # N m per 1 ms period
    t_b, tau_b = boukattaya_run.result.trace["t"], boukattaya_run.result.trace["tau"]
    assert np.abs(np.diff(tau_b[t_b >= 0.5], axis=0)).max() > 10 * steps.max()


def test_dead_zone_freezes_the_adaptive_gains(sofntsm_run, paper):
    trace = sofntsm_run.result.trace
    sigma_norm = np.linalg.norm(trace["sigma"], axis=1)
    v_hat = trace["v_hat"]
    epsilon = paper.controller_options["sofntsm"].epsilon
    inside = sigma_norm[:-1] < epsilon
    change = np.abs(np.diff(v_hat, axis=0)).max(axis=1)
    assert inside.sum() > 1000 and (~inside).sum() > 10  # both regimes occur in the run
    assert np.all(change[inside] == 0.0)
    assert np.all(change[~inside] > 0.0)


def test_computed_torque_with_exact_model_tracks_to_discretization_precision(paper):
    """Exact model, no disturbance, no load change: the only error left is the zero-order hold's,
    first order in the period."""
    plant = {k: v for k, v in paper.plant_parameters.items() if not k.startswith("d")}
    plant["load_change"] = False
    truth = TwoLinkArm(m1=0.5, m2=1.5, l1=1.0, l2=0.85, J1=5.0, J2=5.0, g=9.81)
    errors = {}
    for period in (1e-3, 5e-4):
        exact = replace(paper, plant_parameters=plant, model=truth, period_s=period, duration_s=3.0)
        t, e = tracking_error(run_direct(exact, "computed_torque"))
        errors[period] = np.abs(e[t >= 2.0]).max()
    assert errors[1e-3] < 1e-5
    assert 1.6 < errors[1e-3] / errors[5e-4] < 2.5  # halving the period halves the error


def test_noise_case_stays_bounded():
    run = run_direct(load_scenario(SCENARIOS / "paper_noise.toml"), "sofntsm")
    t, e = tracking_error(run)
    assert run.result.safe_stop is None
    assert np.all(np.isfinite(run.result.trace["tau"]))
    assert np.abs(e[t >= 1.5]).max() < 0.05  # rad; the noise itself has a standard deviation of 0.032 rad
    assert run.metrics.joints[0].peak_torque_nm < 200
    # and the controller did see noisy positions
    measured_minus_true = run.result.trace["q"] - run.result.trace["q_true"]
    assert 0.02 < measured_minus_true.std() < 0.045


def test_the_urdf_of_table_1_tracks_as_the_analytic_model(tmp_path, sofntsm_run):
    """[model] type = "urdf": controller/models/two_link_paper.urdf is eq. 22 with Table 1's nominal
    values (J1, J2 as reflected rotor inertias), the same model as type = "two_link" up to rounding,
    so the run on the two-link FMU follows the analytic model's run to rounding too."""
    text = (SCENARIOS / "paper.toml").read_text()
    path = tmp_path / "paper_urdf.toml"
    path.write_text(text[: text.index("[model]")] + '[model]\ntype = "urdf"\nurdf = "two_link_paper.urdf"\n\n'
                    + text[text.index("# eq. (23)"):])
    scenario = load_scenario(path)
    assert type(scenario.model).__name__ == "UrdfModel" and scenario.n_joints == 2
    run = run_direct(scenario, "sofntsm")
    expected, actual = sofntsm_run.result.trace, run.result.trace
    assert run.result.safe_stop is None and actual.length == expected.length
    np.testing.assert_allclose(actual["q_true"], expected["q_true"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(actual["tau"], expected["tau"], rtol=0, atol=1e-8)
    for metric, per_joint in sofntsm_run.metrics.to_dict().items():
        assert run.metrics.to_dict()[metric] == pytest.approx(per_joint, rel=1e-6), metric
