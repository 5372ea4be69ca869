"""The fast 2-D KS statistic against NR's O(n^2) loops, and its statistical properties."""

from __future__ import annotations

import numpy as np
import pytest
from reference_ks2d import reference_d1_d2, reference_statistic, reference_statistic_vectorised
from scipy import stats

from demosift.stats.ks2d import (
    ks2d_2samp,
    ks2d_pairwise,
    ks2d_pvalue,
    ks2d_statistic,
    sample_correlation,
)


def _cases():
    rng = np.random.default_rng(12)
    yield "random", rng.normal(size=(37, 2)), rng.normal(0.3, 1.2, size=(51, 2))
    yield "random-small", rng.uniform(size=(3, 2)), rng.uniform(size=(2, 2))
    yield "ties", rng.integers(0, 4, size=(40, 2)), rng.integers(0, 4, size=(33, 2))
    yield (
        "ties-one-axis",
        np.c_[rng.integers(0, 3, 30), rng.normal(size=30)],
        np.c_[rng.integers(0, 3, 25), rng.normal(size=25)],
    )
    yield "identical-points", np.ones((10, 2)), np.ones((7, 2))
    yield "identical-points-apart", np.zeros((5, 2)), np.ones((6, 2))
    yield "one-point", np.array([[0.5, 0.5]]), rng.uniform(size=(20, 2))
    yield "one-point-each", np.array([[0.5, 0.5]]), np.array([[0.5, 0.25]])
    t = rng.uniform(size=25)
    yield "collinear", np.c_[t, 2 * t + 1], np.c_[t[:15] * 0.5, t[:15] + 1]
    yield "vertical-line", np.c_[np.zeros(12), rng.normal(size=12)], rng.normal(size=(9, 2))
    yield "shared-points", *(lambda s: (s[:30], s[10:]))(rng.integers(0, 6, size=(50, 2)))


@pytest.mark.parametrize("name,a,b", list(_cases()), ids=[c[0] for c in _cases()])
def test_matches_reference(name, a, b):
    d1_ref, d2_ref = reference_d1_d2(a, b)
    res = ks2d_2samp(a, b)
    assert abs(res.d1 - d1_ref) <= 1e-12
    assert abs(res.d2 - d2_ref) <= 1e-12
    assert abs(res.statistic - 0.5 * (d1_ref + d2_ref)) <= 1e-12


def test_matches_reference_many_random_draws():
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(200):
        n1, n2 = rng.integers(1, 40, size=2)
        levels = rng.choice([2, 5, 1000])
        a = rng.integers(0, levels, size=(n1, 2)) + rng.normal(size=(n1, 2)) * (levels == 1000)
        b = rng.integers(0, levels, size=(n2, 2)) + rng.normal(size=(n2, 2)) * (levels == 1000)
        worst = max(worst, abs(ks2d_statistic(a, b) - reference_statistic_vectorised(a, b)))
    assert worst <= 1e-12


def test_vectorised_reference_equals_loop_reference():
    rng = np.random.default_rng(4)
    a, b = rng.integers(0, 3, size=(15, 2)), rng.normal(size=(11, 2))
    assert reference_statistic_vectorised(a, b) == pytest.approx(reference_statistic(a, b), abs=0)


def test_symmetric():
    rng = np.random.default_rng(5)
    for _ in range(20):
        a = rng.normal(size=(rng.integers(1, 50), 2))
        b = rng.integers(0, 3, size=(rng.integers(1, 50), 2))
        r_ab, r_ba = ks2d_2samp(a, b), ks2d_2samp(b, a)
        assert r_ab.statistic == r_ba.statistic
        assert r_ab.pvalue == r_ba.pvalue


@pytest.mark.parametrize("kind", ["normal", "ties", "single", "constant"])
def test_identical_samples_give_zero(kind):
    rng = np.random.default_rng(6)
    a = {
        "normal": rng.normal(size=(40, 2)),
        "ties": rng.integers(0, 3, size=(40, 2)),
        "single": np.array([[1.0, 2.0]]),
        "constant": np.full((9, 2), 3.0),
    }[kind]
    res = ks2d_2samp(a, a.copy())
    assert res.statistic == 0.0
    assert res.pvalue == pytest.approx(1.0)
    assert ks2d_statistic(a, a[::-1]) == 0.0  # order of points is irrelevant


def test_invariant_to_increasing_transforms_exactly():
    rng = np.random.default_rng(7)
    a = rng.normal(size=(60, 2))
    b = np.c_[rng.normal(0.5, 1, 45), rng.integers(-1, 2, 45)].astype(float)
    d = ks2d_statistic(a, b)

    def fx(v):
        return np.exp(v) * 3 + 1

    def fy(v):
        return np.arctan(v) + v**3

    ta = np.c_[fx(a[:, 0]), fy(a[:, 1])]
    tb = np.c_[fx(b[:, 0]), fy(b[:, 1])]
    assert ks2d_statistic(ta, tb) == d


def test_decreasing_transform_moves_d_by_at_most_one_point():
    # Mirroring an axis mirrors the quadrants; the origin stays in its own "c" quadrant, so on
    # tie-free data D can change by at most 1/n (documented in demosift.stats.ks2d).
    rng = np.random.default_rng(8)
    for _ in range(20):
        a = rng.normal(size=(30, 2))
        b = rng.normal(0.2, 1, size=(40, 2))
        flipped = ks2d_statistic(a * [-1, 1], b * [-1, 1])
        assert abs(flipped - ks2d_statistic(a, b)) <= 1 / 30 + 1e-12


