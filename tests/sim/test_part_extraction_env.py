"""The part-extraction environment: gymnasium conformance, physics sanity, initial states."""

from __future__ import annotations

import itertools
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import demosift.sim  # noqa: F401  (registers the environments)
from demosift.errors import ConfigError
from demosift.sim.experts import PartExtractionExpert
from demosift.sim.part_extraction import (
    CLUSTER_MEAN,
    CLUSTER_VARIANCE,
    HOME_POSE,
    N_TEST,
    N_TRAIN,
    PART_SHAPES,
    R_LIMITS,
    STATE_DIM,
    SUCCESS_DISTANCE,
    THETA_LIMITS,
    InitialState,
    PartExtractionEnv,
    canonical_slots,
    initial_states,
    is_extracted,
    nearest_neighbour_distances,
    sample_initial_state,
    transform,
)


@pytest.mark.parametrize("obs_mode", ["both", "state", "image"])
def test_check_env_passes(obs_mode):
    env = gym.make("demosift/PartExtraction-v0", image_size=32, obs_mode=obs_mode)
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


def test_observation_contents_and_render():
    env = PartExtractionEnv(image_size=48)
    obs, info = env.reset(seed=3)
    assert obs["state"].shape == (STATE_DIM,) and obs["state"].dtype == np.float32
    assert obs["image"].shape == (48, 48, 3) and obs["image"].dtype == np.uint8
    np.testing.assert_array_equal(env.render(), obs["image"])
    # the gripper starts at the home pose, the arm at rest
    np.testing.assert_allclose(obs["state"][2:6], [HOME_POSE[0], HOME_POSE[1], 0, 0], atol=1e-6)
    # red parts are visible: some pixels are strongly red
    img = obs["image"].astype(int)
    assert ((img[..., 0] > 150) & (img[..., 1] < 80)).sum() > 20
    assert info["success"] is False
    assert PartExtractionEnv(image_size=250).reset(seed=0)[0]["image"].shape == (250, 250, 3)


def test_same_seed_same_episode():
    def run(seed):
        env = PartExtractionEnv(image_size=32)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        states, images = [obs["state"]], [obs["image"]]
        for _ in range(25):
            obs, *_ = env.step(rng.uniform(-1, 1, 2))
            states.append(obs["state"])
            images.append(obs["image"])
        return np.array(states), np.array(images)

    s1, i1 = run(11)
    s2, i2 = run(11)
    s3, _ = run(12)
    np.testing.assert_array_equal(s1, s2)
    np.testing.assert_array_equal(i1, i2)
    assert not np.array_equal(s1, s3)


def _max_penetration(env: PartExtractionEnv) -> float:
    """Deepest overlap (metres) between any two parts or a part and the arm, by SAT."""
    polys = []
    for shape in [shape for _, shape in env._parts] + list(env._slider.shapes):
        body = shape.body
        local = np.array([tuple(v) for v in shape.get_vertices()])
        polys.append((id(body), transform(local, body.position.x, body.position.y, body.angle)))
    worst = 0.0
    for (ba, a), (bb, b) in itertools.combinations(polys, 2):
        if ba != bb:
            worst = max(worst, -_polygon_gap(a, b))
    return worst


def test_parts_do_not_interpenetrate():
    env = PartExtractionEnv(obs_mode="state")
    expert = PartExtractionExpert()
    rng = np.random.default_rng(5)
    worst = 0.0
    for episode in range(3):
        obs, _ = env.reset(seed=episode)
        for _ in range(100):
            if episode == 2:  # a flailing operator: random full-scale controls
                action = rng.choice([-1.0, 1.0], size=2)
            else:
                action = expert.act(obs["state"])
            obs, _, term, trunc, _ = env.step(action)
            worst = max(worst, _max_penetration(env))
            if term or trunc:
                break
    assert worst < 0.003, f"parts overlap by {worst * 1000:.2f} mm"


def test_arm_respects_its_limits():
    env = PartExtractionEnv(obs_mode="state")
    env.reset(options={"initial_state": _row_of_parts(0.13, y=0.45)})
    thetas, rs = [], []
    for action in [(1, 1)] * 70 + [(-1, -1)] * 140:
        obs, *_ = env.step(action)
        thetas.append(obs["state"][2])
        rs.append(obs["state"][3])
    thetas, rs = np.array(thetas), np.array(rs)
    tol = math.radians(0.5)
    assert thetas.max() <= THETA_LIMITS[1] + tol and thetas.min() >= THETA_LIMITS[0] - tol
    assert rs.max() <= R_LIMITS[1] + 0.002 and rs.min() >= R_LIMITS[0] - 0.002
    # and it actually gets to both ends
    assert thetas.max() > THETA_LIMITS[1] - tol and thetas.min() < THETA_LIMITS[0] + tol
    assert rs.max() > R_LIMITS[1] - 0.002 and rs.min() < R_LIMITS[0] + 0.002


def test_pose_control_tracks_the_delta():
    env = PartExtractionEnv(obs_mode="state")
    obs, _ = env.reset(options={"initial_state": _row_of_parts(0.2, y=0.5)})
    for action in [(0.0, 1.0), (1.0, 0.0), (-0.5, -0.5)]:
        before = obs["state"][2:4].astype(np.float64)
        obs, *_ = env.step(action)
        moved = obs["state"][2:4] - before
        np.testing.assert_allclose(
            moved, [action[0] * math.radians(1.5), action[1] * 0.01], atol=2e-4
        )


