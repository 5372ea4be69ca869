"""Threshold rules that turn per-frame scores into a decision: absolute, quantile, knee.

Every rule maps an array of scores (higher = more suspect; NaN = not scored) to one number
``tau``; the frames flagged are those with ``score > tau`` (strictly greater, as in Chuck et al.
2017, section VI-A: "error values greater than 0.65 are displayed to the expert"). NaN scores
are ignored when a rule is computed and are never flagged.

Rules
-----
``AbsoluteThreshold(0.65)``
    A fixed value (the paper's 0.65 normalised cross-validation error).
``QuantileThreshold(0.95)``
    The ``q`` quantile of the scored values, so about ``1 - q`` of them are flagged (the paper
    "selected the error threshold to consider only 5% of the highest-error data").
``KneeThreshold()``
    The knee of the sorted score curve, "where the error begins to increase drastically with the
    points' error-based rank" (paper, VI-A), found with the Kneedle rule (Satopaa et al. 2011,
    "Finding a 'Kneedle' in a Haystack", ICDCS workshops): both axes of the ascending sorted
    curve are scaled to [0, 1] and the knee is the point farthest below the chord joining its
    ends (the maximum of ``rank - value`` in scaled units). For a sorted, hence monotone, curve
    this equals the point of greatest perpendicular distance to that chord; Kneedle's smoothing
    step is not needed because sorting already makes the curve monotone. The threshold is the
    score at the knee, so the frames beyond it are flagged.

:func:`parse_threshold` reads the CLI's spellings: ``"0.65"``, ``"q0.95"`` / ``"quantile:0.95"``,
``"knee"``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from demosift.errors import ConfigError, did_you_mean


def _finite(scores: Any) -> np.ndarray:
    values = np.asarray(scores, dtype=np.float64).reshape(-1)
    return values[np.isfinite(values)]


def flag(scores: Any, threshold: float) -> np.ndarray:
    """Boolean mask of ``scores > threshold``; NaN scores are never flagged.

    Parameters
    ----------
    scores
        Array of scores, any shape.
    threshold
        The value ``tau``; a score must exceed it strictly to be flagged.
    """
    values = np.asarray(scores, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return np.isfinite(values) & (values > float(threshold))


def quantile_threshold(scores: Any, q: float) -> float:
    """The ``q`` quantile (linear interpolation) of the finite scores.

    Flagging ``score > quantile_threshold(scores, q)`` keeps about ``1 - q`` of the scored frames
    (fewer where scores tie at the quantile). Raises :class:`~demosift.errors.ConfigError` for
    ``q`` outside (0, 1) and when no score is finite.
    """
    if not 0.0 < float(q) < 1.0:
        raise ConfigError(f"quantile must lie strictly between 0 and 1, got {q}")
    values = _finite(scores)
    if values.size == 0:
        raise ConfigError("no finite scores to take a quantile of")
    return float(np.quantile(values, float(q)))


def knee_index(sorted_values: Any) -> int:
    """Position of the knee of an ascending curve (Kneedle; see the module docstring).

    Parameters
    ----------
    sorted_values
        Ascending values (e.g. ``np.sort(scores)``), at least one.

    Returns
    -------
    int
        The index ``i`` maximising ``x_i - y_i`` where ``x`` is the rank and ``y`` the value,
        both scaled to [0, 1]. A flat curve (all values equal) or one with fewer than 3 points
        returns the last index (nothing beyond the knee).
    """
    y = np.asarray(sorted_values, dtype=np.float64).reshape(-1)
    n = y.size
    if n == 0:
        raise ConfigError("no values to find a knee in")
    if np.any(np.diff(y) < 0):
        raise ValueError("knee_index needs ascending values; pass np.sort(scores)")
    span = y[-1] - y[0]
    if n < 3 or span <= 0:
        return n - 1
    x = np.arange(n, dtype=np.float64) / (n - 1)
    difference = x - (y - y[0]) / span
    return int(np.argmax(difference))


def knee_threshold(scores: Any) -> float:
    """The score at the knee of the ascending sorted finite scores (Kneedle rule)."""
    values = np.sort(_finite(scores))
    if values.size == 0:
        raise ConfigError("no finite scores to find a knee in")
    return float(values[knee_index(values)])


@dataclass(frozen=True)
class AbsoluteThreshold:
    """A fixed threshold value (default: the paper's 0.65 normalised error)."""

    value: float = 0.65

    def __post_init__(self) -> None:
        if not np.isfinite(self.value):
            raise ConfigError(f"threshold must be a finite number, got {self.value}")

    @property
    def rule(self) -> str:
        return "absolute"

    def compute(self, scores: Any) -> float:
        return float(self.value)

    def describe(self) -> str:
        return f"absolute {self.value:g}"


@dataclass(frozen=True)
class QuantileThreshold:
    """The ``q`` quantile of the scores: about ``1 - q`` of the scored frames are flagged."""

    q: float = 0.95

    def __post_init__(self) -> None:
        if not 0.0 < float(self.q) < 1.0:
            raise ConfigError(f"quantile must lie strictly between 0 and 1, got {self.q}")

    @property
    def rule(self) -> str:
        return "quantile"

    def compute(self, scores: Any) -> float:
        return quantile_threshold(scores, self.q)

    def describe(self) -> str:
        return f"quantile {self.q:g} (top {100 * (1 - self.q):.3g}%)"


@dataclass(frozen=True)
class KneeThreshold:
    """The knee of the sorted score curve (Kneedle, Satopaa et al. 2011)."""

    @property
    def rule(self) -> str:
        return "knee"

    def compute(self, scores: Any) -> float:
        return knee_threshold(scores)

    def describe(self) -> str:
        return "knee of the sorted curve (Kneedle)"


ThresholdRule = AbsoluteThreshold | QuantileThreshold | KneeThreshold
"""Any of the three rules; each has ``rule``, ``compute(scores)`` and ``describe()``."""


def as_threshold_rule(spec: Any) -> ThresholdRule:
    """Turn a user's threshold into a rule object.

    Parameters
    ----------
    spec
        A number (absolute), ``"knee"``, a string accepted by :func:`parse_threshold`, or a rule.
    """
    if isinstance(spec, (AbsoluteThreshold, QuantileThreshold, KneeThreshold)):
        return spec
    if isinstance(spec, str):
        return parse_threshold(spec)
    if isinstance(spec, (int, float, np.number)) and not isinstance(spec, bool):
        return AbsoluteThreshold(float(spec))
    raise ConfigError(
        f"threshold must be a number, 'knee', 'q0.95' or a threshold rule; got {spec!r}"
    )


def parse_threshold(text: str) -> ThresholdRule:
    """Read ``"0.65"`` (absolute), ``"q0.95"`` / ``"quantile:0.95"`` (quantile) or ``"knee"``."""
    s = text.strip().lower()
    if s == "knee":
        return KneeThreshold()
    for prefix in ("quantile:", "quantile=", "q"):
        if s.startswith(prefix):
            q = _parse_float(s[len(prefix) :], text)
            return QuantileThreshold(q)
    return AbsoluteThreshold(_parse_float(s, text))


def _parse_float(s: str, text: str) -> float:
    try:
        return float(s)
    except ValueError:
        raise ConfigError(
            f"cannot read threshold {text!r}; use a number (0.65), a quantile (q0.95) or 'knee'."
            + did_you_mean(s, ["knee"])
        ) from None


def rule_info(rule: ThresholdRule) -> dict[str, Any]:
    """JSON-able description of a rule: ``{"rule": ..., "parameter": ...}``."""
    parameter = {"absolute": getattr(rule, "value", None), "quantile": getattr(rule, "q", None)}
    return {"rule": rule.rule, "parameter": parameter.get(rule.rule)}


def rule_from_info(info: dict[str, Any]) -> ThresholdRule:
    """Inverse of :func:`rule_info`."""
    name = info.get("rule")
    if name == "absolute":
        return AbsoluteThreshold(float(info["parameter"]))
    if name == "quantile":
        return QuantileThreshold(float(info["parameter"]))
    if name == "knee":
        return KneeThreshold()
    raise ConfigError(f"unknown threshold rule {name!r}; expected absolute, quantile or knee")
