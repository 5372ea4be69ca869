"""Simulated FetchPush operators: labels that mean what they say, seeding, the dataset's shape."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sim_digest import dataset_digest

pytest.importorskip(
    "gymnasium_robotics", reason="the FetchPush task needs the [fetch] extra (gymnasium-robotics)"
)

from demosift.data.labels import MISTAKE_NONE, MISTAKE_OBSTRUCTIVE  # noqa: E402
from demosift.errors import ConfigError  # noqa: E402
from demosift.sim.fetch_push import ENV_ID, STATE_DIM, initial_states  # noqa: E402
from demosift.sim.fetch_push_expert import FetchPushExpert  # noqa: E402
from demosift.sim.fetch_push_operators import (  # noqa: E402
    ERROR_MODES,
    LABEL_TOLERANCE,
    PUSH_OPERATOR_PROFILES,
    PushOperatorProfile,
    simulate_push_demonstrations,
)

NO_MODES = {f"p_{m}": 0.0 for m in ERROR_MODES}
ALL_MODES = {f"p_{m}": 1.0 for m in ERROR_MODES}


def _profile(**changes) -> PushOperatorProfile:
    return dataclasses.replace(PUSH_OPERATOR_PROFILES[2], **changes)


def test_a_perfect_operator_demonstrates_what_the_expert_does():
    perfect = _profile(
        gain=1.0, delay=0.0, neuromotor_lag=1e-4, observation_noise=0.0, motor_noise=0.0,
        dead_zone=0.0, **NO_MODES,
    )  # fmt: skip
    demos = simulate_push_demonstrations(
        n_operators=1, profiles=[perfect], states=initial_states("test")[:3]
    )
    np.testing.assert_allclose(demos.actions, demos.annotations["intended_actions"], atol=1e-5)
    assert np.all(demos.annotations["mistake"] == MISTAKE_NONE)
    assert demos.meta_column("success").astype(bool).all()
    expert = FetchPushExpert()
    np.testing.assert_allclose(
        expert.correct(demos, np.arange(demos.n_frames)), demos.actions, atol=1e-5
    )


def test_labels_follow_deviations_and_error_modes():
    demos = simulate_push_demonstrations(
        n_operators=1, profiles=[_profile(**ALL_MODES)], states=initial_states("train")[:4]
    )
    mistake = np.asarray(demos.annotations["mistake"])
    deviation = np.linalg.norm(demos.actions - demos.annotations["intended_actions"], axis=1)
    np.testing.assert_array_equal(mistake == MISTAKE_NONE, deviation <= LABEL_TOLERANCE)
    kinds = set()
    in_event = np.zeros(demos.n_frames, dtype=bool)
    for ep, rows in zip(demos.episode_meta, demos.episode_slices()):
        for event in ep["events"]:
            kinds.add(event["mode"])
            end = event.get("end", rows.stop - rows.start)
            in_event[rows.start + event["start"] : rows.start + end + 1] = True
    assert kinds == set(ERROR_MODES)  # every mode happened somewhere in four episodes
    obstructive = mistake == MISTAKE_OBSTRUCTIVE
    assert obstructive.sum() > 10
    assert not np.any(obstructive & ~in_event)  # obstructive only while a mode is active


def test_same_seed_same_data_and_first_episodes_stable():
    a = simulate_push_demonstrations(n_operators=2, n_episodes=1, seed=3)
    b = simulate_push_demonstrations(n_operators=2, n_episodes=1, seed=3)
    c = simulate_push_demonstrations(n_operators=2, n_episodes=1, seed=4)
    np.testing.assert_array_equal(a.actions, b.actions)
    np.testing.assert_array_equal(a.observations["state"], b.observations["state"])
    assert not np.array_equal(a.actions[:50], c.actions[:50])
    one = simulate_push_demonstrations(n_operators=1, n_episodes=1, seed=3)
    np.testing.assert_array_equal(one.actions, a.actions[: one.n_frames])


def test_dataset_shape_and_metadata():
    demos = simulate_push_demonstrations(n_operators=2, n_episodes=1, seed=0)
    assert demos.observations["state"].shape == (demos.n_frames, STATE_DIM)
    assert demos.actions.shape == (demos.n_frames, 3)
    assert demos.action_names == ["dx", "dy", "dz"]
    assert demos.attrs["env_id"] == ENV_ID
    assert demos.control_hz == pytest.approx(25.0)
    assert list(demos.meta_column("operator")) == ["op0", "op1"]
    assert set(demos.annotations) >= {"mistake", "intended_actions", "gripper_xy"}
    assert np.all(np.linalg.norm(demos.actions, axis=1) <= 1.0 + 1e-5)


def test_bad_settings_are_config_errors():
    with pytest.raises(ConfigError, match="n_operators"):
        simulate_push_demonstrations(n_operators=9)
    with pytest.raises(ConfigError, match="n_episodes"):
        simulate_push_demonstrations(n_operators=1, n_episodes=61)
    with pytest.raises(ConfigError, match="delay"):
        _profile(delay=0.9)
    with pytest.raises(ConfigError, match="probability"):
        _profile(p_backtrack=1.5)


@pytest.mark.slow
def test_parallel_generation_gives_the_same_data():
    serial = simulate_push_demonstrations(n_operators=2, n_episodes=3, seed=1, n_jobs=1)
    parallel = simulate_push_demonstrations(n_operators=2, n_episodes=3, seed=1, n_jobs=2)
    np.testing.assert_array_equal(serial.actions, parallel.actions)
    np.testing.assert_array_equal(serial.annotations["mistake"], parallel.annotations["mistake"])


def test_cli_oracle_answers_with_the_fetch_expert(tmp_path):
    from demosift.cli import main
    from demosift.data import load

    demos = simulate_push_demonstrations(n_operators=1, n_episodes=4, seed=2)
    data = demos.save(tmp_path / "push.npz")
    out = tmp_path / "clean.npz"
    args = ["clean", data, "-o", out, "--lcc", "--oracle", "--folds", "3", "--group-by",
            "none", "--iterations", "30", "--threshold", "q0.9"]  # fmt: skip
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    assert exc.value.code == 0
    cleaned = load(out)
    changed = np.flatnonzero(np.any(cleaned.actions != demos.actions, axis=1))
    assert changed.size > 0
    np.testing.assert_allclose(
        cleaned.actions[changed], FetchPushExpert().correct(demos, changed), atol=1e-6
    )


def test_the_default_operators_data_are_bit_identical_to_before_the_bad_episode_mode():
    # recorded with the code before p_wrong_goal existed (main at 634cc1d): the off-by-default
    # mode draws nothing and writes nothing, so every existing dataset stays as it was
    demos = simulate_push_demonstrations(n_operators=8, n_episodes=1, seed=3)
    assert (
        dataset_digest(demos) == "f9ad26b3b0084f64971e2c335c7c7d337e7e38811e191a82a3e67c7fac1a1775"
    )
    assert all("p_wrong_goal" not in p for p in demos.attrs["operators"].values())


def test_misread_goal_data_are_bit_identical_to_before_the_shared_operator():
    # recorded with the code before demosift.sim.teleop (main at 448f620): both simulators'
    # operators now share its steering loop, and the data, bad episodes included, stay as they were
    from demosift.sim.fetch_push_operators import with_wrong_goal

    demos = simulate_push_demonstrations(
        n_operators=4, n_episodes=2, seed=6, profiles=with_wrong_goal(PUSH_OPERATOR_PROFILES, 0.5)
    )
    assert (
        dataset_digest(demos) == "f0dcbac0021d99e38f93a19aabf7677dbb98eedf23802b23eec198ffdb12f2f6"
    )
    assert any(e["mode"] == "wrong_goal" for m in demos.episode_meta for e in m["events"])


def test_a_misread_goal_makes_the_whole_episode_wrong():
    from demosift.sim.fetch_push_operators import with_wrong_goal

    profiles = [PUSH_OPERATOR_PROFILES[1]]
    states = initial_states("test")[:2]
    bad = simulate_push_demonstrations(
        n_operators=1, seed=4, states=states, profiles=with_wrong_goal(profiles, 1.0)
    )
    good = simulate_push_demonstrations(n_operators=1, seed=4, states=states, profiles=profiles)
    mistake = np.asarray(bad.annotations["mistake"])
    for i, meta in enumerate(bad.episode_meta):
        goal = [e for e in meta["events"] if e["mode"] == "wrong_goal"]
        assert len(goal) == 1 and goal[0]["start"] == 0 and 90 <= goal[0]["turn_deg"] <= 270
        frames = slice(bad.episode_starts[i], bad.episode_ends[i])
        assert (mistake[frames] == MISTAKE_OBSTRUCTIVE).mean() > 0.5  # wrong start to end
        assert not meta["success"]  # the block went elsewhere
    assert all(m["success"] for m in good.episode_meta)
    assert (np.asarray(good.annotations["mistake"]) == MISTAKE_OBSTRUCTIVE).mean() < 0.3
    assert bad.attrs["operators"]["op1"]["p_wrong_goal"] == 1.0
    with pytest.raises(ConfigError, match="p_wrong_goal"):
        with_wrong_goal(profiles, 1.5)