def test_detects_a_shift_and_not_a_relabelling():
    rng = np.random.default_rng(9)
    a = rng.normal(size=(200, 2))
    assert ks2d_2samp(a, rng.normal(size=(200, 2))).pvalue > 0.01
    assert ks2d_2samp(a, rng.normal(0.6, 1, size=(200, 2))).pvalue < 1e-4
    # same marginals, different dependence: 1-D tests cannot see this, the 2-D test can
    x = rng.normal(size=300)
    pos = np.c_[x, x + 0.3 * rng.normal(size=300)]
    neg = np.c_[x, -x + 0.3 * rng.normal(size=300)]
    assert ks2d_2samp(pos, neg).pvalue < 1e-6


def test_uniform_vs_uniform_pvalues_roughly_uniform():
    # NR: the approximation is good for N_e >= ~20 and p <~ 0.2; check the rejection rates in
    # that range over many draws against the nominal level (binomial 4-sigma bands).
    rng = np.random.default_rng(10)
    n_draws, n = 1000, 60
    p = np.array(
        [
            ks2d_2samp(rng.uniform(size=(n, 2)), rng.uniform(size=(n, 2))).pvalue
            for _ in range(n_draws)
        ]
    )
    for level in (0.05, 0.1, 0.2):
        rate = (p < level).mean()
        band = 4 * np.sqrt(level * (1 - level) / n_draws)
        assert abs(rate - level) < band, (level, rate)
    assert 0.3 < np.median(p) < 0.7


def test_pvalue_formula_against_nr():
    # NR: prob = probks(D sqen / (1 + rr (0.25 - 0.75 / sqen)))
    d, n1, n2, r1, r2 = 0.2, 50, 70, 0.3, -0.5
    sqen = np.sqrt(n1 * n2 / (n1 + n2))
    rr = np.sqrt(1 - 0.5 * (r1**2 + r2**2))
    lam = d * sqen / (1 + rr * (0.25 - 0.75 / sqen))
    j = np.arange(1, 101)
    probks = 2 * np.sum((-1.0) ** (j - 1) * np.exp(-2 * j**2 * lam**2))
    assert ks2d_pvalue(d, n1, n2, r1, r2) == pytest.approx(probks, rel=1e-10)


def test_correlation_guard():
    rng = np.random.default_rng(11)
    assert sample_correlation(np.c_[np.full(10, 2.0), rng.normal(size=10)]) == 1.0
    assert sample_correlation(np.array([[1.0, 2.0]])) == 1.0
    s = rng.normal(size=(50, 2))
    assert sample_correlation(s) == pytest.approx(stats.pearsonr(s[:, 0], s[:, 1])[0])
    res = ks2d_2samp(np.c_[np.zeros(20), rng.normal(size=20)], rng.normal(size=(20, 2)))
    assert np.isfinite(res.pvalue) and 0 <= res.pvalue <= 1


def test_pairwise_matches_single_pairs():
    rng = np.random.default_rng(13)
    samples = [rng.normal(rng.uniform(-1, 1), 1, size=(rng.integers(1, 30), 2)) for _ in range(9)]
    samples.append(rng.integers(0, 2, size=(12, 2)).astype(float))
    samples.append(samples[0].copy())
    res = ks2d_pairwise(samples, n_jobs=2)
    assert res.statistic.shape == (11, 11)
    assert np.array_equal(res.statistic, res.statistic.T)
    assert np.all(np.diag(res.statistic) == 0)
    for i in range(11):
        for j in range(i + 1, 11):
            one = ks2d_2samp(samples[i], samples[j])
            assert (
                abs(res.statistic[i, j] - reference_statistic_vectorised(samples[i], samples[j]))
                <= 1e-12
            )
            assert res.pvalue[i, j] == pytest.approx(one.pvalue, rel=1e-12, abs=1e-300)
    assert res.statistic[0, 10] == 0.0
    assert len(res.condensed()) == 55


def test_pairwise_threads_agree_and_small_inputs():
    rng = np.random.default_rng(14)
    samples = [rng.normal(size=(20, 2)) for _ in range(40)]
    one = ks2d_pairwise(samples, n_jobs=1).statistic
    two = ks2d_pairwise(samples, n_jobs=2).statistic
    assert np.array_equal(one, two)
    assert ks2d_pairwise(samples[:1]).statistic.shape == (1, 1)
    assert ks2d_pairwise([]).statistic.shape == (0, 0)


def test_bad_input_errors():
    with pytest.raises(ValueError, match=r"\(n, 2\)"):
        ks2d_2samp(np.zeros((5, 3)), np.zeros((5, 2)))
    with pytest.raises(ValueError, match="empty"):
        ks2d_2samp(np.zeros((0, 2)), np.zeros((5, 2)))
    with pytest.raises(ValueError, match="row 2"):
        ks2d_2samp(np.array([[0, 0], [1, 1], [np.nan, 1.0]]), np.zeros((5, 2)))
    with pytest.raises(ValueError, match=r"samples\[1\]"):
        ks2d_pairwise([np.zeros((3, 2)), np.zeros((3,))])
