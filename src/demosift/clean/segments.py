"""Contiguous mistake segments from per-frame scores (hysteresis), and the thresholds they use.

Human mistakes come in runs: an overshoot and its return, a back-and-forth, a wrong-direction
excursion. Correcting an isolated high-error frame inside a longer mistake leaves contradicting
targets beside it, so the unit of a repair is a **segment**: a run of frames inside one episode.

Hysteresis
----------
:func:`hysteresis_segments` seeds a segment at every frame whose score exceeds ``high`` and grows
it over the neighbouring frames while their scores stay above ``low`` (``low <= high``), at
most ``max_grow`` frames beyond the nearest seed, never across an episode boundary or an
unscored (NaN) frame. Seeds closer than ``2 * max_grow + 1`` frames join one segment when the
frames between stay above ``low``. A segment's score is the mean score of its frames.

Thresholds from the score distribution
--------------------------------------
:func:`null_thresholds` derives ``high`` and ``low`` from the scores themselves, so they mean
the same on any task: a Gamma distribution is fitted to the **lower half** of the finite scores
(its median and lower quartile, where mistakes are rare), as the null distribution of a frame
whose control is right and whose error is the policy's ordinary noise (a sum of squared Gaussian
residuals is Gamma-distributed; the fitted shape adapts to the action dimension and to heavier
tails). ``high`` is the null's ``1 - seed_p`` quantile (default ``seed_p = 0.01``: a correct
frame seeds a segment once in a hundred), ``low`` its ``1 - grow_p`` quantile (default
``grow_p = 0.2``). Both probabilities were fixed before looking at any task's flags. A dataset
with few mistakes gets few segments; one with many, many.

Contract
--------
Segments are a numpy structured array of :data:`SEGMENT_DTYPE`
(``episode``, ``start``, ``stop``, ``score``): ``start``/``stop`` are flat frame rows of the
scored dataset (``stop`` exclusive, inside one episode), sorted by ``score`` descending; a
per-frame ``segment`` int64 array indexes into it (-1: in no segment). An
:class:`~demosift.clean.base.IssueReport` carries them as ``segments`` and
``arrays["segment"]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from demosift.clean.base import SEGMENT_DTYPE

DEFAULT_SEED_P = 0.01
"""Null probability of a correct frame exceeding the seed threshold (see the module docstring)."""
DEFAULT_GROW_P = 0.2
"""Null probability of a correct frame exceeding the growth threshold."""
DEFAULT_MAX_GROW = 8
"""Frames a segment may grow beyond its nearest seed on each side (2.8 s at 0.35 s per step)."""


def empty_segments() -> np.ndarray:
    """A 0-row segment array (for methods that do not segment)."""
    return np.zeros(0, dtype=SEGMENT_DTYPE)


def null_thresholds(
    scores: Any, *, seed_p: float = DEFAULT_SEED_P, grow_p: float = DEFAULT_GROW_P
) -> dict[str, float]:
    """Seed and growth thresholds from a Gamma null fitted to the lower half of the scores.

    Parameters
    ----------
    scores
        Per-frame scores (higher = more suspect, >= 0); NaN = unscored, ignored.
    seed_p, grow_p
        Null exceedance probabilities of the seed (``high``) and growth (``low``) thresholds,
        ``0 < seed_p <= grow_p < 1``.

    Returns
    -------
    dict
        ``high``, ``low``, the fitted null's ``shape``, ``scale`` and ``median``
        (:func:`demosift.stats.null.fit_gamma_null`), ``seed_p`` and ``grow_p``.
    """
    from demosift.stats.null import fit_gamma_null, null_quantile

    if not 0 < seed_p <= grow_p < 1:
        raise ValueError(f"need 0 < seed_p <= grow_p < 1, got seed_p={seed_p}, grow_p={grow_p}")
    null = fit_gamma_null(scores)
    return {
        "high": null_quantile(null, seed_p),
        "low": null_quantile(null, grow_p),
        "shape": null["shape"],
        "scale": null["scale"],
        "median": null["median"],
        "seed_p": float(seed_p),
        "grow_p": float(grow_p),
    }


def hysteresis_segments(
    scores: Any,
    episode_ends: Any,
    high: float,
    low: float,
    *,
    max_grow: int | None = DEFAULT_MAX_GROW,
    exclude: Any = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Segments seeded above ``high`` and grown while the scores stay above ``low``.

    Parameters
    ----------
    scores
        N per-frame scores over all episodes end to end (NaN = unscored: never in a segment).
    episode_ends
        E exclusive end rows of the episodes (``Demonstrations.episode_ends``).
    high, low
        Seed and growth thresholds (strict ``>``), ``low <= high``.
    max_grow
        At most this many frames beyond the nearest seed on each side (None: unbounded).
    exclude
        Optional N bool: frames that may neither seed nor join a segment (e.g. frames an
        expert already corrected).

    Returns
    -------
    segments : numpy.ndarray
        :data:`SEGMENT_DTYPE`, sorted by score descending (ties: earlier first).
    segment : numpy.ndarray
        N int64: each frame's position in ``segments``, -1 for frames in none.
    """
    if low > high:
        raise ValueError(f"the growth threshold ({low}) exceeds the seed threshold ({high})")
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    n = s.size
    ends = np.asarray(episode_ends, dtype=np.int64).reshape(-1)
    if n != (int(ends[-1]) if ends.size else 0):
        raise ValueError(f"{n} scores for episodes ending at {ends[-1] if ends.size else 0}")
    finite = np.isfinite(s)
    allowed = finite if exclude is None else finite & ~np.asarray(exclude, dtype=bool)
    above_low = allowed & (np.where(finite, s, -np.inf) > low)
    seed = allowed & (np.where(finite, s, -np.inf) > high)
    segment = np.full(n, -1, dtype=np.int64)
    if not seed.any():
        return empty_segments(), segment
    episode = np.searchsorted(ends, np.arange(n), side="right")
    # runs of consecutive above-low frames inside one episode
    starts_run = above_low & np.r_[True, ~above_low[:-1] | (episode[1:] != episode[:-1])]
    run = np.cumsum(starts_run) - 1
    run = np.where(above_low, run, -1)
    idx = np.arange(n)
    if max_grow is not None:
        last_seed = np.maximum.accumulate(np.where(seed, idx, -1))
        next_seed = np.minimum.accumulate(np.where(seed, idx, n)[::-1])[::-1]
        safe_last = np.clip(last_seed, 0, n - 1)
        safe_next = np.clip(next_seed, 0, n - 1)
        near_last = (last_seed >= 0) & (run[safe_last] == run) & (idx - last_seed <= max_grow)
        near_next = (next_seed < n) & (run[safe_next] == run) & (next_seed - idx <= max_grow)
        keep = above_low & (near_last | near_next)
    else:
        seeded_runs = np.unique(run[seed])
        keep = above_low & np.isin(run, seeded_runs)
    # connected pieces of the kept frames (within one episode) are the segments
    first = keep & np.r_[True, ~keep[:-1] | (episode[1:] != episode[:-1])]
    piece = np.cumsum(first) - 1
    starts = np.flatnonzero(first)
    stops = np.r_[starts[1:], n]
    # a piece ends where keep ends
    kept_rows = np.flatnonzero(keep)
    stop_rows = np.zeros(len(starts), dtype=np.int64)
    np.maximum.at(stop_rows, piece[kept_rows], kept_rows + 1)
    stops = np.minimum(stops, stop_rows)
    sums = np.zeros(len(starts))
    np.add.at(sums, piece[kept_rows], s[kept_rows])
    mean_score = sums / (stops - starts)
    order = np.lexsort((starts, -mean_score))
    segments = np.zeros(len(starts), dtype=SEGMENT_DTYPE)
    segments["episode"] = episode[starts[order]]
    segments["start"] = starts[order]
    segments["stop"] = stops[order]
    segments["score"] = mean_score[order]
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    segment[kept_rows] = rank[piece[kept_rows]]
    return segments, segment