def _row_of_parts(gap: float, y: float = 0.35) -> InitialState:
    """Parts 1-3 in a row 12 cm apart, part 0 ``gap`` to the right of part 3."""
    poses = ((0.0 + gap, y, 0.0), (-0.24, y, 0.0), (-0.12, y, 0.0), (0.0, y, 0.0))
    return InitialState(part_poses=poses)


@pytest.mark.parametrize("gap, expected", [(0.13, True), (0.1299, False), (0.12, False)])
def test_success_detected_exactly_at_13_cm(gap, expected):
    env = PartExtractionEnv(obs_mode="state")
    _, info = env.reset(options={"initial_state": _row_of_parts(gap)})
    assert info["success"] is expected
    obs, reward, terminated, truncated, info = env.step((0.0, 0.0))
    assert info["success"] is expected and terminated is expected and not truncated
    assert reward == (1.0 if expected else 0.0)
    centres = obs["state"][6:].reshape(4, 4)[:, :2]
    assert is_extracted(centres.astype(np.float64)) is expected or gap == 0.13


def test_separation_helpers():
    centres = np.array([[0, 0], [0.1, 0], [0.2, 0], [0.33, 0]])
    np.testing.assert_allclose(nearest_neighbour_distances(centres), [0.1, 0.1, 0.1, 0.13])
    assert is_extracted(centres)
    assert not is_extracted(centres, distance=0.1300001)
    assert SUCCESS_DISTANCE == 0.13


def test_truncates_at_max_steps():
    env = PartExtractionEnv(obs_mode="state", max_steps=5)
    env.reset(seed=0)
    flags = [env.step((0.0, 0.0))[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]


def test_initial_state_sets_are_fixed_and_disjoint():
    train, test = initial_states("train"), initial_states("test")
    assert len(train) == N_TRAIN == 60 and len(test) == N_TEST == 30
    assert initial_states("train", seed=0) == train
    assert initial_states("train", seed=1) != train
    train_poses = {s.part_poses for s in train}
    assert not train_poses & {s.part_poses for s in test}
    assert [s.index for s in train] == list(range(60))
    with pytest.raises(ConfigError):
        initial_states("validation")


def test_initial_state_roundtrip_and_reset_options():
    s = initial_states("test")[4]
    assert InitialState.from_dict(s.to_dict()) == s
    env = PartExtractionEnv(obs_mode="state")
    a, _ = env.reset(options={"initial_state": s})
    b, _ = env.reset(options={"initial_state": s.to_dict()})
    np.testing.assert_array_equal(a["state"], b["state"])
    c, _ = env.reset(options={"initial_state": 7})
    assert env.initial_state == initial_states("train")[7]
    with pytest.raises(ConfigError):
        env.reset(options={"initial_state": 60})


def test_initial_parts_touch_without_overlap():
    for s in initial_states("train")[:20]:
        polys = [transform(PART_SHAPES[i], *p) for i, p in enumerate(s.part_poses)]
        gaps = np.full((4, 4), np.inf)
        for i, j in itertools.combinations(range(4), 2):
            gaps[i, j] = gaps[j, i] = _polygon_gap(polys[i], polys[j])
        assert gaps.min() > -0.002, "parts overlap at reset"
        # every part touches (within 3 mm) at least one other: the group is a cluster
        assert np.all(gaps.min(axis=1) < 0.003)


def _polygon_gap(a: np.ndarray, b: np.ndarray) -> float:
    """Signed separation of two convex polygons (negative = overlap), by separating axes."""
    best = -np.inf
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        pa, pb = a @ normals.T, b @ normals.T
        gap = np.maximum(pb.min(0) - pa.max(0), pa.min(0) - pb.max(0))
        best = max(best, gap.max())
    return float(best)


def test_initial_state_distribution_matches_section_iii():
    rng = np.random.default_rng(2024)
    states = [sample_initial_state(rng) for _ in range(400)]
    xy = np.array([s.cluster_xy for s in states])
    angles = np.degrees([s.cluster_angle for s in states])
    # mean within 4 standard errors, variance within 25% of 20 cm^2 (truncation is ~1%)
    se = math.sqrt(CLUSTER_VARIANCE / len(states))
    assert np.all(np.abs(xy.mean(axis=0) - CLUSTER_MEAN) < 4 * se + 0.002)
    assert np.all(np.abs(xy.var(axis=0) / CLUSTER_VARIANCE - 1) < 0.25)
    assert angles.min() >= -15 and angles.max() <= 15 and angles.std() > 7
    # random order: every identity shows up in the target slot
    firsts = {s.slot_order[0] for s in states}
    assert firsts == {0, 1, 2, 3}


def test_canonical_slots_order_near_right_first():
    centres = np.array([[-0.05, 0.25], [0.05, 0.25], [-0.05, 0.35], [0.05, 0.35]])
    assert canonical_slots(centres) == [1, 0, 3, 2]


def test_bad_arguments_raise_clear_errors():
    with pytest.raises(ConfigError):
        PartExtractionEnv(obs_mode="pixels")
    env = PartExtractionEnv()
    with pytest.raises(RuntimeError):
        env.step((0, 0))
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step((0, 0, 0))
    with pytest.raises(ValueError):
        env.step((np.nan, 0))
