"""Simulated operators: determinism, labels, the steering model's structure, dataset layout."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sim_digest import dataset_digest

from demosift.data.io import load
from demosift.data.labels import MISTAKE_LABELS, MISTAKE_NONE, MISTAKE_OBSTRUCTIVE
from demosift.errors import ConfigError
from demosift.sim.operators import (
    LABEL_TOLERANCE,
    OPERATOR_PROFILES,
    XINPUT_RIGHT_DEAD_ZONE,
    OperatorProfile,
    apply_dead_zone,
    simulate_demonstrations,
)
from demosift.sim.part_extraction import InitialState, PartExtractionEnv, initial_states


@pytest.fixture(scope="module")
def small():
    # the two ends of the skill range, 4 episodes each, with 32 x 32 images
    profiles = [OPERATOR_PROFILES[1], OPERATOR_PROFILES[7]]
    return simulate_demonstrations(
        n_operators=2, n_episodes=4, image_size=32, seed=3, profiles=profiles
    )


def test_same_seed_same_dataset_whatever_n_jobs(small):
    profiles = [OPERATOR_PROFILES[1], OPERATOR_PROFILES[7]]
    again = simulate_demonstrations(
        n_operators=2, n_episodes=4, image_size=32, seed=3, profiles=profiles, n_jobs=2
    )
    np.testing.assert_array_equal(small.actions, again.actions)
    np.testing.assert_array_equal(small.episode_ends, again.episode_ends)
    np.testing.assert_array_equal(small.observations["image"], again.observations["image"])
    for key in small.annotations:
        np.testing.assert_array_equal(small.annotations[key], again.annotations[key])
    assert small.episode_meta == again.episode_meta
    other = simulate_demonstrations(
        n_operators=2, n_episodes=4, image_size=32, seed=4, profiles=profiles
    )
    assert not np.array_equal(small.actions[:50], other.actions[:50])


def test_dataset_layout_matches_the_interface(small):
    assert small.n_episodes == 8
    assert [m["operator"] for m in small.episode_meta] == ["op1"] * 4 + ["op7"] * 4
    assert [m["index"] for m in small.episode_meta] == [0, 1, 2, 3] * 2
    assert all(m["source"] == "sim" and isinstance(m["success"], bool) for m in small.episode_meta)
    train = initial_states("train")
    for m in small.episode_meta:
        assert InitialState.from_dict(m["initial_state"]) == train[m["index"]]
    assert small.control_hz == pytest.approx(1 / 0.35)
    assert small.action_names == ["rotation", "extension"]
    np.testing.assert_array_equal(small.action_low, [-1, -1])
    assert small.attrs["env_id"] == "demosift/PartExtraction-v0"
    assert small.attrs["label_names"]["mistake"] == list(MISTAKE_LABELS)
    assert len(small.attrs["state_names"]) == small.observations["state"].shape[1]
    assert small.observations["image"].shape[1:] == (32, 32, 3)
    np.testing.assert_array_equal(small.annotations["gripper_xy"], small.frames("state")[:, :2])
    assert np.all(np.abs(small.actions) <= 1)


def test_episodes_replay_exactly_and_end_on_success_or_at_100_steps(small):
    env = PartExtractionEnv(image_size=32)
    for i in (0, 5):
        ep = small.episode(i)
        obs, _ = env.reset(options={"initial_state": ep.meta["initial_state"]})
        for t, action in enumerate(ep.actions):
            np.testing.assert_array_equal(obs["state"], ep.observations["state"][t])
            obs, _, terminated, truncated, info = env.step(action)
            last = t == len(ep) - 1
            assert (terminated or truncated) == last
        assert info["success"] == ep.meta["success"]
        assert ep.meta["success"] or len(ep) == 100


def test_labels_are_present_and_consistent(small):
    mistake = small.annotations["mistake"]
    assert mistake.dtype == np.int8 and set(np.unique(mistake)) <= {0, 1, 2}
    deviation = np.hypot(*(small.actions - small.annotations["intended_actions"]).T)
    assert np.all(deviation[mistake == MISTAKE_NONE] <= LABEL_TOLERANCE + 1e-6)
    assert np.all(deviation[mistake != MISTAKE_NONE] > LABEL_TOLERANCE)
    # obstructive frames lie inside the episode's recorded error-mode windows
    frame = small.frame_in_episode
    for row in np.flatnonzero(mistake == MISTAKE_OBSTRUCTIVE):
        events = small.episode_meta[small.episode_index[row]]["events"]
        assert any(e["start"] <= frame[row] <= e.get("end", 10**6) for e in events)
    # the erratic novice makes more mistakes than the practised operator
    novice = small.select(np.arange(4, 8)).annotations["mistake"]
    practised = small.select(np.arange(0, 4)).annotations["mistake"]
    assert (novice != 0).mean() > (practised != 0).mean()


def test_npz_round_trip(small, tmp_path):
    path = small.save(tmp_path / "demos.npz")
    back = load(path)
    np.testing.assert_array_equal(back.actions, small.actions)
    assert back.episode_meta == small.episode_meta
    assert back.attrs["operators"]["op7"]["gain"] == OPERATOR_PROFILES[7].gain


def _ideal(**changes) -> OperatorProfile:
    base = dict(
        name="ideal", description="test", gain=1.0, delay=0.0, neuromotor_lag=1e-6,
        observation_noise=0.0, motor_noise=0.0, p_overshoot_extension=0.0,
        p_overshoot_rotation=0.0, p_early_sweep=0.0, p_backtrack=0.0, dead_zone=0.0,
    )  # fmt: skip
    base.update(changes)
    return OperatorProfile(**base)


def test_an_ideal_operator_is_the_expert():
    d = simulate_demonstrations(n_operators=1, n_episodes=2, obs_mode="state", profiles=[_ideal()])
    np.testing.assert_allclose(d.actions, d.annotations["intended_actions"], atol=1e-5)
    assert np.all(d.annotations["mistake"] == MISTAKE_NONE)


def test_jitter_is_structured_not_white_noise():
    # no remnant noise at all: delay and gain alone make the operator deviate from the intent,
    # in runs of consecutive frames (oscillation), not as independent draws
    quiet = _ideal(gain=1.6, delay=0.40, neuromotor_lag=0.12, dead_zone=XINPUT_RIGHT_DEAD_ZONE)
    d = simulate_demonstrations(n_operators=1, n_episodes=4, obs_mode="state", profiles=[quiet])
    deviation = d.actions - d.annotations["intended_actions"]
    jitter = d.annotations["mistake"] == 1
    assert jitter.mean() > 0.05
    assert np.all(d.annotations["mistake"] != MISTAKE_OBSTRUCTIVE)
    # deterministic: the same states give the same deviations with another seed
    again = simulate_demonstrations(
        n_operators=1, n_episodes=4, obs_mode="state", profiles=[quiet], seed=99
    )
    np.testing.assert_array_equal(deviation, again.actions - again.annotations["intended_actions"])
    # runs: a jitter frame is followed by another jitter frame far more often than chance
    runs = (jitter[1:] & jitter[:-1]).sum() / max(jitter[:-1].sum(), 1)
    assert runs > 2 * jitter.mean()


def test_dead_zone():
    np.testing.assert_array_equal(apply_dead_zone(np.array([0.2, 0.1]), 0.265), [0, 0])
    out = apply_dead_zone(np.array([0.6, 0.8]), 0.265)
    assert np.hypot(*out) == pytest.approx(1.0)
    half = apply_dead_zone(np.array([0.0, 0.265 + 0.735 / 2]), 0.265)
    np.testing.assert_allclose(half, [0, 0.5])


def test_profiles_are_documented_and_validated():
    assert len(OPERATOR_PROFILES) == 8
    assert [p.name for p in OPERATOR_PROFILES] == [f"op{i}" for i in range(8)]
    assert all(len(p.description) > 20 for p in OPERATOR_PROFILES)
    with pytest.raises(ConfigError):
        dataclasses.replace(OPERATOR_PROFILES[0], gain=-1.0)
    with pytest.raises(ConfigError):
        simulate_demonstrations(n_operators=9)
    with pytest.raises(ConfigError):
        simulate_demonstrations(n_episodes=61)


def test_more_episodes_leave_the_first_ones_unchanged_and_custom_states_work():
    two = simulate_demonstrations(n_operators=1, n_episodes=2, obs_mode="state")
    three = simulate_demonstrations(n_operators=1, n_episodes=3, obs_mode="state")
    np.testing.assert_array_equal(two.actions, three.actions[: two.n_frames])
    rng = np.random.default_rng(8)
    from demosift.sim.part_extraction import sample_initial_state

    states = [sample_initial_state(rng) for _ in range(2)]
    custom = simulate_demonstrations(n_operators=1, obs_mode="image", states=states)
    assert [m["index"] for m in custom.episode_meta] == [0, 1]
    assert set(custom.observations) == {"image"} and "gripper_xy" in custom.annotations


def test_the_default_operators_data_are_bit_identical_to_before_the_bad_episode_mode():
    # recorded with the code before p_wrong_goal existed (main at 634cc1d): the off-by-default
    # mode draws nothing and writes nothing, so every existing dataset stays as it was
    demos = simulate_demonstrations(n_operators=8, n_episodes=2, obs_mode="state", seed=3)
    assert (
        dataset_digest(demos) == "f3dcfa0aa9afefee368633fed6a408db5aafeb0a03ebbee8217daafd0c0ea31a"
    )
    assert all("p_wrong_goal" not in p for p in demos.attrs["operators"].values())


def test_misread_goal_data_are_bit_identical_to_before_the_shared_operator():
    # recorded with the code before demosift.sim.teleop (main at 448f620): both simulators'
    # operators now share its steering loop, and the data, bad episodes included, stay as they were
    from demosift.sim.operators import with_wrong_goal

    demos = simulate_demonstrations(
        n_operators=4,
        n_episodes=3,
        obs_mode="state",
        seed=6,
        profiles=with_wrong_goal(OPERATOR_PROFILES, 0.5),
    )
    assert (
        dataset_digest(demos) == "62a056b79e06fe9b84f4434987aa897eb9cb98d70c355cbf53dd29d07e0dd246"
    )
    assert any(e["mode"] == "wrong_goal" for m in demos.episode_meta for e in m["events"])


def test_a_misread_goal_makes_the_whole_episode_wrong():
    from demosift.sim.operators import with_wrong_goal

    profiles = with_wrong_goal([OPERATOR_PROFILES[1], OPERATOR_PROFILES[6]], 1.0)
    demos = simulate_demonstrations(
        n_operators=2, n_episodes=3, obs_mode="state", seed=4, profiles=profiles
    )
    normal = simulate_demonstrations(
        n_operators=2,
        n_episodes=3,
        obs_mode="state",
        seed=4,
        profiles=[OPERATOR_PROFILES[1], OPERATOR_PROFILES[6]],
    )
    mistake = np.asarray(demos.annotations["mistake"])
    base = np.asarray(normal.annotations["mistake"])
    for i, meta in enumerate(demos.episode_meta):
        goal = [e for e in meta["events"] if e["mode"] == "wrong_goal"]
        assert len(goal) == 1 and goal[0]["slot"] in (1, 2, 3) and goal[0]["start"] == 0
        frames = slice(demos.episode_starts[i], demos.episode_ends[i])
        assert (mistake[frames] == MISTAKE_OBSTRUCTIVE).mean() > 0.7  # wrong start to end
    assert (base == MISTAKE_OBSTRUCTIVE).mean() < 0.3
    assert demos.attrs["operators"]["op1"]["p_wrong_goal"] == 1.0
    with pytest.raises(ConfigError, match="p_wrong_goal"):
        with_wrong_goal(OPERATOR_PROFILES[:1], 1.5)
