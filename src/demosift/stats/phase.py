"""A dissimilarity of whole trajectories that respects time: distance at a common phase.

The 2-D KS statistic of coherence-based filtering compares the *distributions* of the frames of
two demonstrations, so it cannot see *when* a demonstration does something: an extra motion
that visits sensing-action pairs a good demonstration also visits, at another time, is
invisible to it, and its p-values assume independent frames where successive frames are
autocorrelated over tens of steps. This module compares trajectories point by point instead:
each demonstration is resampled to ``n_points`` equally spaced instants of its own duration (its
phase, 0 at the first frame and 1 at the last, linear interpolation between frames), and two
demonstrations are as far apart as the root mean square difference of their features over the
common phase.

The features should share a scale (standardise them first, e.g. with
:func:`demosift.clean.coherence.scale_blocks`); the distance is then in those units. Resampling
to a phase removes the demonstrations' durations from the comparison: a demonstration that does
the same things more slowly is close; one that does something else in between is not.

References
----------
Sakoe & Chiba, "Dynamic programming algorithm optimization for spoken word recognition" (1978)
for the time-warped alternative; the linear phase used here is its no-warping special case.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["phase_distances", "phase_resample"]


def phase_resample(trajectory: Any, n_points: int = 50) -> np.ndarray:
    """One trajectory's features at ``n_points`` equally spaced instants of its duration.

    Parameters
    ----------
    trajectory
        (T, p) features of T >= 1 frames (a 1-D array is one feature).
    n_points
        Instants, >= 2; the first and the last frame are always among them.

    Returns
    -------
    (n_points, p) float64, linearly interpolated between frames (a single frame is repeated).
    """
    x = np.asarray(trajectory, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or len(x) < 1:
        raise ValueError(f"a trajectory must be (T, p) with T >= 1, got shape {x.shape}")
    if n_points < 2:
        raise ValueError(f"n_points must be >= 2, got {n_points}")
    if len(x) == 1:
        return np.repeat(x, n_points, axis=0)
    position = np.linspace(0.0, len(x) - 1, n_points)
    low = np.minimum(np.floor(position).astype(np.int64), len(x) - 2)
    frac = (position - low)[:, None]
    return x[low] * (1.0 - frac) + x[low + 1] * frac


def phase_distances(trajectories: Sequence[Any], n_points: int = 50) -> np.ndarray:
    """All pairwise distances of E trajectories at a common phase.

    ``d[i, j] = sqrt(mean over phase and features of (r_i - r_j)^2)``, with ``r_i`` =
    :func:`phase_resample` of trajectory ``i``.

    Parameters
    ----------
    trajectories
        E arrays (T_i, p), the same p for all.
    n_points
        Phase instants per trajectory.

    Returns
    -------
    E x E symmetric float64, zero on the diagonal.
    """
    from scipy.spatial.distance import pdist, squareform

    resampled = [phase_resample(t, n_points) for t in trajectories]
    if not resampled:
        return np.zeros((0, 0))
    widths = {r.shape[1] for r in resampled}
    if len(widths) != 1:
        raise ValueError(f"every trajectory needs the same features, got widths {sorted(widths)}")
    flat = np.stack([r.reshape(-1) for r in resampled])
    if len(flat) < 2:
        return np.zeros((len(flat), len(flat)))
    return squareform(pdist(flat, "euclidean")) / np.sqrt(flat.shape[1])
