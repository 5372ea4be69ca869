"""Targeted jitter repair: finds what lies above the task's band, repairs only that, keeps
deliberate switches sharp, and refuses a repair that makes held-out frames worse."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import roc_auc_score

from demosift.clean.jitter import JitterCorrection
from demosift.clean.jitter_targeted import (
    SEGMENT_DTYPE,
    TargetedJitterCorrection,
    null_threshold,
    task_band,
)
from demosift.data.demonstrations import Demonstrations
from demosift.errors import DatasetError

FS = 10.0


def _switching_task(n_episodes=40, length=100, seed=0):
    """A slow task with one sharp deliberate switch at frame 50; every other episode carries a
    burst of 8 jittery frames (a 5 Hz alternation plus noise) somewhere else."""
    rng = np.random.default_rng(seed)
    actions, labels, states = [], [], []
    t = np.arange(length)
    for e in range(n_episodes):
        u = np.where(t < 50, 0.8, -0.8)[:, None] * np.array([1.0, 0.5])
        u = u + 0.2 * np.sin(2 * np.pi * 0.05 * t + rng.uniform(0, 6))[:, None]
        jitter = np.zeros(length, bool)
        if e % 2 == 0:
            start = int(rng.choice(np.r_[5:38, 58:85]))
            jitter[start : start + 8] = True
            alternation = np.where(np.arange(8) % 2 == 0, 1.0, -1.0)[:, None]
            u[jitter] += 0.5 * alternation * np.array([1.0, -1.0])
            u[jitter] += 0.3 * rng.standard_normal((8, 2))
        actions.append(u)
        labels.append(jitter)
        states.append(np.c_[t / length, np.full(length, e % 3)])
    demos = Demonstrations(
        np.concatenate(actions).astype(np.float32),
        np.cumsum([length] * n_episodes),
        observations={"state": np.concatenate(states).astype(np.float32)},
        control_hz=FS,
        action_low=[-2, -2],
        action_high=[2, 2],
    )
    return demos, np.concatenate(labels)


def test_detects_the_bursts_and_reports_contract_segments():
    demos, jitter = _switching_task()
    report = TargetedJitterCorrection(check=False).score(demos)
    assert report.method == "jitter_targeted" and report.level == "frame"
    assert roc_auc_score(jitter, report.scores) > 0.9
    assert report.is_issue[jitter].mean() > 0.8  # recall of the bursts
    band = report.info["task_band_hz"]
    assert 0 < band < FS / 2
    segs = report.segments
    assert segs.dtype == SEGMENT_DTYPE and len(segs) > 0
    assert np.all(np.diff(segs["score"]) <= 0)  # sorted by score, descending
    starts = demos.episode_ends - demos.episode_lengths
    assert np.all(starts[segs["episode"]] <= segs["start"])
    assert np.all(segs["stop"] <= demos.episode_ends[segs["episode"]])
    seg_of = report.arrays["segment"]
    for k, s in enumerate(segs):
        assert np.all(seg_of[s["start"] : s["stop"]] == k)
    assert np.array_equal(seg_of >= 0, report.is_issue)


def test_repairs_only_segments_and_keeps_the_switch_sharp():
    demos, jitter = _switching_task()
    result = TargetedJitterCorrection(check=False).clean(demos)
    report = result.report
    old = np.asarray(demos.actions)
    new = np.asarray(result.demos.actions)
    outside = ~report.is_issue
    assert np.array_equal(new[outside], old[outside])  # bit for bit
    assert np.abs(new[jitter] - old[jitter]).max() > 0.2  # the bursts were filtered
    # the jitter's alternation is gone: the repaired bursts are far smoother than before
    before = np.abs(np.diff(old, axis=0))[jitter[1:] & jitter[:-1]].mean()
    after = np.abs(np.diff(new, axis=0))[jitter[1:] & jitter[:-1]].mean()
    assert after < 0.5 * before
    # the deliberate switch at frame 50: found, and no smearing across it (unlike the paper's
    # global filter, which spreads it over several frames)
    starts = demos.episode_ends - demos.episode_lengths
    assert report.arrays["switch"][starts + 50].all()
    glob = np.asarray(JitterCorrection(cutoff_hz=0.5).clean(demos).demos.actions)
    odd = starts[1::2]  # episodes without a burst
    for rows in (odd + 49, odd + 50):
        assert np.abs(new[rows] - old[rows]).max() < 0.1
        assert np.abs(glob[rows] - old[rows]).max() > 0.3
    assert result.demos.provenance[-1]["step"] == "jitter_targeted"
    assert "original_actions" in result.demos.annotations


def _informative_oscillation(seed=0):
    """Fast episodes whose high-frequency actions follow the state (a = 0.8 s), beside slow
    episodes with the same mapping: 'repairing' the fast ones teaches the wrong mapping."""
    rng = np.random.default_rng(seed)
    actions, states = [], []
    t = np.arange(100)
    for e in range(30):
        f = 2.5 if e % 3 == 0 else 0.1
        s = np.sin(2 * np.pi * f * t / FS + rng.uniform(0, 6))
        actions.append(np.c_[0.8 * s, 0.4 * s])
        states.append(s[:, None])
    return Demonstrations(
        np.concatenate(actions).astype(np.float32),
        np.cumsum([100] * 30),
        observations={"state": np.concatenate(states).astype(np.float32)},
        control_hz=FS,
    )


def test_refuses_a_harmful_repair_unless_forced():
    demos = _informative_oscillation()
    result = TargetedJitterCorrection().clean(demos)
    check = result.report.info["check"]
    assert check["verdict"] == "harmful" and check["refused"]
    assert check["error_with"] > check["error_without"]
    assert result.report.summary["repair_refused"]
    assert result.demos is demos  # nothing changed, nothing new written
    forced = TargetedJitterCorrection(force=True).clean(demos)
    assert forced.report.info["check"]["forced"]
    assert not np.array_equal(np.asarray(forced.demos.actions), np.asarray(demos.actions))


def test_a_helpful_repair_passes_the_check():
    demos, _ = _switching_task()
    result = TargetedJitterCorrection().clean(demos)
    check = result.report.info["check"]
    assert check["verdict"] in ("helps", "neutral") and not check["refused"]
    assert check["test"].startswith("one-sided paired t-test")
    assert result.demos is not demos


def _noisy_mapping(seed):
    """u = sin(3 x) + noise; half the episodes' frames 'touched'. A neutral repair redraws
    the touched frames' noise from the same distribution: no better and no worse."""
    rng = np.random.default_rng(seed)
    n_ep, length = 30, 40
    x = rng.uniform(-1, 1, (n_ep * length, 1))
    clean = np.c_[np.sin(3 * x[:, 0]), np.cos(2 * x[:, 0])]
    actions = clean + 0.3 * rng.standard_normal(clean.shape)
    touched = rng.random(len(x)) < 0.2
    neutral = actions.copy()
    neutral[touched] = clean[touched] + 0.3 * rng.standard_normal((touched.sum(), 2))
    harmful = actions.copy()
    harmful[touched] = -clean[touched]  # the wrong mapping
    demos = Demonstrations(
        actions.astype(np.float32),
        np.cumsum([length] * n_ep),
        observations={"state": x.astype(np.float32)},
        control_hz=FS,
    )
    return demos, neutral, harmful, touched


