"""The points of a study: grid order, the random axes' distributions, Latin hypercube strata, seeds;
and the shipped studies resolve into valid scenarios."""

from pathlib import Path

import numpy as np
import pytest

from core.scenario import load_scenario
from sofntsm.study.points import resolve_points
from sofntsm.study.sampling import study_points
from sofntsm.study.study_file import load_study
from tests.study.studies import write_study

STUDIES = Path(__file__).parents[2] / "scenarios" / "studies"


def draws(tmp_path, axis: str, method: str = "random", samples: int = 400, seed: int = 7) -> np.ndarray:
    study = load_study(write_study(tmp_path, f'[sampling]\nmethod = "{method}"\nsamples = {samples}\nseed = {seed}\n'
                                             f'\n[[axes]]\nkey = "model.m2"\n{axis}\n'))
    return np.array([point.values[0][1] for point in study_points(study)])


def test_grid_axes_combine_first_axis_slowest_with_linspace_values(tmp_path):
    study = load_study(write_study(tmp_path, '[[axes]]\nkey = "model.m1"\nvalues = [0.4, 0.5]\n\n'
                                             '[[axes]]\nkey = "model.m2"\nlinspace = { start = 1.0, stop = 2.0, num = 3 }\n'
                                             '\n[repetitions]\ncount = 2\n'))
    points = study_points(study)
    assert [dict(p.values) for p in points[::2]] == [{"model.m1": m1, "model.m2": m2}
                                                     for m1 in (0.4, 0.5) for m2 in (1.0, 1.5, 2.0)]
    assert [p.seed for p in points] == [0, 1] * 6 and [p.index for p in points] == list(range(12))


def test_random_axes_follow_their_distributions_and_their_seed(tmp_path):
    uniform = draws(tmp_path, "uniform = { low = 1.0, high = 3.0 }")
    assert uniform.min() >= 1.0 and uniform.max() < 3.0 and abs(uniform.mean() - 2.0) < 0.1
    normal = draws(tmp_path, "normal = { mean = 1.5, std = 0.1 }")
    assert abs(normal.mean() - 1.5) < 0.02 and abs(normal.std() - 0.1) < 0.02
    log_uniform = draws(tmp_path, "log_uniform = { low = 0.1, high = 10.0 }")
    assert log_uniform.min() >= 0.1 and log_uniform.max() < 10.0 and abs(np.median(np.log10(log_uniform))) < 0.15
    assert np.array_equal(uniform, draws(tmp_path, "uniform = { low = 1.0, high = 3.0 }"))
    assert not np.array_equal(uniform, draws(tmp_path, "uniform = { low = 1.0, high = 3.0 }", seed=8))


def test_a_latin_hypercube_puts_one_draw_in_every_stratum(tmp_path):
    values = draws(tmp_path, "uniform = { low = 0.0, high = 1.0 }", method="latin_hypercube", samples=20)
    assert sorted(np.floor(values * 20).astype(int)) == list(range(20))
    independent = draws(tmp_path, "uniform = { low = 0.0, high = 1.0 }", samples=20)
    assert sorted(np.floor(independent * 20).astype(int)) != list(range(20))  # what the hypercube adds


def test_an_array_element_and_a_per_joint_axis_land_in_the_points_scenario(tmp_path):
    study = load_study(write_study(tmp_path, '[[axes]]\nkey = "plant.q0[1]"\nvalues = [1.9]\n\n'
                                             '[[axes]]\nkey = "controllers.sofntsm.beta"\nper_joint = true\nvalues = [30.0]\n',
                                   scenario="paper.toml"))
    base = load_scenario(study.scenario_path)
    (point,) = resolve_points(study, study_points(study), base, tmp_path / "points")
    assert point.scenario.plant_parameters["q1_start"] == 0.2 and point.scenario.plant_parameters["q2_start"] == 1.9
    assert point.scenario.controller_options["sofntsm"].beta == (30.0, 30.0)
    assert point.scenario.duration_s == 0.2 and point.scenario.model == base.model


@pytest.mark.parametrize("name, runs", [("paper_monte_carlo", 96), ("sofntsm_gains", 16)])
def test_the_shipped_studies_resolve_into_valid_scenarios(tmp_path, name, runs):
    study = load_study(STUDIES / f"{name}.toml")
    points = resolve_points(study, study_points(study), load_scenario(study.scenario_path), tmp_path)
    assert len(points) * len(study.controllers) == runs
    assert len({point.digest for point in points}) == len(points)
