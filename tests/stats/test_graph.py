from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components as scipy_components

from demosift.stats.graph import UnionFind, components_from_adjacency, connected_components


def test_union_find_basics():
    uf = UnionFind(6)
    assert uf.n_sets == 6
    assert uf.union(0, 1) and uf.union(1, 2)
    assert not uf.union(0, 2)
    uf.union(4, 5)
    assert uf.connected(0, 2) and not uf.connected(2, 3)
    assert uf.n_sets == 3
    assert uf.sets() == [[0, 1, 2], [4, 5], [3]]


def test_components_match_scipy_on_random_graphs():
    rng = np.random.default_rng(0)
    for _ in range(100):
        n = int(rng.integers(1, 40))
        m = int(rng.integers(0, 2 * n))
        edges = rng.integers(0, n, size=(m, 2))
        ours = connected_components(n, edges)
        graph = coo_matrix((np.ones(m), (edges[:, 0], edges[:, 1])), shape=(n, n))
        k, labels = scipy_components(graph, directed=False)
        theirs = sorted(
            (sorted(np.flatnonzero(labels == c).tolist()) for c in range(k)),
            key=lambda g: (-len(g), g[0]),
        )
        assert ours == theirs
        assert sorted(v for c in ours for v in c) == list(range(n))


def test_paper_rule_sets_replaced_by_union():
    # 1-2 and 2-3 share 2, so {1,2} and {2,3} become {1,2,3}; 4 stays alone
    assert connected_components(5, [(1, 2), (2, 3)]) == [[1, 2, 3], [0], [4]]


def test_adjacency_and_errors():
    adj = np.zeros((4, 4), bool)
    adj[0, 3] = True  # one direction is enough
    assert components_from_adjacency(adj) == [[0, 3], [1], [2]]
    with pytest.raises(ValueError, match="endpoints"):
        connected_components(3, [(0, 3)])
    with pytest.raises(ValueError, match="square"):
        components_from_adjacency(np.zeros((2, 3)))
    assert connected_components(0, []) == []
