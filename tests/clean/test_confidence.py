"""Low-confidence correction: pure functions and the report, with constructed predictions."""

import numpy as np
import pytest

from demosift.clean import IssueReport, LowConfidenceCorrection, rethreshold
from demosift.clean.confidence import (
    action_scale,
    cv_scores,
    low_confidence_frames,
    squared_error,
)
from demosift.data.synthetic import make_demos
from demosift.errors import ConfigError, DatasetError
from demosift.stats.thresholds import KneeThreshold, QuantileThreshold


def _predictions(demos, bad_rows, noise=0.05, seed=0):
    """Held-out predictions close to the demonstration except at ``bad_rows`` (reversed)."""
    rng = np.random.default_rng(seed)
    preds = demos.actions + rng.normal(0, noise, demos.actions.shape)
    preds[bad_rows] = -demos.actions[bad_rows]
    return np.clip(preds, -1, 1)


def test_action_scale_std_and_box():
    acts = np.array([[0.0, 1.0], [1.0, 1.0], [2.0, 1.0]])
    np.testing.assert_allclose(action_scale(acts), [np.std([0, 1, 2]), 1.0])  # 0 std -> 1
    np.testing.assert_allclose(action_scale(acts, method="box", low=[-1, -2], high=[1, 2]), [2, 4])
    np.testing.assert_allclose(action_scale(acts, method="box"), [2.0, 1.0])  # observed range
    np.testing.assert_allclose(
        action_scale(acts, method="box", low=[-np.inf, 0], high=[np.inf, 3]), [2.0, 3.0]
    )
    with pytest.raises(ConfigError, match="Did you mean 'box'"):
        action_scale(acts, method="bx")


def test_scores_are_the_documented_normalised_squared_error():
    acts = np.array([[0.5, -0.5], [0.2, 0.1], [0.0, 0.0]])
    preds = np.array([[-0.5, 0.5], [0.2, 0.1], [np.nan, np.nan]])
    np.testing.assert_allclose(squared_error(acts, preds)[:2], [2.0, 0.0])
    scores = cv_scores(acts, preds, scale=[0.5, 2.0])
    assert scores[0] == pytest.approx(((1 / 0.5) ** 2 + (1 / 2.0) ** 2) / 2)
    assert scores[1] == 0 and np.isnan(scores[2])


def test_low_confidence_frames_flags_planted_disagreements():
    demos = make_demos(6, 30, seed=1)
    bad = np.array([5, 6, 7, 70, 71, 150])
    preds = _predictions(demos, bad)
    preds[:30] = np.nan  # an unscored test fold
    flagged = low_confidence_frames(demos.actions, preds, 0.65)
    expected = np.zeros(demos.n_frames, dtype=bool)
    expected[bad[bad >= 30]] = True
    np.testing.assert_array_equal(flagged, expected)
    assert low_confidence_frames(demos.actions, preds, "q0.99").sum() == 2
    assert not low_confidence_frames(demos.actions, np.full_like(preds, np.nan), 0.65).any()


def test_report_layout_matches_the_scores_file_contract(tmp_path):
    demos = make_demos(6, 20, n_operators=2, seed=2)
    path = demos.save(tmp_path / "d.npz")
    from demosift.data import load

    demos = load(path)
    bad = np.array([3, 44, 45, 65])  # 44, 45: in the test fold
    preds = _predictions(demos, bad)
    fold = np.repeat(np.array([0, 1, 2, 0, 1, 2]), 20)
    preds[fold == 2] = np.nan
    lcc = LowConfidenceCorrection(n_folds=2, threshold=0.65, holdout_test_fold=True)
    report = lcc.report_from_predictions(demos, preds, fold)
    assert report.method == "low_confidence" and report.level == "frame"
    assert set(report.arrays) >= {"heldout_predictions", "cv_error", "fold"}
    assert report.arrays["heldout_predictions"].shape == (120, 2)
    info = report.info
    assert info["dataset_path"] == str(path.resolve())
    assert info["threshold"] == 0.65 and info["threshold_rule"] == "absolute"
    assert info["n_folds"] == 2 and info["test_fold"] == 2 and info["normalisation"] == "std"
    assert np.isnan(report.scores[fold == 2]).all() and not report.is_issue[fold == 2].any()
    np.testing.assert_array_equal(np.flatnonzero(report.is_issue), [3, 65])
    assert report.summary["frames_scored"] == 80 and report.summary["frames_flagged"] == 2
    saved = IssueReport.load(report.save(tmp_path / "scores.h5"))
    np.testing.assert_array_equal(saved.scores, report.scores)
    np.testing.assert_array_equal(saved.arrays["fold"], fold)
    assert saved.info == report.info