def test_the_check_refuses_a_neutral_repair_only_at_its_level():
    """20 datasets, each with a repair that is neutral by construction: the one-sided test at
    alpha 0.05 refuses few (P(>= 5 of 20) < 0.3% when calibrated), where refusing at any
    positive mean difference refuses about half; a harmful repair is refused every time."""
    from demosift.clean.jitter_targeted import heldout_check

    refused = positive = harmful_refused = 0
    for seed in range(20):
        demos, neutral, harmful, touched = _noisy_mapping(seed)
        scale = np.ones(2)
        check = heldout_check(demos, neutral, touched, scale, seed=seed)
        refused += check["verdict"] == "harmful"
        positive += check["mean_episode_difference"] > 0
        assert 0 <= check["p_worse"] <= 1 and check["alpha"] == 0.05
        if seed < 5:
            bad = heldout_check(demos, harmful, touched, scale, seed=seed)
            harmful_refused += bad["verdict"] == "harmful"
    assert refused <= 4
    assert positive >= 5  # the old rule (any positive mean) would have refused these
    assert harmful_refused == 5


def test_the_check_without_evidence_passes():
    from demosift.clean.jitter_targeted import heldout_check

    demos, _, _, touched = _noisy_mapping(0)
    same = np.asarray(demos.actions, dtype=np.float64)
    check = heldout_check(demos, same, touched, np.ones(2))
    assert check["mean_episode_difference"] == 0 and check["verdict"] == "neutral"
    assert check["p_worse"] == 1.0


