"""The uint8 fast path of LeRobot's histogram quantiles gives the general path's numbers."""

from __future__ import annotations

import numpy as np
import pytest

from demosift.data.formats import lerobot_stats


@pytest.mark.parametrize("kind", ["uniform", "narrow", "constant_column", "two_values"])
def test_byte_quantiles_equal_the_histogram_quantiles(kind):
    rng = np.random.default_rng(len(kind))
    if kind == "uniform":
        values = rng.integers(0, 256, (50_000, 3))
    elif kind == "narrow":
        values = rng.normal(120, 3, (7_000, 3)).clip(0, 255)
    elif kind == "constant_column":
        values = rng.integers(0, 256, (999, 3))
        values[:, 1] = 7
    else:
        values = rng.choice([0, 255], (1_001, 3))
    values = values.astype(np.uint8)
    as_float = values.astype(np.float64)
    low, high = as_float.min(axis=0), as_float.max(axis=0)
    expected = lerobot_stats._histogram_quantiles(as_float, low, high)
    np.testing.assert_array_equal(lerobot_stats._byte_quantiles(values, low, high), expected)


def test_byte_stats_equal_the_float_path():
    rng = np.random.default_rng(0)
    values = rng.integers(0, 256, (20_000, 3)).astype(np.uint8)
    fast = lerobot_stats._vector_stats(values)
    slow = lerobot_stats._vector_stats(values.astype(np.int16))  # the general path
    for key in lerobot_stats.STAT_KEYS:
        np.testing.assert_allclose(fast[key], slow[key], rtol=1e-12, err_msg=key)
    assert fast["min"].dtype == np.int64 and fast["count"][0] == 20_000
