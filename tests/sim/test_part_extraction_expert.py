"""The scripted part-extraction expert: success rate, acting from the state alone, corrections."""

from __future__ import annotations

import numpy as np
import pytest

from demosift.data.demonstrations import Demonstrations
from demosift.errors import DatasetError
from demosift.sim.experts import PartExtractionExpert
from demosift.sim.part_extraction import STATE_DIM, PartExtractionEnv, sample_initial_state


def _rollout(expert, env, state):
    obs, _ = env.reset(options={"initial_state": state})
    states, actions, phases = [], [], []
    for _ in range(env.max_steps):
        states.append(obs["state"])
        phases.append(expert.plan(obs["state"]).phase)
        actions.append(expert.act(obs["state"]))
        obs, _, terminated, truncated, info = env.step(actions[-1])
        if terminated or truncated:
            break
    return np.array(states), np.array(actions), phases, info["success"]


def test_expert_extracts_a_part_from_random_initial_states():
    # the full figure (200 states) is measured by benchmarks/bench_sim.py; here a sample of 12
    rng = np.random.default_rng(77)
    env, expert = PartExtractionEnv(obs_mode="state"), PartExtractionExpert()
    results = [_rollout(expert, env, sample_initial_state(rng))[3] for _ in range(12)]
    assert sum(results) >= 11


def test_expert_phases_run_align_insert_sweep():
    env, expert = PartExtractionEnv(obs_mode="state"), PartExtractionExpert()
    _, _, phases, success = _rollout(expert, env, sample_initial_state(np.random.default_rng(3)))
    assert success
    first = {p: phases.index(p) for p in ("align", "insert", "sweep")}
    assert first["align"] < first["insert"] < first["sweep"]
    assert phases[-1] == "sweep"


def _as_demos(states, actions):
    return Demonstrations(
        actions=actions,
        episode_ends=[len(actions)],
        observations={"state": states},
    )


def test_act_uses_the_state_alone_and_correct_agrees():
    env, expert = PartExtractionEnv(obs_mode="state"), PartExtractionExpert()
    states, actions, _, _ = _rollout(expert, env, sample_initial_state(np.random.default_rng(4)))
    # a fresh expert object, a copy of the state vector: same control
    other = PartExtractionExpert()
    np.testing.assert_array_equal(other.act(states[5].copy()), actions[5])
    assert np.all(np.hypot(actions[:, 0], actions[:, 1]) <= 1 + 1e-6)
    demos = _as_demos(states, actions)
    rows = np.array([9, 2, 2, 0, len(states) - 1])  # unsorted, repeated
    np.testing.assert_array_equal(expert.correct(demos, rows), actions[rows])
    np.testing.assert_array_equal(expert.act_batch(states), actions)
    assert expert.correct(demos, []).shape == (0, 2)


def test_correct_rejects_datasets_without_a_part_extraction_state():
    expert = PartExtractionExpert()
    wrong = Demonstrations(
        actions=np.zeros((3, 2)), episode_ends=[3], observations={"state": np.zeros((3, 4))}
    )
    with pytest.raises(DatasetError, match="PartExtraction"):
        expert.correct(wrong, [0])
    no_state = Demonstrations(actions=np.zeros((3, 2)), episode_ends=[3])
    with pytest.raises(DatasetError, match="state"):
        expert.correct(no_state, [0])
    with pytest.raises(ValueError):
        expert.act(np.zeros(STATE_DIM + 1))


@pytest.mark.slow
def test_expert_succeeds_on_at_least_95_percent_of_200_random_states():
    rng = np.random.default_rng(20170)  # the benchmark's seed
    env, expert = PartExtractionEnv(obs_mode="state"), PartExtractionExpert()
    results = [_rollout(expert, env, sample_initial_state(rng))[3] for _ in range(200)]
    assert np.mean(results) >= 0.95