def test_task_band_of_a_pure_tone_and_the_null_threshold():
    t = np.arange(2000)
    x = np.sin(2 * np.pi * 0.5 * t / FS)[:, None]
    band, _, _ = task_band(x, [500, 1000, 1500, 2000], FS, band_quantile=0.5)
    assert abs(band - 0.5) < 0.1
    rng = np.random.default_rng(0)
    null = rng.gamma(2.0, 1.0, 5000)
    scores = np.r_[null, rng.gamma(2.0, 1.0, 500) + 30.0]
    fit = null_threshold(scores, p=0.01)
    assert abs(fit["shape"] - 2.0) < 0.5  # the upper tail did not move the fit
    assert (null > fit["threshold"]).mean() < 0.03


def test_a_dataset_without_a_control_rate_names_the_option():
    demos, _ = _switching_task(n_episodes=4)
    bare = Demonstrations(np.asarray(demos.actions), demos.episode_ends)
    with pytest.raises(DatasetError, match="--control-hz"):
        TargetedJitterCorrection().score(bare)
    assert TargetedJitterCorrection(control_hz=FS, check=False).score(bare).n_issues >= 0


def _run(args):
    from demosift.cli import main

    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    return exc.value.code


def test_cli_jitter_targeted_repairs_and_refuses(tmp_path, capsys):
    from demosift.data import load

    demos, _ = _switching_task()
    path = demos.save(tmp_path / "demos.npz")
    out = tmp_path / "clean.npz"
    assert _run(["clean", path, "-o", out, "--jitter-targeted"]) == 0
    printed = capsys.readouterr().out
    assert "targeted jitter repair" in printed and "held-out check" in printed
    cleaned = load(out)
    np.testing.assert_array_equal(cleaned.annotations["original_actions"], demos.actions)
    assert cleaned.provenance[-1]["step"] == "jitter_targeted"
    assert not np.array_equal(cleaned.actions, demos.actions)
    # a harmful repair is refused: the output carries the input's controls unchanged
    harmful = _informative_oscillation()
    path = harmful.save(tmp_path / "informative.npz")
    assert _run(["clean", path, "-o", tmp_path / "same.npz", "--jitter-targeted"]) == 0
    captured = capsys.readouterr()
    assert "REFUSED" in captured.out and "--jitter-force" in captured.err
    np.testing.assert_array_equal(load(tmp_path / "same.npz").actions, harmful.actions)
    forced = tmp_path / "forced.npz"
    assert _run(["clean", path, "-o", forced, "--jitter-targeted", "--jitter-force"]) == 0
    assert not np.array_equal(load(forced).actions, harmful.actions)
    # a dataset without a control rate: one error line naming the option
    bare = Demonstrations(np.asarray(demos.actions), demos.episode_ends)
    path = bare.save(tmp_path / "bare.npz")
    assert _run(["clean", path, "-o", tmp_path / "b.npz", "--jitter-targeted"]) != 0
    assert "--control-hz" in capsys.readouterr().err
    assert (
        _run(["clean", path, "-o", tmp_path / "b.npz", "--jitter-targeted", "--control-hz", "10"])
        == 0
    )
    assert _run(["clean", path, "-o", tmp_path / "c.npz", "--jitter", "--jitter-targeted"]) == 2


def test_cli_exclude_reaches_the_targeted_repair(tmp_path, capsys):
    from demosift.data import load

    task, _ = _switching_task(n_episodes=12)
    demos = Demonstrations(
        np.asarray(task.actions),
        task.episode_ends,
        observations={"state": np.asarray(task.observations["state"])},
        control_hz=FS,
        action_names=["arm", "gripper"],
    )
    path = demos.save(tmp_path / "demos.npz")
    out = tmp_path / "clean.npz"
    args = ["clean", path, "-o", out, "--jitter-targeted", "--jitter-force"]
    assert _run([*args, "--exclude", "gripper"]) == 0
    cleaned = load(out)
    assert not np.array_equal(cleaned.actions[:, 0], demos.actions[:, 0])  # repaired
    np.testing.assert_array_equal(cleaned.actions[:, 1], demos.actions[:, 1])  # never touched
    capsys.readouterr()
    assert _run([*args, "--exclude", "arm", "--exclude", "gripper", "--overwrite"]) == 2
    err = capsys.readouterr().err
    assert "every action dimension is excluded" in err and "Traceback" not in err


