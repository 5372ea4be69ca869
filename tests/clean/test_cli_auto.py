"""`demosift clean --auto` and the every-frame defaults of `score` / `clean` on small files."""

import re

import numpy as np
import pytest

from demosift.clean.base import IssueReport
from demosift.data import load
from demosift.data.synthetic import make_demos

FAST = ["--folds", "3", "--iterations", "40", "--group-by", "none"]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    demos = make_demos(12, 30, outlier_fraction=0.1, seed=1)
    return demos.save(tmp_path_factory.mktemp("d") / "demos.npz"), demos


def test_score_scores_every_frame_by_default_and_can_hold_out_a_fold(
    data, tmp_path, capsys, run_cli
):
    path, demos = data
    assert run_cli(["score", path, "-o", tmp_path / "all.h5", *FAST]) == 0
    printed = capsys.readouterr().out
    every = IssueReport.load(tmp_path / "all.h5")
    assert np.isfinite(every.scores).all()
    assert f"{demos.n_frames} of {demos.n_frames}" in printed and "frames flagged" in printed
    assert every.info["threshold_rule"] == "null"
    assert 0 < every.summary["flagged_share"] < 0.5
    assert len(every.segments) == every.summary["segments"] > 0  # the review app shows them
    assert (every.arrays["segment"] >= 0).sum() == every.summary["frames_in_segments"]
    assert run_cli(["score", path, "-o", tmp_path / "held.h5", *FAST, "--holdout-test-fold"]) == 0
    held = IssueReport.load(tmp_path / "held.h5")
    assert np.isnan(held.scores).any() and held.info["holdout_test_fold"] is True


def test_clean_auto_removes_segments_and_says_what_it_did(data, tmp_path, capsys, run_cli):
    path, demos = data
    out = tmp_path / "auto.npz"
    scores = tmp_path / "auto_scores.h5"
    figures = tmp_path / "figures"
    args = ["clean", path, "-o", out, "--auto", *FAST, "--save-scores", scores, "--plots", figures]
    assert run_cli(args) == 0
    assert (figures / "fig4_cv_error.png").stat().st_size > 1000  # round 1's scores
    printed = capsys.readouterr().out
    assert "auto clean" in printed and f"{demos.n_frames} of {demos.n_frames}" in printed
    cleaned = load(out)
    report = IssueReport.load(scores)
    # one decision, one count: no round's own low-confidence table beside auto's
    assert "low-confidence scores" not in printed and printed.count("frames flagged") == 1
    shown = re.search(r"frames flagged, all rounds\W+(\d+) \(", printed)
    assert shown and int(shown[1]) == report.summary["frames_flagged"]
    assert report.method == "auto" and len(report.segments) > 0
    assert cleaned.n_frames == demos.n_frames - report.summary["frames_removed"]
    assert any(p.get("step") == "keep_frames" for p in cleaned.provenance)
    np.testing.assert_array_equal(load(path).actions, demos.actions)  # input untouched


def test_clean_auto_refuses_a_budget_without_an_expert(data, tmp_path, capsys, run_cli):
    path, _ = data
    assert run_cli(["clean", path, "-o", tmp_path / "x.npz", "--auto", "--budget", "0.1"]) == 2
    assert "--corrections" in capsys.readouterr().err
    assert run_cli(["clean", path, "-o", tmp_path / "y.npz", "--auto", "--budget", "lots"]) == 2
    assert "--budget" in capsys.readouterr().err
    assert run_cli(["clean", path, "-o", tmp_path / "z.npz", "--jitter", "--budget", "0.1"]) == 2
    assert "--auto" in capsys.readouterr().err


def test_clean_auto_novel_episodes_drops_demonstrations_that_went_elsewhere(
    tmp_path, capsys, run_cli
):
    from demosift.data.demonstrations import Demonstrations

    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 25)
    states, actions, planted = [], [], {3, 10}
    for i in range(16):
        path = np.stack([t, t**2, np.zeros_like(t), np.sin(3 * t)], axis=1)
        if i in planted:  # this demonstration heads for another goal throughout
            path[:, 2] = 1.5 * (t + 0.3) * (-1) ** i
        states.append(path + rng.normal(0, 0.05, path.shape))
        actions.append(np.tanh(np.diff(path[:, :2], axis=0, append=path[-1:, :2]) * 20))
    demos = Demonstrations(
        actions=np.concatenate(actions).astype(np.float32),
        episode_ends=np.cumsum([25] * 16),
        observations={"state": np.concatenate(states).astype(np.float32)},
        episode_meta=[{"operator": f"op{i % 4}"} for i in range(16)],
    )
    path = demos.save(tmp_path / "paths.npz")
    args = ["clean", path, "--auto", "--folds", "3", "--iterations", "40", "--rounds", "1"]
    assert run_cli([*args, "-o", tmp_path / "plain.npz", "--save-scores", tmp_path / "p.h5"]) == 0
    novel_args = ["-o", tmp_path / "novel.npz", "--save-scores", tmp_path / "n.h5"]
    assert run_cli([*args, *novel_args, "--novel-episodes"]) == 0
    capsys.readouterr()
    plain, novel = load(tmp_path / "plain.npz"), load(tmp_path / "novel.npz")
    kept_sources = {int(i) // 25 for i in novel.frame_ids}
    assert planted.isdisjoint(kept_sources)  # both planted demonstrations are gone
    assert len(kept_sources) == 16 - len(planted)  # and nothing else was dropped whole
    reports = {name: IssueReport.load(tmp_path / f"{name}.h5") for name in ("p", "n")}
    assert reports["n"].info["novel_episodes"] and not reports["p"].info["novel_episodes"]
    assert reports["n"].info["rounds"][0]["episodes_dropped"] == len(planted)
    assert novel.n_frames <= plain.n_frames
