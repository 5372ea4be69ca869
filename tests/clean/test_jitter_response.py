"""The response detector of the targeted jitter repair: each frame against the control one
response time later (the response time read from the data), reversals ranked down, and flags
that stay sane when most frames are jittery."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import roc_auc_score

from demosift.clean.jitter_targeted import (
    TargetedJitterCorrection,
    mixture_threshold,
    null_threshold,
    response_time,
)
from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError

FS = 10.0
TOLERANCE = 0.25  # the simulators' label tolerance: a frame deviating more is a mistake


def _lagging_operator(n_episodes=30, length=80, lag=0.6, overshoot_every=2, seed=0, delay=0):
    """An operator who follows a piecewise-constant intent on the unit circle ``delay`` frames
    late and through a first-order lag (``u_t = lag u_(t-1) + (1 - lag) u*_(t-delay)``) plus a
    little noise: the frames that trail a switch by more than the tolerance are *jitter*.
    Every ``overshoot_every``-th
    episode also carries a planted *overshoot*: at one switch the operator keeps pushing the
    old way, then the opposite way (a wrong move and its undo, 4 frames each), a mistake of
    intent labelled apart (obstructive) whatever its size.

    Returns ``(demos, jitter, overshoot, deviation)``: per-frame booleans and the oracle
    deviation ``|u - u*|``.
    """
    rng = np.random.default_rng(seed)
    actions, jitter, overshoot, states, deviation = [], [], [], [], []
    for e in range(n_episodes):
        intended = np.zeros((length, 2))
        t = 0
        while t < length:
            hold = int(rng.integers(8, 16))
            angle = rng.uniform(0, 2 * np.pi)
            intended[t : t + hold] = [np.cos(angle), np.sin(angle)]
            t += hold
        wrong = np.zeros(length, bool)
        target = intended.copy()
        if e % overshoot_every == 0:
            start = int(rng.integers(20, length - 20))
            old = intended[start - 1]
            target[start : start + 4] = old  # keeps going the old way
            target[start + 4 : start + 8] = -old  # then undoes it
            wrong[start : start + 8] = True
        u = np.zeros((length, 2))
        u[0] = target[0]
        for k in range(1, length):
            u[k] = lag * u[k - 1] + (1 - lag) * target[max(k - delay, 0)]
        u += 0.02 * rng.standard_normal(u.shape)
        deviation.append(np.linalg.norm(u - intended, axis=1))
        off = deviation[-1] > TOLERANCE
        actions.append(u)
        jitter.append(off & ~wrong)
        overshoot.append(off & wrong)
        states.append(np.c_[np.arange(length) / length, np.full(length, e % 3)])
    demos = Demonstrations(
        np.concatenate(actions).astype(np.float32),
        np.cumsum([length] * n_episodes),
        observations={"state": np.concatenate(states).astype(np.float32)},
        control_hz=FS,
        action_low=[-1.5, -1.5],
        action_high=[1.5, 1.5],
    )
    return demos, np.concatenate(jitter), np.concatenate(overshoot), np.concatenate(deviation)


def test_response_time_recovers_a_known_lag():
    # increments of a first-order lag behind a piecewise-constant intent are AR(1) with
    # coefficient ``lag``: rho_k = lag ** k, so tau = (1 + lag) / (1 - lag) (lags whose response
    # is over long before the next switch, 8-16 frames later)
    for lag, expected in ((0.4, 7 / 3), (0.6, 4.0)):
        demos, *_ = _lagging_operator(n_episodes=60, lag=lag, overshoot_every=10**6)
        tau = response_time(demos.actions, demos.episode_ends, np.ones(2))
        assert tau == pytest.approx(expected, rel=0.2)
    # a control that jumps to each intent at once has white increments: tau near 1
    demos, *_ = _lagging_operator(n_episodes=60, lag=0.0, overshoot_every=10**6)
    assert response_time(demos.actions, demos.episode_ends, np.ones(2)) < 1.5


def test_response_ranks_planted_jitter_above_planted_overshoot():
    # the simulators' operator in small: a frame's delay and a short lag
    demos, jitter, overshoot, deviation = _lagging_operator(lag=0.3, delay=1)
    assert jitter.sum() > 200 and overshoot.sum() > 60
    report = TargetedJitterCorrection(detector="response", check=False).score(demos)
    scores = report.scores
    either = jitter | overshoot
    # the overshoot deviates far more than the trailing frames: the oracle |u - u*| ranks it
    # first; the response score ranks the jitter above it, and finds the jitter among the rest
    oracle = roc_auc_score(jitter[either], deviation[either])
    assert oracle < 0.45
    assert roc_auc_score(jitter[either], scores[either]) > max(0.6, oracle + 0.25)
    assert roc_auc_score(jitter[~overshoot], scores[~overshoot]) > 0.9
    assert roc_auc_score(jitter, scores) > 0.9
    assert report.info["detector"] == "response" and report.info["flag_rule"] == "mixture"
    assert report.info["reaction_delay_s"] == pytest.approx(
        report.info["response_time_frames"] / FS
    )


def test_response_deviation_ranks_a_reversal_down():
    from demosift.clean.jitter_targeted import response_deviation

    # one episode: steady at +1, a late frame (0.5 instead of 1), then a full reversal to -1
    x = np.array([[1.0], [1.0], [0.5], [1.0], [1.0], [-1.0], [-1.0], [-1.0]])
    score, full = response_deviation(x, [8], 1.0, [1.0])
    assert full == pytest.approx(1.0)
    # frame 2 deviates 0.5 from the next control: 0.25; frame 4 turns round (deviation 2,
    # beyond a full deflection): ranked as 2 * 1 - 2 = 0; frame 1 deviates 0.5 as well
    np.testing.assert_allclose(score, [0.0, 0.25, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0], atol=1e-12)
    # over a two-frame window the deviations average: frame 3 sees 0 then 2 -> sqrt(2) > 1
    score2, _ = response_deviation(x, [8], 2.0, [1.0])
    r3 = np.sqrt((0.0 + 4.0) / 2)  # leads 1 and 2 (ceil(2) + 1 = 3 points: 1, 1.5, 2)
    assert score2[3] < r3**2


def test_mixture_flags_a_sane_share_when_most_frames_are_jittery():
    rng = np.random.default_rng(0)
    n = 5000
    jittery = rng.random(n) < 0.6  # most frames: the lower half is no null
    deviation = np.where(jittery, rng.normal(0.5, 0.12, n), np.abs(rng.normal(0.0, 0.06, n)))
    scores = deviation**2
    null = null_threshold(scores)
    assert (scores > null["threshold"]).mean() < 0.1  # the lower-half null flags little
    mix = mixture_threshold(scores, seed=0)
    flagged = scores > mix["threshold"]
    assert 0.5 < flagged.mean() < 0.7
    assert (flagged & jittery).sum() / flagged.sum() > 0.95
    assert (flagged & jittery).sum() / jittery.sum() > 0.9
    assert mix == mixture_threshold(scores, seed=0)  # seeded: deterministic
    assert mixture_threshold(np.ones(20))["threshold"] == np.inf  # nothing to split


def test_flag_rule_choice_and_segments():
    demos, *_ = _lagging_operator(n_episodes=12)
    response = TargetedJitterCorrection(detector="response", check=False)
    report = response.score(demos)
    above = report.arrays["above_threshold"]
    assert above.any()
    # no widening: every segment frame is flagged or bridges a one-frame gap between flags
    in_segment = report.is_issue
    assert in_segment.sum() <= above.sum() + len(report.segments)
    null = TargetedJitterCorrection(detector="response", flag_rule="null", check=False)
    assert null.score(demos).info["flag_rule"] == "null"
    band = TargetedJitterCorrection(detector="band", check=False).score(demos)
    assert band.info["flag_rule"] == "null"  # the band score keeps its rule
    with pytest.raises(ConfigError, match="mixture"):
        TargetedJitterCorrection(detector="response", flag_rule="mixtur").score(demos)


def test_cli_jitter_detector_response(tmp_path, capsys):
    from demosift.cli import main

    demos, *_ = _lagging_operator(n_episodes=12)
    path = demos.save(tmp_path / "lag.npz")
    args = ["clean", str(path), "-o", str(tmp_path / "o.npz"), "--jitter-targeted"]
    with pytest.raises(SystemExit) as exc:
        main([*args, "--jitter-detector", "response"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "targeted jitter repair" in out and "response time" in out and "mixture" in out
    with pytest.raises(SystemExit) as exc:
        main(["clean", "--help"])
    assert "response" in capsys.readouterr().out
