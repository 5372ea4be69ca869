"""Segments (hysteresis), the Gamma null thresholds, episode scores and the rule on them."""

import numpy as np
import pytest

from demosift.clean.base import SEGMENT_DTYPE, IssueReport
from demosift.clean.episodes import bad_episodes, episode_scores
from demosift.clean.segments import (
    hysteresis_segments,
    null_thresholds,
    segment_mask,
    segment_rows,
)
from demosift.stats.null import fit_gamma_null, null_quantile
from demosift.stats.thresholds import NullThreshold, as_threshold_rule, rule_from_info, rule_info


def test_hysteresis_seeds_high_grows_low_and_stops_at_episode_ends():
    #                 ep 0 (rows 0-7)                  ep 1 (rows 8-13)
    s = np.array([0, 0.5, 0.6, 3.0, 0.7, 0.1, 0.9, 0.8, 0.9, 3.0, 0.2, 0.6, 0.6, 0.1])
    segs, idx = hysteresis_segments(s, [8, 14], high=2.0, low=0.4, max_grow=None)
    assert segs.dtype == SEGMENT_DTYPE
    # episode 0: seed 3 grows to 1..4 (0.1 at row 5 stops it); rows 6-7 have no seed
    # episode 1: seed 9 grows back to 8 (not across the episode boundary to 7), stops at 10
    got = sorted((int(a), int(b), int(e)) for e, a, b, _ in segs.tolist())
    assert got == [(1, 5, 0), (8, 10, 1)]
    assert np.all(np.diff(segs["score"]) <= 0)  # sorted by score, descending
    np.testing.assert_allclose(segs["score"], sorted([s[1:5].mean(), s[8:10].mean()], reverse=True))
    for k, (_, a, b, _) in enumerate(segs.tolist()):
        assert (idx[a:b] == k).all()
    assert (idx[~segment_mask(segs, len(s))] == -1).all()


def test_growth_is_bounded_and_nan_and_excluded_frames_break_segments():
    s = np.full(30, 1.0)
    s[15] = 5.0
    segs, _ = hysteresis_segments(s, [30], high=2.0, low=0.5, max_grow=3)
    assert [(int(a), int(b)) for a, b in zip(segs["start"], segs["stop"])] == [(12, 19)]
    s[13] = np.nan
    exclude = np.zeros(30, bool)
    exclude[18] = True
    segs, idx = hysteresis_segments(s, [30], high=2.0, low=0.5, max_grow=3, exclude=exclude)
    assert [(int(a), int(b)) for a, b in zip(segs["start"], segs["stop"])] == [(14, 18)]
    assert idx[13] == -1 and idx[18] == -1
    with pytest.raises(ValueError, match="exceeds the seed"):
        hysteresis_segments(s, [30], high=0.5, low=2.0)


def test_no_seed_no_segment_and_rows_helpers():
    segs, idx = hysteresis_segments(np.zeros(10), [10], high=1.0, low=0.5)
    assert len(segs) == 0 and (idx == -1).all()
    assert segment_rows(segs).size == 0


def test_gamma_null_recovers_its_parameters_and_flags_about_p_of_clean_data():
    rng = np.random.default_rng(0)
    clean = rng.gamma(0.7, 0.3, 20000)
    null = fit_gamma_null(clean)
    assert null["shape"] == pytest.approx(0.7, rel=0.1)
    assert null["scale"] == pytest.approx(0.3, rel=0.15)
    tau = null_quantile(null, 0.01)
    assert (clean > tau).mean() == pytest.approx(0.01, abs=0.004)
    # mistakes in the upper tail barely move the null, and are flagged on top of it
    dirty = np.r_[clean, rng.uniform(5, 20, 4000)]
    rule = NullThreshold(0.01)
    share = (dirty > rule.compute(dirty)).mean()
    assert 0.15 < share < 0.20  # 4000 / 24000 mistakes plus about 1% of the clean frames
    th = null_thresholds(dirty)
    assert th["low"] < th["high"] and th["grow_p"] == 0.2


def test_null_threshold_is_a_threshold_rule():
    rule = as_threshold_rule("null:0.02")
    assert rule == NullThreshold(0.02) and as_threshold_rule("null") == NullThreshold(0.01)
    assert rule_from_info(rule_info(rule)) == rule


def test_episode_rule_drops_only_episodes_wrong_throughout():
    s = np.r_[np.full(10, 0.1), np.full(10, 0.1), np.full(10, 5.0)]
    s[3:7] = 9.0  # a mistake run inside episode 0: not enough to drop it
    e = episode_scores(s, [10, 20, 30])
    np.testing.assert_allclose(e, [0.1, 0.1, 5.0])
    np.testing.assert_array_equal(bad_episodes(e, high=2.0), [False, False, True])
    assert not bad_episodes([5.0, 6.0], high=2.0).all()  # never every episode


def test_segments_survive_the_scores_file(tmp_path):
    segs, idx = hysteresis_segments(np.array([0, 3.0, 1.0, 0]), [4], high=2.0, low=0.5)
    report = IssueReport(
        "low_confidence", "frame", np.zeros(4), idx >= 0, arrays={"segment": idx}, segments=segs
    )
    loaded = IssueReport.load(report.save(tmp_path / "s.h5"))
    assert loaded.segments.dtype == SEGMENT_DTYPE
    np.testing.assert_array_equal(loaded.segments, segs)
    old = IssueReport("x", "frame", np.zeros(2), np.zeros(2, bool))
    assert len(IssueReport.load(old.save(tmp_path / "o.h5")).segments) == 0
