"""Summary statistics for experiments: means with standard errors, paired differences, bootstrap.

The papers report success rates averaged over operators with the standard error of the mean,
and treatment effects as paired differences to the baseline (same operator, same test states).
These functions take plain arrays so every number in a report can be recomputed from
``results.json``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Estimate:
    """A mean over units (e.g. operators) with its standard error and a 95% interval."""

    mean: float
    se: float
    ci_low: float
    ci_high: float
    n: int

    def to_dict(self) -> dict[str, float | int]:
        return asdict(self)

    def fmt(self, scale: float = 100.0, digits: int = 1) -> str:
        """``"62.5 ± 2.0"`` (scaled, e.g. to percent)."""
        return f"{self.mean * scale:.{digits}f} ± {self.se * scale:.{digits}f}"


def standard_error(values: np.ndarray) -> float:
    """Standard error of the mean (sample std with ddof=1 over sqrt(n)); 0 for one value."""
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if len(values) < 2:
        return 0.0
    return float(values.std(ddof=1) / np.sqrt(len(values)))


def bootstrap_ci(
    values: np.ndarray, *, n_resamples: int = 10_000, level: float = 0.95, seed: int = 0
) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean, resampling units with replacement."""
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if len(values) == 0:
        return (float("nan"), float("nan"))
    if len(values) == 1:
        return (float(values[0]), float(values[0]))
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(values), size=(n_resamples, len(values)))
    means = values[idx].mean(axis=1)
    alpha = (1 - level) / 2
    low, high = np.quantile(means, [alpha, 1 - alpha])
    return (float(low), float(high))


def estimate(values: np.ndarray, *, seed: int = 0) -> Estimate:
    """Mean, standard error and 95% bootstrap interval of per-unit values."""
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    low, high = bootstrap_ci(values, seed=seed)
    return Estimate(float(values.mean()), standard_error(values), low, high, len(values))


def paired_difference(treated: np.ndarray, baseline: np.ndarray, *, seed: int = 0) -> Estimate:
    """Estimate of ``mean(treated - baseline)`` over paired units (same operator)."""
    treated = np.asarray(treated, dtype=np.float64).reshape(-1)
    baseline = np.asarray(baseline, dtype=np.float64).reshape(-1)
    if treated.shape != baseline.shape:
        raise ValueError(f"paired arrays differ in shape: {treated.shape} vs {baseline.shape}")
    return estimate(treated - baseline, seed=seed)


def precision_recall(flagged: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Precision, recall and F1 of boolean flags against boolean ground truth."""
    flagged = np.asarray(flagged, dtype=bool)
    truth = np.asarray(truth, dtype=bool)
    tp = int((flagged & truth).sum())
    precision = tp / flagged.sum() if flagged.any() else float("nan")
    recall = tp / truth.sum() if truth.any() else float("nan")
    f1 = (
        2 * precision * recall / (precision + recall)
        if flagged.any() and truth.any() and (precision + recall) > 0
        else float("nan")
    )
    return {
        "precision": float(precision),
        "recall": float(recall),
        "f1": float(f1),
        "flagged": int(flagged.sum()),
        "positives": int(truth.sum()),
        "true_positives": tp,
    }


def auroc(scores: np.ndarray, truth: np.ndarray) -> float:
    """Area under the ROC curve of ``scores`` for boolean ``truth`` (NaN scores ignored)."""
    from sklearn.metrics import roc_auc_score

    scores = np.asarray(scores, dtype=np.float64)
    truth = np.asarray(truth, dtype=bool)
    ok = np.isfinite(scores)
    if truth[ok].all() or not truth[ok].any():
        return float("nan")
    return float(roc_auc_score(truth[ok], scores[ok]))
