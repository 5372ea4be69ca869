import numpy as np
import pytest

from demosift.experiments.stats import (
    auroc,
    bootstrap_ci,
    estimate,
    paired_difference,
    precision_recall,
    standard_error,
)


def test_standard_error_matches_formula():
    x = np.array([0.5, 0.7, 0.6, 0.9])
    assert standard_error(x) == pytest.approx(x.std(ddof=1) / 2)
    assert standard_error(np.array([0.3])) == 0.0


def test_bootstrap_interval_contains_mean_and_is_seeded():
    rng = np.random.default_rng(1)
    x = rng.normal(0.6, 0.1, size=8)
    low, high = bootstrap_ci(x, seed=3)
    assert low < x.mean() < high
    assert bootstrap_ci(x, seed=3) == (low, high)
    # a 95% interval of the mean is roughly mean +- 2 SE
    se = standard_error(x)
    assert high - low == pytest.approx(2 * 1.96 * se, rel=0.35)


def test_paired_difference_uses_pairs():
    base = np.array([0.2, 0.5, 0.8])
    treated = base + 0.1
    d = paired_difference(treated, base)
    assert d.mean == pytest.approx(0.1)
    assert d.se == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError):
        paired_difference(treated, base[:2])


def test_estimate_format():
    e = estimate(np.array([0.6, 0.65]))
    assert e.fmt().startswith("62.5 ±")


def test_precision_recall_and_auroc():
    truth = np.array([1, 1, 0, 0, 0], dtype=bool)
    flagged = np.array([1, 0, 1, 0, 0], dtype=bool)
    pr = precision_recall(flagged, truth)
    assert pr["precision"] == 0.5 and pr["recall"] == 0.5
    assert auroc(np.array([0.9, 0.8, 0.1, 0.2, 0.3]), truth) == 1.0
    assert np.isnan(auroc(np.ones(3), np.ones(3, dtype=bool)))


def test_proportion_ci_is_the_wilson_interval():
    from demosift.experiments.stats import proportion_ci

    z = 1.959963984540054
    for k, n in [(7, 9), (0, 10), (10, 10), (45, 200)]:
        p = k / n
        centre = (p + z * z / (2 * n)) / (1 + z * z / n)
        half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
        assert proportion_ci(k, n) == pytest.approx((centre - half, centre + half), abs=1e-9)
    assert np.isnan(proportion_ci(0, 0)).all()


def test_bootstrap_of_constant_values_is_that_value():
    assert bootstrap_ci(np.full(5, 0.25)) == (0.25, 0.25)
    assert np.isnan(precision_recall(np.zeros(4, bool), np.zeros(4, bool))["precision"])
