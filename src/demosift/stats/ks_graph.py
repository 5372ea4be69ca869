"""2-D KS tests at scale: listed pairs on any backend, and a sparse comparison graph.

Coherence-based filtering (:mod:`demosift.clean.coherence`) compares every pair of episodes:
``E (E - 1) / 2`` tests, 5 x 10^9 for 100,000 episodes. Its candidate sets are the connected
components of the graph of non-rejected pairs, and a component needs only a spanning set of its
edges, not all of them. :func:`knn_coherence_graph` therefore tests

1. each episode against its ``n_neighbors`` nearest episodes in an embedding of the point sets
   (the empirical distribution function on a grid of the pooled data's quantiles: two episodes
   whose 2-D KS statistic is small have close distribution functions, so close embeddings),
2. a seeded random sample of ``threshold_pairs`` pairs (all pairs when there are fewer), whose
   median D stands in for the median of all pairs (the paper's threshold), and
3. every episode left outside the largest component against ``verify_neighbors`` more nearest
   episodes, so that an episode is left alone only after a wider search,

and takes the connected components of the non-rejected tested pairs. The cost is
``O(E (n_neighbors + verify_neighbors) + threshold_pairs)`` tests plus a nearest-neighbour search
(a k-d tree on a PCA of the embedding), close to linear in ``E``.

It approximates the all-pairs graph: an edge it does not test can only split a component, never
join two, and the sampled median has a sampling error (about ``1 / sqrt(threshold_pairs)`` in
quantile). Agreement with all pairs is measured in ``benchmarks/bench_ks_graph.py`` and tested in
``tests/stats/test_ks_graph.py``.

:func:`pair_statistics` computes D for listed pairs on a backend (:mod:`demosift.backends`),
:func:`ks2d_pairwise_on` all pairs in row blocks; both give exactly the numbers of
:func:`~demosift.stats.ks2d.ks2d_pairwise` (the same kernel per pair).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from demosift.backends.base import Backend, opened_backend
from demosift.errors import ConfigError, did_you_mean
from demosift.stats.graph import choose_largest_set
from demosift.stats.ks2d import (
    PairwiseKS2D,
    _as_sample,
    _correlations,
    _listed_pairs,
    _numba_threads,
    ks2d_pvalue,
)

__all__ = [
    "PackedSamples",
    "SparseKS2D",
    "choose_sparse_set",
    "episode_embedding",
    "knn_coherence_graph",
    "knn_pairs",
    "ks2d_pairwise_on",
    "pack_samples",
    "pair_statistics",
    "random_pairs",
]

#: Pairs whose median D estimates the all-pairs median (quantile error about 1/sqrt of it).
DEFAULT_THRESHOLD_PAIRS = 200_000
#: Nearest episodes tested per episode.
DEFAULT_NEIGHBORS = 10
#: Grid of the embedding (its quantile cut points per axis).
DEFAULT_GRID = 8
#: Pairs per task on a distributed backend.
DEFAULT_BLOCK_PAIRS = 250_000
#: Query rows per nearest-neighbour task on a distributed backend.
DEFAULT_BLOCK_ROWS = 20_000


# ------------------------------------------------------------------------------ packed samples
@dataclass(frozen=True)
class PackedSamples:
    """E validated (n_i, 2) samples end to end, each sorted once by x and once by y.

    Built by :func:`pack_samples`; what a KS task needs (``nbytes``: about 32 bytes a point),
    shared by all tasks of a run (on Ray through the object store, once).
    """

    xs: np.ndarray
    ys: np.ndarray
    offsets: np.ndarray
    order_x: np.ndarray
    order_y: np.ndarray
    sizes: np.ndarray
    correlations: np.ndarray

    def __len__(self) -> int:
        return len(self.sizes)

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.xs, self.ys, self.offsets, self.order_x, self.order_y))

    def sample(self, i: int) -> np.ndarray:
        """Sample ``i`` as an (n_i, 2) array."""
        sl = slice(self.offsets[i], self.offsets[i + 1])
        return np.c_[self.xs[sl], self.ys[sl]]


def pack_samples(samples: Any) -> PackedSamples:
    """Validate and pack E samples (a :class:`PackedSamples` passes through)."""
    if isinstance(samples, PackedSamples):
        return samples
    arrays = [_as_sample(s, f"samples[{k}]") for k, s in enumerate(samples)]
    sizes = np.array([len(a) for a in arrays], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    flat = np.concatenate(arrays) if arrays else np.zeros((0, 2))
    order_x = [np.argsort(a[:, 0], kind="stable") for a in arrays]
    order_y = [np.argsort(a[:, 1], kind="stable") for a in arrays]
    return PackedSamples(
        xs=np.ascontiguousarray(flat[:, 0]),
        ys=np.ascontiguousarray(flat[:, 1]),
        offsets=offsets,
        order_x=np.concatenate(order_x).astype(np.int64) if arrays else np.zeros(0, np.int64),
        order_y=np.concatenate(order_y).astype(np.int64) if arrays else np.zeros(0, np.int64),
        sizes=sizes,
        correlations=_correlations(arrays),
    )


def _statistics(packed: PackedSamples, first: np.ndarray, second: np.ndarray, n_jobs) -> Any:
    lo = np.minimum(first, second).astype(np.int64)
    hi = np.maximum(first, second).astype(np.int64)
    if len(lo) == 0:
        return np.zeros(0)
    with _numba_threads(n_jobs) as threads:
        n_chunks = int(max(1, min(len(lo), 64 * threads)))
        return _listed_pairs(
            packed.xs, packed.ys, packed.offsets, packed.order_x, packed.order_y, lo, hi, n_chunks
        )


def _pairs_task(payload: tuple) -> np.ndarray:
    """A backend task: D of listed pairs (payload: packed handle, first, second, n_jobs)."""
    handle, first, second, n_jobs = payload
    return _statistics(Backend.get(handle), first, second, n_jobs)


def _rows_task(payload: tuple) -> np.ndarray:
    """A backend task: D of the pairs (i, j > i) for rows ``i`` in ``[r0, r1)``, row-major."""
    handle, r0, r1, n_jobs = payload
    packed = Backend.get(handle)
    e = len(packed)
    first = np.concatenate([np.full(e - 1 - i, i, np.int64) for i in range(r0, r1)])
    second = np.concatenate([np.arange(i + 1, e, dtype=np.int64) for i in range(r0, r1)])
    return _statistics(packed, first, second, n_jobs)


def pair_statistics(
    samples: Any,
    first: Any,
    second: Any,
    *,
    backend: str | Backend = "local",
    n_jobs: int | None = None,
    block_pairs: int = DEFAULT_BLOCK_PAIRS,
) -> np.ndarray:
    """The 2-D KS statistic D of the listed pairs ``(first[k], second[k])``.

    Parameters
    ----------
    samples
        E (n_i, 2) samples or a :class:`PackedSamples`.
    first, second
        Sample positions of each pair (any order within a pair).
    backend
        ``"local"``, ``"ray"`` or a :class:`~demosift.backends.Backend`; on a distributed
        backend the packed samples go to the object store once and each task computes
        ``block_pairs`` pairs.
    n_jobs
        Numba threads per task (None: all cores of the worker).

    Returns
    -------
    numpy.ndarray
        D per pair, exactly the value :func:`~demosift.stats.ks2d.ks2d_pairwise` gives.
    """
    packed = pack_samples(samples)
    first = np.asarray(first, dtype=np.int64).reshape(-1)
    second = np.asarray(second, dtype=np.int64).reshape(-1)
    if first.shape != second.shape:
        raise ValueError("first and second must have the same length")
    if len(first) and (
        min(first.min(), second.min()) < 0 or max(first.max(), second.max()) >= len(packed)
    ):
        raise ValueError(f"pair positions must lie in [0, {len(packed)})")
    with opened_backend(backend) as runner:
        if getattr(runner, "in_process", False):
            return _statistics(packed, first, second, n_jobs)
        handle = runner.put(packed)
        cuts = range(0, len(first), max(1, int(block_pairs)))
        payloads = [
            (handle, first[c : c + block_pairs], second[c : c + block_pairs], n_jobs) for c in cuts
        ]
        parts = runner.map(_pairs_task, payloads, memory=_task_memory(packed, block_pairs))
    return np.concatenate(parts) if parts else np.zeros(0)


def _task_memory(packed: PackedSamples, n_pairs: int) -> int:
    return int(packed.nbytes + 48 * n_pairs + (256 << 20))


def ks2d_pairwise_on(
    samples: Any,
    *,
    backend: str | Backend = "local",
    pvalues: bool = True,
    n_jobs: int | None = None,
    block_pairs: int = DEFAULT_BLOCK_PAIRS,
) -> PairwiseKS2D:
    """All pairs, like :func:`~demosift.stats.ks2d.ks2d_pairwise`, in row-block tasks on a backend.

    The result is identical to ``ks2d_pairwise``'s (the same kernel per pair). Each task covers
    consecutive rows of the upper triangle holding about ``block_pairs`` pairs.
    """
    with opened_backend(backend) as runner:
        if getattr(runner, "in_process", False):
            from demosift.stats.ks2d import ks2d_pairwise

            return ks2d_pairwise(samples, pvalues=pvalues, n_jobs=n_jobs)
        packed = pack_samples(samples)
        e = len(packed)
        stat = np.zeros((e, e))
        if e >= 2:
            handle = runner.put(packed)
            parts = runner.map(
                _rows_task,
                [(handle, a, b, n_jobs) for a, b in _row_blocks(e, block_pairs)],
                memory=_task_memory(packed, block_pairs),
            )
    if e >= 2:
        i, j = np.triu_indices(e, k=1)
        d = np.concatenate(parts)
        stat[i, j] = d
        stat[j, i] = d
    pval = None
    if pvalues:
        pval = np.ones((e, e))
        if e >= 2:
            i, j = np.triu_indices(e, k=1)
            p = _pvalues(packed, i, j, stat[i, j])
            pval[i, j] = p
            pval[j, i] = p
    return PairwiseKS2D(stat, pval, packed.sizes, packed.correlations)


def _row_blocks(e: int, block_pairs: int) -> list[tuple[int, int]]:
    """Consecutive row ranges ``[r0, r1)`` of the upper triangle, ~``block_pairs`` pairs each."""
    bounds, acc, r0 = [], 0, 0
    for r, count in enumerate(range(e - 1, 0, -1)):
        acc += count
        if acc >= block_pairs:
            bounds.append((r0, r + 1))
            r0, acc = r + 1, 0
    if r0 < e - 1:
        bounds.append((r0, e - 1))
    return bounds


def _pvalues(packed: PackedSamples, first: np.ndarray, second: np.ndarray, d: np.ndarray) -> Any:
    s, c = packed.sizes, packed.correlations
    return np.asarray(ks2d_pvalue(d, s[first], s[second], c[first], c[second]), dtype=np.float64)


# ------------------------------------------------------------------------------ the sparse graph
def episode_embedding(samples: Any, grid: int = DEFAULT_GRID) -> np.ndarray:
    """Each sample's empirical distribution function on a grid: (E, (grid + 1)^2) float32.

    The ``grid`` cut points per axis are the pooled data's quantiles (so the embedding, like D,
    depends on the data mostly through ranks). Column ``a (grid + 1) + b`` holds
    ``F(x <= qx_a, y <= qy_b)``, with ``qx_grid = qy_grid = +inf`` (the marginals). Every
    quadrant fraction of the 2-D KS statistic at a grid origin is a linear function of these, so
    the largest coordinate difference of two embeddings is a grid version of D.
    """
    packed = pack_samples(samples)
    e = len(packed)
    if grid < 1:
        raise ConfigError(f"grid must be >= 1, got {grid}")
    q = np.linspace(0, 1, grid + 2)[1:-1]
    cx = np.quantile(packed.xs, q) if len(packed.xs) else np.zeros(grid)
    cy = np.quantile(packed.ys, q) if len(packed.ys) else np.zeros(grid)
    # cell of each point: how many cut points lie strictly below it (0 .. grid)
    bx = np.searchsorted(cx, packed.xs, side="left")
    by = np.searchsorted(cy, packed.ys, side="left")
    episode = np.repeat(np.arange(e), packed.sizes)
    cells = (grid + 1) ** 2
    hist = np.bincount(episode * cells + bx * (grid + 1) + by, minlength=e * cells)
    hist = hist.reshape(e, grid + 1, grid + 1).astype(np.float64)
    # cdf[:, a, b] = share of points with x <= qx_a and y <= qy_b; the last row and column
    # (a or b = grid: no upper bound) are the marginals, the corner is 1
    cdf = hist.cumsum(axis=1).cumsum(axis=2) / packed.sizes[:, None, None]
    return np.ascontiguousarray(cdf.reshape(e, -1), dtype=np.float32)


def knn_pairs(
    embedding: np.ndarray,
    n_neighbors: int,
    *,
    n_components: int = 16,
    seed: int = 0,
    rows: np.ndarray | None = None,
    backend: str | Backend = "local",
    block_rows: int = DEFAULT_BLOCK_ROWS,
) -> tuple[np.ndarray, np.ndarray]:
    """Unique pairs ``(i, j)``, ``i < j``, joining each row to its ``n_neighbors`` nearest rows.

    Euclidean distance after a PCA to ``n_components`` (a k-d tree is fast at that size).
    ``rows``: only these rows' neighbours (all rows are candidates). On a backend that runs
    tasks out of process the queries go in blocks of ``block_rows`` rows, each task building
    the same k-d tree from the projected embedding (sent once) and querying its block: a row's
    neighbours do not depend on the other rows queried, so the pairs are those of one query.
    """
    from sklearn.decomposition import PCA

    e = len(embedding)
    k = int(min(n_neighbors, e - 1))
    if k < 1:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    z = np.asarray(embedding, dtype=np.float64)
    dims = int(min(n_components, z.shape[1], e))
    if dims < z.shape[1]:
        z = PCA(n_components=dims, svd_solver="randomized", random_state=seed).fit_transform(z)
    z = np.ascontiguousarray(z)
    query = np.arange(e) if rows is None else np.asarray(rows, dtype=np.int64)
    if len(query) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    if int(block_rows) < 1:
        raise ConfigError(f"block_rows must be >= 1, got {block_rows}")
    with opened_backend(backend) as runner:
        if getattr(runner, "in_process", False):
            nbr = _nearest(z, query, k)
        else:
            handle = runner.put(z)
            cuts = range(0, len(query), int(block_rows))
            memory = int(3 * z.nbytes + 16 * (k + 1) * int(block_rows) + (256 << 20))
            parts = runner.map(
                _knn_task, [(handle, query[c : c + block_rows], k) for c in cuts], memory=memory
            )
            nbr = np.concatenate(parts)
    first = np.repeat(query, nbr.shape[1])
    second = nbr.reshape(-1)
    keep = first != second
    return _unique_pairs(first[keep], second[keep], e)


def _nearest(z: np.ndarray, query: np.ndarray, k: int) -> np.ndarray:
    """The ``k + 1`` nearest rows of ``z`` (itself included) of each row in ``query``."""
    from sklearn.neighbors import NearestNeighbors

    index = NearestNeighbors(n_neighbors=k + 1, algorithm="kd_tree").fit(z)
    return index.kneighbors(z[query], return_distance=False)


def _knn_task(payload: tuple) -> np.ndarray:
    """A backend task: the nearest rows of one block of query rows (payload: z handle, rows, k)."""
    handle, rows, k = payload
    return _nearest(Backend.get(handle), rows, k)


def random_pairs(n: int, n_pairs: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``min(n_pairs, n (n - 1) / 2)`` distinct pairs ``i < j`` drawn without replacement (seeded).

    All pairs when there are no more than ``n_pairs``.
    """
    total = n * (n - 1) // 2
    if total <= n_pairs:
        i, j = np.triu_indices(n, k=1)
        return i.astype(np.int64), j.astype(np.int64)
    rng = np.random.default_rng(seed)
    picked = np.unique(rng.integers(0, total, size=int(n_pairs * 1.05) + 16))
    while len(picked) < n_pairs:
        picked = np.unique(np.r_[picked, rng.integers(0, total, size=n_pairs)])
    picked = rng.permutation(picked)[:n_pairs]
    picked.sort()
    # flat upper-triangle index -> (i, j), row-major
    row_start = np.concatenate([[0], np.cumsum(np.arange(n - 1, 0, -1))])
    i = np.searchsorted(row_start, picked, side="right") - 1
    j = picked - row_start[i] + i + 1
    return i.astype(np.int64), j.astype(np.int64)


