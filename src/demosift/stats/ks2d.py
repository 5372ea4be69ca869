"""The two-sample two-dimensional Kolmogorov-Smirnov test (Fasano-Franceschini, Numerical Recipes).

This is the statistic of Numerical Recipes in C, 2nd edition, routine ``ks2d2s`` (Press et al.
1992, section 14.7; the paper's reference [12]), built on Peacock (1983) and Fasano &
Franceschini (1987), computed exactly but in O(n log n) per pair instead of O(n^2).

Definition
----------
Every point ``(X, Y)`` of either sample is used in turn as an origin. It splits the plane into
four quadrants, and for each quadrant the two samples' *fractions* of points in it are compared.
``d1`` is the largest absolute difference over the origins taken from sample 1 and the four
quadrants, ``d2`` the same over the origins from sample 2, and the statistic is
``D = (d1 + d2) / 2``.

Conventions (those of NR in C, 2nd edition, ``quadct``)
-------------------------------------------------------
- A point ``(x, y)`` lies in quadrant ``a`` when ``x > X and y > Y``, ``b`` when
  ``x <= X and y > Y``, ``c`` when ``x <= X and y <= Y`` and ``d`` when ``x > X and y <= Y``.
  Ties therefore go to the *lower* / *left* side, on both axes.
- The origin point itself is counted, in its own sample, in quadrant ``c`` (as is every point
  equal to it). The 3rd edition instead skips points equal to the origin and adds the origin to
  whichever quadrant makes the difference larger; that rule gives ``D = 1/n`` for two identical
  samples, ours gives ``D = 0``.
- Hence ``D`` depends on the data only through the ranks (with ties) of each coordinate: it is
  exactly invariant to strictly *increasing* transformations of either axis. A decreasing
  transformation mirrors the quadrants, which moves the origin (and points tied with it) to the
  other side, and can change ``D`` by at most the tied points' share (``1/n`` without ties).

Significance
------------
NR's approximation: with ``N_e = n1 n2 / (n1 + n2)``, ``r1`` and ``r2`` the samples' Pearson
correlation coefficients and ``R = sqrt(1 - (r1^2 + r2^2) / 2)``,
``p = Q_KS(D sqrt(N_e) / (1 + R (0.25 - 0.75 / sqrt(N_e))))`` where ``Q_KS`` is the Kolmogorov
distribution's survival function (:func:`scipy.special.kolmogorov`, NR's ``probks``). NR notes
the approximation is good for ``N_e >= ~20`` and ``p <~ 0.2``; large p-values are only rough.
When a sample has a constant coordinate (or a single point) its correlation is undefined; the
sample then lies on an axis-parallel line, a one-dimensional distribution, and we use the
collinear limit ``r^2 = 1`` (which turns the formula into the one-dimensional KS test's).

Glossary (paper -> code): ``D_{n,m}`` -> ``statistic``, the sensing/action pairs ``(s_j, a_j)``
of a behaviour -> one sample (``(n, 2)`` array), the sample size ``N_i`` -> ``n``.

References
----------
Press, Teukolsky, Vetterling & Flannery, *Numerical Recipes in C*, 2nd ed. (1992), sec. 14.7.
Fasano & Franceschini, MNRAS 225 (1987) 155-170. Peacock, MNRAS 202 (1983) 615-627.
Remy, Park & Howard, "Improving the performance of ANN training with an unsupervised filtering
method", sec. III-B (coherence-based filtering).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numba import njit, prange
from scipy.special import kolmogorov

__all__ = [
    "KS2DResult",
    "PairwiseKS2D",
    "ks2d_2samp",
    "ks2d_pairwise",
    "ks2d_pvalue",
    "ks2d_statistic",
    "sample_correlation",
]


# ------------------------------------------------------------------------------ kernels
@njit(cache=True, nogil=True)
def _dense_ranks(values: np.ndarray, order: np.ndarray, ranks: np.ndarray) -> int:
    """Write 1-based dense ranks of ``values`` (sorted by ``order``) into ``ranks``."""
    n = values.shape[0]
    r = 0
    prev = 0.0
    for k in range(n):
        i = order[k]
        v = values[i]
        if k == 0 or v != prev:
            r += 1
            prev = v
        ranks[i] = r
    return r


@njit(cache=True, nogil=True)
def _pair_maxima(
    x: np.ndarray,
    y: np.ndarray,
    n1: int,
    order_x: np.ndarray,
    order_y: np.ndarray,
    ranks: np.ndarray,
    tree1: np.ndarray,
    tree2: np.ndarray,
    cum1: np.ndarray,
    cum2: np.ndarray,
) -> tuple[float, float]:
    """(d1, d2) of the pooled points ``x, y`` whose first ``n1`` rows are sample 1.

    ``order_x`` / ``order_y`` are argsorts of ``x`` / ``y``; the other arrays are scratch
    space of at least ``len(x) + 1`` rows. One sweep in increasing x with a Fenwick tree per sample
    over the dense y-ranks counts, for every origin, each sample's points with ``x <= X and
    y <= Y``; the marginal counts (``x <= X``, ``y <= Y``) come from the sweep position and from
    cumulative counts per y-rank.
    """
    n = x.shape[0]
    n2 = n - n1
    n_ranks = _dense_ranks(y, order_y, ranks)
    for r in range(n_ranks + 1):
        tree1[r] = 0
        tree2[r] = 0
        cum1[r] = 0
        cum2[r] = 0
    for i in range(n):
        if i < n1:
            cum1[ranks[i]] += 1
        else:
            cum2[ranks[i]] += 1
    for r in range(1, n_ranks + 1):
        cum1[r] += cum1[r - 1]
        cum2[r] += cum2[r - 1]
    inv1 = 1.0 / n1
    inv2 = 1.0 / n2
    d1 = 0.0
    d2 = 0.0
    left1 = 0  # points of each sample with x <= the current origin's X
    left2 = 0
    k = 0
    while k < n:
        # one group of equal x: insert all of it, then query each of its points
        end = k + 1
        xk = x[order_x[k]]
        while end < n and x[order_x[end]] == xk:
            end += 1
        for g in range(k, end):
            i = order_x[g]
            r = ranks[i]
            if i < n1:
                left1 += 1
                while r <= n_ranks:
                    tree1[r] += 1
                    r += r & (-r)
            else:
                left2 += 1
                while r <= n_ranks:
                    tree2[r] += 1
                    r += r & (-r)
        for g in range(k, end):
            i = order_x[g]
            r0 = ranks[i]
            c1 = 0
            c2 = 0
            r = r0
            while r > 0:
                c1 += tree1[r]
                c2 += tree2[r]
                r -= r & (-r)
            below1 = cum1[r0]
            below2 = cum2[r0]
            # quadrant counts: c (x<=X, y<=Y), b (x<=X, y>Y), d (x>X, y<=Y), a (x>X, y>Y)
            dc = abs(c1 * inv1 - c2 * inv2)
            db = abs((left1 - c1) * inv1 - (left2 - c2) * inv2)
            dd = abs((below1 - c1) * inv1 - (below2 - c2) * inv2)
            da = abs((n1 - left1 - below1 + c1) * inv1 - (n2 - left2 - below2 + c2) * inv2)
            m = max(max(da, db), max(dc, dd))
            if i < n1:
                if m > d1:
                    d1 = m
            elif m > d2:
                d2 = m
        k = end
    return d1, d2


@njit(cache=True, nogil=True)
def _merge_orders(xs, offsets, order, a, b, out_vals, out_order):
    """Pool samples ``a`` then ``b`` (rows of the flat ``xs``) and merge their sorted orders.

    ``order`` holds, per sample, the stable argsort of its values (local indices). The pooled
    values go to ``out_vals`` (sample ``a`` first) and their merged stable order to ``out_order``.
    """
    sa, ea = offsets[a], offsets[a + 1]
    sb, eb = offsets[b], offsets[b + 1]
    na = ea - sa
    nb = eb - sb
    for i in range(na):
        out_vals[i] = xs[sa + i]
    for i in range(nb):
        out_vals[na + i] = xs[sb + i]
    i = 0
    j = 0
    k = 0
    while i < na and j < nb:
        ia = order[sa + i]
        jb = order[sb + j]
        if out_vals[ia] <= out_vals[na + jb]:  # ties: sample a first (stable)
            out_order[k] = ia
            i += 1
        else:
            out_order[k] = na + jb
            j += 1
        k += 1
    while i < na:
        out_order[k] = order[sa + i]
        i += 1
        k += 1
    while j < nb:
        out_order[k] = na + order[sb + j]
        j += 1
        k += 1


@njit(cache=True, nogil=True)
def _scratch(offsets):
    """Work arrays for one pair of the packed samples (sized for the two longest)."""
    max_len = 0
    for s in range(offsets.shape[0] - 1):
        length = offsets[s + 1] - offsets[s]
        if length > max_len:
            max_len = length
    size = 2 * max_len
    return (
        np.empty(size),
        np.empty(size),
        np.empty(size, np.int64),
        np.empty(size, np.int64),
        np.empty(size, np.int64),
        np.empty(size + 1, np.int64),
        np.empty(size + 1, np.int64),
        np.empty(size + 1, np.int64),
        np.empty(size + 1, np.int64),
    )


@njit(cache=True, nogil=True)
def _packed_pair(xs, ys, offsets, order_x, order_y, i, j, scratch):
    """D of packed samples ``i`` and ``j``: pool, merge the sorted orders, sweep."""
    x, y, ox, oy, ranks, tree1, tree2, cum1, cum2 = scratch
    n = offsets[i + 1] - offsets[i] + offsets[j + 1] - offsets[j]
    _merge_orders(xs, offsets, order_x, i, j, x, ox)
    _merge_orders(ys, offsets, order_y, i, j, y, oy)
    d1, d2 = _pair_maxima(
        x[:n], y[:n], offsets[i + 1] - offsets[i], ox[:n], oy[:n],
        ranks, tree1, tree2, cum1, cum2,
    )  # fmt: skip
    return 0.5 * (d1 + d2)


@njit(cache=True, parallel=True)
def _all_pairs(xs, ys, offsets, order_x, order_y, n_chunks):
    """D for every pair i < j of the samples packed in ``xs, ys`` (rows ``offsets[i]:[i+1]``)."""
    n_samples = offsets.shape[0] - 1
    n_pairs = n_samples * (n_samples - 1) // 2
    out = np.zeros((n_samples, n_samples))
    chunk = (n_pairs + n_chunks - 1) // n_chunks
    for c in prange(n_chunks):
        start = c * chunk
        stop = min(n_pairs, start + chunk)
        if start >= stop:
            continue
        scratch = _scratch(offsets)
        # flat pair index -> (i, j), row-major over the upper triangle
        i = 0
        rest = start
        while rest >= n_samples - 1 - i:
            rest -= n_samples - 1 - i
            i += 1
        j = i + 1 + rest
        for _ in range(start, stop):
            d = _packed_pair(xs, ys, offsets, order_x, order_y, i, j, scratch)
            out[i, j] = d
            out[j, i] = d
            j += 1
            if j == n_samples:
                i += 1
                j = i + 1
    return out


@njit(cache=True, parallel=True)
def _listed_pairs(xs, ys, offsets, order_x, order_y, first, second, n_chunks):
    """D for the listed pairs ``(first[k], second[k])`` (the same arithmetic as ``_all_pairs``).

    Added for sparse comparison graphs (:mod:`demosift.stats.ks_graph`): one pair's D is
    bit-identical to the one :func:`_all_pairs` computes for it (both call
    :func:`_packed_pair`).
    """
    n_pairs = first.shape[0]
    out = np.zeros(n_pairs)
    chunk = (n_pairs + n_chunks - 1) // n_chunks
    for c in prange(n_chunks):
        start = c * chunk
        stop = min(n_pairs, start + chunk)
        if start >= stop:
            continue
        scratch = _scratch(offsets)
        for k in range(start, stop):
            out[k] = _packed_pair(xs, ys, offsets, order_x, order_y, first[k], second[k], scratch)
    return out


def _one_pair(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(d1, d2) of two validated samples; numpy sorts (introsort), the numba kernel sweeps."""
    n1 = len(a)
    n = n1 + len(b)
    x = np.concatenate([a[:, 0], b[:, 0]])
    y = np.concatenate([a[:, 1], b[:, 1]])
    order_x = np.argsort(x)  # stability is not needed: equal x form one group, ranks are dense
    order_y = np.argsort(y)
    ranks = np.empty(n, np.int64)
    scratch = [np.empty(n + 1, np.int64) for _ in range(4)]
    return _pair_maxima(x, y, n1, order_x, order_y, ranks, *scratch)


