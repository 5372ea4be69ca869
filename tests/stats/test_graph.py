from __future__ import annotations

import numpy as np
import pytest

from demosift.stats.graph import components_from_adjacency, connected_components, majority_sets


def _bfs_components(n: int, edges: np.ndarray) -> list[list[int]]:
    """A plain breadth-first reference for the components."""
    neighbours: list[set[int]] = [set() for _ in range(n)]
    for i, j in edges:
        neighbours[i].add(j)
        neighbours[j].add(i)
    seen, out = set(), []
    for start in range(n):
        if start in seen:
            continue
        queue, comp = [start], []
        seen.add(start)
        while queue:
            v = queue.pop()
            comp.append(v)
            for w in neighbours[v] - seen:
                seen.add(w)
                queue.append(w)
        out.append(sorted(comp))
    return sorted(out, key=lambda g: (-len(g), g[0]))


def test_components_match_a_breadth_first_search_on_random_graphs():
    rng = np.random.default_rng(0)
    for _ in range(100):
        n = int(rng.integers(1, 40))
        m = int(rng.integers(0, 2 * n))
        edges = rng.integers(0, n, size=(m, 2))
        ours = connected_components(n, edges)
        assert ours == _bfs_components(n, edges)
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


def test_one_close_neighbour_cannot_carry_an_outsider_into_the_majority_set():
    adj = np.zeros((10, 10), bool)
    adj[:9, :9] = True  # a clique of nine coherent episodes
    adj[9, 0] = adj[0, 9] = True  # episode 9 is coherent with episode 0 only
    np.fill_diagonal(adj, False)
    assert components_from_adjacency(adj)[0] == list(range(10))  # the paper's rule keeps 9
    assert majority_sets(adj) == [list(range(9)), [9]]


def test_majority_sets_partition_and_every_member_sees_half_its_set():
    rng = np.random.default_rng(1)
    for _ in range(60):
        n = int(rng.integers(1, 25))
        upper = np.triu(rng.random((n, n)) < rng.uniform(0.1, 0.9), 1)
        adj = upper | upper.T
        sets = majority_sets(adj, rng.random((n, n)))
        assert sorted(v for s in sets for v in s) == list(range(n))
        for s in sets:
            if len(s) > 1:
                share = adj[np.ix_(s, s)].sum(axis=1) / (len(s) - 1)
                assert share.min() >= 0.5
        # never coarser than the components: each set lies inside one component
        label = {v: k for k, c in enumerate(components_from_adjacency(adj)) for v in c}
        assert all(len({label[v] for v in s}) == 1 for s in sets)
