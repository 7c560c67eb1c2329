"""The points of a study: every combination of the grid axes' values (the first axis slowest), times
the draws of the random axes, times the repetition seeds.

The random axes are drawn together, `samples` rows of one unit cube: independent uniform numbers
(numpy's default generator, seeded) for "random", a Latin hypercube (scipy.stats.qmc, seeded) for
"latin_hypercube"; each column is then mapped through its distribution's quantile function. The
draws depend only on the study file, so a study is the same on every engine and worker count."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sofntsm.study.study_file import Axis, Study, StudyError


@dataclass(frozen=True)
class Point:
    index: int  # the point's place in the study, the order of the table
    values: tuple[tuple[str, Any], ...]  # (axis key, value) in the study's axis order
    seed: int | None  # the repetition seed; None without repetitions


def unit_draws(study: Study, n_axes: int) -> np.ndarray:
    """(samples, n_axes) numbers in [0, 1): the random axes' draws before their distributions."""
    if study.sampling_method == "latin_hypercube":
        from scipy.stats import qmc

        return qmc.LatinHypercube(d=n_axes, seed=np.random.default_rng(study.sampling_seed)).random(study.samples)
    return np.random.default_rng(study.sampling_seed).random((study.samples, n_axes))


def quantile(axis: Axis, u: np.ndarray) -> np.ndarray:
    """The values of a random axis at unit draws u."""
    first, second = axis.parameters
    if axis.kind == "uniform":
        return first + (second - first) * u
    if axis.kind == "log_uniform":
        return np.exp(math.log(first) + (math.log(second) - math.log(first)) * u)
    if axis.kind == "normal":
        from scipy.stats import norm

        return norm.ppf(u, loc=first, scale=second)
    raise AssertionError(axis.kind)


def study_points(study: Study) -> list[Point]:
    grid = [axis for axis in study.axes if axis.is_grid]
    random_axes = [axis for axis in study.axes if not axis.is_grid]
    if random_axes:
        if study.samples == 0:
            raise StudyError(study.path, "sampling.samples", "missing: the random axes need a number of samples")
        u = unit_draws(study, len(random_axes))
        columns = [quantile(axis, u[:, i]) for i, axis in enumerate(random_axes)]
        draws = [tuple(float(column[row]) for column in columns) for row in range(study.samples)]
    else:
        draws = [()]
    points = []
    for grid_values in itertools.product(*(axis.values for axis in grid)):
        for drawn in draws:
            by_key = dict(zip((axis.key for axis in grid), grid_values))
            by_key.update(zip((axis.key for axis in random_axes), drawn))
            values = tuple((axis.key, by_key[axis.key]) for axis in study.axes)
            for seed in study.seeds:
                points.append(Point(len(points), values, seed))
    return points
