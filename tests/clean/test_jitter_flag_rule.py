"""The response detector's flag rule decides first whether there is jitter at all: data without
a jitter component (the simulators' jitter-free operators, data already low-passed) flag
nothing, jittery operators keep the mixture's flags; and ``--jitter-flag-rule`` on the CLI."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from demosift.clean.jitter import JitterCorrection
from demosift.clean.jitter_targeted import FLAG_RULES, TargetedJitterCorrection, remnant_test
from demosift.data.labels import MISTAKE_JITTER
from demosift.sim.operators import ERROR_MODES, OPERATOR_PROFILES, simulate_demonstrations

DEV_SEED = 100  # the part-extraction dev seed (never a report seed)


def _jitter_free(profile, modes=ERROR_MODES, neuromotor_lag=1e-6):
    """The profile with its steering made ideal (no delay, lag, remnant or dead zone) and no
    error modes: the operator demonstrates the expert's own controls, no frame labelled."""
    return dataclasses.replace(
        profile,
        name="jitter-free",
        gain=1.0,
        delay=0.0,
        neuromotor_lag=neuromotor_lag,
        observation_noise=0.0,
        motor_noise=0.0,
        dead_zone=0.0,
        **{f"p_{mode}": 0.0 for mode in modes},
    )


@pytest.fixture(scope="module")
def jitter_free():
    return simulate_demonstrations(
        1, 20, seed=DEV_SEED, obs_mode="state", profiles=[_jitter_free(OPERATOR_PROFILES[3])]
    )


@pytest.fixture(scope="module")
def jittery():
    # op3: slow reactions, 18% of its frames jitter on the dev seed
    return simulate_demonstrations(
        1, 20, seed=DEV_SEED, obs_mode="state", profiles=[OPERATOR_PROFILES[3]]
    )


def _flags(demos, **params):
    report = TargetedJitterCorrection(check=False, **params).score(demos)
    return report, np.asarray(report.arrays["above_threshold"], dtype=bool)


def test_a_jitter_free_operator_flags_almost_nothing(jitter_free):
    assert not np.any(np.asarray(jitter_free.annotations["mistake"]) == MISTAKE_JITTER)
    report, flagged = _flags(jitter_free)
    assert report.info["flag_rule"] == "mixture"
    assert flagged.mean() < 0.02 and report.is_issue.mean() < 0.02
    remnant = report.info["null"]["remnant"]
    assert not remnant["remnant"] and remnant["steady_roughness"] < remnant["steady_cut"]
    # the mixture alone splits the task's own switches off as if they were jitter
    _, split = _flags(jitter_free, flag_rule="split")
    assert split.mean() > 0.1


def test_a_jittery_operator_keeps_the_mixture_flags(jittery):
    jitter = np.asarray(jittery.annotations["mistake"]) == MISTAKE_JITTER
    assert jitter.mean() > 0.1
    report, flagged = _flags(jittery)
    _, split = _flags(jittery, flag_rule="split")
    assert report.info["null"]["remnant"]["remnant"]
    recall = (flagged & jitter).sum() / jitter.sum()
    recall_split = (split & jitter).sum() / jitter.sum()
    assert recall > 0.5 and recall >= 0.95 * recall_split
    assert (flagged & jitter).sum() / flagged.sum() > 0.5  # precision


def test_data_already_low_passed_flag_nothing(jittery):
    # the paper's filter removes the remnant: what the split flags there is the task's switches
    smooth = JitterCorrection(cutoff_hz=0.2).clean(jittery).demos
    _, flagged = _flags(smooth)
    _, split = _flags(smooth, flag_rule="split")
    assert flagged.mean() < 0.02 and split.mean() > 0.2


def test_remnant_test_tells_smooth_noisy_and_bursting_controls_apart():
    rng = np.random.default_rng(0)
    t = np.arange(200)
    smooth = np.c_[np.sin(2 * np.pi * t / 50), np.cos(2 * np.pi * t / 70)]
    ends = [100, 200]
    none = np.zeros(200, dtype=bool)
    assert not remnant_test(smooth, ends, np.ones(2), none)["remnant"]
    # white noise on the control: about sqrt(3); a little of it on the trend is a remnant too
    noise = rng.standard_normal(smooth.shape)
    test = remnant_test(smooth + 0.5 * noise, ends, np.ones(2), none)
    assert test["remnant"] and test["steady_roughness"] == pytest.approx(np.sqrt(3), rel=0.15)
    assert remnant_test(smooth + 0.05 * noise, ends, np.ones(2), none)["remnant"]
    burst = smooth.copy()
    upper = np.zeros(200, dtype=bool)
    upper[120:130] = True
    burst[upper] += 0.3 * np.where(np.arange(10) % 2 == 0, 1.0, -1.0)[:, None]
    test = remnant_test(burst, ends, np.ones(2), upper)
    assert test["steady_roughness"] < test["steady_cut"]
    assert test["upper_roughness"] > test["upper_cut"] and test["remnant"]
    # the same frames moving one way (a deliberate switch) do not oscillate
    ramp = smooth.copy()
    ramp[upper] += np.linspace(0, 0.3, 10)[:, None]
    assert not remnant_test(ramp, ends, np.ones(2), upper)["remnant"]


