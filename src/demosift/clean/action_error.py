"""How far apart two controls are, on one normalised scale shared by every method.

The low-confidence cross-validation error (:mod:`demosift.clean.confidence`), jitter
correction's control change (:mod:`demosift.clean.jitter`), the segment finder and the expert
queue (:mod:`demosift.clean.segments`, :mod:`demosift.clean.auto`) all measure a control
difference as ``mean_j ((a_j - b_j) / s_j) ** 2`` with the per-dimension scale ``s`` of
:func:`action_scale`, so their numbers share one axis. This module imports only numpy, so a
method that needs the scale does not import the treatments chain.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from demosift.errors import ConfigError, did_you_mean

NORMALISATIONS = ("std", "box")


def action_scale(
    actions: Any, *, method: str = "std", low: Any = None, high: Any = None
) -> np.ndarray:
    """Per-dimension scale ``s`` (d,) that normalises squared control errors.

    Parameters
    ----------
    actions
        N x d demonstrated controls.
    method
        ``"std"``: each dimension's standard deviation; ``"box"``: ``high - low`` (the observed
        range ``max - min`` where a bound is missing or infinite).
    low, high
        Declared action bounds (d,), or None.

    Returns
    -------
    numpy.ndarray
        (d,) float64, zeros replaced by 1.
    """
    acts = np.asarray(actions, dtype=np.float64)
    if acts.ndim != 2:
        raise ValueError(f"actions must be N x d, got shape {acts.shape}")
    if method == "std":
        scale = acts.std(axis=0) if len(acts) else np.ones(acts.shape[1])
    elif method == "box":
        observed_low = acts.min(axis=0) if len(acts) else np.zeros(acts.shape[1])
        observed_high = acts.max(axis=0) if len(acts) else np.ones(acts.shape[1])
        lo = observed_low if low is None else np.asarray(low, dtype=np.float64).reshape(-1)
        hi = observed_high if high is None else np.asarray(high, dtype=np.float64).reshape(-1)
        lo = np.where(np.isfinite(lo), lo, observed_low)
        hi = np.where(np.isfinite(hi), hi, observed_high)
        scale = hi - lo
    else:
        raise ConfigError(
            f"normalisation must be one of {NORMALISATIONS}, got {method!r}."
            + did_you_mean(str(method), NORMALISATIONS)
        )
    return np.where(scale > 0, scale, 1.0)


def squared_error(actions: Any, predictions: Any) -> np.ndarray:
    """Raw cross-validation error ``||u_R - u_H||_2^2`` per frame (N,); NaN where unpredicted."""
    a = np.asarray(actions, dtype=np.float64)
    p = np.asarray(predictions, dtype=np.float64)
    if a.shape != p.shape:
        raise ValueError(f"actions {a.shape} and predictions {p.shape} differ in shape")
    return ((p - a) ** 2).sum(axis=1)


def normalised_squared_error(a: Any, b: Any, scale: Any) -> np.ndarray:
    """``mean_j ((a_j - b_j) / scale_j) ** 2`` per row (N,); NaN rows stay NaN."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"arrays {a.shape} and {b.shape} differ in shape")
    s = np.asarray(scale, dtype=np.float64).reshape(1, -1)
    return (((a - b) / s) ** 2).mean(axis=1)
