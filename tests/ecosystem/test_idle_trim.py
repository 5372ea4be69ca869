"""clean --trim-idle: idle starts and ends trimmed, each end separately, never a whole episode."""

from __future__ import annotations

import numpy as np
import pytest

from demosift.clean.idle import IdleTrim, idle_ends
from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError


def _episodes(lead, trail, moving=20, seed=0):
    """Episodes with ``lead[i]`` idle frames, ``moving`` moving ones, then ``trail[i]`` idle."""
    rng = np.random.default_rng(seed)
    parts, meta = [], []
    for a, b in zip(lead, trail):
        move = rng.normal(0, 1, (moving, 3))
        move[:, 2] = np.where(np.arange(moving) < moving // 2, -1.0, 1.0)  # the gripper closes
        idle_a = np.c_[rng.normal(0, 1e-4, (a, 2)), np.full(a, -1.0)]
        idle_b = np.c_[rng.normal(0, 1e-4, (b, 2)), np.full(b, 1.0)]
        parts.append(np.concatenate([idle_a, move, idle_b]))
        meta.append({})
    lengths = [len(p) for p in parts]
    return Demonstrations(
        np.concatenate(parts),
        np.cumsum(lengths),
        action_names=["vx", "vy", "gripper"],
        control_hz=15,
    )


def test_trims_each_end_and_reports_it():
    demos = _episodes([5, 0, 3], [0, 4, 2])
    result = IdleTrim().clean(demos)
    report = result.report
    assert report.info["trimmed_start"] == [5, 0, 3]
    assert report.info["trimmed_end"] == [0, 4, 2]
    assert report.info["gripper_dimensions"] == ["gripper"]
    assert report.summary["frames_trimmed_at_start"] == 8
    assert report.summary["frames_trimmed_at_end"] == 6
    assert result.demos.episode_lengths.tolist() == [20, 20, 20]
    assert np.array_equal(result.demos.actions, demos.actions[~report.is_issue])


@pytest.mark.parametrize("side,start,end", [("start", [5, 3], [0, 0]), ("end", [0, 0], [4, 2])])
def test_one_end_only(side, start, end):
    demos = _episodes([5, 3], [4, 2])
    report = IdleTrim(side=side).score(demos)
    assert report.info["trimmed_start"] == start and report.info["trimmed_end"] == end


def test_a_gripper_that_changes_is_not_idle():
    demos = _episodes([6], [0])
    actions = np.array(demos.actions)
    actions[3, 2] = 1.0  # the gripper moves while the arm is still
    demos = Demonstrations(actions, demos.episode_ends, action_names=demos.action_names)
    assert IdleTrim().score(demos).info["trimmed_start"] == [3]


def test_never_empties_an_episode():
    idle = np.zeros((7, 2), dtype=np.float32)
    moving = np.random.default_rng(0).normal(size=(10, 2))
    demos = Demonstrations(np.concatenate([idle, moving]), [7, 17])
    result = IdleTrim().clean(demos)
    assert result.demos.n_episodes == 2
    assert result.demos.episode_lengths[0] == 1
    assert result.report.summary["episodes_left_one_frame"] == 1


def test_tolerance_given_or_derived_from_the_spread():
    demos = _episodes([4], [0])
    derived = IdleTrim().score(demos).info
    spread = np.subtract(*np.percentile(demos.actions, [99, 1], axis=0))
    np.testing.assert_allclose(derived["tolerance"], 0.01 * spread, rtol=1e-6)
    assert "1-99% range" in derived["tolerance_rule"]
    strict = IdleTrim(tolerance=0.0).score(demos).info
    assert strict["trimmed_start"] == [0] and strict["tolerance_rule"] == "given"


def test_absolute_controls_idle_while_the_target_holds():
    target = np.r_[np.zeros(4), np.linspace(0.1, 1, 10), np.ones(3)][:, None]
    ends = idle_ends(target, np.array([17]), np.array([1e-6]), controls="absolute")
    assert ends[0].tolist() == [4] and ends[1].tolist() == [3]  # the arrival frame stays


def test_bad_side_names_the_choices():
    with pytest.raises(ConfigError, match="both"):
        IdleTrim(side="middle").score(_episodes([1], [1]))


def test_a_relative_tolerance_of_zero_trims_exact_zeros_only():
    """[0, 1) as --idle-relative-tolerance and IdleTrim's own check say (0 = exactly idle)."""
    actions = np.r_[
        np.zeros((3, 2)), np.full((2, 2), 1e-6), np.random.default_rng(0).normal(size=(15, 2))
    ]
    demos = Demonstrations(actions, [20], control_hz=10)
    info = IdleTrim(relative_tolerance=0.0, side="start").score(demos).info
    assert info["trimmed_start"] == [3]
    with pytest.raises(ConfigError, match=r"\[0(\.0)?, 1(\.0)?\)"):
        IdleTrim(relative_tolerance=1.0).score(demos)
