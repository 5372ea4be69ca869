"""ReachGrasp-v0: gymnasium conformance, geometry, outcomes, and the expert's demonstrations."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import demosift.sim  # noqa: F401  (registers the environments)
from demosift.sim.reach_grasp import (
    AREA_CENTER,
    AREA_HALF,
    FOCAL_PX,
    GRASP_Z,
    IMAGE_HEIGHT,
    IMAGE_WIDTH,
    MARKER_DIAMETER,
    ReachGraspEnv,
    project,
    relative_target,
)
from demosift.sim.reach_grasp_operator import (
    GOOD_LENGTH,
    ReachGraspOperator,
    simulate_reach_grasp_demos,
)


def test_registered_and_passes_check_env():
    env = gym.make("demosift/ReachGrasp-v0", behaviour=2)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs["state"].shape == (6,) and obs["state"].dtype == np.float32
    assert info["outcome"] == "running"


def test_seeded_determinism():
    def run(seed):
        env = ReachGraspEnv(behaviour=1)
        obs, _ = env.reset(seed=seed)
        out = [obs["state"]]
        rng = np.random.default_rng(seed)
        for _ in range(20):
            obs, *_ = env.step(rng.uniform(-0.2, 0.2, 4) * [1, 1, 1, 0] - [0, 0, 0, 1])
            out.append(obs["state"])
        return np.array(out)

    assert np.array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_camera_geometry():
    # 54 degree diagonal field of view on a 320 x 240 sensor
    assert np.degrees(2 * np.arctan(200 / FOCAL_PX)) == pytest.approx(54.0)
    target = np.array([30.0, 2.0])
    ee = np.array([31.0, 2.0, -10.0])  # camera 1 cm behind the fingertips: right above the marker
    u, v, w = project(ee, target)
    assert (u, v) == pytest.approx((IMAGE_WIDTH / 2, IMAGE_HEIGHT / 2))
    depth = ee[2] + 9.0 - (-24.0)
    assert w == pytest.approx(FOCAL_PX * MARKER_DIAMETER / depth)
    # W grows as the arm descends; the inverse projection recovers the relative position
    assert project(ee - [0, 0, 5], target)[2] > w
    for _ in range(20):
        rng = np.random.default_rng(_)
        e = np.array([*(target + rng.uniform(-3, 3, 2)), rng.uniform(-20, 0)])
        rel = relative_target(project(e, target))
        assert rel == pytest.approx(np.r_[target, GRASP_Z] - e, abs=1e-9)


def test_outcomes():
    env = ReachGraspEnv(behaviour=2)
    target = AREA_CENTER + [2.0, -1.0]
    obs, _ = env.reset(seed=0, options={"target": target, "start": [*target, GRASP_Z + 0.3]})
    _, reward, terminated, truncated, info = env.step([0, 0, 0, 1])
    assert info["outcome"] == "grasped" and reward == 1.0 and terminated and not truncated
    env.reset(seed=0, options={"target": target, "start": [*(target + [1.5, 0]), GRASP_Z]})
    *_, info = env.step([0, 0, 0, 1])
    assert info["outcome"] == "missed" and not info["success"]
    env.reset(seed=0, options={"target": target, "start": [*target, GRASP_Z + 6]})
    for _ in range(30):
        *_, terminated, truncated, info = env.step([0, 1, 0, -1])
        if terminated:
            break
    assert info["outcome"] == "out_of_view"
    env = ReachGraspEnv(behaviour=1, max_steps=5)
    env.reset(seed=0)
    for _ in range(5):
        *_, terminated, truncated, info = env.step([0, 0, 0, -1])
    assert truncated and not terminated and info["outcome"] == "timeout"


def test_targets_in_area_and_object_in_view_at_start():
    for behaviour in (1, 2):
        env = ReachGraspEnv(behaviour=behaviour)
        for seed in range(50):
            obs, info = env.reset(seed=seed)
            assert np.all(np.abs(info["target"] - AREA_CENTER) <= AREA_HALF)
            u, v, _ = obs["state"][3:]
            assert 0 <= u < IMAGE_WIDTH and 0 <= v < IMAGE_HEIGHT


def test_render_shows_the_marker():
    env = ReachGraspEnv(render_mode="rgb_array")
    obs, _ = env.reset(seed=1)
    img = env.render()
    assert img.shape == (240, 320, 3) and img.dtype == np.uint8
    u, v, _ = obs["state"][3:]
    assert tuple(img[int(v), int(u)]) == (200, 30, 30)


def test_expert_demonstrations_match_the_paper():
    demos = simulate_reach_grasp_demos(seed=0)
    assert demos.n_episodes == 24
    meta = demos.episode_meta
    assert [m["trajectory"] for m in meta] == list(range(1, 25))
    labels = [(m["behaviour"], m["label"]) for m in meta]
    assert labels == [(1, "good")] * 9 + [(2, "good")] * 9 + [(1, "bad")] * 3 + [(2, "bad")] * 3
    lengths = demos.episode_lengths
    good = np.array([m["label"] == "good" for m in meta])
    assert np.all((lengths[good] >= GOOD_LENGTH[0]) & (lengths[good] <= GOOD_LENGTH[1]))
    assert lengths[~good].mean() > lengths[good].mean()  # extra motion takes time
    assert demos.control_hz == 10.0 and demos.action_names == ["dx", "dy", "dz", "grasp"]
    # every episode ends with one grasp command, and replaying its actions grasps
    for i in (0, 9, 18, 23):
        ep = demos.episode(i)
        assert np.flatnonzero(ep.actions[:, 3] > 0).tolist() == [len(ep) - 1]
        env = ReachGraspEnv(behaviour=ep.meta["behaviour"])
        obs, _ = env.reset(options={"target": ep.meta["target"], "start": ep.meta["start"]})
        assert np.allclose(obs["state"], ep.observations["state"][0], atol=1e-4)
        for a in ep.actions:
            obs, _, terminated, truncated, info = env.step(a)
        assert terminated and info["success"]


def test_bad_demonstrations_move_more():
    demos = simulate_reach_grasp_demos(n_good=6, n_bad=6, behaviours=(1,), seed=1)
    good = demos.select(np.arange(6))
    bad = demos.select(np.arange(6, 12))
    path = [
        np.mean([np.abs(np.diff(ep.observations["state"][:, :3], axis=0)).sum() for ep in d])
        for d in (good, bad)
    ]
    assert path[1] > 1.3 * path[0]
    assert np.all(bad.annotations["bad"]) and not np.any(good.annotations["bad"])


def test_same_seed_same_demos():
    a = simulate_reach_grasp_demos(n_good=2, n_bad=1, seed=5)
    b = simulate_reach_grasp_demos(n_good=2, n_bad=1, seed=5)
    assert np.array_equal(a.actions, b.actions)
    assert a.episode_meta == b.episode_meta


def test_operator_grasps_only_after_extra_motion():
    rng = np.random.default_rng(0)
    op = ReachGraspOperator(1, True, rng)
    assert op.extra_motion_pending
