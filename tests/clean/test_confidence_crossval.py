"""Low-confidence correction with real cross-validated policies (tiny, seconds)."""

import numpy as np
import pytest

from demosift.clean import IssueReport, JitterCorrection, LowConfidenceCorrection, Pipeline
from demosift.data import load
from demosift.data.labels import MISTAKE_OBSTRUCTIVE
from demosift.data.synthetic import make_demos
from demosift.experiments.stats import auroc

TINY = {"iterations": 300, "batch_size": 64}


@pytest.fixture(scope="module")
def planted():
    return make_demos(24, 30, outlier_fraction=0.1, n_operators=2, seed=0)


@pytest.fixture(scope="module")
def scored(planted):
    lcc = LowConfidenceCorrection(
        n_folds=5, group_by=None, train_kwargs=TINY, treatment="none", seed=0
    )
    return lcc.score(planted)


def test_injected_outliers_get_the_highest_cv_errors(planted, scored):
    truth = planted.annotations["mistake"] == MISTAKE_OBSTRUCTIVE
    scored_rows = np.isfinite(scored.scores)
    assert auroc(scored.scores, truth) > 0.9
    # the top-ranked frames, as many as there are planted ones, are mostly planted ones
    n_pos = int(truth[scored_rows].sum())
    top = np.argsort(-np.where(scored_rows, scored.scores, -np.inf))[:n_pos]
    assert truth[top].mean() > 0.7
    # and the planted frames score far above the rest on average
    assert np.nanmean(scored.scores[truth]) > 5 * np.nanmean(scored.scores[~truth])


def test_folds_never_split_an_episode_and_the_test_fold_is_unscored(planted, scored):
    fold = scored.arrays["fold"]
    for sl in planted.episode_slices():
        assert len(np.unique(fold[sl])) == 1
    assert set(np.unique(fold)) == set(range(6))
    test = fold == 5
    assert test.any() and np.isnan(scored.scores[test]).all()
    assert not scored.is_issue[test].any()
    assert np.isfinite(scored.scores[~test]).all()
    assert np.isnan(scored.arrays["heldout_predictions"][test]).all()
    np.testing.assert_allclose(
        scored.arrays["cv_error"][~test],
        ((scored.arrays["heldout_predictions"][~test] - planted.actions[~test]) ** 2).sum(1),
        rtol=1e-5,
    )


def test_per_operator_scoring_gives_each_operator_its_folds(planted):
    lcc = LowConfidenceCorrection(n_folds=3, train_kwargs={"iterations": 50}, treatment="none")
    report = lcc.score(planted)
    assert report.info["groups"] == ["op0", "op1"]
    ops = np.array([m["operator"] for m in planted.episode_meta])[planted.episode_index]
    for g, op in enumerate(["op0", "op1"]):
        rows = ops == op
        assert (report.arrays["group"][rows] == g).all()
        assert set(np.unique(report.arrays["fold"][rows])) == {0, 1, 2, 3}  # 3 + test fold
    assert set(report.summary["flagged_per_group"]) == {"op0", "op1"}


def test_same_seed_same_scores(planted, scored):
    again = LowConfidenceCorrection(
        n_folds=5, group_by=None, train_kwargs=TINY, treatment="none", seed=0
    ).score(planted)
    np.testing.assert_array_equal(again.scores, scored.scores)


class ZeroExpert:
    def correct(self, demos, rows):
        return np.zeros((len(rows), demos.action_dim))


def test_pipeline_lcc_then_jitter_end_to_end(planted):
    before = planted.actions.copy()
    lcc = LowConfidenceCorrection(
        n_folds=5, group_by=None, train_kwargs=TINY, threshold="q0.9", expert=ZeroExpert()
    )
    result = Pipeline([lcc, JitterCorrection()]).clean(planted)
    assert np.array_equal(planted.actions, before)
    lcc_report, jc_report = result.reports
    assert (lcc_report.method, jc_report.method) == ("low_confidence", "jitter")
    flagged = lcc_report.is_issue
    assert 0 < flagged.sum() <= 0.11 * np.isfinite(lcc_report.scores).sum()
    np.testing.assert_array_equal(result.demos.annotations["original_actions"], before)
    np.testing.assert_array_equal(result.demos.annotations["low_confidence"], flagged)
    # the jitter step filtered the expert-corrected controls, not the original ones
    corrected = before.copy()
    corrected[flagged] = 0.0
    expected = JitterCorrection().clean(planted.with_actions(corrected, step={"step": "t"}))
    np.testing.assert_allclose(result.demos.actions, expected.demos.actions, atol=1e-6)


def test_cli_score_then_clean_from_the_scores_file(planted, tmp_path):
    from demosift.cli import main

    data = planted.save(tmp_path / "planted.npz")
    scores = tmp_path / "scores.h5"
    args = [
        "score",
        data,
        "-o",
        scores,
        "--folds",
        "3",
        "--iterations",
        "100",
        "--group-by",
        "none",
        "--threshold",
        "q0.9",
        "--plots",
        tmp_path / "plots",
    ]
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    assert exc.value.code == 0
    report = IssueReport.load(scores)
    assert report.method == "low_confidence" and report.level == "frame"
    assert report.info["dataset_path"] == str(data.resolve())
    assert report.info["threshold_rule"] == "quantile" and report.info["n_folds"] == 3
    assert {"heldout_predictions", "cv_error", "fold"} <= set(report.arrays)
    assert (tmp_path / "plots" / "fig4_cv_error.png").exists()

    out = tmp_path / "clean.npz"
    args = [
        "clean",
        data,
        "-o",
        out,
        "--lcc",
        "--scores",
        scores,
        "--treatment",
        "remove",
        "--threshold",
        "knee",
        "--jitter",
    ]
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    assert exc.value.code == 0
    cleaned = load(out)
    from demosift.clean.confidence import rethreshold

    n_flagged = rethreshold(report, "knee").n_issues
    assert n_flagged > 0 and cleaned.n_frames == planted.n_frames - n_flagged
    assert [p["step"] for p in cleaned.provenance][-2:] == ["keep_frames", "jitter_correction"]
    other = make_demos(24, 30, seed=5).save(tmp_path / "other.npz")
    args = [
        "clean",
        other,
        "-o",
        tmp_path / "o.npz",
        "--lcc",
        "--scores",
        scores,
        "--treatment",
        "robot",
    ]
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    assert exc.value.code == 2