# ------------------------------------------------------------------------------ inputs
def _as_sample(sample: Any, name: str) -> np.ndarray:
    arr = np.asarray(sample, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must be an (n, 2) array of points, got shape {arr.shape}")
    if arr.shape[0] == 0:
        raise ValueError(f"{name} is empty: the 2-D KS test needs at least one point per sample")
    if not np.isfinite(arr).all():
        row = int(np.argmax(~np.isfinite(arr).all(axis=1)))
        raise ValueError(f"{name} has a non-finite value at row {row}")
    return np.ascontiguousarray(arr)


def sample_correlation(sample: Any) -> float:
    """Pearson correlation of an (n, 2) sample, with the guard used for the significance.

    Returns 1.0 (the collinear limit, see the module docstring) when either coordinate is
    constant or the sample has one point, where the coefficient is undefined.
    """
    arr = _as_sample(sample, "sample")
    return float(_correlations([arr])[0])


def _correlations(samples: Sequence[np.ndarray]) -> np.ndarray:
    out = np.ones(len(samples))
    for k, s in enumerate(samples):
        if len(s) < 2:
            continue
        dx = s[:, 0] - s[:, 0].mean()
        dy = s[:, 1] - s[:, 1].mean()
        sxx, syy = float(dx @ dx), float(dy @ dy)
        scale = max(1.0, float(np.abs(s).max())) ** 2 * len(s) * 1e-24
        if sxx <= scale or syy <= scale:  # a constant coordinate: r undefined
            continue
        out[k] = float(np.clip((dx @ dy) / np.sqrt(sxx * syy), -1.0, 1.0))
    return out


# ------------------------------------------------------------------------------ public API
@dataclass(frozen=True)
class KS2DResult:
    """Result of :func:`ks2d_2samp`.

    Attributes
    ----------
    statistic
        ``D = (d1 + d2) / 2`` in [0, 1].
    pvalue
        NR's approximate significance (small = the samples differ).
    d1, d2
        The maxima over the origins taken from sample 1 and from sample 2.
    r1, r2
        The samples' correlation coefficients used for the significance (guarded).
    """

    statistic: float
    pvalue: float
    d1: float
    d2: float
    r1: float
    r2: float


def ks2d_pvalue(statistic: Any, n1: Any, n2: Any, r1: Any, r2: Any) -> np.ndarray | float:
    """NR's approximate significance of a 2-D two-sample KS statistic (broadcasts).

    Parameters
    ----------
    statistic
        ``D`` values.
    n1, n2
        Sample sizes.
    r1, r2
        Correlation coefficients of the samples (see :func:`sample_correlation`).

    Returns
    -------
    The probability, under the null hypothesis of one parent distribution, of a statistic at least
    this large (a float for scalar input).
    """
    d = np.asarray(statistic, dtype=np.float64)
    n1 = np.asarray(n1, dtype=np.float64)
    n2 = np.asarray(n2, dtype=np.float64)
    r1 = np.asarray(r1, dtype=np.float64)
    r2 = np.asarray(r2, dtype=np.float64)
    sqen = np.sqrt(n1 * n2 / (n1 + n2))
    rr = np.sqrt(np.clip(1.0 - 0.5 * (r1 * r1 + r2 * r2), 0.0, 1.0))
    p = kolmogorov(d * sqen / (1.0 + rr * (0.25 - 0.75 / sqen)))
    return float(p) if p.ndim == 0 else p


def ks2d_statistic(sample1: Any, sample2: Any) -> float:
    """The 2-D two-sample KS statistic ``D`` of two (n, 2) point sets (see the module docstring).

    O((n1 + n2) log(n1 + n2)) time; exact (the same counts as NR's O(n1 n2) loops).
    """
    a = _as_sample(sample1, "sample1")
    b = _as_sample(sample2, "sample2")
    d1, d2 = _one_pair(a, b)
    return 0.5 * (d1 + d2)


def ks2d_2samp(sample1: Any, sample2: Any) -> KS2DResult:
    """Two-sample 2-D Kolmogorov-Smirnov test (NR's ``ks2d2s``), exact D in O(n log n).

    Parameters
    ----------
    sample1, sample2
        (n1, 2) and (n2, 2) arrays of points; finite values, at least one point each.

    Returns
    -------
    KS2DResult
        ``statistic`` D, ``pvalue``, and the parts ``d1``, ``d2``, ``r1``, ``r2``.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> a, b = rng.normal(size=(100, 2)), rng.normal(size=(120, 2))
    >>> round(ks2d_2samp(a, a).statistic, 12)
    0.0
    """
    a = _as_sample(sample1, "sample1")
    b = _as_sample(sample2, "sample2")
    d1, d2 = _one_pair(a, b)
    r1, r2 = _correlations([a, b])
    d = 0.5 * (d1 + d2)
    return KS2DResult(d, float(ks2d_pvalue(d, len(a), len(b), r1, r2)), d1, d2, r1, r2)


@dataclass(frozen=True)
class PairwiseKS2D:
    """Result of :func:`ks2d_pairwise` for E samples.

    Attributes
    ----------
    statistic
        E x E symmetric matrix of ``D`` (zero diagonal).
    pvalue
        E x E symmetric matrix of significances (ones on the diagonal), or None when not asked.
    sizes
        E sample sizes.
    correlations
        E guarded correlation coefficients.
    """

    statistic: np.ndarray
    pvalue: np.ndarray | None
    sizes: np.ndarray
    correlations: np.ndarray

    def condensed(self) -> np.ndarray:
        """The E(E-1)/2 upper-triangle statistics, row-major (scipy's condensed form)."""
        i, j = np.triu_indices(len(self.sizes), k=1)
        return self.statistic[i, j]


@contextlib.contextmanager
def _numba_threads(n_jobs: int | None) -> Iterator[int]:
    available = numba.config.NUMBA_NUM_THREADS
    if n_jobs is None or n_jobs == -1:
        n = available
    elif n_jobs < 1:
        n = max(1, available + 1 + n_jobs)
    else:
        n = min(int(n_jobs), available)
    before = numba.get_num_threads()
    numba.set_num_threads(n)
    try:
        yield n
    finally:
        numba.set_num_threads(before)


def ks2d_pairwise(
    samples: Sequence[Any], *, pvalues: bool = True, n_jobs: int | None = None
) -> PairwiseKS2D:
    """The 2-D KS statistic (and significance) for every pair of many samples, in parallel.

    Parameters
    ----------
    samples
        E arrays of shape (n_i, 2); sizes may differ.
    pvalues
        Also compute the E x E significance matrix (cheap next to the statistics).
    n_jobs
        Threads (numba ``prange``); None or -1 = all cores, -2 = all but one, ...

    Returns
    -------
    PairwiseKS2D
        ``statistic`` (E x E), ``pvalue`` (E x E or None), ``sizes``, ``correlations``.

    Notes
    -----
    Each sample is sorted once by x and once by y; a pair then merges the two sorted orders in
    O(n) and sweeps with a Fenwick tree in O(n log n). Pairs are split into equal chunks, many more
    than threads, so the work is balanced. Memory: two E x E float64 matrices.
    """
    arrays = [_as_sample(s, f"samples[{k}]") for k, s in enumerate(samples)]
    n_samples = len(arrays)
    sizes = np.array([len(a) for a in arrays], dtype=np.int64)
    correlations = _correlations(arrays)
    if n_samples < 2:
        stat = np.zeros((n_samples, n_samples))
    else:
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        flat = np.concatenate(arrays)
        xs = np.ascontiguousarray(flat[:, 0])
        ys = np.ascontiguousarray(flat[:, 1])
        order_x = np.concatenate([np.argsort(a[:, 0], kind="stable") for a in arrays])
        order_y = np.concatenate([np.argsort(a[:, 1], kind="stable") for a in arrays])
        n_pairs = n_samples * (n_samples - 1) // 2
        with _numba_threads(n_jobs) as threads:
            n_chunks = int(max(1, min(n_pairs, 64 * threads)))
            stat = _all_pairs(
                xs, ys, offsets, order_x.astype(np.int64), order_y.astype(np.int64), n_chunks
            )
    pval = None
    if pvalues:
        pval = np.ones((n_samples, n_samples))
        if n_samples >= 2:
            i, j = np.triu_indices(n_samples, k=1)
            p = ks2d_pvalue(stat[i, j], sizes[i], sizes[j], correlations[i], correlations[j])
            pval[i, j] = p
            pval[j, i] = p
    return PairwiseKS2D(stat, pval, sizes, correlations)
