"""Summary statistics for experiments: means with standard errors, paired differences, bootstrap.

The work is scipy's (:func:`scipy.stats.bootstrap`, :func:`scipy.stats.binomtest`) and
scikit-learn's (:mod:`sklearn.metrics`); this module fixes the conventions (percentile
intervals, seeds, NaN for undefined ratios) in one place.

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
    """Percentile bootstrap interval of the mean (:func:`scipy.stats.bootstrap`), seeded."""
    import inspect

    from scipy.stats import bootstrap

    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if len(values) == 0:
        return (float("nan"), float("nan"))
    if len(values) == 1 or np.all(values == values[0]):
        return (float(values[0]), float(values[0]))
    # scipy >= 1.15 names the generator ``rng`` (``random_state`` is deprecated there)
    seeding = "rng" if "rng" in inspect.signature(bootstrap).parameters else "random_state"
    result = bootstrap(
        (values,),
        np.mean,
        n_resamples=n_resamples,
        confidence_level=level,
        method="percentile",
        vectorized=True,
        **{seeding: np.random.default_rng(seed)},
    )
    ci = result.confidence_interval
    return (float(ci.low), float(ci.high))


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
    """Precision, recall and F1 of boolean flags against boolean ground truth (scikit-learn's;
    NaN where a ratio divides by zero), with the counts behind them.
    """
    from sklearn.metrics import confusion_matrix, f1_score, precision_score, recall_score

    flagged = np.asarray(flagged, dtype=bool).reshape(-1)
    truth = np.asarray(truth, dtype=bool).reshape(-1)
    nan = float("nan")
    if flagged.size == 0:
        scores = (nan, nan, nan)
        tp = 0
    else:
        scores = tuple(
            float(metric(truth, flagged, zero_division=np.nan))
            for metric in (precision_score, recall_score, f1_score)
        )
        tp = int(confusion_matrix(truth, flagged, labels=[False, True])[1, 1])
    return {
        "precision": scores[0],
        "recall": scores[1],
        "f1": scores[2],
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


def proportion_ci(successes: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion, NaN for ``n == 0``.

    ``scipy.stats.binomtest(successes, n).proportion_ci(level, method="wilson")``.
    """
    from scipy.stats import binomtest

    if n == 0:
        return (float("nan"), float("nan"))
    ci = binomtest(int(successes), int(n)).proportion_ci(confidence_level=level, method="wilson")
    return (float(ci.low), float(ci.high))
