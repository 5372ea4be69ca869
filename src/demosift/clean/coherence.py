"""Coherence-based filtering (CBF): keep the demonstrations that behave like each other.

Remy, Park & Howard, "Improving the performance of ANN training with an unsupervised filtering
method" (sec. III and V-A). A behaviour is a mapping from sensing to action; each episode ``B_i``
becomes a 2-D point set ``{(s_j, a_j)}`` once every frame's sensing and action are reduced to one
dimension each. Every pair of episodes is compared with the two-sample 2-D Kolmogorov-Smirnov test
(:mod:`demosift.stats.ks2d`); a pair whose test does not reject is an edge, and the candidate sets
are the connected components of that graph (the paper's "sets replaced by their union",
:mod:`demosift.stats.graph`). The largest candidate set is kept by default; the others are
reported and can be trained on separately (:meth:`CoherenceFilter.split`).

Beside the paper's statistic and rule (kept unchanged, the defaults): ``statistic="phase"``
compares the episodes point by point at a common phase (:mod:`demosift.stats.phase`), which sees
*when* an episode does what it does (the 2-D KS statistic sees only the distribution of its
frames, and its p-values assume independent frames); ``set_rule="majority"``,
``set_rule="outlier"`` (median + ``outlier_k`` scaled MADs on the mean dissimilarity) and
``set_rule="gamma_null"`` (the mean dissimilarity's p-value under a Gamma null fitted to the
group's own episodes, at a family-wise level) form the sets so that one close neighbour cannot
carry an incoherent episode in.

Steps, and where each is configured
-----------------------------------
1. Sensing features per frame: the ``sensing`` observation keys (``sensing_columns`` picks
   columns of a vector key, by index or by ``attrs["state_names"]``), images reduced by
   ``image_features`` (default: grayscale, block-averaged to ``image_size`` pixels square, then
   PCA to ``image_components``), and the time step when ``include_time`` (the paper's "sensor
   values with temporal markers"). Action features: all action dimensions.
2. Reduction to 1-D, fitted on all frames of the dataset (or of the group, with ``group_by``):
   ``reducer="pca"`` keeps the first principal component, after standardising each sensing
   feature (they come in different units: cm, pixels, steps) but scaling the action dimensions
   together (they share the action space's units, so their relative sizes are kept; an almost
   constant grasp command must not be blown up to unit variance);
   ``"first"`` keeps the first feature; any scikit-learn-style transformer (``fit_transform``,
   first output column) or a callable ``X -> (N,)`` can be passed instead.
3. Optional quantisation to ``levels = (sensing_levels, action_levels)`` equal-width levels over
   the dataset's range (the paper used 100 and 25 values); a non-decreasing map, so it only adds
   ties (see the tie convention in :mod:`demosift.stats.ks2d`).
4. All pairwise tests; ``threshold="median"`` rejects a pair when its ``D`` exceeds the median
   ``D`` of all pairs (the paper), ``threshold="alpha"`` when its p-value is below ``alpha``, a
   float when ``D`` exceeds that value.
5. Candidate sets = connected components; the kept set is the largest (ties: the lower mean
   within-set ``D``, for single episodes the lower mean ``D`` to the others, then the lowest
   episode position).

Glossary (paper -> code): ``B_i`` -> episode ``i``; ``s_j``, ``a_j`` -> the 1-D sensing and action
values of frame ``j`` (``point_sets(demos)[0][i]``); ``D_{n,m}`` -> ``ks_statistic[i, j]``;
"behaviour candidate set" -> ``candidate_sets``.

Report (an episode-level :class:`~demosift.clean.base.IssueReport`, method ``"coherence"``)
------------------------------------------------------------------------------------------
``scores``: each episode's mean ``D`` to the other episodes of its group, in [0, 1] (higher =
less coherent with the rest); ``is_issue``: not in its group's kept set. ``arrays``:
``ks_statistic`` and ``p_value`` (E x E; NaN across groups; with ``statistic="phase"``
``phase_distance`` instead, and ``scores`` in its units, not in [0, 1]), ``adjacency`` (E x E
bool, the graph; not what forms the sets under ``set_rule="outlier"``), ``candidate_set`` (E
int, a global set id; sets are numbered largest first within each group), ``degree`` (E int),
and three episode-level scores other steps can use: ``robust_z`` (of ``scores`` within the
group), ``coherent_share`` (share of the group coherent with the episode under the graph) and
``null_p_value`` (:func:`null_p_values` of ``scores`` within the group: the chance that a
coherent episode of this group is as far from the others; NaN in groups of fewer than 4).
``info``: the rule, the threshold per group, the candidate sets, the kept sets and why, the
reducers' explained variance, the sensing features used.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Literal

import numpy as np

from demosift.backends.base import Backend, opened_backend
from demosift.clean.base import CleaningMethod, CleaningResult, Interval, IssueReport, Options
from demosift.data.demonstrations import Demonstrations
from demosift.data.frames import iter_batches
from demosift.data.metadata import to_jsonable
from demosift.errors import ConfigError, DatasetError, did_you_mean
from demosift.stats.graph import choose_largest_set, components_from_adjacency, majority_sets
from demosift.stats.ks_graph import ks2d_pairwise_on

__all__ = [
    "CoherenceFilter",
    "candidate_sets",
    "choose_candidate_set",
    "coherence_graph",
    "downsample_images",
    "gamma_null_sets",
    "mean_dissimilarity",
    "null_p_values",
    "outlier_sets",
    "quantize",
    "reduce_to_1d",
    "scale_blocks",
]

Reducer = str | Callable[[np.ndarray], np.ndarray] | Any


# ------------------------------------------------------------------------------ pure functions
def reduce_to_1d(
    features: Any, reducer: Reducer = "pca", *, blocks: Any = None, seed: int = 0
) -> tuple[np.ndarray, dict]:
    """Reduce an (N, p) feature matrix to N values.

    Parameters
    ----------
    features
        (N, p) array (a 1-D array is taken as one feature).
    reducer
        ``"pca"`` (standardise, first principal component), ``"first"`` (the first column), a
        scikit-learn-style transformer (cloned, ``fit_transform``, first output column) or a
        callable returning N values.
    blocks
        For ``"pca"``: a block id per column. Each block is scaled as a whole (by the square root
        of its columns' mean variance), so the relative variances inside a block survive, as they
        must for image principal components; by default every column is its own block
        (standardisation).
    seed
        Seeds a randomised reducer (``random_state`` of a cloned estimator that has one).

    Returns
    -------
    values
        N float64 values.
    info
        What was done (``explained_variance_ratio`` for PCA).
    """
    x = np.asarray(features, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2:
        raise ValueError(f"features must be (N, p), got shape {x.shape}")
    if isinstance(reducer, str):
        if reducer == "first":
            return x[:, 0].copy(), {"reducer": "first"}
        if reducer != "pca":
            raise ConfigError(
                f"unknown reducer {reducer!r}; use 'pca', 'first', a transformer or a callable."
                + did_you_mean(reducer, ["pca", "first"])
            )
        if x.shape[1] == 1:
            return x[:, 0].copy(), {"reducer": "pca", "explained_variance_ratio": 1.0}
        z = scale_blocks(x, blocks)
        from sklearn.decomposition import PCA

        pca = PCA(n_components=1, svd_solver="full")
        values = pca.fit_transform(z)[:, 0]
        # fix the sign (PCA's is arbitrary): the largest loading positive
        comp = pca.components_[0]
        if comp[np.argmax(np.abs(comp))] < 0:
            values, comp = -values, -comp
        return values, {
            "reducer": "pca",
            "explained_variance_ratio": float(pca.explained_variance_ratio_[0]),
            "loadings": comp.tolist(),
        }
    if hasattr(reducer, "fit_transform"):
        from sklearn.base import clone

        try:
            est = clone(reducer)
        except TypeError:
            est = reducer
        if hasattr(est, "random_state") and hasattr(est, "set_params"):
            est.set_params(random_state=seed)
        out = np.asarray(est.fit_transform(x), dtype=np.float64)
        return out.reshape(len(x), -1)[:, 0], {"reducer": type(reducer).__name__}
    if callable(reducer):
        out = np.asarray(reducer(x), dtype=np.float64).reshape(-1)
        if out.shape != (len(x),):
            raise ConfigError(f"the reducer returned {out.size} values for {len(x)} frames")
        return out, {"reducer": getattr(reducer, "__name__", type(reducer).__name__)}
    raise ConfigError(
        f"reducer must be 'pca', 'first', a transformer or a callable, got {reducer!r}"
    )


def scale_blocks(features: Any, blocks: Any = None) -> np.ndarray:
    """Centre an (N, p) feature matrix and scale each block of columns as a whole.

    A block is divided by the square root of its columns' mean variance, so the relative
    variances inside a block survive (columns sharing units, e.g. the action dimensions or an
    image's principal components); by default every column is its own block (standardisation).
    A constant block is only centred.
    """
    x = np.asarray(features, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    var = x.var(axis=0)
    block = np.arange(x.shape[1]) if blocks is None else np.asarray(blocks).reshape(-1)
    if block.shape != (x.shape[1],):
        raise ValueError(f"blocks has {block.size} ids for {x.shape[1]} columns")
    scale = np.ones(x.shape[1])
    for b in np.unique(block):
        cols = block == b
        scale[cols] = np.sqrt(var[cols].mean())
    return (x - x.mean(axis=0)) / np.where(scale > 0, scale, 1.0)


def quantize(values: Any, levels: int) -> np.ndarray:
    """Map values to ``levels`` equal-width integer levels over their range (0 .. levels-1)."""
    v = np.asarray(values, dtype=np.float64)
    if levels < 1:
        raise ConfigError(f"levels must be >= 1, got {levels}")
    lo, hi = float(v.min()), float(v.max())
    if hi <= lo:
        return np.zeros_like(v)
    return np.clip(np.floor((v - lo) / (hi - lo) * levels), 0, levels - 1)


def downsample_images(images: Any, size: int = 16, batch_size: int = 512) -> np.ndarray:
    """Grayscale, block-averaged ``size`` x ``size`` copies of N images (N, size*size) float32.

    Reads a lazy frame array in batches, so the images need not fit in memory.
    """
    shape = images.shape
    if len(shape) not in (3, 4):
        raise ValueError(f"images must be (N, H, W) or (N, H, W, C), got shape {shape}")
    h, w = shape[1], shape[2]
    rows = np.linspace(0, h, min(size, h) + 1).astype(int)[:-1]
    cols = np.linspace(0, w, min(size, w) + 1).astype(int)[:-1]
    out = []
    for block in iter_batches(images, batch_size):
        g = block.astype(np.float32)
        if g.ndim == 4:
            g = g.mean(axis=3)
        g = np.add.reduceat(np.add.reduceat(g, rows, axis=1), cols, axis=2)
        counts = np.outer(np.diff(np.r_[rows, h]), np.diff(np.r_[cols, w]))
        out.append((g / counts).reshape(len(g), -1))
    return np.concatenate(out) if out else np.zeros((0, len(rows) * len(cols)), np.float32)


def coherence_graph(
    statistic: np.ndarray,
    pvalue: np.ndarray | None,
    threshold: str | float = "median",
    alpha: float = 0.05,
) -> tuple[np.ndarray, float | None]:
    """The graph of non-rejected pairs.

    Parameters
    ----------
    statistic, pvalue
        E x E matrices from :func:`demosift.stats.ks2d.ks2d_pairwise`.
    threshold
        ``"median"``: reject when D exceeds the median D of the E(E-1)/2 pairs (the paper);
        ``"alpha"``: reject when the p-value is below ``alpha``; a float: reject when D exceeds it.

    Returns
    -------
    adjacency
        E x E symmetric bool, False on the diagonal.
    value
        The D threshold used (None for ``"alpha"``).
    """
    n = statistic.shape[0]
    off = ~np.eye(n, dtype=bool)
    if n < 2:
        return np.zeros((n, n), bool), None
    if isinstance(threshold, str):
        if threshold == "median":
            i, j = np.triu_indices(n, k=1)
            value = float(np.median(statistic[i, j]))
            return (statistic <= value) & off, value
        if threshold == "alpha":
            if pvalue is None:
                raise ConfigError("threshold='alpha' needs p-values")
            return (pvalue >= alpha) & off, None
        raise ConfigError(
            f"unknown threshold {threshold!r}; use 'median', 'alpha' or a D value."
            + did_you_mean(threshold, ["median", "alpha"])
        )
    value = float(threshold)
    return (statistic <= value) & off, value


SET_RULES = ("components", "majority", "outlier", "gamma_null")
"""How candidate sets are formed: the paper's union of sets (connected components of the graph),
:func:`demosift.stats.graph.majority_sets` (each member coherent with a majority of its set, so
one close neighbour cannot carry an episode in), :func:`outlier_sets` (no graph: every
episode whose mean dissimilarity to the others is a robust outlier is set apart) or
:func:`gamma_null_sets` (no graph: every episode whose mean dissimilarity is improbable under a
null fitted to the group's own episodes, at a family-wise level)."""

STATISTICS = ("ks2d", "phase")
"""The pairwise dissimilarity of episodes: the paper's 2-D KS statistic of the (sensing, action)
point sets, or the distance at a common phase (:func:`demosift.stats.phase.phase_distances`)."""


def outlier_sets(
    statistic: np.ndarray, k: float = 3.0, *, mean_d: np.ndarray | None = None
) -> list[list[int]]:
    """Set apart every episode whose mean dissimilarity to the others is a robust outlier.

    An episode's score is its mean ``statistic`` to the other episodes (``mean_d``, its
    :func:`mean_dissimilarity`, when already computed); it is an outlier when its
    :func:`robust_z` exceeds ``k`` (median + k scaled MADs: about 0.1% of normal scores for
    k = 3). The first set holds every other episode; each outlier is a set of its own.
    """
    n = statistic.shape[0]
    if n < 3:  # no robust spread from fewer than three episodes
        return [list(range(n))] if n else []
    flagged = robust_z(mean_dissimilarity(statistic) if mean_d is None else mean_d) > k
    return _set_apart(flagged)


def _set_apart(flagged: np.ndarray) -> list[list[int]]:
    """Every unflagged episode in the first set, each flagged one in a set of its own."""
    return [np.flatnonzero(~flagged).tolist()] + [[int(i)] for i in np.flatnonzero(flagged)]


def check_sensing_keys(demos: Demonstrations, sensing: str | Sequence[str]) -> list[str]:
    """The ``sensing`` observation keys as a list, each checked to be one of ``demos``'.

    A missing key is a :class:`~demosift.errors.ConfigError` naming the dataset's file and
    observations, with a "did you mean" (the CLI says ``--cbf-key`` for ``sensing``): the one
    check of :class:`CoherenceFilter`, ``clean --cbf`` and ``score --method coherence``.
    """
    keys = [sensing] if isinstance(sensing, str) else list(sensing)
    available = sorted(demos.observations)
    for key in keys:
        if key not in demos.observations:
            where = "" if demos.source is None else f" of {demos.source}"
            raise ConfigError(
                f"sensing={key!r}: no such observation{where}; available: "
                f"{', '.join(available) or 'none'}." + did_you_mean(key, available)
            )
    return keys


def mean_dissimilarity(statistic: np.ndarray) -> np.ndarray:
    """Each episode's mean ``statistic`` to the other episodes (E,); the diagonal is ignored."""
    n = statistic.shape[0]
    if n < 2:
        return np.zeros(n)
    return np.nansum(np.where(np.eye(n, dtype=bool), 0.0, statistic), axis=1) / (n - 1)


GAMMA_NULL_MIN_EPISODES = 4
"""Fewest episodes a group needs for :func:`null_p_values` (the null is fitted to their lower
half: its median and lower quartile)."""


def null_p_values(scores: Any) -> tuple[np.ndarray, dict[str, float] | None]:
    """How improbable each episode's score is among its group's episodes.

    A Gamma distribution is fitted to the **lower half** of the scores (their median and lower
    quartile, :func:`demosift.stats.null.fit_gamma_null`: the fit the frame-level null rules
    use) and stands for coherent episodes; each score's p-value is its upper-tail probability
    under that null. The lower half barely moves while fewer than half the episodes are
    incoherent, so the null describes the coherent ones whatever the others do.

    Parameters
    ----------
    scores
        (E,) scores >= 0, higher = less coherent (e.g. :func:`mean_dissimilarity`).

    Returns
    -------
    p_values
        (E,) in [0, 1]; all NaN with fewer than :data:`GAMMA_NULL_MIN_EPISODES` finite scores.
    null
        The fitted ``shape``, ``scale``, ``median`` and ``n``, or None when not fitted.
    """
    from demosift.stats.null import fit_gamma_null, null_survival

    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    if np.isfinite(s).sum() < GAMMA_NULL_MIN_EPISODES:
        return np.full(s.shape, np.nan), None
    null = fit_gamma_null(s)
    return null_survival(null, s), null


def gamma_null_sets(
    statistic: np.ndarray, alpha: float = 0.05, *, mean_d: np.ndarray | None = None
) -> tuple[list[list[int]], dict[str, Any]]:
    """Set apart every episode whose mean dissimilarity is improbable among its group's episodes.

    Each episode's score is its :func:`mean_dissimilarity` (``mean_d`` when already computed);
    :func:`null_p_values` gives its
    p-value under a Gamma null fitted to the lower half of the scores, and an episode is set
    apart when its p-value is below ``alpha / E`` (Bonferroni over the E episodes): a group of
    coherent episodes that follows the null loses any of them with probability at most
    ``alpha``. Groups of fewer than :data:`GAMMA_NULL_MIN_EPISODES` episodes are kept whole.

    Returns
    -------
    sets
        The first set holds every other episode; each one set apart is a set of its own.
    info
        ``null`` (the fitted Gamma, or None), ``alpha``, ``p_cut`` (= alpha / E) and
        ``score_cut`` (the score above which an episode is set apart; None when not fitted).
    """
    from demosift.stats.null import null_quantile

    n = statistic.shape[0]
    p, null = null_p_values(mean_dissimilarity(statistic) if mean_d is None else mean_d)
    info: dict[str, Any] = {"null": null, "alpha": alpha, "p_cut": None, "score_cut": None}
    if null is None:
        return ([list(range(n))] if n else []), info
    info["p_cut"] = alpha / n
    info["score_cut"] = null_quantile(null, alpha / n)
    return _set_apart(p < alpha / n), info


def candidate_sets(
    adjacency: np.ndarray,
    rule: str = "components",
    statistic: np.ndarray | None = None,
    outlier_k: float = 3.0,
    null_alpha: float = 0.05,
    *,
    mean_d: np.ndarray | None = None,
) -> list[list[int]]:
    """The candidate sets (largest first, each sorted) by ``rule``.

    ``"components"``: connected components of the graph (the paper); ``"majority"``: every
    member coherent with a majority of its set (ties broken by the mean ``statistic`` to the
    set); ``"outlier"``: :func:`outlier_sets` of ``statistic`` with ``k = outlier_k``;
    ``"gamma_null"``: :func:`gamma_null_sets` of ``statistic`` at family-wise ``null_alpha``
    (neither uses the graph; ``mean_d``: the statistic's :func:`mean_dissimilarity` when
    already computed).
    """
    if rule == "components":
        return components_from_adjacency(adjacency)
    if rule == "majority":
        return majority_sets(adjacency, statistic)
    if rule == "outlier":
        if statistic is None:
            raise ConfigError("set_rule='outlier' needs the pairwise statistic")
        return outlier_sets(statistic, outlier_k, mean_d=mean_d)
    if rule == "gamma_null":
        if statistic is None:
            raise ConfigError("set_rule='gamma_null' needs the pairwise statistic")
        return gamma_null_sets(statistic, null_alpha, mean_d=mean_d)[0]
    raise ConfigError(
        f"unknown set rule {rule!r}; use one of {SET_RULES}." + did_you_mean(str(rule), SET_RULES)
    )


def robust_z(values: Any) -> np.ndarray:
    """``(v - median) / (1.4826 MAD)``: how far each value lies above the typical one.

    Comparable across groups and tasks (about a standard normal for well-behaved values); a
    zero MAD falls back to the standard deviation, then to 1.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return v.copy()
    med = float(np.median(v))
    spread = 1.4826 * float(np.median(np.abs(v - med)))
    if spread <= 0:
        spread = float(v.std()) or 1.0
    return (v - med) / spread


def choose_candidate_set(
    sets: Sequence[Sequence[int]], statistic: np.ndarray, rule: str = "components"
) -> tuple[int, str]:
    """Pick the largest set; say why.

    Ties go to the set with the lowest mean within-set D (for single episodes: the lowest mean D
    to all the other episodes, the most central one), then to the lowest episode position.
    ``rule`` is the :data:`SET_RULES` name the sets came from (the explanation of a single set
    under ``"outlier"`` speaks of outliers, not of a connected graph).
    """
    n = statistic.shape[0]
    if rule in ("outlier", "gamma_null") and len(sets) == 1:
        return 0, f"the only candidate set ({len(sets[0])} episodes): no episode is an outlier"

    def coherence(s):
        s = np.asarray(s)
        if len(s) < 2:
            return float(statistic[s[0]].sum() / max(n - 1, 1))
        sub = statistic[np.ix_(s, s)]
        return float(sub[np.triu_indices(len(s), k=1)].mean())

    return choose_largest_set(
        sets, lambda k: coherence(sets[k]), alone="to the others", within="within-set D"
    )


class GroupSets:
    """The candidate sets of every group of a scoring run, gathered in global episode positions.

    Attributes
    ----------
    set_id
        Per episode: the global id of its candidate set (sets numbered largest first within
        each group, groups in order).
    kept
        Per episode: in its group's kept set.
    all_sets, group_info
        The sets as lists of episode positions; one ``info`` record per group.
    """

    def __init__(self, n_episodes: int) -> None:
        self.set_id = np.full(n_episodes, -1, np.int64)
        self.kept = np.zeros(n_episodes, bool)
        self.all_sets: list[list[int]] = []
        self.group_info: list[dict[str, Any]] = []

    def add(
        self,
        value: Any,
        members: np.ndarray,
        sets: Sequence[Sequence[int]],
        best: int,
        why: str,
        threshold_value: float | None,
        n_edges: int,
        feat_info: dict[str, Any],
        **extra: Any,
    ) -> None:
        """One group's sets (positions within the group, ``members`` maps them back)."""
        first_id = len(self.all_sets)
        for k, s in enumerate(sets):
            self.set_id[members[s]] = first_id + k
            self.all_sets.append([int(members[i]) for i in s])
        self.kept[members[sets[best]]] = True
        m = len(members)
        self.group_info.append(
            {
                "group": value,
                "episodes": [int(i) for i in members],
                "threshold_value": threshold_value,
                "candidate_sets": [[int(members[i]) for i in s] for s in sets],
                "kept_set": first_id + best,
                "kept_episodes": [int(members[i]) for i in sets[best]],
                "why": why,
                "n_edges": n_edges,
                "n_pairs": m * (m - 1) // 2,
                **extra,
                **feat_info,
            }
        )

    def summary(self) -> dict[str, int]:
        """The report's summary: episodes, kept, removed, candidate sets, groups."""
        return {
            "episodes": len(self.set_id),
            "kept": int(self.kept.sum()),
            "removed": int((~self.kept).sum()),
            "candidate_sets": len(self.all_sets),
            "groups": len(self.group_info),
        }


# ------------------------------------------------------------------------------ the method
class CoherenceFilter(CleaningMethod):
    """Coherence-based filtering of whole episodes (the paper's 2-D KS test, or a phase distance).

    Parameters
    ----------
    sensing
        Observation key(s) making up the sensing features (vector or image keys).
    sensing_columns
        Columns of a single vector ``sensing`` key to use (indices, or names from
        ``attrs["state_names"]``); None = all.
    include_time
        Add each frame's time step within its episode to the sensing features.
    reducer
        ``"pca"`` (default), ``"first"``, a transformer or a callable (see :func:`reduce_to_1d`);
        used for both sensing and action.
    image_features
        How image keys become features: ``"pca"`` (downsample to ``image_size``, then PCA to
        ``image_components``) or a callable ``images (T, H, W, C) -> (T, k)``.
    image_size, image_components
        Settings of the default image features.
    levels
        ``(sensing_levels, action_levels)`` to quantise the 1-D values (the paper: (100, 25)), or
        None to keep them continuous.
    threshold
        ``"median"`` (the paper), ``"alpha"`` or a D value (see :func:`coherence_graph`).
    alpha
        Significance level for ``threshold="alpha"``. The KS p-value treats a demonstration's
        frames as independent samples; successive frames are strongly autocorrelated (about 35
        steps of integrated autocorrelation on the reach-to-grasp task, ~3 effective samples
        per demonstration), so these p-values are far too small and ``"alpha"`` rejects
        coherent pairs too: prefer ``"median"`` (docs/results/remy2009, pilot rules).
    set_rule
        How the graph becomes candidate sets: ``"components"`` (the paper: connected components,
        "sets replaced by their union") or ``"majority"`` (every member coherent with a majority
        of its set; see :func:`demosift.stats.graph.majority_sets`) or ``"outlier"`` (no
        graph: the episodes whose mean dissimilarity to the others exceeds the median by more
        than ``outlier_k`` scaled MADs are set apart, :func:`outlier_sets`) or
        ``"gamma_null"`` (no graph: an episode is set apart when its mean dissimilarity's
        p-value under a Gamma fitted to the lower half of its group's mean dissimilarities is
        below ``null_alpha / E``, :func:`gamma_null_sets`; a group of coherent episodes loses
        any of them with probability about ``null_alpha``).
    group_by
        Episode-metadata key: run the filter separately within each group (e.g. per behaviour or
        per task) and keep the largest set of each. None = one group.
    mode
        ``"drop"``: :meth:`clean` returns only the kept episodes; ``"mark"``: it returns every
        episode with filter keys ``<filter_key>`` (the kept ones) and ``<filter_key>_set<k>``
        (each candidate set), the robomimic-mask way.
    filter_key
        Name of the filter key written in ``"mark"`` mode.
    n_jobs
        Threads for the pairwise tests (None = all cores).
    seed
        Seeds randomised reducers (and the sparse graph's random pairs).
    graph
        ``"all"`` (the paper: every pair tested) or ``"knn"``: a sparse comparison graph, KS
        only on each episode's ``n_neighbors`` nearest episodes and a random sample for the
        median, close to linear in the episodes (:mod:`demosift.clean.coherence_knn`).
    n_neighbors
        Nearest episodes tested per episode with ``graph="knn"``.
    backend
        Where the tests run: ``"local"``, ``"ray"`` or a :class:`~demosift.backends.Backend`
        (identical statistics on every backend).
    statistic
        The pairwise dissimilarity of episodes: ``"ks2d"`` (the paper: the 2-D KS statistic D
        of the (sensing, action) point sets, after ``reducer`` and ``levels``) or ``"phase"``
        (ours: every episode's sensing features and actions resampled to ``n_phase_points``
        instants of its own duration, the root mean square difference at a common phase,
        :func:`demosift.stats.phase.phase_distances`). ``"phase"`` sees *when* an episode does
        what it does, which the distribution of its frames cannot show: on the reach-to-grasp
        pilot seeds (0-9) it ranked the 3 bad demonstrations above the 9 good ones in 20 of 20
        (seed, behaviour) cases, the KS mean D in 9 (docs/results/remy2009). It uses the
        sensing features without the time step (the phase is the time axis), each sensing
        feature standardised and the action dimensions scaled together (:func:`scale_blocks`);
        ``reducer`` and ``levels`` do not apply, nor ``threshold="alpha"`` (no p-value) or
        ``graph="knn"``. It assumes the episodes of a group perform one behaviour in one order
        (as the paper's behaviours do); a task done along several routes needs a ``group_by``
        per route, or the KS statistic, which does not compare order.
    n_phase_points
        Instants per episode for ``statistic="phase"``.
    outlier_k
        Robust z above which ``set_rule="outlier"`` sets an episode apart (3, fixed a priori,
        not tuned on any result).
    null_alpha
        Family-wise level of ``set_rule="gamma_null"`` (0.05, fixed a priori: the chance that
        a group of coherent episodes loses any of them under the null).

    References
    ----------
    Remy, Park & Howard, sec. III-A to III-C and V-A.
    """

    name = "coherence"
    _parameter_constraints = {
        "include_time": ["boolean"],
        "image_size": [Interval(int, 1, None)],
        "image_components": [Interval(int, 1, None)],
        "levels": [tuple, list, None],
        "threshold": [Options("median", "alpha"), Interval(float, 0, None)],
        "alpha": [Interval(float, 0, 1, closed="neither")],
        "statistic": [Options(*STATISTICS)],
        "n_phase_points": [Interval(int, 2, None)],
        "set_rule": [Options(*SET_RULES)],
        "outlier_k": [Interval(float, 0, None)],
        "null_alpha": [Interval(float, 0, 1, closed="neither")],
        "group_by": [str, None],
        "mode": [Options("drop", "mark")],
        "filter_key": [str],
        "n_jobs": [Interval(int, None, None), None],
        "seed": [Interval(int, None, None)],
        "graph": [Options("all", "knn")],
        "n_neighbors": [Interval(int, 1, None)],
    }

    def __init__(
        self,
        sensing: str | Sequence[str] = "state",
        sensing_columns: Sequence[int | str] | None = None,
        include_time: bool = False,
        reducer: Reducer = "pca",
        image_features: str | Callable[[np.ndarray], np.ndarray] = "pca",
        image_size: int = 16,
        image_components: int = 8,
        levels: tuple[int, int] | None = None,
        threshold: Literal["median", "alpha"] | float = "median",
        alpha: float = 0.05,
        set_rule: Literal["components", "majority", "outlier", "gamma_null"] = "components",
        group_by: str | None = None,
        mode: Literal["drop", "mark"] = "drop",
        filter_key: str = "coherent",
        n_jobs: int | None = None,
        seed: int = 0,
        graph: Literal["all", "knn"] = "all",
        n_neighbors: int = 10,
        backend: Any = "local",
        statistic: Literal["ks2d", "phase"] = "ks2d",
        n_phase_points: int = 50,
        outlier_k: float = 3.0,
        null_alpha: float = 0.05,
    ) -> None:
        self.sensing = sensing
        self.sensing_columns = sensing_columns
        self.include_time = include_time
        self.reducer = reducer
        self.image_features = image_features
        self.image_size = image_size
        self.image_components = image_components
        self.levels = levels
        self.threshold = threshold
        self.alpha = alpha
        self.set_rule = set_rule
        self.group_by = group_by
        self.mode = mode
        self.filter_key = filter_key
        self.n_jobs = n_jobs
        self.seed = seed
        self.graph = graph
        self.n_neighbors = n_neighbors
        self.backend = backend
        self.statistic = statistic
        self.n_phase_points = n_phase_points
        self.outlier_k = outlier_k
        self.null_alpha = null_alpha

    # ---------------------------------------------------------------- features
    def _check_params(self) -> None:  # the rest is declared in _parameter_constraints
        if self.levels is not None and (len(self.levels) != 2 or min(self.levels) < 1):
            raise ConfigError(f"levels must be (sensing_levels, action_levels), got {self.levels}")
        if self.graph == "knn" and self.set_rule != "components":
            raise ConfigError(
                f"graph='knn' forms its sets as connected components; set_rule={self.set_rule!r} "
                "needs graph='all'"
            )
        if self.statistic == "phase":
            if self.threshold == "alpha":
                raise ConfigError(
                    "statistic='phase' has no p-value; use threshold='median' or a distance"
                )
            if self.graph == "knn":
                raise ConfigError("graph='knn' needs statistic='ks2d' (the KS embedding)")

    def _sensing_features(self, demos: Demonstrations) -> tuple[np.ndarray, list[str], np.ndarray]:
        keys = check_sensing_keys(demos, self.sensing)
        if not keys and not self.include_time:
            raise ConfigError("no sensing features: give sensing keys or include_time=True")
        parts, names, blocks = [], [], []
        for key in keys:
            arr = demos.observations[key]
            if arr.ndim >= 3:
                feats = self._image_features(arr)
                parts.append(feats)
                names += [f"{key}[pc{k}]" for k in range(feats.shape[1])]
                blocks += [len(names) + 1000] * feats.shape[1]  # one block per image key
                continue
            values = np.asarray(demos.frames(key), dtype=np.float64).reshape(demos.n_frames, -1)
            cols = list(range(values.shape[1]))
            col_names = list(
                demos.attrs.get(f"{key}_names") or demos.attrs.get("state_names") or []
            )
            if len(col_names) != values.shape[1]:
                col_names = [f"{key}[{c}]" for c in cols]
            if self.sensing_columns is not None:
                if len(keys) != 1:
                    raise ConfigError("sensing_columns applies to a single sensing key")
                cols = []
                for c in self.sensing_columns:
                    if isinstance(c, str):
                        if c not in col_names:
                            raise ConfigError(
                                f"no column {c!r} in {key!r}; columns: {col_names}."
                                + did_you_mean(c, col_names)
                            )
                        cols.append(col_names.index(c))
                    else:
                        if not -values.shape[1] <= int(c) < values.shape[1]:
                            raise ConfigError(
                                f"column {c} out of range for {key!r} ({values.shape[1]} columns)"
                            )
                        cols.append(int(c) % values.shape[1])
            parts.append(values[:, cols])
            names += [col_names[c] for c in cols]
            blocks += list(range(len(blocks), len(blocks) + len(cols)))
        if self.include_time:
            parts.append(demos.frame_in_episode.astype(np.float64)[:, None])
            names.append("time_step")
            blocks.append(len(blocks))
        return np.concatenate(parts, axis=1), names, np.asarray(blocks)

    def _image_features(self, images: Any) -> np.ndarray:
        if callable(self.image_features):
            return np.asarray(self.image_features(images), dtype=np.float64).reshape(
                len(images), -1
            )
        if self.image_features != "pca":
            raise ConfigError(
                f"image_features must be 'pca' or a callable, got {self.image_features!r}"
            )
        small = downsample_images(images, self.image_size).astype(np.float64)
        k = int(min(self.image_components, small.shape[1], max(1, len(small) - 1)))
        from sklearn.decomposition import PCA

        return PCA(n_components=k, random_state=self.seed).fit_transform(small - small.mean(0))

    def point_sets(self, demos: Demonstrations) -> tuple[list[np.ndarray], dict[str, Any]]:
        """Each episode's (T_i, 2) points ``(s_j, a_j)`` (reducers fitted on all of ``demos``)."""
        sensing, names, blocks = self._sensing_features(demos)
        s, s_info = reduce_to_1d(sensing, self.reducer, blocks=blocks, seed=self.seed)
        # the action dimensions share the action space's units: one block (no standardisation)
        a, a_info = reduce_to_1d(
            demos.actions, self.reducer, blocks=np.zeros(demos.action_dim), seed=self.seed
        )
        if self.levels is not None:
            s, a = quantize(s, self.levels[0]), quantize(a, self.levels[1])
        pts = np.c_[s, a]
        info = {
            "sensing_features": names,
            "action_features": list(demos.action_names),
            "sensing_reduction": s_info,
            "action_reduction": a_info,
        }
        return demos.split_by_episode(pts), info

    def phase_trajectories(self, demos: Demonstrations) -> tuple[list[np.ndarray], dict[str, Any]]:
        """Each episode's (T_i, p) scaled sensing features and actions, for ``"phase"``.

        The time step is left out (resampling to a phase replaces it); each sensing feature is
        standardised (an image key's components together), the action dimensions are scaled
        together (they share the action space's units), over all frames of ``demos``.
        """
        sensing, names, blocks = self._sensing_features(demos)
        keep = np.array([n != "time_step" for n in names], bool)
        if not keep.any():
            raise ConfigError("statistic='phase' needs sensing features besides the time step")
        feats = np.c_[
            scale_blocks(sensing[:, keep], blocks[keep]),
            scale_blocks(demos.actions, np.zeros(demos.action_dim)),
        ]
        info = {
            "sensing_features": [n for n, k in zip(names, keep) if k],
            "action_features": list(demos.action_names),
            "n_phase_points": self.n_phase_points,
        }
        return demos.split_by_episode(feats), info

    def pairwise(
        self, demos: Demonstrations, backend: Backend
    ) -> tuple[np.ndarray, np.ndarray | None, dict[str, Any]]:
        """The E x E dissimilarity of ``statistic``, its p-values (None for ``"phase"``), info."""
        if self.statistic == "phase":
            from demosift.stats.phase import phase_distances

            trajectories, feat_info = self.phase_trajectories(demos)
            return phase_distances(trajectories, self.n_phase_points), None, feat_info
        points, feat_info = self.point_sets(demos)
        pair = ks2d_pairwise_on(points, backend=backend, n_jobs=self.n_jobs)
        return pair.statistic, pair.pvalue, feat_info

    # ---------------------------------------------------------------- scoring
    def score(self, demos: Demonstrations) -> IssueReport:
        """Test all pairs, build the graph and candidate sets; drop or repair nothing."""
        self._check_params()
        with opened_backend(self.backend) as backend:  # one for all groups; closed if made here
            if self.graph == "knn":
                from demosift.clean.coherence_knn import score_knn

                return score_knn(self, demos, backend=backend)
            return self._score_all_pairs(demos, backend)

    def groups_of(self, demos: Demonstrations) -> dict[Any, np.ndarray]:
        """Episode positions per ``group_by`` value (one group of all when None), checked by
        :func:`demosift.clean.base.group_indices` (a key no episode has is an error).
        """
        from demosift.clean.base import group_indices

        return group_indices(demos, self.group_by, verb="compare")

    def report_info(self, sets: GroupSets, score: str, **rule: Any) -> dict[str, Any]:
        """The report's ``info``: the settings (``rule``: what the graph adds), the sets."""
        return {
            "threshold_rule": self.threshold if isinstance(self.threshold, str) else "value",
            **rule,
            "alpha": self.alpha if self.threshold == "alpha" else None,
            "levels": list(self.levels) if self.levels is not None else None,
            "group_by": self.group_by,
            "include_time": self.include_time,
            "reducer": self.reducer if isinstance(self.reducer, str) else repr(self.reducer),
            "candidate_sets": sets.all_sets,
            "kept_episodes": np.flatnonzero(sets.kept).tolist(),
            "groups": sets.group_info,
            "score": score,
        }

    def _score_all_pairs(self, demos: Demonstrations, backend: Backend) -> IssueReport:
        n = demos.n_episodes
        groups = self.groups_of(demos)
        stat = np.full((n, n), np.nan)
        pval = np.full((n, n), np.nan)
        adjacency = np.zeros((n, n), bool)
        scores = np.zeros(n)
        z = np.zeros(n)
        share = np.zeros(n)
        null_p = np.full(n, np.nan)
        found = GroupSets(n)
        for value, members in groups.items():
            sub = demos if self.group_by is None else demos.select(members)
            d, p, feat_info = self.pairwise(sub, backend)
            adj, thr = coherence_graph(d, p, self.threshold, self.alpha)
            mean_d = mean_dissimilarity(d)  # the score, and what the set rules read
            extra: dict[str, Any] = {}
            if self.set_rule == "gamma_null":
                sets, extra = gamma_null_sets(d, self.null_alpha, mean_d=mean_d)
                extra = {"gamma_null": extra}
            else:
                sets = candidate_sets(adj, self.set_rule, d, self.outlier_k, mean_d=mean_d)
            best, why = choose_candidate_set(sets, d, self.set_rule)
            ix = np.ix_(members, members)
            stat[ix], adjacency[ix] = d, adj
            if p is not None:
                pval[ix] = p
            m = len(members)
            scores[members] = mean_d
            z[members] = robust_z(scores[members])
            share[members] = adj.sum(axis=1) / max(m - 1, 1)
            null_p[members] = null_p_values(scores[members])[0]
            found.add(value, members, sets, best, why, thr, int(adj.sum() // 2), feat_info, **extra)
        phase = self.statistic == "phase"
        what = "distance at a common phase" if phase else "2-D KS D"
        info = self.report_info(
            found,
            f"mean {what} to the other episodes of the group (higher = less coherent)",
            set_rule=self.set_rule,
            statistic=self.statistic,
            n_phase_points=self.n_phase_points if phase else None,
            outlier_k=self.outlier_k if self.set_rule == "outlier" else None,
            null_alpha=self.null_alpha if self.set_rule == "gamma_null" else None,
        )
        set_id, kept = found.set_id, found.kept
        matrices = {"phase_distance": stat} if phase else {"ks_statistic": stat, "p_value": pval}
        report = IssueReport(
            method=self.name,
            level="episode",
            scores=scores,
            is_issue=~kept,
            info=info,
            arrays={
                **matrices,
                "adjacency": adjacency,
                "candidate_set": set_id,
                "degree": adjacency.sum(axis=1).astype(np.int64),
                "robust_z": z,
                "coherent_share": share,
                "null_p_value": null_p,
            },
            summary=found.summary(),
        )
        return report

    def clean(self, demos: Demonstrations) -> CleaningResult:
        """Score, then keep the kept sets' episodes (``"drop"``) or mark them (``"mark"``)."""
        report = self.score(demos)
        kept = np.flatnonzero(~report.is_issue)
        step = {
            "step": "coherence_filter",
            "params": to_jsonable(self.get_params(deep=False), default=repr),
            "kept_episodes": kept.tolist(),
            "removed_episodes": np.flatnonzero(report.is_issue).tolist(),
            "why": [g["why"] for g in report.info["groups"]],
        }
        if self.mode == "mark":
            out = demos.with_filter_key(self.filter_key, kept)
            for k, members in enumerate(report.info["candidate_sets"]):
                out = out.with_filter_key(f"{self.filter_key}_set{k}", members)
        else:
            out = demos.select(kept)
        out = out.with_step(step)
        return CleaningResult(out, [report])

    def split(
        self, demos: Demonstrations, report: IssueReport | None = None
    ) -> list[Demonstrations]:
        """One dataset per candidate set (largest first within each group), to train per set.

        Uses ``report`` (or scores ``demos`` first when None).
        """
        report = self.score(demos) if report is None else report
        if len(report.scores) != demos.n_episodes:
            raise DatasetError(
                f"the report covers {len(report.scores)} episodes, the dataset has "
                f"{demos.n_episodes}",
                path=demos.source,
            )
        return [demos.select(members) for members in report.info["candidate_sets"]]