def _unique_pairs(first: np.ndarray, second: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    lo = np.minimum(first, second).astype(np.int64)
    hi = np.maximum(first, second).astype(np.int64)
    key = np.unique(lo * n + hi)
    return key // n, key % n


@dataclass
class SparseKS2D:
    """Result of :func:`knn_coherence_graph`: the tested pairs, the graph, the candidate sets.

    Attributes
    ----------
    first, second
        The tested pairs (``first < second``), sorted.
    statistic, pvalue
        D and NR's significance per tested pair.
    is_edge
        Per tested pair: not rejected (an edge of the graph).
    threshold_value
        The D threshold (None for ``threshold="alpha"``).
    sets
        Connected components, largest first (ties: smallest member), each sorted.
    scores
        Per episode: mean D over its tested pairs.
    degree
        Per episode: its edges among the tested pairs.
    info
        How many pairs of each kind were tested, the parameters, seconds per stage.
    """

    first: np.ndarray
    second: np.ndarray
    statistic: np.ndarray
    pvalue: np.ndarray
    is_edge: np.ndarray
    threshold_value: float | None
    sets: list[list[int]]
    scores: np.ndarray
    degree: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def labels(self) -> np.ndarray:
        """Per episode: the position of its candidate set in :attr:`sets`."""
        out = np.empty(len(self.scores), np.int64)
        for k, s in enumerate(self.sets):
            out[s] = k
        return out


def _components(n: int, first: np.ndarray, second: np.ndarray) -> list[list[int]]:
    """Connected components (scipy), ordered as :meth:`demosift.stats.graph.UnionFind.sets`."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(first), bool), (first, second)), shape=(n, n))
    n_comp, label = connected_components(graph, directed=False)
    order = np.argsort(label, kind="stable")
    counts = np.bincount(label, minlength=n_comp)
    groups = np.split(order, np.cumsum(counts)[:-1])
    sets = [g.tolist() for g in groups]
    return sorted(sets, key=lambda g: (-len(g), g[0]))


def knn_coherence_graph(
    samples: Any,
    *,
    n_neighbors: int = DEFAULT_NEIGHBORS,
    verify_neighbors: int | None = None,
    threshold: str | float = "median",
    alpha: float = 0.05,
    threshold_pairs: int = DEFAULT_THRESHOLD_PAIRS,
    grid: int = DEFAULT_GRID,
    seed: int = 0,
    backend: str | Backend = "local",
    n_jobs: int | None = None,
) -> SparseKS2D:
    """Candidate sets from a sparse comparison graph (see the module docstring).

    Parameters
    ----------
    samples
        E (n_i, 2) point sets (``CoherenceFilter.points_``) or a :class:`PackedSamples`.
    n_neighbors
        Nearest episodes (in the embedding) tested per episode (default 10).
    verify_neighbors
        Nearest episodes tested, in a second pass, for each episode outside the largest
        component (default ``4 * n_neighbors``; 0 skips the pass).
    threshold, alpha
        As in :func:`demosift.clean.coherence.coherence_graph`: ``"median"`` (of the sampled
        pairs' D), ``"alpha"`` (p-value below ``alpha`` rejects) or a D value.
    threshold_pairs
        Random pairs tested for the median (all pairs when there are fewer; default 200,000).
    grid
        Cut points per axis of the embedding.
    seed
        Seeds the random pairs and the PCA.
    backend, n_jobs
        Where the tests run (:func:`pair_statistics`); a backend made here from a name is
        closed before this returns.
    """
    if isinstance(threshold, str) and threshold not in ("median", "alpha"):
        raise ConfigError(
            f"unknown threshold {threshold!r}; use 'median', 'alpha' or a D value."
            + did_you_mean(threshold, ["median", "alpha"])
        )
    if int(n_neighbors) < 1:
        raise ConfigError(f"n_neighbors must be >= 1, got {n_neighbors}")
    if threshold == "median" and int(threshold_pairs) < 1:
        raise ConfigError(
            "threshold='median' estimates the median D from random pairs: threshold_pairs must "
            "be >= 1 (or give a D value as threshold)"
        )
    verify = 4 * int(n_neighbors) if verify_neighbors is None else int(verify_neighbors)
    with opened_backend(backend) as runner:  # one for every stage; closed if made here
        return _knn_graph(
            samples, runner, int(n_neighbors), verify, threshold, alpha, int(threshold_pairs),
            int(grid), seed, n_jobs,
        )  # fmt: skip


def _knn_graph(
    samples: Any,
    runner: Backend,
    n_neighbors: int,
    verify: int,
    threshold: str | float,
    alpha: float,
    threshold_pairs: int,
    grid: int,
    seed: int,
    n_jobs: int | None,
) -> SparseKS2D:
    """:func:`knn_coherence_graph`'s stages on an open backend (arguments checked)."""
    import time

    clock = {}
    t0 = time.perf_counter()
    packed = pack_samples(samples)
    e = len(packed)

    def test(first: np.ndarray, second: np.ndarray) -> np.ndarray:
        return pair_statistics(packed, first, second, backend=runner, n_jobs=n_jobs)

    # 1. the threshold from random pairs (median rule), 2. nearest neighbours
    rf, rs = (
        random_pairs(e, int(threshold_pairs), seed=seed) if e > 1 else (np.zeros(0, np.int64),) * 2
    )
    rd = test(rf, rs)
    value: float | None
    if threshold == "median":
        value = float(np.median(rd)) if len(rd) else None
    elif threshold == "alpha":
        value = None
    else:
        value = float(threshold)
    clock["threshold"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    emb = episode_embedding(packed, grid)
    kf, ks = knn_pairs(emb, n_neighbors, seed=seed, backend=runner)
    clock["neighbours"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    tested: dict[str, Any] = {"random": len(rf)}
    first, second, stat = _merge(rf, rs, rd, kf, ks, None, e, test)
    tested["neighbours"] = len(first) - len(rf)

    def edges(f: np.ndarray, s: np.ndarray, d: np.ndarray) -> np.ndarray:
        if threshold == "alpha":
            return _pvalues(packed, f, s, d) >= alpha
        return d <= value if value is not None else np.zeros(len(d), bool)

    is_edge = edges(first, second, stat)
    sets = _components(e, first[is_edge], second[is_edge])
    clock["tests"] = time.perf_counter() - t1
    # 3. a wider search for every episode outside the largest component
    outside = np.concatenate([np.asarray(s) for s in sets[1:]]) if len(sets) > 1 else []
    if verify > 0 and len(outside):
        t1 = time.perf_counter()
        vf, vs = knn_pairs(
            emb, n_neighbors + verify, seed=seed, rows=np.asarray(outside), backend=runner
        )
        before = len(first)
        first, second, stat = _merge(first, second, stat, vf, vs, None, e, test)
        tested["verify"] = len(first) - before
        is_edge = edges(first, second, stat)
        sets = _components(e, first[is_edge], second[is_edge])
        clock["verify"] = time.perf_counter() - t1
    pvalue = _pvalues(packed, first, second, stat)
    sums = np.bincount(first, stat, e) + np.bincount(second, stat, e)
    counts = np.bincount(first, minlength=e) + np.bincount(second, minlength=e)
    scores = sums / np.maximum(counts, 1)
    degree = np.bincount(first[is_edge], minlength=e) + np.bincount(second[is_edge], minlength=e)
    clock["total"] = time.perf_counter() - t0
    info = {
        "graph": "knn",
        "n_neighbors": int(n_neighbors),
        "verify_neighbors": verify,
        "threshold_pairs": int(threshold_pairs),
        "grid": int(grid),
        "pairs_tested": int(len(first)),
        "pairs_tested_by_kind": tested,
        "all_pairs": e * (e - 1) // 2,
        "seconds": clock,
        "backend": runner.describe(),
    }
    return SparseKS2D(first, second, stat, pvalue, is_edge, value, sets, scores, degree, info)


def _merge(f1, s1, d1, f2, s2, d2, n, test) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Union of two pair lists with their D (testing the new pairs of the second)."""
    key1 = f1 * n + s1
    f2, s2 = _unique_pairs(f2, s2, n)
    key2 = f2 * n + s2
    new = ~np.isin(key2, key1)
    f2, s2 = f2[new], s2[new]
    d2 = test(f2, s2) if d2 is None else d2[new]
    key = np.r_[key1, f2 * n + s2]
    d = np.r_[d1, d2]
    order = np.argsort(key, kind="stable")
    key, d = key[order], d[order]
    return key // n, key % n, d


def choose_sparse_set(graph: SparseKS2D) -> tuple[int, str]:
    """The kept set of a sparse graph: the largest; say why.

    Ties: the lowest mean D over the tested pairs inside the set (a single episode: over all its
    tested pairs), then the lowest episode position, as
    :func:`~demosift.clean.coherence.choose_candidate_set` does with all pairs.
    """
    sets = graph.sets
    labels = graph.labels
    inside = labels[graph.first] == labels[graph.second]
    within = np.bincount(labels[graph.first][inside], graph.statistic[inside], len(sets))
    n_within = np.bincount(labels[graph.first][inside], minlength=len(sets))

    def coherence(k: int) -> float:
        if len(sets[k]) < 2 or n_within[k] == 0:
            return float(graph.scores[sets[k]].mean())
        return float(within[k] / n_within[k])

    return choose_largest_set(
        sets, coherence, alone="over its tested pairs", within="D over its tested pairs"
    )
