"""The FetchPush task: gymnasium conformance, seeding, initial states and the scripted expert."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

pytest.importorskip(
    "gymnasium_robotics", reason="the FetchPush task needs the [fetch] extra (gymnasium-robotics)"
)

from demosift.errors import ConfigError  # noqa: E402
from demosift.sim import make_expert  # noqa: E402
from demosift.sim.fetch_push import (  # noqa: E402
    INITIAL_GRIPPER_XYZ,
    MIN_PUSH_DISTANCE,
    N_TEST,
    N_TRAIN,
    STATE_DIM,
    SUCCESS_DISTANCE,
    TABLE_HEIGHT,
    FetchPushEnv,
    PushState,
    initial_states,
)
from demosift.sim.fetch_push_expert import FetchPushExpert  # noqa: E402


def test_check_env_passes():
    env = gym.make("demosift/FetchPush-v0")
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_registered_on_import_demosift_alone():
    # a fresh interpreter: `import demosift` is enough for gym.make, and it imports no simulator
    code = (
        "import sys, gymnasium as gym, demosift\n"
        "assert 'mujoco' not in sys.modules and 'pymunk' not in sys.modules\n"
        "assert 'demosift/FetchPush-v0' in gym.registry\n"
        "env = gym.make('demosift/PartExtraction-v0', image_size=16); env.reset(seed=0)\n"
        "env = gym.make('demosift/FetchPush-v0'); env.reset(seed=0)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")


def test_constants_match_the_installed_fetchpush():
    env = FetchPushEnv()
    np.testing.assert_allclose(env._fetch.initial_gripper_xpos, INITIAL_GRIPPER_XYZ, atol=1e-6)
    assert env._fetch.height_offset == pytest.approx(TABLE_HEIGHT, abs=1e-6)
    assert env._fetch.distance_threshold == SUCCESS_DISTANCE
    env.close()


def test_reset_places_block_and_goal_and_seeds_determine_episodes():
    def run(seed):
        env = FetchPushEnv()
        obs, info = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        states = [obs["state"]]
        for _ in range(30):
            obs, *_ = env.step(rng.uniform(-1, 1, 3))
            states.append(obs["state"])
        env.close()
        return np.array(states), env.initial_state

    s1, start1 = run(4)
    s2, _ = run(4)
    s3, _ = run(5)
    np.testing.assert_array_equal(s1, s2)
    assert not np.array_equal(s1, s3)
    assert s1.shape == (31, STATE_DIM) and s1.dtype == np.float32
    np.testing.assert_allclose(s1[0, 3:5], start1.block_xy, atol=1e-6)
    np.testing.assert_allclose(s1[0, 16:18], start1.goal_xyz[:2], atol=1e-6)
    np.testing.assert_allclose(s1[0, 18:20], s1[0, 16:18] - s1[0, 3:5], atol=1e-6)
    np.testing.assert_allclose(s1[0, 8:10], [1.0, 0.0], atol=1e-6)  # the block starts square
    np.testing.assert_allclose(s1[0, 5:7], s1[0, 3:5] - s1[0, 0:2], atol=1e-6)
    assert np.all(np.isfinite(s1)) and np.all(np.abs(s1[:, 8:10]) <= 1.0 + 1e-6)


def test_fixed_initial_states_are_seeded_disjoint_and_admissible():
    train, test = initial_states("train"), initial_states("test")
    assert len(train) == N_TRAIN and len(test) == N_TEST
    assert initial_states("train") == train
    assert initial_states("train", seed=1) != train
    assert not {s.block_xy for s in train} & {s.block_xy for s in test}
    home = np.asarray(INITIAL_GRIPPER_XYZ[:2])
    for s in train + test:
        assert s.push_distance >= MIN_PUSH_DISTANCE
        assert np.all(np.abs(np.asarray(s.block_xy) - home) <= 0.15)
        assert np.hypot(*(np.asarray(s.block_xy) - home)) >= 0.1
        assert PushState.from_dict(s.to_dict()) == s
    with pytest.raises(ConfigError, match="split"):
        initial_states("validation")


def test_bad_arguments_are_config_errors():
    with pytest.raises(ConfigError, match="obs_mode"):
        FetchPushEnv(obs_mode="image")
    env = FetchPushEnv()
    with pytest.raises(ConfigError, match="initial_state"):
        env.reset(options={"initial_state": 99})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="3 finite"):
        env.step([0.0, 0.0])
    env.close()
    with pytest.raises(ConfigError, match="no scripted expert.*FetchPush"):
        make_expert("demosift/FetchPus-v0")
    assert isinstance(make_expert("demosift/FetchPush-v0"), FetchPushExpert)


def _expert_rollouts(states):
    env, expert = FetchPushEnv(), FetchPushExpert()
    results = []
    for s in states:
        obs, _ = env.reset(options={"initial_state": s})
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(expert.act(obs["state"]))
            done = terminated or truncated
        results.append((info["success"], info["steps"], terminated))
    env.close()
    return results


def test_expert_pushes_the_block_to_the_goal():
    # 10 of the fixed test states in the default run; every state (and random ones) in the slow one
    results = _expert_rollouts(initial_states("test")[:10])
    assert all(ok for ok, _, _ in results)
    assert all(terminated for _, _, terminated in results)  # success ends the episode


@pytest.mark.slow
def test_expert_succeeds_on_train_test_and_random_states():
    rng = np.random.default_rng(123)
    from demosift.sim.fetch_push import sample_push_state

    random_states = [sample_push_state(rng) for _ in range(100)]
    for states in (initial_states("train"), initial_states("test"), random_states):
        results = _expert_rollouts(states)
        assert np.mean([ok for ok, _, _ in results]) >= 0.97


def test_expert_correct_reads_state_rows_and_checks_the_dataset():
    from demosift.data.demonstrations import Demonstrations
    from demosift.errors import DatasetError

    rng = np.random.default_rng(0)
    states = rng.normal(size=(12, STATE_DIM)).astype(np.float32)
    demos = Demonstrations(
        actions=np.zeros((12, 3), np.float32),
        episode_ends=np.array([5, 12]),
        observations={"state": states},
    )
    expert = FetchPushExpert()
    rows = np.array([7, 2, 11])
    np.testing.assert_array_equal(expert.correct(demos, rows), expert.act_batch(states[rows]))
    assert np.all(np.linalg.norm(expert.act_batch(states), axis=1) <= 1.0 + 1e-6)
    wrong = Demonstrations(
        actions=np.zeros((12, 3), np.float32),
        episode_ends=np.array([12]),
        observations={"state": states[:, :12]},
    )
    with pytest.raises(DatasetError, match="FetchPush"):
        expert.correct(wrong, rows)
