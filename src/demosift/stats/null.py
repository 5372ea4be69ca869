"""A null distribution for per-frame error scores, fitted where mistakes are rare.

Thresholds that mean the same on any task come from the scores themselves: a Gamma
distribution is fitted to the **lower half** of the finite scores (their median and lower
quartile), as the distribution of a frame whose control is right and whose error is the
policy's ordinary noise (a mean of squared Gaussian residuals is Gamma-distributed; the fitted
shape adapts to the action dimension and to heavier tails). Mistakes live in the upper tail and
barely move the lower half as long as fewer than about half the frames are wrong. A threshold
is the null's ``1 - p`` quantile: a correct frame exceeds it with probability ``p``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Gamma shapes searched when matching the median / lower-quartile ratio.
SHAPE_RANGE = (0.05, 200.0)


def fit_gamma_null(scores: Any) -> dict[str, float]:
    """Gamma ``shape`` and ``scale`` matching the median and lower quartile of ``scores``.

    Parameters
    ----------
    scores
        Scores >= 0 (higher = more suspect); NaN ignored; at least 4 finite values.

    Returns
    -------
    dict
        ``shape``, ``scale``, ``median`` (of the finite scores), ``n`` (how many).

    Notes
    -----
    The ratio ``Q50 / Q25`` of a Gamma distribution depends on its shape alone and falls as the
    shape grows, so the shape is the root of one monotone equation (Brent's method, in log
    shape); a ratio outside the family's range over :data:`SHAPE_RANGE` takes the nearest end.
    The scale then matches the median. A median of 0 gives a degenerate null (scale 0).
    """
    from scipy import optimize, stats

    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    s = s[np.isfinite(s)]
    if s.size < 4:
        raise ValueError(f"need at least 4 finite scores to fit the null, got {s.size}")
    q25, q50 = np.quantile(s, [0.25, 0.5])
    if q50 <= 0:
        return {"shape": 1.0, "scale": 0.0, "median": 0.0, "n": int(s.size)}
    target = np.log(q50 / max(q25, q50 * 1e-12))

    def mismatch(log_k: float) -> float:
        k = np.exp(log_k)
        return float(np.log(stats.gamma.ppf(0.5, k) / stats.gamma.ppf(0.25, k)) - target)

    lo, hi = np.log(SHAPE_RANGE[0]), np.log(SHAPE_RANGE[1])
    if mismatch(lo) <= 0:
        log_k = lo
    elif mismatch(hi) >= 0:
        log_k = hi
    else:
        log_k = optimize.brentq(mismatch, lo, hi, xtol=1e-8)
    shape = float(np.exp(log_k))
    scale = float(q50 / stats.gamma.ppf(0.5, shape))
    return {"shape": shape, "scale": scale, "median": float(q50), "n": int(s.size)}


def null_quantile(null: dict[str, float], p: float) -> float:
    """The score a correct frame exceeds with probability ``p`` under a fitted null."""
    from scipy import stats

    if not 0 < p < 1:
        raise ValueError(f"p must lie strictly between 0 and 1, got {p}")
    if null["scale"] <= 0:
        return 0.0
    return float(stats.gamma.isf(p, null["shape"], scale=null["scale"]))


def null_survival(null: dict[str, float], scores: Any) -> np.ndarray:
    """Each score's upper-tail probability under a fitted null (the chance a correct item
    scores at least this high); NaN stays NaN, and a degenerate null gives 1 at 0, else 0.
    """
    from scipy import stats

    s = np.asarray(scores, dtype=np.float64)
    if null["scale"] <= 0:
        return np.where(np.isnan(s), np.nan, np.where(s <= 0, 1.0, 0.0))
    return stats.gamma.sf(s, null["shape"], scale=null["scale"])
