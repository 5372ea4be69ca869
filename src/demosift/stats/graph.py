"""Candidate sets from a graph of coherent pairs: connected components and the majority rule.

Coherence-based filtering puts two behaviours in the same candidate set when their test does not
reject, and "if any behavior is in more than one candidate set then these sets are replaced by
their union" (Remy et al., sec. V-A): the candidate sets are the connected components of the graph
whose edges are the non-rejected pairs (:func:`connected_components`, computed by
:func:`scipy.sparse.csgraph.connected_components`).

A component is held together by single edges: one bad demonstration close to one good one joins
the good set. :func:`majority_sets` is the stricter rule: every member of a set must be coherent
(share an edge) with a majority of the set's other members; members that are not are peeled off
one at a time (the least connected first) and form sets of their own by the same rule.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph

__all__ = [
    "choose_largest_set",
    "components_from_adjacency",
    "connected_components",
    "majority_sets",
]


def _ordered(labels: np.ndarray) -> list[list[int]]:
    """Groups of a label array as sorted lists, largest first, ties by smallest member."""
    groups: dict[int, list[int]] = {}
    for i, lab in enumerate(labels.tolist()):
        groups.setdefault(lab, []).append(i)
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
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if edges.size and (edges.min() < 0 or edges.max() >= n):
        raise ValueError(f"edge endpoints must lie in [0, {n})")
    if n == 0:
        return []
    graph = scipy.sparse.coo_matrix(
        (np.ones(len(edges), dtype=np.int8), (edges[:, 0], edges[:, 1])), shape=(n, n)
    )
    _, labels = scipy.sparse.csgraph.connected_components(graph, directed=False)
    return _ordered(labels)


def _adjacency(adjacency: Any) -> np.ndarray:
    adj = np.asarray(adjacency, dtype=bool)
    if adj.ndim != 2 or adj.shape[0] != adj.shape[1]:
        raise ValueError(f"adjacency must be a square matrix, got shape {adj.shape}")
    adj = adj | adj.T
    np.fill_diagonal(adj, False)
    return adj


def components_from_adjacency(adjacency: Any) -> list[list[int]]:
    """Connected components of a symmetric boolean adjacency matrix (the diagonal is ignored)."""
    adj = _adjacency(adjacency)
    i, j = np.nonzero(np.triu(adj, k=1))
    return connected_components(adj.shape[0], np.c_[i, j])


def majority_sets(adjacency: Any, weights: Any = None) -> list[list[int]]:
    """Candidate sets in which every member is coherent with a majority of the other members.

    Starting from the connected components, the member with the smallest share of edges to the
    rest of its set is removed while that share is below one half (ties: the larger mean of
    ``weights`` to the set, e.g. the mean KS ``D``, then the higher index); the removed members
    are grouped again by the same rule. A set of two needs its edge; one member is a set.

    Parameters
    ----------
    adjacency
        E x E symmetric boolean matrix of coherent pairs.
    weights
        Optional E x E dissimilarities used to break ties (higher = removed first).

    Returns
    -------
    Sets as sorted lists, largest first (ties: by smallest member); together a partition.
    """
    adj = _adjacency(adjacency)
    n = adj.shape[0]
    w = np.zeros((n, n)) if weights is None else np.asarray(weights, dtype=np.float64)
    out: list[list[int]] = []
    todo = [np.asarray(c) for c in components_from_adjacency(adj)]
    while todo:
        members = todo.pop()
        removed: list[int] = []
        while len(members) > 1:
            sub = adj[np.ix_(members, members)]
            share = sub.sum(axis=1) / (len(members) - 1)
            tie = np.nan_to_num(w[np.ix_(members, members)]).sum(axis=1) / (len(members) - 1)
            worst = np.lexsort((members, tie, -share))[-1]  # lowest share, highest tie, index
            if share[worst] >= 0.5:
                break
            removed.append(int(members[worst]))
            members = np.delete(members, worst)
        out.append(sorted(int(i) for i in members))
        if removed:
            rest = np.asarray(sorted(removed))
            for c in components_from_adjacency(adj[np.ix_(rest, rest)]):
                todo.append(rest[np.asarray(c)])
    return sorted(out, key=lambda g: (-len(g), g[0]))


def choose_largest_set(
    sets: Sequence[Sequence[int]],
    coherence: Callable[[int], float],
    *,
    alone: str,
    within: str,
) -> tuple[int, str]:
    """The position of the set to keep, and why: the largest one.

    Ties go to the lowest ``coherence(k)`` (a mean D: the most coherent set), then to the set
    with the lowest member. ``alone`` and ``within`` name what ``coherence`` averages, for the
    explanation: over a single episode's pairs (``"to the others"``) and over a set's pairs
    (``"within-set D"``).
    """
    order = sorted(range(len(sets)), key=lambda k: (-len(sets[k]), coherence(k), min(sets[k])))
    best = order[0]
    size = len(sets[best])
    runner = len(sets[order[1]]) if len(order) > 1 else 0
    if len(sets) == 1:
        why = f"the only candidate set ({size} episodes): every episode is connected"
    elif runner < size:
        why = f"the largest candidate set ({size} episodes; the next largest has {runner})"
    elif size == 1:
        why = (
            "every episode is its own candidate set; kept the most central one (lowest mean D "
            f"{alone}, {coherence(best):.4f})"
        )
    else:
        why = (
            f"tied for largest ({size} episodes); kept the one with the lowest mean {within} "
            f"({coherence(best):.4f})"
        )
    return best, why
