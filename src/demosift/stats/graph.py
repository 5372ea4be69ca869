"""Union-find (disjoint sets) and the connected components of a graph given by its edges.

Coherence-based filtering puts two behaviours in the same candidate set when their test does not
reject, and "if any behavior is in more than one candidate set then these sets are replaced by
their union" (Remy et al., sec. V-A): the candidate sets are the connected components of the graph
whose edges are the non-rejected pairs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["UnionFind", "connected_components", "components_from_adjacency"]


class UnionFind:
    """Disjoint sets over ``0 .. n-1`` with union by size and path halving.

    Parameters
    ----------
    n
        Number of elements; each starts in its own set.
    """

    def __init__(self, n: int) -> None:
        if n < 0:
            raise ValueError(f"n must be >= 0, got {n}")
        self._parent = list(range(n))
        self._size = [1] * n
        self.n_sets = n

    def __len__(self) -> int:
        return len(self._parent)

    def find(self, i: int) -> int:
        """The representative of ``i``'s set."""
        parent = self._parent
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    def union(self, i: int, j: int) -> bool:
        """Merge the sets of ``i`` and ``j``; True when they were different sets."""
        ri, rj = self.find(i), self.find(j)
        if ri == rj:
            return False
        if self._size[ri] < self._size[rj]:
            ri, rj = rj, ri
        self._parent[rj] = ri
        self._size[ri] += self._size[rj]
        self.n_sets -= 1
        return True

    def connected(self, i: int, j: int) -> bool:
        """Whether ``i`` and ``j`` are in the same set."""
        return self.find(i) == self.find(j)

    def sets(self) -> list[list[int]]:
        """The sets, each sorted, ordered by size (largest first), then by smallest member."""
        groups: dict[int, list[int]] = {}
        for i in range(len(self._parent)):
            groups.setdefault(self.find(i), []).append(i)
        return sorted(groups.values(), key=lambda g: (-len(g), g[0]))


def connected_components(n: int, edges: Any) -> list[list[int]]:
    """Connected components of the undirected graph on ``0 .. n-1`` with the given edges.

    Parameters
    ----------
    n
        Number of vertices (isolated vertices are components of their own).
    edges
        (m, 2) integer pairs.

    Returns
    -------
    Components as sorted lists, largest first (ties: by smallest member).
    """
    uf = UnionFind(n)
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if edges.size and (edges.min() < 0 or edges.max() >= n):
        raise ValueError(f"edge endpoints must lie in [0, {n})")
    for i, j in edges:
        uf.union(int(i), int(j))
    return uf.sets()


def components_from_adjacency(adjacency: Any) -> list[list[int]]:
    """Connected components of a symmetric boolean adjacency matrix (the diagonal is ignored)."""
    adj = np.asarray(adjacency, dtype=bool)
    if adj.ndim != 2 or adj.shape[0] != adj.shape[1]:
        raise ValueError(f"adjacency must be a square matrix, got shape {adj.shape}")
    i, j = np.nonzero(np.triu(adj | adj.T, k=1))
    return connected_components(adj.shape[0], np.c_[i, j])
