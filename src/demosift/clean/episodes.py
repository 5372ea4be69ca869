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
