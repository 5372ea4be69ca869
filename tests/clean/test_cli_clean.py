"""`demosift clean` / `demosift score` end to end on small files."""

import numpy as np
import pytest

from demosift.data import load
from demosift.data.synthetic import make_demos


@pytest.fixture
def data(tmp_path):
    demos = make_demos(6, 30, jitter_std=0.2, seed=0)
    return demos.save(tmp_path / "demos.npz"), demos


def test_clean_jitter_round_trip(data, tmp_path, capsys, run_cli):
    path, demos = data
    out = tmp_path / "clean.npz"
    code = run_cli(["clean", path, "-o", out, "--jitter", "--plots", tmp_path / "plots"])
    assert code == 0
    assert "jitter correction" in capsys.readouterr().out
    cleaned = load(out)
    np.testing.assert_array_equal(cleaned.annotations["original_actions"], demos.actions)
    assert not np.array_equal(cleaned.actions, demos.actions)
    assert cleaned.provenance[-1]["step"] == "jitter_correction"
    assert (tmp_path / "plots" / "fig5_jitter.png").stat().st_size > 1000
    np.testing.assert_array_equal(load(path).actions, demos.actions)  # input untouched


def test_clean_to_hdf5_with_options(data, tmp_path, run_cli):
    path, demos = data
    out = tmp_path / "clean.h5"
    assert run_cli(["clean", path, "-o", out, "--jitter", "--causal", "--cutoff-hz", "0.3"]) == 0
    cleaned = load(out)
    step = cleaned.provenance[-1]
    assert step["zero_phase"] is False and step["cutoff_hz"] == 0.3
    assert cleaned.n_frames == demos.n_frames


