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


def _histogram_quantiles(values: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """LeRobot's histogram quantiles of every column of ``values`` (n x D): a (Q, D) array.

    Bins are ``HISTOGRAM_BINS`` equal parts of ``[low - 1e-10, high + 1e-10]`` (the edges of
    ``numpy.linspace``), half open except the last, as ``numpy.histogram`` bins them; a quantile
    is the first bin whose cumulative count reaches ``q * n``, interpolated linearly inside that
    bin (the lowest bin gives its left edge). Computed from the sorted values' bin numbers, which
    gives the same result as building the 5000-bin histogram, at a fraction of the cost.
    """
    n, dims = values.shape
    bins = HISTOGRAM_BINS
    start, stop = low - 1e-10, high + 1e-10
    step = (stop - start) / bins

    def edge(i: np.ndarray) -> np.ndarray:  # numpy.linspace(start, stop, bins + 1)[i]
        return np.where(i >= bins, stop, i * step + start)

    ordered = np.sort(values, axis=0)
    scale = np.divide(1.0, step, out=np.zeros_like(step), where=step > 0)
    index = np.clip(((ordered - start) * scale).astype(np.int64), 0, bins - 1)
    index -= ordered < edge(index)  # exact comparisons with the edges, as numpy.histogram
    index = np.clip(index, 0, bins - 1)
    index += (ordered >= edge(index + 1)) & (index != bins - 1)
    out = np.empty((len(QUANTILES), dims))
    for qi, q in enumerate(QUANTILES):
        target = q * n
        k = min(n, max(1, int(np.ceil(target))))
        i = index[k - 1]  # the bin holding the k-th smallest value
        below = (index < i).sum(axis=0)
        inside = (index == i).sum(axis=0)
        left = edge(i)
        value = left + (target - below) / np.maximum(inside, 1) * (edge(i + 1) - left)
        out[qi] = np.where(i == 0, start, value)
    return out


def _byte_counts(values: np.ndarray) -> np.ndarray:
    """D x 256 counts of each byte value per column of an n x D uint8 array (one pass)."""
    dims = values.shape[1]
    offset = (np.arange(dims, dtype=np.int64) * 256)[None, :]
    return np.bincount((values + offset).reshape(-1), minlength=256 * dims).reshape(dims, 256)


def _byte_quantiles(
    values: np.ndarray, low: np.ndarray, high: np.ndarray, counts: np.ndarray | None = None
) -> np.ndarray:
    """:func:`_histogram_quantiles` of uint8 columns, from counts of their 256 possible values.

    The same bins and the same interpolation, applied to each distinct value with its count
    instead of to every sorted pixel: identical results, many times faster on images (an
    episode's sampled pixels are millions of values but at most 256 distinct ones).
    """
    n, dims = values.shape
    counts = _byte_counts(values) if counts is None else counts
    out = np.empty((len(QUANTILES), dims))
    for j in range(dims):
        distinct = np.flatnonzero(counts[j])
        weight = counts[j][distinct]
        cumulative = np.cumsum(weight)
        start, stop = low[j] - 1e-10, high[j] + 1e-10
        step = (stop - start) / HISTOGRAM_BINS

        def edge(i: np.ndarray, start: float = start, stop: float = stop, step: float = step):
            return np.where(i >= HISTOGRAM_BINS, stop, i * step + start)

        u = distinct.astype(np.float64)
        scale = 1.0 / step if step > 0 else 0.0
        index = np.clip(((u - start) * scale).astype(np.int64), 0, HISTOGRAM_BINS - 1)
        index -= u < edge(index)
        index = np.clip(index, 0, HISTOGRAM_BINS - 1)
        index += (u >= edge(index + 1)) & (index != HISTOGRAM_BINS - 1)
        for qi, q in enumerate(QUANTILES):
            target = q * n
            k = min(n, max(1, int(np.ceil(target))))
            i = index[int(np.searchsorted(cumulative, k))]  # the bin of the k-th smallest
            below = weight[index < i].sum()
            inside = weight[index == i].sum()
            left = float(edge(i))
            value = left + (target - below) / max(inside, 1) * (float(edge(i + 1)) - left)
            out[qi, j] = start if i == 0 else value
    return out


def _byte_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`_vector_stats` of an n x D uint8 array (n >= 2) from per-column value counts."""
    n, dims = values.shape
    levels = np.arange(256, dtype=np.float64)
    counts = _byte_counts(values)
    low = np.array([np.flatnonzero(c)[0] for c in counts], dtype=np.float64)
    high = np.array([np.flatnonzero(c)[-1] for c in counts], dtype=np.float64)
    mean = counts @ levels / n
    square = counts @ levels**2 / n
    out = {"min": low.astype(np.int64), "max": high.astype(np.int64), "mean": mean}
    out["std"] = np.sqrt(np.maximum(0.0, square - mean**2))
    for k, q in zip(QUANTILE_KEYS, _byte_quantiles(values, low, high, counts)):
        out[k] = q
    out["count"] = np.array([n], dtype=np.int64)
    out["_finite"] = np.full(dims, float(n))
    return {k: out[k] for k in (*STAT_KEYS, "_finite")}


def _vector_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """Stats of an n x D array, per column; NaN and inf are left out of each column."""
    n, dims = values.shape
    if values.dtype == np.uint8 and n >= 2:
        return _byte_stats(values)
    as_float = values.astype(np.float64)
    finite = np.isfinite(as_float)
    if finite.all():
        columns = [(slice(None), as_float)]
    else:  # columns with non-finite values: one at a time, over their finite values
        columns = [(slice(j, j + 1), as_float[finite[:, j], j][:, None]) for j in range(dims)]
    out = {k: np.full(dims, np.nan) for k in STAT_KEYS if k != "count"}
    for where, block in columns:
        if block.shape[0] == 0:
            continue
        low, high = block.min(axis=0), block.max(axis=0)
        mean = block.mean(axis=0)
        out["min"][where], out["max"][where], out["mean"][where] = low, high, mean
        if block.shape[0] < 2:
            out["std"][where] = 0.0
            quantiles = np.broadcast_to(mean, (len(QUANTILES), block.shape[1]))
        else:
            out["std"][where] = np.sqrt(np.maximum(0.0, (block**2).mean(axis=0) - mean**2))
            quantiles = _histogram_quantiles(block, low, high)
        for k, q in zip(QUANTILE_KEYS, quantiles):
            out[k][where] = q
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


def episode_stats(values: np.ndarray, lengths: Sequence[int]) -> list[dict[str, np.ndarray]]:
    """:func:`feature_stats` (``kind="vector"``) of every episode of a flat N-row array at once.

    Equal to calling :func:`feature_stats` on each episode's rows, vectorised over episodes
    (one sort per column for all of them), which matters for datasets of many short episodes.
    """
    values = np.asarray(values)
    lengths = np.asarray(lengths, dtype=np.int64)
    flat = (values.reshape(len(values), -1) if values.ndim != 1 else values[:, None]).astype(
        np.float64
    )
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    if len(lengths) == 0 or lengths.min() < 2 or not np.isfinite(flat).all():
        return [feature_stats(values[s : s + n], kind="vector") for s, n in zip(starts, lengths)]
    n_ep, dims = len(lengths), flat.shape[1]
    count = lengths[:, None].astype(np.float64)
    low = np.minimum.reduceat(flat, starts, axis=0)
    high = np.maximum.reduceat(flat, starts, axis=0)
    mean = np.add.reduceat(flat, starts, axis=0) / count
    std = np.sqrt(np.maximum(0.0, np.add.reduceat(flat**2, starts, axis=0) / count - mean**2))
    bins = HISTOGRAM_BINS
    episode = np.repeat(np.arange(n_ep), lengths)
    quantiles = np.empty((len(QUANTILES), n_ep, dims))
    for j in range(dims):
        ordered = flat[np.lexsort((flat[:, j], episode)), j]
        start_e, stop_e = low[:, j] - 1e-10, high[:, j] + 1e-10
        step_e = (stop_e - start_e) / bins
        start, stop, step = start_e[episode], stop_e[episode], step_e[episode]
        scale = np.divide(1.0, step, out=np.zeros_like(step), where=step > 0)
        index = np.clip(((ordered - start) * scale).astype(np.int64), 0, bins - 1)
        index -= ordered < np.where(index >= bins, stop, index * step + start)
        index = np.clip(index, 0, bins - 1)
        upper = np.where(index + 1 >= bins, stop, (index + 1) * step + start)
        index += (ordered >= upper) & (index != bins - 1)
        key = episode * (bins + 1) + index  # non-decreasing: episodes in order, values sorted
        for qi, q in enumerate(QUANTILES):
            target = q * lengths
            k = np.clip(np.ceil(target).astype(np.int64), 1, lengths)
            i = index[starts + k - 1]
            lo = np.searchsorted(key, np.arange(n_ep) * (bins + 1) + i, side="left")
            hi = np.searchsorted(key, np.arange(n_ep) * (bins + 1) + i, side="right")
            below, inside = lo - starts, hi - lo
            left = np.where(i >= bins, stop_e, i * step_e + start_e)
            right = np.where(i + 1 >= bins, stop_e, (i + 1) * step_e + start_e)
            value = left + (target - below) / np.maximum(inside, 1) * (right - left)
            quantiles[qi, :, j] = np.where(i == 0, start_e, value)
    integer = np.issubdtype(values.dtype, np.integer) or values.dtype == bool
    out = []
    for e in range(n_ep):
        stats = {
            "min": low[e].astype(np.int64) if integer else low[e],
            "max": high[e].astype(np.int64) if integer else high[e],
            "mean": mean[e],
            "std": std[e],
            "count": np.array([lengths[e]], dtype=np.int64),
        }
        for qi, k in enumerate(QUANTILE_KEYS):
            stats[k] = quantiles[qi, e]
        stats["_finite"] = np.full(dims, float(lengths[e]))
        out.append({k: stats[k] for k in (*STAT_KEYS, "_finite")})
    return out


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

    return {
        k: (np.asarray(v).tolist() if np.isfinite(v).all() else clean(np.asarray(v).tolist()))
        for k, v in stats.items()
        if not k.startswith("_")
    }
