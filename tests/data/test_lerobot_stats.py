"""LeRobot statistics: vectorised histogram quantiles equal a plain numpy.histogram reference."""

from __future__ import annotations

import numpy as np
import pytest

from demosift.data.formats import lerobot_stats as ls


def reference_quantile(column: np.ndarray, q: float) -> float:
    """LeRobot's RunningQuantileStats, one column, one update, written out plainly."""
    edges = np.linspace(column.min() - 1e-10, column.max() + 1e-10, ls.HISTOGRAM_BINS + 1)
    cumulative = np.cumsum(np.histogram(column, bins=edges)[0])
    target = q * len(column)
    i = int(np.searchsorted(cumulative, target))
    if i == 0:
        return float(edges[0])
    if i >= len(cumulative):
        return float(edges[-1])
    inside = cumulative[i] - cumulative[i - 1]
    if inside == 0:
        return float(edges[i])
    return float(edges[i] + (target - cumulative[i - 1]) / inside * (edges[i + 1] - edges[i]))


@pytest.mark.parametrize(
    "values",
    [
        np.random.default_rng(0).normal(size=(300, 4)),
        np.random.default_rng(1).integers(0, 5, size=(60, 3)).astype(float),  # ties on edges
        np.linspace(-1, 1, 21)[:, None],
        np.full((10, 2), 3.0),  # constant
        np.random.default_rng(2).uniform(size=(7, 1)),
    ],
)
def test_quantiles_equal_the_reference(values):
    stats = ls.feature_stats(values, kind="vector")
    for k, q in zip(ls.QUANTILE_KEYS, ls.QUANTILES):
        expected = [reference_quantile(values[:, j], q) for j in range(values.shape[1])]
        np.testing.assert_allclose(stats[k], expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(stats["std"], values.std(axis=0), atol=1e-9)
    assert stats["count"].tolist() == [len(values)]


def test_nonfinite_values_are_left_out_and_pooling_is_exact():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(40, 2)), rng.normal(2, 3, size=(25, 2))
    a[[3, 9], 1] = np.nan
    pooled = ls.aggregate([ls.feature_stats(a, kind="vector"), ls.feature_stats(b, kind="vector")])
    both = np.concatenate([a, b])
    for j in range(2):
        col = both[np.isfinite(both[:, j]), j]
        assert pooled["mean"][j] == pytest.approx(col.mean(), rel=1e-12)
        assert pooled["std"][j] == pytest.approx(col.std(), rel=1e-9)
        assert pooled["min"][j] == col.min() and pooled["max"][j] == col.max()
    assert pooled["count"].tolist() == [65]


def test_image_stats_shape_and_sampling():
    images = np.random.default_rng(4).integers(0, 256, (250, 8, 8, 3), dtype=np.uint8)
    stats = ls.feature_stats(images, kind="image")
    assert stats["mean"].shape == (3, 1, 1) and stats["count"].tolist() == [100]
    sample = images[ls.image_sample_indices(250)].reshape(-1, 3) / 255.0
    np.testing.assert_allclose(stats["std"].ravel(), sample.std(axis=0), rtol=1e-9)
    assert ls.image_sample_indices(50).tolist() == list(range(50))
    assert len(ls.image_sample_indices(20_000)) == int(20_000**0.75)
    assert ls.downsample_image(np.zeros((1, 600, 400, 3))).shape == (1, 150, 100, 3)


@pytest.mark.parametrize("dtype", [np.float32, np.int64])
def test_episode_stats_equal_per_episode_stats(dtype):
    rng = np.random.default_rng(5)
    lengths = [2, 17, 60, 5, 33]
    values = (rng.normal(size=(sum(lengths), 3)) * 10).astype(dtype)
    values[17:19] = values[17]  # repeated values inside an episode
    batched = ls.episode_stats(values, lengths)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    for s, n, got in zip(starts, lengths, batched):
        want = ls.feature_stats(values[s : s + n], kind="vector")
        for k in ls.STAT_KEYS:
            assert np.asarray(got[k]).dtype == np.asarray(want[k]).dtype, k
            np.testing.assert_allclose(got[k], want[k], rtol=1e-12, atol=1e-12, err_msg=k)
    scalars = ls.episode_stats(np.arange(10), [4, 6])
    assert scalars[1]["min"].tolist() == [4] and scalars[1]["q50"].shape == (1,)
