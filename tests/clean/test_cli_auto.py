"""`demosift clean --auto` and the every-frame defaults of `score` / `clean` on small files."""

import numpy as np
import pytest

from demosift.clean.base import IssueReport
from demosift.cli import main
from demosift.data import load
from demosift.data.synthetic import make_demos

FAST = ["--folds", "3", "--iterations", "40", "--group-by", "none"]


def run(args):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    return exc.value.code


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    demos = make_demos(12, 30, outlier_fraction=0.1, seed=1)
    return demos.save(tmp_path_factory.mktemp("d") / "demos.npz"), demos


def test_score_scores_every_frame_by_default_and_can_hold_out_a_fold(data, tmp_path, capsys):
    path, demos = data
    assert run(["score", path, "-o", tmp_path / "all.h5", *FAST]) == 0
    printed = capsys.readouterr().out
    every = IssueReport.load(tmp_path / "all.h5")
    assert np.isfinite(every.scores).all()
    assert f"{demos.n_frames} of {demos.n_frames}" in printed and "frames flagged" in printed
    assert every.info["threshold_rule"] == "null"
    assert 0 < every.summary["flagged_share"] < 0.5
    assert len(every.segments) == every.summary["segments"] > 0  # the review app shows them
    assert (every.arrays["segment"] >= 0).sum() == every.summary["frames_in_segments"]
    assert run(["score", path, "-o", tmp_path / "held.h5", *FAST, "--holdout-test-fold"]) == 0
    held = IssueReport.load(tmp_path / "held.h5")
    assert np.isnan(held.scores).any() and held.info["holdout_test_fold"] is True


def test_clean_auto_removes_segments_and_says_what_it_did(data, tmp_path, capsys):
    path, demos = data
    out = tmp_path / "auto.npz"
    scores = tmp_path / "auto_scores.h5"
    assert run(["clean", path, "-o", out, "--auto", *FAST, "--save-scores", scores]) == 0
    printed = capsys.readouterr().out
    assert "auto clean" in printed and f"{demos.n_frames} of {demos.n_frames}" in printed
    cleaned = load(out)
    report = IssueReport.load(scores)
    assert report.method == "auto" and len(report.segments) > 0
    assert cleaned.n_frames == demos.n_frames - report.summary["frames_removed"]
    assert any(p.get("step") == "keep_frames" for p in cleaned.provenance)
    np.testing.assert_array_equal(load(path).actions, demos.actions)  # input untouched


def test_clean_auto_refuses_a_budget_without_an_expert(data, tmp_path, capsys):
    path, _ = data
    assert run(["clean", path, "-o", tmp_path / "x.npz", "--auto", "--budget", "0.1"]) == 2
    assert "--corrections" in capsys.readouterr().err
    assert run(["clean", path, "-o", tmp_path / "y.npz", "--auto", "--budget", "lots"]) == 2
    assert "--budget" in capsys.readouterr().err
    assert run(["clean", path, "-o", tmp_path / "z.npz", "--jitter", "--budget", "0.1"]) == 2
    assert "--auto" in capsys.readouterr().err
