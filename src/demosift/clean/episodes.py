"""Episode scores from frame scores, and the rule that drops demonstrations wrong throughout.

Segments (:mod:`demosift.clean.segments`) repair runs of mistakes inside a demonstration; a
demonstration that is wrong from start to end (the operator misunderstood the task, a recording
of the wrong thing) has no correct frame to keep, and a segment there would cover it piecewise.
Such an episode is dropped whole.

Episode score
-------------
The **median** of its frames' scores (NaN frames ignored; NaN when none is scored). The median
is robust: one mistake run, however bad, moves it only when it covers more than half the
episode.

Rule
----
Drop an episode when its score exceeds the segments' seed threshold ``high``: more than half of
its frames would seed a segment on their own. Nothing is fitted beyond the frame-level null, so
the rule means the same on any task; on data whose mistakes are short runs it drops nothing.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


def episode_scores(scores: Any, episode_ends: Any) -> np.ndarray:
    """Median frame score of each episode (E,); NaN for an episode with no scored frame."""
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    ends = np.asarray(episode_ends, dtype=np.int64).reshape(-1)
    starts = np.r_[0, ends[:-1]]
    out = np.full(len(ends), np.nan)
    for i, (a, b) in enumerate(zip(starts, ends)):
        values = s[a:b]
        values = values[np.isfinite(values)]
        if values.size:
            out[i] = float(np.median(values))
    return out


def bad_episodes(episode_score: Any, high: float, *, keep_at_least: int = 1) -> np.ndarray:
    """E bool: episodes whose median frame score exceeds ``high`` (see the module docstring).

    ``keep_at_least`` episodes (the lowest-scored) are never dropped, so a dataset is never
    emptied.
    """
    e = np.asarray(episode_score, dtype=np.float64).reshape(-1)
    drop = np.isfinite(e) & (e > high)
    if (~drop).sum() < keep_at_least:
        order = np.argsort(np.where(np.isfinite(e), e, -np.inf), kind="stable")
        drop[order[:keep_at_least]] = False
    return drop


def state_novelty(
    observations: Any,
    episode_ends: Any,
    groups: Any = None,
    *,
    n_folds: int = 8,
) -> np.ndarray:
    """Per-frame distance (N,) from each frame's state to the nearest state of *other* data.

    The states are standardised per dimension; "other data" is every other group (one group
    per operator when ``groups`` gives each episode's, so a person is compared with the other
    people) or, without groups (or with one), the other of ``n_folds`` interleaved folds of
    episodes. A
    demonstration that goes where nobody else went (the wrong part, a misread goal) is novel
    from start to end, which the cross-validated policy error can miss: a policy that reads the
    robot's own velocities predicts a consistent wrong motion well.
    """
    from sklearn.neighbors import NearestNeighbors

    x = np.asarray(observations, dtype=np.float64).reshape(len(observations), -1)
    x = (x - x.mean(axis=0)) / np.where(x.std(axis=0) > 0, x.std(axis=0), 1.0)
    ends = np.asarray(episode_ends, dtype=np.int64).reshape(-1)
    episode = np.repeat(np.arange(len(ends)), np.diff(np.r_[0, ends]))
    if groups is None or len(set(groups)) < 2:  # one person: folds of their episodes
        group_of_episode = np.arange(len(ends)) % max(2, int(n_folds))
    else:
        _, group_of_episode = np.unique(np.asarray(groups), return_inverse=True)
    group = group_of_episode[episode]
    out = np.full(len(x), np.nan)
    for g in np.unique(group):
        mine = group == g
        if mine.all():  # one group only: nothing to compare with
            return out
        nn = NearestNeighbors(n_neighbors=1).fit(x[~mine])
        out[mine] = nn.kneighbors(x[mine])[0][:, 0]
    return out


def novel_episodes(novelty: Any, episode_ends: Any, *, p: float = 0.01) -> np.ndarray:
    """E bool: episodes whose median frame novelty exceeds the frames' null ``p`` quantile.

    The same rule as for the policy error: a Gamma fitted to the lower half of the **frames'**
    novelties stands for ordinary frames (:func:`demosift.stats.null.fit_gamma_null`), and an
    episode goes when its median frame is beyond that null's ``p`` quantile, i.e. when more
    than half of its frames are as far from everybody else's as an ordinary frame is with
    probability below ``p``.
    """
    from demosift.stats.null import fit_gamma_null, null_quantile

    v = np.asarray(novelty, dtype=np.float64)
    if np.isfinite(v).sum() < 4:
        return np.zeros(len(np.asarray(episode_ends).reshape(-1)), dtype=bool)
    threshold = null_quantile(fit_gamma_null(v[np.isfinite(v)]), p)
    return bad_episodes(episode_scores(v, episode_ends), threshold)


def incoherent_episodes(
    demos: Any,
    *,
    group_by: str | None = None,
    sensing: str | Sequence[str] = "state",
    null_alpha: float = 0.05,
) -> tuple[np.ndarray, Any]:
    """E bool: episodes incoherent with the rest of their group, and the coherence report.

    :class:`~demosift.clean.coherence.CoherenceFilter` with ``statistic="phase"`` (each episode's
    ``sensing`` observation and actions resampled to a common phase) and
    ``set_rule="gamma_null"``: an episode goes when its mean phase distance to the other
    episodes of its ``group_by`` group is improbable (p < ``null_alpha`` / E, family-wise)
    under a Gamma fitted to the lower half of the group's mean distances. A demonstration of
    the wrong goal does something else at every phase, which the policy error can miss. Groups
    of fewer than 4 episodes are kept whole. A ``group_by`` key that no episode's meta has is a
    :class:`~demosift.errors.ConfigError` naming the keys there are; episodes that leave it
    unset are compared together as one more group, with a ``DatasetWarning`` (as the
    low-confidence scores group them). ``sensing`` names the observation(s) compared beside
    the actions (each must exist). Nothing is trained: a second or so per group of 60.

    Returns
    -------
    drop
        (E,) bool, the episodes the rule sets apart.
    report
        The coherence report (episode level, keyed on episode ids; ``arrays["null_p_value"]``
        per episode; ``info`` names the dataset by path and fingerprint, as a scores file does).
    """
    from pathlib import Path

    from demosift.clean.coherence import CoherenceFilter
    from demosift.clean.corrections import dataset_fingerprint

    report = CoherenceFilter(
        sensing=sensing,
        statistic="phase",
        set_rule="gamma_null",
        null_alpha=null_alpha,
        group_by=group_by,
    ).score(demos)
    report.info["dataset_fingerprint"] = dataset_fingerprint(demos)
    source = None if demos.source is None else str(Path(demos.source).resolve())
    report.info["dataset_path"] = source
    report.info["episode_rule"] = "incoherent_episodes"
    return np.asarray(report.is_issue, dtype=bool), report