def test_cli_cbf_rule_majority(tmp_path, capsys):
    from demosift.data import load
    from demosift.experiments.remy2009 import paper_cbf_filter_params  # noqa: F401 (sim data)
    from demosift.sim.reach_grasp_operator import simulate_reach_grasp_demos

    demos = simulate_reach_grasp_demos(9, 3, seed=0)
    demos = demos.select(np.flatnonzero(demos.meta_column("behaviour") == 1))
    path = demos.save(tmp_path / "b1.npz")
    assert _run(["clean", path, "-o", tmp_path / "m.npz", "--cbf", "--cbf-rule", "majority"]) == 0
    kept = load(tmp_path / "m.npz")
    assert kept.provenance[-1]["params"]["set_rule"] == "majority"
    assert _run(["clean", path, "-o", tmp_path / "x.npz", "--cbf", "--cbf-rule", "majorty"]) == 2
    assert "majority" in capsys.readouterr().err


def _late_operator(n_episodes=30, length=60, seed=0):
    """An operator who gives each intended control one frame late (0.1 s at 10 Hz), with a
    little remnant noise: the late frames are the ones whose control is wrong."""
    rng = np.random.default_rng(seed)
    actions, late, states = [], [], []
    for _ in range(n_episodes):
        intended = np.zeros((length, 2))
        t = 0
        while t < length:  # piecewise-constant intent with switches every 4-12 frames
            hold = int(rng.integers(4, 13))
            intended[t : t + hold] = rng.uniform(-1, 1, 2)
            t += hold
        shown = np.vstack([intended[:1], intended[:-1]])  # one frame late
        shown = shown + 0.03 * rng.standard_normal(shown.shape)
        actions.append(shown)
        late.append(np.linalg.norm(shown - intended, axis=1) > 0.25)
        states.append(np.arange(length)[:, None] / length)
    demos = Demonstrations(
        np.concatenate(actions).astype(np.float32),
        np.cumsum([length] * n_episodes),
        observations={"state": np.concatenate(states).astype(np.float32)},
        control_hz=FS,
    )
    return demos, np.concatenate(late)


def test_lead_detector_finds_late_controls_the_band_score_misses():
    demos, late = _late_operator()
    lead = TargetedJitterCorrection(detector="lead", reaction_delay=0.1, check=False)
    report = lead.score(demos)
    band = TargetedJitterCorrection(detector="band", check=False).score(demos)
    assert report.info["detector"] == "lead" and report.info["reaction_delay_s"] == 0.1
    assert roc_auc_score(late, report.scores) > 0.95
    assert roc_auc_score(late, report.scores) > roc_auc_score(late, band.scores) + 0.1
    assert report.is_issue[late].mean() > 0.8
    with pytest.raises(Exception, match="band, lead"):
        TargetedJitterCorrection(detector="leed").score(demos)


def test_lead_deviation_interpolates_and_stops_at_episode_ends():
    from demosift.clean.jitter_targeted import lead_deviation

    x = np.array([[0.0], [1.0], [3.0], [10.0], [20.0]])
    ends = [3, 5]
    # lead 1.5 frames: u_hat(0) = (u1 + u2) / 2 = 2; u_hat(1) = u2 (held at the episode's end)
    score = lead_deviation(x, ends, 10.0, 0.15, [1.0])
    np.testing.assert_allclose(score, [4.0, 4.0, 0.0, 100.0, 0.0])


def test_cli_jitter_detector_lead(tmp_path, capsys):
    demos, _ = _late_operator(n_episodes=12)
    path = demos.save(tmp_path / "late.npz")
    args = ["clean", path, "-o", tmp_path / "o.npz", "--jitter-targeted"]
    assert _run([*args, "--jitter-detector", "lead", "--reaction-delay", "0.1"]) == 0
    assert "targeted jitter repair" in capsys.readouterr().out
    assert _run([*args, "--jitter-detector", "leed"]) == 2
    assert "lead" in capsys.readouterr().err


def test_the_experiments_forced_treatment_writes_what_the_checked_one_refuses():
    from demosift.experiments.chuck2017 import Chuck2017Config
    from demosift.experiments.chuck2017.treatments import TreatmentContext, get_treatment

    demos = _informative_oscillation()
    ctx = TreatmentContext(Chuck2017Config.tiny(), demos, 0, None, None)
    assert get_treatment("jitter_targeted").run(ctx) is demos  # refused: the very dataset
    forced = get_treatment("jitter_targeted_forced").run(ctx)
    assert not np.array_equal(np.asarray(forced.actions), np.asarray(demos.actions))


def test_the_forced_treatment_runs_only_when_named():
    from demosift.experiments.chuck2017 import Chuck2017Config

    assert "jitter_targeted" in Chuck2017Config.tiny().treatments
    assert "jitter_targeted_forced" not in Chuck2017Config.tiny().treatments
    named = Chuck2017Config.tiny(treatments=("baseline", "jitter_targeted_forced"))
    assert "jitter_targeted_forced" in named.all_treatments
