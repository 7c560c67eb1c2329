"""bridge.timing.percentiles_us: p50 and p99 as np.percentile gives them (linear interpolation), in us."""

import numpy as np
import pytest

from bridge.timing import percentiles_us


@pytest.mark.parametrize("n", [1, 2, 3, 10, 101, 5000])
def test_percentiles_are_numpys(n):
    values = np.random.default_rng(n).exponential(1e-4, n)
    got = percentiles_us(list(values))
    p50, p99 = np.percentile(values, [50, 99])
    assert got["p50_us"] == pytest.approx(p50 * 1e6, rel=1e-12)
    assert got["p99_us"] == pytest.approx(p99 * 1e6, rel=1e-12)
    assert got["max_us"] == values.max() * 1e6


def test_no_values_no_percentiles():
    assert percentiles_us([]) == {}