def _run(args):
    from demosift.cli import main

    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    return exc.value.code


def test_cli_jitter_flag_rule(tmp_path, capsys, monkeypatch, jitter_free):
    monkeypatch.setenv("COLUMNS", "200")  # --help's option names are not cut off
    path = jitter_free.save(tmp_path / "free.npz")
    args = ["clean", path, "-o", tmp_path / "o.npz", "--jitter-targeted", "--overwrite"]
    assert _run(args) == 0
    out = capsys.readouterr().out
    assert "jitter component" in out and "nothing flagged" in out
    assert "0 segments, 0 frames" in out
    assert _run([*args, "--jitter-flag-rule", "split"]) == 0
    out = capsys.readouterr().out
    assert "split rule" in out and "0 segments, 0 frames" not in out
    assert _run([*args, "--jitter-flag-rule", "null"]) == 0
    assert "null rule" in capsys.readouterr().out
    assert _run([*args, "--jitter-flag-rule", "mixtur"]) == 2
    err = capsys.readouterr().err.strip()
    first = err.splitlines()[0]  # one error line (the CLI's --debug hint may follow)
    assert first.startswith("error: --jitter-flag-rule")
    assert "did you mean 'mixture'" in first.lower()
    assert "Traceback" not in err
    assert _run(["clean", "--help"]) == 0
    help_text = " ".join(capsys.readouterr().out.split())
    assert "--jitter-flag-rule" in help_text
    for rule in ("auto", *FLAG_RULES):
        assert rule in help_text


@pytest.mark.slow
def test_fetch_push_jitter_free_and_jittery_operators():
    # FetchPush at 25 Hz: the expert's controls change smoothly on every frame, and most of a
    # jittery operator's frames are jitter (what the mixture was made for); 24 s, loaded machine
    from demosift.sim.fetch_push_operators import ERROR_MODES as PUSH_MODES
    from demosift.sim.fetch_push_operators import (
        PUSH_OPERATOR_PROFILES,
        simulate_push_demonstrations,
    )

    op2 = PUSH_OPERATOR_PROFILES[2]
    free = _jitter_free(op2, PUSH_MODES, neuromotor_lag=1e-4)
    smooth = simulate_push_demonstrations(1, 4, seed=0, profiles=[free])
    _, flagged = _flags(smooth)
    _, split = _flags(smooth, flag_rule="split")
    assert flagged.mean() < 0.02 and split.mean() > 0.1
    jittery = simulate_push_demonstrations(1, 4, seed=0, profiles=[op2])
    jitter = np.asarray(jittery.annotations["mistake"]) == MISTAKE_JITTER
    assert jitter.mean() > 0.3
    _, flagged = _flags(jittery)
    _, split = _flags(jittery, flag_rule="split")
    assert (flagged & jitter).sum() >= 0.95 * (split & jitter).sum() > 0.3 * jitter.sum()


def test_remnant_test_sees_through_controls_held_for_several_frames():
    # teleop logged faster than the device updates: every control held (zero-order hold) for
    # `hold` frames. The test reads the sequence of updates, so a held smooth trend stays
    # smooth and held noise stays noisy, whatever the hold
    rng = np.random.default_rng(0)
    t = np.arange(800)
    smooth = np.c_[np.sin(2 * np.pi * t / 200), np.cos(2 * np.pi * t / 280)]
    noisy = smooth + 0.5 * rng.standard_normal(smooth.shape)
    ends = [384, 800]  # a whole number of holds in the first episode
    none = np.zeros(800, dtype=bool)
    for hold in (2, 3, 4):
        held = np.arange(800) // hold * hold  # each frame repeats its block's first control
        quiet = remnant_test(smooth[held], ends, np.ones(2), none)
        assert not quiet["remnant"] and quiet["steady_roughness"] < quiet["steady_cut"], hold
        loud = remnant_test(noisy[held], ends, np.ones(2), none)
        assert loud["remnant"], (hold, loud)
        assert loud["steady_roughness"] == pytest.approx(np.sqrt(3), rel=0.15), hold
        assert loud["held_frames"] == 800 - len(np.unique(held))
    # controls that never change: no evidence either way, said so, not a 0 / 0
    still = remnant_test(np.ones((800, 2)), ends, np.ones(2), none)
    assert not still["remnant"] and still["evidence"] == "none"
    assert np.isnan(still["steady_roughness"]) and still["held_frames"] == 798