def test_rethreshold_changes_decisions_not_scores(tmp_path):
    demos = make_demos(8, 25, seed=3)
    preds = _predictions(demos, np.arange(0, 200, 17), noise=0.1)
    report = LowConfidenceCorrection().report_from_predictions(
        demos, preds, np.zeros(demos.n_frames, int)
    )
    loaded = IssueReport.load(report.save(tmp_path / "s.h5"))
    top = rethreshold(loaded, QuantileThreshold(0.9))
    np.testing.assert_array_equal(top.scores, loaded.scores)
    assert top.is_issue.sum() == 20 and top.info["threshold_rule"] == "quantile"
    assert top.info["threshold_parameter"] == 0.9
    knee = rethreshold(loaded, KneeThreshold())
    assert knee.info["threshold_rule"] == "knee"
    assert set(np.flatnonzero(knee.is_issue)) >= set(np.flatnonzero(report.is_issue)) or (
        knee.is_issue.sum() <= report.is_issue.sum()
    )
    assert rethreshold(loaded, 1e9).is_issue.sum() == 0


@pytest.mark.parametrize("treatment", ["remove", "robot", "select", "none"])
def test_treat_applies_the_threshold_and_treatment_from_a_report(treatment):
    demos = make_demos(6, 20, seed=4)
    before = demos.actions.copy()
    bad = np.array([2, 3, 50])
    preds = _predictions(demos, bad)
    report = LowConfidenceCorrection().report_from_predictions(
        demos, preds, np.zeros(demos.n_frames, int)
    )
    reviewer = (lambda d, rows: rows == rows.min()) if treatment == "select" else None
    lcc = LowConfidenceCorrection(treatment=treatment, reviewer=reviewer, threshold=0.65)
    result = lcc.treat(demos, report)
    assert np.array_equal(demos.actions, before)
    out = result.demos
    np.testing.assert_array_equal(np.flatnonzero(result.report.is_issue), bad)
    if treatment == "remove":
        np.testing.assert_array_equal(out.actions, np.delete(before, bad, axis=0))
    elif treatment == "select":  # the reviewer removes only the first flagged frame
        np.testing.assert_array_equal(out.actions, np.delete(before, [2], axis=0))
    elif treatment == "robot":
        np.testing.assert_allclose(out.actions[bad], preds[bad].astype(np.float32))
        keep = np.setdiff1d(np.arange(demos.n_frames), bad)
        np.testing.assert_array_equal(out.actions[keep], before[keep])
    else:
        np.testing.assert_array_equal(out.actions, before)
    assert "cv_error" in out.annotations and "low_confidence" in out.annotations
    assert result.report.summary["treatment"]["treatment"] == treatment


def test_bad_configuration_errors():
    demos = make_demos(4, 10, seed=5)
    report = LowConfidenceCorrection().report_from_predictions(
        demos, demos.actions.copy(), np.zeros(demos.n_frames, int)
    )
    with pytest.raises(ConfigError, match="Did you mean 'remove'"):
        LowConfidenceCorrection(treatment="remov").treat(demos, report)
    with pytest.raises(ConfigError, match="needs an expert"):
        LowConfidenceCorrection(treatment="expert", threshold=-1).treat(demos, report)
    with pytest.raises(ConfigError, match="needs reviewer"):
        LowConfidenceCorrection(treatment="select").clean(demos)  # before any training
    with pytest.raises(DatasetError, match="score this dataset"):
        LowConfidenceCorrection(treatment="none").treat(make_demos(3, 10), report)
    with pytest.raises(ConfigError, match="fewer than the 11 folds"):
        LowConfidenceCorrection(n_folds=11, group_by=None).score(demos)
