"""Phase resampling and the distance at a common phase."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from demosift.stats.phase import phase_distances, phase_resample


def test_resample_keeps_the_ends_and_interpolates_linearly():
    x = np.c_[np.arange(5.0), 10 * np.arange(5.0)]
    r = phase_resample(x, 9)
    assert r.shape == (9, 2)
    np.testing.assert_allclose(r[[0, -1]], x[[0, -1]])
    np.testing.assert_allclose(r[:, 0], np.linspace(0, 4, 9))  # a line stays a line
    np.testing.assert_allclose(phase_resample(np.ones((1, 3)), 4), np.ones((4, 3)))
    np.testing.assert_allclose(phase_resample(np.arange(3.0), 3)[:, 0], [0, 1, 2])
    with pytest.raises(ValueError, match="n_points"):
        phase_resample(x, 1)
    with pytest.raises(ValueError, match="T >= 1"):
        phase_resample(np.zeros((0, 2)))


def test_the_same_motion_at_another_pace_is_close_an_extra_motion_is_not():
    def path(t_len, bump=False):
        u = np.linspace(0, 1, t_len)
        x = np.c_[np.cos(np.pi * u), np.sin(np.pi * u)]
        if bump:  # an extra excursion in the middle of the movement
            x[:, 0] += 0.5 * np.exp(-(((u - 0.5) / 0.08) ** 2))
        return x

    d = phase_distances([path(60), path(150), path(90, bump=True)])
    assert d.shape == (3, 3) and np.allclose(d, d.T) and np.all(np.diag(d) == 0)
    assert d[0, 1] < 0.01  # the same path, 2.5 times slower
    assert d[0, 2] > 10 * d[0, 1] and d[1, 2] > 10 * d[0, 1]
    with pytest.raises(ValueError, match="same features"):
        phase_distances([np.zeros((5, 2)), np.zeros((5, 3))])
    assert phase_distances([]).shape == (0, 0)


@settings(max_examples=30, deadline=None)
@given(
    lengths=st.lists(st.integers(1, 40), min_size=2, max_size=5),
    seed=st.integers(0, 2**16),
    shift=st.floats(-5, 5),
)
def test_a_metric_that_a_common_shift_does_not_change(lengths, seed, shift):
    rng = np.random.default_rng(seed)
    trajs = [rng.normal(size=(n, 3)) for n in lengths]
    d = phase_distances(trajs, 10)
    assert np.all(d >= 0) and np.allclose(d, d.T) and np.allclose(np.diag(d), 0)
    e = len(trajs)
    for i in range(e):  # the triangle inequality
        for j in range(e):
            assert np.all(d[i, j] <= d[i] + d[:, j] + 1e-9)
    np.testing.assert_allclose(phase_distances([t + shift for t in trajs], 10), d, atol=1e-9)
