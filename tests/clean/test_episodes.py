"""Episodes wrong from start to end: the median-score rule and the state-novelty rule."""

import numpy as np
import pytest

from demosift.clean.episodes import (
    bad_episodes,
    episode_scores,
    novel_episodes,
    state_novelty,
)


def _paths(n_episodes=48, length=30, planted=(5, 17, 30, 41), seed=0):
    """Every episode follows one path with noise; each planted one heads somewhere else."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, length)
    states = []
    for i in range(n_episodes):
        path = np.stack([t, t**2, np.zeros_like(t), np.sin(3 * t)], axis=1)
        if i in planted:  # heading for its own wrong goal throughout
            k = list(planted).index(i)
            path[:, 2] = (1.0 + 0.5 * k) * (t + 0.3) * (-1) ** k
        states.append(path + rng.normal(0, 0.05, path.shape))
    ends = np.cumsum([length] * n_episodes)
    return np.concatenate(states), ends, np.array(planted)


def test_the_novelty_rule_drops_the_demonstrations_that_went_elsewhere():
    states, ends, planted = _paths()
    groups = [f"op{i % 4}" for i in range(len(ends))]
    for g in (groups, None):
        novelty = state_novelty(states, ends, g)
        assert np.isfinite(novelty).all()
        drop = novel_episodes(novelty, ends)
        assert set(np.flatnonzero(drop)) == set(planted)


def test_the_novelty_rule_drops_nothing_when_everybody_did_the_same():
    states, ends, _ = _paths(planted=())
    drop = novel_episodes(state_novelty(states, ends, None), ends)
    assert not drop.any()


def test_the_median_rule_ignores_one_bad_run_but_not_a_bad_episode():
    ends = np.array([20, 40, 60])
    scores = np.full(60, 0.1)
    scores[5:12] = 9.0  # a run in episode 0: 7 of 20 frames
    scores[40:60] = 9.0  # episode 2 wrong throughout
    drop = bad_episodes(episode_scores(scores, ends), high=1.0)
    assert drop.tolist() == [False, False, True]


@pytest.mark.slow
def test_misread_goals_in_the_simulator_are_dropped_and_good_operators_kept():
    from demosift.sim.operators import OPERATOR_PROFILES, simulate_demonstrations, with_wrong_goal

    found = {}
    for p in (0.0, 0.2):
        profiles = with_wrong_goal(OPERATOR_PROFILES, p) if p else OPERATOR_PROFILES
        demos = simulate_demonstrations(
            n_operators=8, n_episodes=12, obs_mode="state", seed=11, profiles=profiles
        )
        planted = np.array(
            [any(e["mode"] == "wrong_goal" for e in m["events"]) for m in demos.episode_meta]
        )
        groups = [m["operator"] for m in demos.episode_meta]
        drop = novel_episodes(
            state_novelty(demos.observations["state"], demos.episode_ends, groups),
            demos.episode_ends,
        )
        found[p] = (drop, planted)
    drop, planted = found[0.0]
    assert not planted.any() and not drop.any()  # the ordinary operators keep everything
    drop, planted = found[0.2]
    assert planted.sum() >= 10 and drop.any()
    assert planted[drop].all()  # every dropped episode is a planted one
