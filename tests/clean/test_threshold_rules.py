import numpy as np
import pytest

from demosift.errors import ConfigError
from demosift.stats.thresholds import (
    AbsoluteThreshold,
    KneeThreshold,
    QuantileThreshold,
    as_threshold_rule,
    flag,
    knee_index,
    knee_threshold,
    parse_threshold,
    quantile_threshold,
    rule_from_info,
    rule_info,
)


def test_flag_is_strict_and_never_flags_nan():
    scores = np.array([0.1, 0.65, 0.66, np.nan, 2.0])
    np.testing.assert_array_equal(flag(scores, 0.65), [False, False, True, False, True])


def test_quantile_flags_the_top_share_of_scored_frames():
    rng = np.random.default_rng(0)
    scores = rng.permutation(np.arange(1000, dtype=float))
    scores_with_nan = np.concatenate([scores, np.full(100, np.nan)])
    tau = quantile_threshold(scores_with_nan, 0.95)
    assert flag(scores_with_nan, tau).sum() == 50
    with pytest.raises(ConfigError):
        quantile_threshold(scores, 1.0)
    with pytest.raises(ConfigError):
        quantile_threshold([np.nan], 0.5)


def _brute_force_knee(y):
    """Farthest point from the chord of the curve with both axes scaled to [0, 1]."""
    n = len(y)
    x = np.arange(n) / (n - 1)
    yn = (y - y[0]) / (y[-1] - y[0])
    # distance of (x, yn) to the line through (0, 0) and (1, 1), on the side below it
    dist = (x - yn) / np.sqrt(2)
    return int(np.argmax(dist))


def test_knee_finds_where_the_curve_turns_up():
    rng = np.random.default_rng(1)
    flat = np.sort(rng.uniform(0.0, 0.1, 900))
    steep = np.linspace(0.1, 10.0, 100)
    curve = np.concatenate([flat, steep])
    i = knee_index(curve)
    assert 880 <= i <= 910
    assert i == _brute_force_knee(curve)
    tau = knee_threshold(rng.permutation(curve))
    assert 0.09 <= tau <= 0.5
    assert 90 <= flag(curve, tau).sum() <= 120


def test_knee_of_exponential_tail_matches_theory():
    # For n exponential scores the scaled curve's slope is 1 where 1 - x = 1 / y_max,
    # so the knee flags about 1 / ln(n) of the frames.
    rng = np.random.default_rng(2)
    scores = rng.exponential(size=20000)
    share = flag(scores, knee_threshold(scores)).mean()
    assert share == pytest.approx(1 / scores.max(), rel=0.25)


def test_knee_degenerate_curves_flag_nothing():
    assert knee_index([1.0, 1.0, 1.0]) == 2
    assert knee_index([0.0, 1.0]) == 1
    assert flag([0.5] * 10, knee_threshold([0.5] * 10)).sum() == 0
    with pytest.raises(ValueError, match="ascending"):
        knee_index([2.0, 1.0, 0.0])


def test_rules_parse_and_round_trip():
    assert parse_threshold("0.65") == AbsoluteThreshold(0.65)
    assert parse_threshold("q0.95") == QuantileThreshold(0.95)
    assert parse_threshold("quantile:0.9") == QuantileThreshold(0.9)
    assert parse_threshold(" KNEE ") == KneeThreshold()
    assert as_threshold_rule(0.5) == AbsoluteThreshold(0.5)
    assert as_threshold_rule("knee") == KneeThreshold()
    for rule in (AbsoluteThreshold(0.3), QuantileThreshold(0.8), KneeThreshold()):
        assert rule_from_info(rule_info(rule)) == rule
    with pytest.raises(ConfigError, match="cannot read"):
        parse_threshold("high")
    with pytest.raises(ConfigError, match="between 0 and 1"):
        parse_threshold("q1.5")
    with pytest.raises(ConfigError):
        as_threshold_rule(True)
