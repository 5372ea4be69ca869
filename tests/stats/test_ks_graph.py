"""Sparse 2-D KS graphs: listed pairs equal all pairs; the kNN graph's sets agree with all pairs."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import adjusted_rand_score

from demosift.backends import LocalBackend
from demosift.clean.coherence import CoherenceFilter, candidate_sets, coherence_graph
from demosift.data.synthetic import planted_point_sets
from demosift.stats.ks2d import ks2d_pairwise
from demosift.stats.ks_graph import (
    episode_embedding,
    knn_coherence_graph,
    ks2d_pairwise_on,
    pair_statistics,
    random_pairs,
)


@pytest.fixture(scope="module")
def samples():
    rng = np.random.default_rng(0)
    out = [rng.normal(size=(int(rng.integers(5, 40)), 2)) for _ in range(30)]
    out[3] = np.round(out[3], 1)  # ties
    return out


def _labels(sets, n):
    out = np.empty(n, np.int64)
    for k, s in enumerate(sets):
        out[s] = k
    return out


def test_listed_pairs_are_bit_identical_to_all_pairs(samples):
    full = ks2d_pairwise(samples, n_jobs=1)
    i, j = np.triu_indices(len(samples), k=1)
    order = np.random.default_rng(1).permutation(len(i))
    d = pair_statistics(samples, j[order], i[order], n_jobs=1)  # either order within a pair
    np.testing.assert_array_equal(d, full.statistic[i[order], j[order]])


def test_row_blocks_on_worker_processes_equal_all_pairs(samples):
    full = ks2d_pairwise(samples, n_jobs=1)
    blocks = ks2d_pairwise_on(samples, backend=LocalBackend(n_jobs=2), n_jobs=1, block_pairs=50)
    np.testing.assert_array_equal(blocks.statistic, full.statistic)
    np.testing.assert_array_equal(blocks.pvalue, full.pvalue)


def test_random_pairs_are_distinct_ordered_and_seeded():
    i, j = random_pairs(1000, 5000, seed=3)
    assert len(i) == 5000 and np.all(i < j) and j.max() < 1000
    assert len(np.unique(i * 1000 + j)) == 5000
    i2, j2 = random_pairs(1000, 5000, seed=3)
    assert np.array_equal(i, i2) and np.array_equal(j, j2)
    a, b = random_pairs(10, 5000)
    assert len(a) == 45  # every pair when there are fewer


def test_embedding_is_a_distribution_function(samples):
    emb = episode_embedding(samples, grid=4).reshape(len(samples), 5, 5)
    assert np.all(np.diff(emb, axis=1) >= 0) and np.all(np.diff(emb, axis=2) >= 0)
    np.testing.assert_allclose(emb[:, -1, -1], 1.0)


def _agreement(n, seed, k=10, threshold_pairs=200_000):
    pts, kind = planted_point_sets(n, seed=seed)
    full = ks2d_pairwise(pts, n_jobs=1)
    adj, _ = coherence_graph(full.statistic, full.pvalue, "median")
    exact = _labels(candidate_sets(adj), n)
    sparse = knn_coherence_graph(
        pts, n_neighbors=k, seed=seed, n_jobs=1, threshold_pairs=threshold_pairs
    )
    return adjusted_rand_score(exact, sparse.labels), sparse, kind


def test_knn_sets_agree_with_all_pairs_on_planted_episodes():
    ari, sparse, kind = _agreement(300, seed=2, threshold_pairs=5000)
    assert ari >= 0.95, ari
    # the planted episodes stay out of the kept (largest) set
    assert not np.isin(np.flatnonzero(kind > 0), sparse.sets[0]).any()
    assert sparse.info["pairs_tested"] < 300 * 299 // 4


@pytest.mark.slow
def test_knn_sets_agree_with_all_pairs_on_1000_episodes():
    ari, sparse, _ = _agreement(1000, seed=1)
    assert ari >= 0.95, ari


@pytest.mark.parametrize("seed", [10, 12, 13])
def test_knn_filter_equals_all_pairs_on_reach_to_grasp(seed):
    from demosift.experiments.remy2009 import paper_cbf_filter_params
    from demosift.sim.reach_grasp_operator import simulate_reach_grasp_demos

    demos = simulate_reach_grasp_demos(9, 3, seed=seed)
    params = {**paper_cbf_filter_params(), "group_by": "behaviour", "n_jobs": 1}
    exact_filter = CoherenceFilter(**params)
    exact = exact_filter.score(demos)
    sparse = CoherenceFilter(**params, graph="knn", n_neighbors=3).score(demos)
    assert sparse.info["candidate_sets"] == exact.info["candidate_sets"]
    np.testing.assert_array_equal(sparse.is_issue, exact.is_issue)
    # at 12 episodes per behaviour the default tests every pair for the median; with the exact
    # threshold given and no random pairs, the neighbour search alone must find the same sets
    for g in exact.info["groups"]:
        members = np.asarray(g["episodes"])
        points, _ = exact_filter.point_sets(demos.select(members))
        graph = knn_coherence_graph(
            points, n_neighbors=3, threshold=g["threshold_value"], threshold_pairs=0, n_jobs=1
        )
        assert [[int(members[i]) for i in s] for s in graph.sets] == g["candidate_sets"]
        assert graph.info["pairs_tested"] < len(members) * (len(members) - 1) // 2


def test_median_needs_random_pairs(samples):
    from demosift.errors import ConfigError

    with pytest.raises(ConfigError, match="threshold_pairs"):
        knn_coherence_graph(samples, threshold="median", threshold_pairs=0)


def test_knn_search_in_row_blocks_on_a_backend_equals_one_search():
    from demosift.stats.ks_graph import knn_pairs

    points, _ = planted_point_sets(300, seed=2)
    emb = episode_embedding(points)
    here = knn_pairs(emb, 10, seed=0)
    assert len(here[0]) >= 300 * 10 // 2
    two_workers = LocalBackend(n_jobs=2)  # tasks in worker processes, as on Ray
    there = knn_pairs(emb, 10, seed=0, backend=two_workers, block_rows=37)  # 9 blocks
    for a, b in zip(here, there):
        np.testing.assert_array_equal(a, b)
    rows = np.array([5, 17, 250, 251])
    some = knn_pairs(emb, 30, seed=0, rows=rows)
    some_there = knn_pairs(emb, 30, seed=0, rows=rows, backend=two_workers, block_rows=3)
    for a, b in zip(some, some_there):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(Exception, match="block_rows"):
        knn_pairs(emb, 10, backend=two_workers, block_rows=0)
