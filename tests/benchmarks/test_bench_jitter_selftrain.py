"""The self-trained jitter scores of ``benchmarks/bench_jitter_detection.py --selftrain`` (issue
11): cross-fitted by episode, seeded, and better than chance on simulated operators. They are a
measurement, not a library detector (they did not beat the response score; benchmarks/README.md).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from demosift.clean.jitter_targeted import TargetedJitterCorrection
from demosift.data.labels import MISTAKE_JITTER, MISTAKE_OBSTRUCTIVE
from demosift.experiments.stats import auroc

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_jitter_detection.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_jitter_detection", _PATH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_crossfit_never_scores_a_frame_with_its_own_episode(bench):
    # each episode's frames share a random label and a feature that names the episode: a model
    # that saw the episode predicts its label perfectly, one that did not can only guess
    rng = np.random.default_rng(0)
    n_episodes, length = 40, 30
    episode = np.repeat(np.arange(n_episodes), length)
    label_of_episode = rng.integers(0, 2, n_episodes)
    labels = label_of_episode[episode]
    features = (episode + 0.01 * rng.standard_normal(len(episode)))[:, None]
    proba = bench.crossfit_proba(features, labels, episode, n_folds=5)
    np.testing.assert_array_equal(proba, bench.crossfit_proba(features, labels, episode, n_folds=5))
    assert proba.shape == (len(labels), 2)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    assert auroc(proba[:, 1], labels == 1) < 0.75
    from sklearn.ensemble import HistGradientBoostingClassifier

    seen = HistGradientBoostingClassifier(max_iter=100, random_state=0).fit(features, labels)
    assert auroc(seen.predict_proba(features)[:, 1], labels == 1) > 0.95  # what a leak gives


@pytest.fixture(scope="module")
def operators():
    from demosift.sim.operators import simulate_demonstrations

    # the 8 simulated operators, 2 episodes each (16 episodes, about 900 frames), scored as one
    return simulate_demonstrations(8, 2, seed=3, obs_mode="state")


def test_selftrain_ranks_jitter_above_clean_frames(bench, operators):
    report = TargetedJitterCorrection(check=False).score(operators)
    response = np.asarray(report.scores)
    flags = np.asarray(report.is_issue, dtype=bool)
    first = bench.selftrain_scores(operators, response, flags)
    # seeded: the neighbour residual's folds (the classifier's are checked above)
    np.testing.assert_array_equal(first["residual"], bench.neighbour_residual(operators))
    mistake = np.asarray(operators.annotations["mistake"])
    jitter = mistake == MISTAKE_JITTER
    clean = ~jitter & (mistake != MISTAKE_OBSTRUCTIVE)
    assert jitter.sum() > 20 and set(np.unique(first["labels"])) == {0, 1, 2}
    rows = jitter | clean
    assert auroc(first["selftrain"][rows], jitter[rows]) > 0.7


def test_the_simulation_cache_is_keyed_on_the_code_and_reads_back_what_it_wrote(
    bench, tmp_path, monkeypatch
):
    from demosift.experiments.cache import code_fingerprint

    monkeypatch.setitem(bench.CACHE, "dir", str(tmp_path))
    first = bench.simulate("part", 3, 1, 1)
    (written,) = tmp_path.glob("*.h5")
    again = bench.simulate("part", 3, 1, 1)  # read back from the file
    np.testing.assert_array_equal(first.actions, again.actions)
    monkeypatch.setattr("demosift.experiments.cache.code_fingerprint", lambda: "other code")
    assert code_fingerprint() != "other code"
    bench.simulate("part", 3, 1, 1)  # another version of the code: a new file, not the stale one
    assert len(list(tmp_path.glob("*.h5"))) == 2 and written.exists()
