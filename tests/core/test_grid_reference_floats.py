"""core.loop.GridReference.sample_floats, the controller's and the loop's look-up: the values of the
whole grid sampled at once, in the loop's order, after jumps and near-grid instants, and with array
look-ups (which may change the block) in between."""

import numpy as np
import pytest

from core.loop import GridReference
from core.references import paper_reference


def expected_row(whole, k):
    return tuple(tuple(field[k].tolist()) for field in whole)


@pytest.mark.parametrize("block_s", [0.0137, 0.5, 100.0])
def test_float_samples_in_order_and_after_jumps(block_s):
    reference, t0, period_s, n_steps = paper_reference(), 0.25, 1e-3, 3001
    whole = reference.sample_many(t0 + np.arange(n_steps) * period_s)
    grid = GridReference(reference, t0, period_s, n_steps, block_s=block_s)
    order = list(range(n_steps)) + [17, 18, 19, 3000, 0, 1, 2999, 1500, 1502, 1503, 40]
    for k in order:
        assert grid.sample_floats(t0 + k * period_s) == expected_row(whole, k), k


def test_float_samples_near_the_grid_and_between_array_look_ups():
    reference, period_s, n_steps = paper_reference(), 1e-3, 2500
    whole = reference.sample_many(np.arange(n_steps) * period_s)
    grid = GridReference(reference, 0.0, period_s, n_steps, block_s=0.5)
    for k in range(n_steps):
        if k % 7 == 3:
            grid(((k + 1700) % n_steps) * period_s)  # another block for the array look-up
        if k % 11 == 0:  # within the grid's tolerance of t_k, not equal to it
            assert grid.sample_floats(k * period_s + 1e-13) == expected_row(whole, k)
        assert grid.sample_floats(k * period_s) == expected_row(whole, k), k


def test_float_samples_off_the_grid_are_passed_through():
    reference = paper_reference()
    grid = GridReference(reference, 0.0, 1e-3, 10)
    for t in (0.0005, 0.01, 5.0):
        assert grid.sample_floats(t) == tuple(tuple(field.tolist()) for field in reference(t))
