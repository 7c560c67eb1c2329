"""core.loop.GridReference samples the reference a block at a time: the same values as the whole
grid sampled at once, and a table that does not grow with the run's length."""

import numpy as np
import pytest

from core.loop import GridReference
from core.references import paper_reference


@pytest.mark.parametrize("block_s", [0.0137, 0.5, 2.0, 100.0])
def test_blocked_reference_gives_the_whole_grid_values(block_s):
    reference, t0, period_s, n_steps = paper_reference(), 0.25, 1e-3, 3001
    whole = reference.sample_many(t0 + np.arange(n_steps) * period_s)
    grid = GridReference(reference, t0, period_s, n_steps, block_s=block_s)
    for k in list(range(n_steps)) + [17, 3000, 0, 2999, 1500]:  # in order, then jumping back and forth
        sample = grid(t0 + k * period_s)
        for field, table in zip(sample, whole):
            assert np.array_equal(field, table[k])


def test_off_grid_and_beyond_the_run_are_passed_through():
    reference = paper_reference()
    grid = GridReference(reference, 0.0, 1e-3, 10)
    for t in (0.0005, 0.01, 5.0):
        assert all(np.array_equal(a, b) for a, b in zip(grid(t), reference(t)))


def test_the_table_holds_one_block_whatever_the_run_length():
    grid = GridReference(paper_reference(), 0.0, 1e-3, 10**12, block_s=2.0)  # 31 700 years of periods
    grid(0.0)
    grid(123456.789)
    assert grid._table.q.shape == (2000, 2)
