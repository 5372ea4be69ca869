"""Feature statistics as LeRobot computes them (``meta/stats.json``, per-episode ``stats/*``).

LeRobot (v3.0, lerobot 0.4) normalises policy inputs and outputs with these statistics, so a
dataset demosift writes must carry them recomputed from the frames it wrote. The procedure
below follows LeRobot's ``compute_episode_stats`` and ``aggregate_stats``:

* per episode and feature: ``min``, ``max``, ``mean``, ``std`` (population), ``count`` (frames)
  and the quantiles ``q01, q10, q50, q90, q99``, estimated from a 5000-bin histogram spanning
  ``[min - 1e-10, max + 1e-10]`` with linear interpolation inside the bin (LeRobot's
  ``RunningQuantileStats``; an episode of one frame gets its mean as every quantile);
* image features: a deterministic sample of frames per episode (all frames up to 100, then
  ``T ** 0.75`` frames up to 10 000, evenly spaced), frames of 300 pixels or more downsampled to
  about 150, statistics per channel over all sampled pixels scaled to [0, 1], each of shape
  (3, 1, 1); ``count`` is the number of sampled frames;
* dataset statistics: ``min`` / ``max`` over episodes; ``mean`` and ``std`` pooled exactly
  (count-weighted mean, law of total variance); quantiles are the count-weighted mean of the
  episodes' quantiles (LeRobot's approximation; they are not exact dataset quantiles).

One deliberate difference: LeRobot 0.4.4 squares uint8 pixels without widening them, so its
image ``std`` wraps around modulo 256 and comes out far too small (the fixture in
``shared/fixtures/lerobot/images_parquet`` has a red-channel std of 0.001 where the pixels'
true std is 0.14). demosift computes image statistics in float64, so its ``std`` is the true
one; every other value matches LeRobot's to floating-point rounding.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{round(q * 100):02d}" for q in QUANTILES)
STAT_KEYS = ("min", "max", "mean", "std", "count", *QUANTILE_KEYS)
HISTOGRAM_BINS = 5000


def image_sample_indices(n_frames: int) -> np.ndarray:
    """Frame positions LeRobot samples from an episode of ``n_frames`` to compute image stats."""
    n_samples = n_frames if n_frames < 100 else max(100, min(int(n_frames**0.75), 10_000))
    return np.round(np.linspace(0, n_frames - 1, n_samples)).astype(np.int64)


def downsample_image(images: np.ndarray) -> np.ndarray:
    """Stride images (T x H x W x C) of 300 pixels or more down to about 150 pixels."""
    height, width = images.shape[1:3]
    if max(height, width) < 300:
        return images
    factor = int(width / 150) if width > height else int(height / 150)
    return images[:, ::factor, ::factor]


def _histogram_quantiles(column: np.ndarray, low: float, high: float) -> list[float]:
    edges = np.linspace(low - 1e-10, high + 1e-10, HISTOGRAM_BINS + 1)
    counts, _ = np.histogram(column, bins=edges)
    cumulative = np.cumsum(counts)
    out = []
    for q in QUANTILES:
        target = q * len(column)
        i = int(np.searchsorted(cumulative, target))
        if i == 0:
            out.append(float(edges[0]))
        elif i >= len(cumulative):
            out.append(float(edges[-1]))
        else:
            before = cumulative[i - 1]
            inside = cumulative[i] - before
            if inside == 0:
                out.append(float(edges[i]))
            else:
                out.append(float(edges[i] + (target - before) / inside * (edges[i + 1] - edges[i])))
    return out


def _vector_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """Stats of an n x D array, per column; NaN and inf are left out of each column."""
    n, dims = values.shape
    as_float = values.astype(np.float64)
    finite = np.isfinite(as_float)
    stats: dict[str, list[Any]] = {k: [] for k in STAT_KEYS if k != "count"}
    for j in range(dims):
        col = as_float[finite[:, j], j]
        if col.size == 0:
            for k in stats:
                stats[k].append(np.nan)
            continue
        low, high = float(col.min()), float(col.max())
        mean = float(col.mean())
        stats["min"].append(low)
        stats["max"].append(high)
        stats["mean"].append(mean)
        if col.size < 2:
            stats["std"].append(0.0)
            quantiles = [mean] * len(QUANTILES)
        else:
            stats["std"].append(float(np.sqrt(max(0.0, float((col**2).mean()) - mean**2))))
            quantiles = _histogram_quantiles(col, low, high)
        for k, v in zip(QUANTILE_KEYS, quantiles):
            stats[k].append(v)
    out = {k: np.asarray(v, dtype=np.float64) for k, v in stats.items()}
    if np.issubdtype(values.dtype, np.integer) or values.dtype == bool:
        for k in ("min", "max"):
            out[k] = out[k].astype(np.int64)
    out["count"] = np.array([n], dtype=np.int64)
    out["_finite"] = finite.sum(axis=0).astype(np.float64)  # weights for pooling; not written
    return out


def feature_stats(values: np.ndarray, *, kind: str) -> dict[str, np.ndarray]:
    """One episode's statistics of one feature.

    Parameters
    ----------
    values
        T-row array: T (scalars), T x D (vectors) or T x H x W x C uint8 (``kind="image"``).
    kind
        ``"vector"`` or ``"image"`` (images are sampled, downsampled and scaled to [0, 1]).

    Returns
    -------
    ``min, max, mean, std, count, q01 .. q99`` as numpy arrays: shape (D,) for vectors, (1,)
    for scalars, (C, 1, 1) for images; ``count`` is (1,).
    """
    values = np.asarray(values)
    if kind == "image":
        sample = downsample_image(values[image_sample_indices(len(values))])
        channels = sample.shape[-1]
        stats = _vector_stats(sample.reshape(-1, channels))
        out = {
            k: (v if k == "count" else (v.astype(np.float64) / 255.0).reshape(channels, 1, 1))
            for k, v in stats.items()
        }
        out["count"] = np.array([len(sample)], dtype=np.int64)
        out["_finite"] = np.full((channels, 1, 1), float(len(sample)))
        return out
    flat = values.reshape(len(values), -1) if values.ndim != 1 else values.reshape(-1, 1)
    return _vector_stats(flat)


def aggregate(stats: Sequence[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Dataset statistics of one feature from its per-episode statistics (see module doc)."""
    counts = np.array([int(s["count"][0]) for s in stats], dtype=np.int64)
    means = np.stack([np.asarray(s["mean"], dtype=np.float64) for s in stats])
    variances = np.stack([np.asarray(s["std"], dtype=np.float64) ** 2 for s in stats])
    # weights: frames per episode (per dimension where some values were not finite)
    weights = np.stack(
        [
            np.asarray(s["_finite"], dtype=np.float64)
            if "_finite" in s
            else np.full(means.shape[1:], float(s["count"][0]))
            for s in stats
        ]
    )
    used = weights > 0
    total = np.where(used.any(axis=0), weights.sum(axis=0), np.nan)

    def pooled(values: np.ndarray) -> np.ndarray:
        return np.where(used, values * weights, 0.0).sum(axis=0) / total

    mean = pooled(means)
    variance = pooled(variances + (means - mean) ** 2)
    out = {
        "min": _reduce(np.min, [s["min"] for s in stats]),
        "max": _reduce(np.max, [s["max"] for s in stats]),
        "mean": mean,
        "std": np.sqrt(variance),
        "count": np.array([int(counts.sum())], dtype=np.int64),
    }
    for k in QUANTILE_KEYS:
        out[k] = pooled(np.stack([s[k] for s in stats]))
    return {k: out[k] for k in STAT_KEYS}


def _reduce(fn: Any, values: list[np.ndarray]) -> np.ndarray:
    stacked = np.stack(values)
    if np.issubdtype(stacked.dtype, np.floating):
        fn = np.nanmin if fn is np.min else np.nanmax
        with np.errstate(invalid="ignore"):
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                return fn(stacked, axis=0)
    return fn(stacked, axis=0)


def to_json(stats: dict[str, np.ndarray]) -> dict[str, Any]:
    """Stats as nested lists (ints stay ints); non-finite values become None (valid JSON)."""

    def clean(value: Any) -> Any:
        if isinstance(value, list):
            return [clean(v) for v in value]
        if isinstance(value, float) and not np.isfinite(value):
            return None
        return value

    return {k: clean(np.asarray(v).tolist()) for k, v in stats.items() if not k.startswith("_")}
