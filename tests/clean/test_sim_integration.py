"""Cleaning simulated part-extraction demonstrations with the simulator's oracle expert."""

import numpy as np
import pytest

from demosift.clean import JitterCorrection, LowConfidenceCorrection, Pipeline
from demosift.data import load

operators = pytest.importorskip("demosift.sim.operators")
experts = pytest.importorskip("demosift.sim.experts")


@pytest.fixture(scope="module")
def sim_demos():
    return operators.simulate_demonstrations(n_operators=1, n_episodes=8, seed=3, obs_mode="state")


def test_oracle_expert_replaces_exactly_the_flagged_frames(sim_demos):
    expert = experts.PartExtractionExpert()
    lcc = LowConfidenceCorrection(
        n_folds=3,
        group_by=None,
        threshold="q0.9",
        expert=expert,
        train_kwargs={"iterations": 100},
    )
    before = sim_demos.actions.copy()
    result = Pipeline([lcc, JitterCorrection()]).clean(sim_demos)
    lcc_report = result.reports[0]
    flagged = lcc_report.is_issue
    assert flagged.any()
    assert np.array_equal(sim_demos.actions, before)
    lcc_only = lcc.treat(sim_demos, lcc_report).demos
    rows = np.flatnonzero(flagged)
    np.testing.assert_array_equal(lcc_only.actions[rows], expert.correct(sim_demos, rows))
    np.testing.assert_array_equal(lcc_only.actions[~flagged], before[~flagged])
    assert result.demos.n_frames == sim_demos.n_frames
    assert result.reports[1].info["control_hz"] == pytest.approx(1 / 0.35)


def test_cli_oracle_on_simulated_data(sim_demos, tmp_path):
    from demosift.cli import main

    data = sim_demos.save(tmp_path / "sim.npz")
    out = tmp_path / "clean.npz"
    args = ["clean", data, "-o", out, "--lcc", "--oracle", "--folds", "3", "--group-by",
            "none", "--iterations", "50", "--threshold", "q0.9"]  # fmt: skip
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    assert exc.value.code == 0
    cleaned = load(out)
    changed = np.any(cleaned.actions != sim_demos.actions, axis=1)
    assert changed.any() and cleaned.annotations["low_confidence"][changed].all()