def test_clean_refuses_bad_requests(data, tmp_path, capsys, run_cli):
    path, _ = data
    assert run_cli(["clean", path, "-o", tmp_path / "a.npz"]) == 2
    assert "nothing to do" in capsys.readouterr().err
    assert run_cli(["clean", path, "-o", path, "--jitter"]) == 2
    assert "never modifies its input" in capsys.readouterr().err
    (tmp_path / "exists.npz").write_bytes(b"")
    assert run_cli(["clean", path, "-o", tmp_path / "exists.npz", "--jitter"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert run_cli(["clean", path, "-o", tmp_path / "b.npz", "--jitter", "--exclude", "u9"]) == 2
    assert "u9" in capsys.readouterr().err
    assert run_cli(["clean", path, "-o", tmp_path / "c.npz", "--lcc"]) == 2
    assert "--corrections" in capsys.readouterr().err
    code = run_cli(
        [
            "clean",
            path,
            "-o",
            tmp_path / "d.npz",
            "--lcc",
            "--treatment",
            "robot",
            "--threshold",
            "q1.5",
        ]
    )
    assert code == 2
    assert "quantile must lie strictly between 0 and 1" in capsys.readouterr().err
    code = run_cli(["clean", path, "-o", tmp_path / "e.npz", "--lcc", "--treatment", "robot",
                "--threshold", "kne"])  # fmt: skip
    assert code == 2
    assert "--threshold" in capsys.readouterr().err


def test_clean_applies_a_reviewers_corrections_from_a_scores_file(tmp_path, run_cli):
    from demosift.clean import LowConfidenceCorrection
    from demosift.clean.corrections import Correction, Corrections, dataset_info, write_json

    demos = make_demos(6, 20, seed=1)
    data = demos.save(tmp_path / "d.npz")
    demos = load(data)
    preds = demos.actions.astype(np.float64).copy()
    bad = [5, 6, 47]  # episode 0 frames 5, 6; episode 2 frame 7
    preds[bad] = -preds[bad]
    report = LowConfidenceCorrection().report_from_predictions(
        demos, preds, np.zeros(demos.n_frames, int)
    )
    assert np.flatnonzero(report.is_issue).tolist() == bad
    scores = report.save(tmp_path / "scores.h5")
    items = [Correction(0, 5, "correct", (0.1, 0.2)), Correction(2, 7, "remove")]
    corrections = write_json(Corrections(items, dataset_info(demos)), tmp_path / "c.json")
    out = tmp_path / "out.npz"
    args = ["clean", data, "-o", out, "--lcc", "--scores", scores, "--corrections", corrections]
    assert run_cli(args) == 0
    cleaned = load(out)
    assert cleaned.n_frames == demos.n_frames - 1
    np.testing.assert_allclose(cleaned.actions[5], [0.1, 0.2])
    np.testing.assert_array_equal(cleaned.actions[6], demos.actions[6])  # unreviewed: kept
    keep = np.setdiff1d(np.arange(demos.n_frames), [5, 47])
    np.testing.assert_array_equal(np.delete(cleaned.actions, 5, axis=0), demos.actions[keep])
    assert run_cli(["clean", data, "-o", tmp_path / "o2.npz", "--lcc", "--oracle"]) == 2


def test_reviewed_scores_keep_their_flags_and_unapplied_corrections_warn(tmp_path, capsys, run_cli):
    """A scores file's own threshold is reused when no rule is given; corrections on frames
    this run does not flag are reported, not silently dropped."""
    from demosift.clean import corrections as C
    from demosift.clean.base import IssueReport

    demos = make_demos(12, 30, outlier_fraction=0.1, seed=1)
    path = demos.save(tmp_path / "demos.npz")
    scores = tmp_path / "scores.h5"
    args = ["score", path, "-o", scores, "--folds", "3", "--iterations", "40", "--threshold=q0.9"]
    assert run_cli(args) == 0
    report = IssueReport.load(scores)
    flagged = np.flatnonzero(report.is_issue)
    unflagged = np.flatnonzero(~report.is_issue & np.isfinite(report.scores))
    ep, fr = demos.locate(np.array([flagged[0], unflagged[0]]))
    store = tmp_path / "c.sqlite"
    with C.CorrectionsStore(store, C.dataset_info(demos)) as db:
        db.record(C.Correction(int(ep[0]), int(fr[0]), "correct", (0.5, -0.5)))
        db.record(C.Correction(int(ep[1]), int(fr[1]), "correct", (0.25, 0.25)))
    out = tmp_path / "clean.npz"
    capsys.readouterr()
    code = run_cli(
        [
            "clean",
            path,
            "-o",
            out,
            "--lcc",
            "--treatment",
            "expert",
            "--scores",
            scores,
            "--corrections",
            store,
        ]
    )
    assert code == 0
    printed = capsys.readouterr()
    assert "1 correction(s) name frames this run did not flag" in printed.err
    assert "decisions" in printed.out and "np.str_" not in printed.out  # words, not reprs
    cleaned = load(out)
    np.testing.assert_allclose(cleaned.actions[flagged[0]], [0.5, -0.5])
    np.testing.assert_array_equal(cleaned.actions[unflagged[0]], demos.actions[unflagged[0]])
    np.testing.assert_array_equal(cleaned.annotations["low_confidence"], report.is_issue)


def mixed_demos():
    """12 episodes; the last 3 react the opposite way to the same sensing (CBF drops them)."""
    from demosift import Demonstrations

    rng = np.random.default_rng(0)
    states, actions = [], []
    for i in range(12):
        t = np.arange(rng.integers(60, 90))
        u = np.sin(rng.uniform(0.3, 0.6) * t + rng.uniform(0, 2 * np.pi))
        v = np.sin(rng.uniform(0.3, 0.6) * t + rng.uniform(0, 2 * np.pi))
        a = np.c_[np.tanh(1.5 * u), 0.5 * np.tanh(1.5 * u)] * (-1 if i >= 9 else 1)
        states.append(np.c_[u, 0.8 * u + 0.2 * v, v])
        actions.append(a + rng.normal(0, 0.02, a.shape))
    return Demonstrations(
        np.concatenate(actions),
        np.cumsum([len(a) for a in actions]),
        observations={"state": np.concatenate(states).astype(np.float32)},
    )


def test_clean_cbf_drops_or_marks_incoherent_episodes(tmp_path, capsys, run_cli):
    """Episodes that react the opposite way to the same sensing are dropped (or marked)."""
    demos = mixed_demos()
    path = demos.save(tmp_path / "mixed.npz")
    out = tmp_path / "coherent.npz"
    assert run_cli(["clean", path, "-o", out, "--cbf"]) == 0
    assert "3 of 12 episodes dropped" in capsys.readouterr().out
    kept = load(out)
    assert kept.n_episodes == 9
    np.testing.assert_array_equal(kept.actions, demos.actions[: demos.episode_ends[8]])
    assert kept.provenance[-1]["step"] == "coherence_filter"
    marked = tmp_path / "marked.npz"
    assert run_cli(["clean", path, "-o", marked, "--cbf", "--cbf-mark"]) == 0
    m = load(marked)
    assert m.n_episodes == 12
    np.testing.assert_array_equal(m.filter_keys["coherent"], np.arange(9))
    assert run_cli(["clean", path, "-o", tmp_path / "x.npz", "--cbf-mark"]) == 2


FAST_LCC = ["--folds", "3", "--iterations", "30", "--group-by", "none", "--policy", "mlp"]


def test_scores_of_the_input_are_treated_after_cbf_dropped_episodes(tmp_path, run_cli):
    """`clean --cbf --lcc --scores S`: the scores of the input file are joined on frame ids."""
    from demosift.clean.base import IssueReport

    demos = mixed_demos()
    path = demos.save(tmp_path / "mixed.npz")
    scores = tmp_path / "scores.h5"
    assert run_cli(["score", path, "-o", scores, *FAST_LCC, "--threshold", "q0.6"]) == 0
    report = IssueReport.load(scores)
    np.testing.assert_array_equal(report.ids, load(path).frame_ids)
    out = tmp_path / "out.npz"
    args = ["clean", path, "-o", out, "--cbf", "--lcc", "--scores", scores, "--treatment", "remove"]
    assert run_cli(args) == 0
    cleaned = load(out)
    kept_frames = demos.episode_ends[8]  # CBF keeps the first 9 episodes
    flagged_kept = report.is_issue[:kept_frames]
    assert 0 < flagged_kept.sum() < report.n_issues  # flags in kept and in dropped episodes
    assert cleaned.n_frames == kept_frames - flagged_kept.sum()
    np.testing.assert_array_equal(cleaned.frame_ids, demos.frame_ids[:kept_frames][~flagged_kept])
    np.testing.assert_array_equal(cleaned.actions, demos.actions[:kept_frames][~flagged_kept])
    # scores of another dataset are still refused
    other = make_demos(12, 30, seed=3).save(tmp_path / "other.npz")
    assert run_cli(["clean", other, "-o", tmp_path / "o.npz", "--lcc", "--scores", scores,
                "--treatment", "remove"]) == 2  # fmt: skip


def test_saved_scores_after_cbf_name_the_input_and_open_in_review(tmp_path, run_cli):
    """`clean --cbf --lcc --save-scores S`: S covers the input file's frames and fingerprint."""
    from demosift.clean.base import IssueReport
    from demosift.clean.corrections import dataset_fingerprint
    from demosift.review.session import ReviewSession

    demos = mixed_demos()
    path = demos.save(tmp_path / "mixed.npz")
    saved = tmp_path / "saved.h5"
    args = ["clean", path, "-o", tmp_path / "out.npz", "--cbf", "--lcc", "--treatment", "robot",
            *FAST_LCC, "--save-scores", saved]  # fmt: skip
    assert run_cli(args) == 0
    report = IssueReport.load(saved)
    source = load(path)
    assert len(report.scores) == source.n_frames
    np.testing.assert_array_equal(report.ids, source.frame_ids)
    assert report.info["dataset_fingerprint"] == dataset_fingerprint(source)
    assert report.info["dataset_path"] == str(path.resolve())
    dropped = slice(int(demos.episode_ends[8]), None)
    assert np.isnan(report.scores[dropped]).all() and not report.is_issue[dropped].any()
    assert np.isfinite(report.scores[: demos.episode_ends[8]]).any()
    session = ReviewSession.open(saved, corrections=tmp_path / "c.sqlite")
    assert session is not None
    # the saved scores treat the input again, CBF or not
    out = tmp_path / "again.npz"
    assert run_cli(["clean", path, "-o", out, "--cbf", "--lcc", "--scores", saved,
                "--treatment", "remove"]) == 0  # fmt: skip
    assert load(out).n_frames == demos.episode_ends[8] - report.is_issue.sum()


def test_cli_messages_name_cli_options(tmp_path, capsys, run_cli):
    """A library error reaches the CLI user in the CLI's words (issue 14: --folds, not n_folds)."""
    demos = make_demos(10, 20, seed=0)  # one operator group with 10 episodes < 11 + 1 folds
    demos = demos.with_meta(episode_meta=[{**m, "operator": "ann"} for m in demos.episode_meta])
    path = demos.save(tmp_path / "few.npz")
    assert run_cli(["score", path, "-o", tmp_path / "s.h5"]) == 2
    err = capsys.readouterr().err
    assert "--folds" in err and "--group-by none" in err
    assert "n_folds" not in err and "group_by" not in err


def test_dataset_warnings_print_as_one_warning_line(tmp_path, capsys, run_cli):
    from demosift import Demonstrations
    from demosift.data import DatasetWarning

    actions = np.zeros((40, 1), np.float32)
    actions[4] = 5
    with pytest.warns(DatasetWarning):
        demos = Demonstrations(actions, [20, 40], action_low=[-1], action_high=[1], control_hz=10)
    path = demos.save(tmp_path / "oob.npz")
    assert run_cli(["clean", path, "-o", tmp_path / "out.npz", "--jitter"]) == 0
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "outside the declared bounds" in line]
    assert lines and all(line.startswith("warning: ") for line in lines)
    assert "warnings.warn" not in err and "DatasetWarning" not in err


def test_plots_name_each_methods_figure(tmp_path, run_cli):
    """`--cbf --jitter --plots`: the coherence figure is not saved as fig5_jitter.png."""
    import os

    path = mixed_demos().with_meta(control_hz=10.0).save(tmp_path / "mixed.npz")
    plots = tmp_path / "plots"
    assert run_cli(["clean", path, "-o", tmp_path / "out.npz", "--cbf", "--plots", plots]) == 0
    assert sorted(os.listdir(plots)) == ["cbf_coherence.png"]
    args = ["clean", path, "-o", tmp_path / "o2.npz", "--cbf", "--jitter", "--plots", plots]
    assert run_cli([*args, "--overwrite"]) == 0
    assert sorted(os.listdir(plots)) == ["cbf_coherence.png", "fig5_jitter.png"]
