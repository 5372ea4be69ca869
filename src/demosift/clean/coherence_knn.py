"""Coherence-based filtering on a sparse comparison graph: ``CoherenceFilter(graph="knn")``.

The same point sets, threshold rule and candidate sets as the all-pairs filter
(:mod:`demosift.clean.coherence`), but KS tests only on the pairs that
:func:`demosift.stats.ks_graph.knn_coherence_graph` chooses (nearest episodes in an embedding of
the point sets, a random sample for the median, a wider search for episodes left outside the
largest set), so 100,000 episodes take minutes instead of days and no E x E matrix is held.

Report (episode level, method ``"coherence"``): as the all-pairs report, except that ``arrays``
hold the tested pairs instead of E x E matrices: ``pair_first`` / ``pair_second`` (episode
positions), ``pair_statistic``, ``pair_p_value``, ``pair_edge``, plus ``candidate_set`` and
``degree`` per episode; ``scores`` are each episode's mean D over its tested pairs (lower than
the all-pairs mean, whose partners include every dissimilar episode; compare scores within one
run only), and ``null_p_value`` as the all-pairs report's: how improbable each score is under
a Gamma null fitted to the lower half of its group's scores
(:func:`~demosift.clean.coherence.null_p_values`; NaN in groups of fewer than
:data:`~demosift.clean.coherence.GAMMA_NULL_MIN_EPISODES`), here of the tested-pairs scores.
``info["groups"][g]["graph"]`` says how many pairs of each kind were tested.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from demosift.clean.base import IssueReport
from demosift.clean.coherence import GroupSets, null_p_values
from demosift.stats.ks_graph import choose_sparse_set, knn_coherence_graph


def score_knn(method: Any, demos: Any, backend: Any = None) -> IssueReport:
    """Score ``demos`` with a :class:`~demosift.clean.coherence.CoherenceFilter`'s settings
    on the sparse graph (its ``n_neighbors``, ``threshold``, ``alpha``, ``seed``, and
    ``backend`` unless one is given: the filter passes the one it opened for all groups).
    """
    n = demos.n_episodes
    groups = method.groups_of(demos)
    scores = np.zeros(n)
    degree = np.zeros(n, np.int64)
    null_p = np.full(n, np.nan)
    pair_parts: list[tuple[np.ndarray, ...]] = []
    found = GroupSets(n)
    for value, members in groups.items():
        sub = demos if method.group_by is None else demos.select(members)
        points, feat_info = method.point_sets(sub)
        graph = knn_coherence_graph(
            points,
            n_neighbors=method.n_neighbors,
            threshold=method.threshold,
            alpha=method.alpha,
            seed=method.seed,
            backend=method.backend if backend is None else backend,
            n_jobs=method.n_jobs,
        )
        best, why = choose_sparse_set(graph)
        scores[members] = graph.scores
        degree[members] = graph.degree
        null_p[members] = null_p_values(graph.scores)[0]
        pair_parts.append(
            (
                members[graph.first],
                members[graph.second],
                graph.statistic,
                graph.pvalue,
                graph.is_edge,
            )
        )
        n_edges = int(graph.is_edge.sum())
        found.add(
            value, members, graph.sets, best, why, graph.threshold_value, n_edges, feat_info,
            graph=graph.info,
        )  # fmt: skip
    first, second, stat, pval, edge = (np.concatenate(c) for c in zip(*pair_parts))
    info = {
        "graph": "knn",
        "n_neighbors": int(method.n_neighbors),
        **method.report_info(
            found, "mean 2-D KS D over the episode's tested pairs (higher = less coherent)"
        ),
    }
    set_id, kept = found.set_id, found.kept
    return IssueReport(
        method=method.name,
        level="episode",
        scores=scores,
        is_issue=~kept,
        info=info,
        arrays={
            "pair_first": first.astype(np.int64),
            "pair_second": second.astype(np.int64),
            "pair_statistic": stat,
            "pair_p_value": pval,
            "pair_edge": edge,
            "candidate_set": set_id,
            "degree": degree,
            "null_p_value": null_p,
        },
        summary={**found.summary(), "pairs_tested": int(len(first))},
    )