def segment_rows(segments: np.ndarray) -> np.ndarray:
    """All flat rows covered by ``segments`` (in the segments' order)."""
    if len(segments) == 0:
        return np.zeros(0, dtype=np.int64)
    return np.concatenate(
        [np.arange(a, b, dtype=np.int64) for a, b in zip(segments["start"], segments["stop"])]
    )


def segment_mask(segments: np.ndarray, n_frames: int) -> np.ndarray:
    """N bool: frames covered by any of ``segments``."""
    mask = np.zeros(n_frames, dtype=bool)
    mask[segment_rows(segments)] = True
    return mask


def as_segment_array(rows: Any) -> np.ndarray:
    """Convert ``(episode, start, stop, score)`` rows to :data:`SEGMENT_DTYPE` (checked)."""
    arr = np.asarray(rows)
    if arr.dtype == SEGMENT_DTYPE:
        return arr
    if arr.size == 0:
        return empty_segments()
    out = np.zeros(len(arr), dtype=SEGMENT_DTYPE)
    if arr.dtype.names:
        for name in SEGMENT_DTYPE.names:
            out[name] = arr[name]
    else:
        arr = np.asarray(rows, dtype=np.float64).reshape(len(arr), 4)
        for j, name in enumerate(SEGMENT_DTYPE.names):
            out[name] = arr[:, j]
    if np.any(out["stop"] <= out["start"]):
        raise ValueError("every segment needs start < stop")
    return out
