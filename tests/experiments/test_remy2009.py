"""The Remy et al. reproduction: a seconds-long configuration end to end; the full run is slow."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from demosift.experiments.remy2009 import (
    PAPER_TABLE3,
    SETS,
    Remy2009Config,
    Remy2009Results,
    run_remy2009,
    wilson_interval,
)
from demosift.experiments.remy2009_report import table1_phase, write_remy2009_report


def table1_phase_text(results: Remy2009Results) -> str:
    header, rows = table1_phase(results)
    return " | ".join(header + [cell for row in rows for cell in row])


@pytest.fixture(scope="module")
def small_results():
    return run_remy2009(Remy2009Config.small())


def test_small_run_structure(small_results):
    r = small_results
    assert len(r.runs) == 1
    run = r.runs[0]
    for b in (1, 2):
        cbf = run["cbf"][b]
        assert len(cbf["trajectories"]) == 12
        assert 0 <= cbf["type_i"] <= 9 and 0 <= cbf["type_ii"] <= 3
        # Type I / II are what the kept set says about the labels
        kept = set(cbf["kept"])
        labels = dict(zip(cbf["trajectories"], cbf["labels"]))
        assert cbf["type_i"] == sum(labels[t] == "good" and t not in kept for t in labels)
        assert cbf["type_ii"] == sum(labels[t] == "bad" and t in kept for t in labels)
        assert sorted(t for s in cbf["candidate_sets"] for t in s) == sorted(cbf["trajectories"])
    sets = run["sets"]
    assert sets["A"]["trajectories"] == list(range(1, 10))
    assert sets["B"]["trajectories"] == [*range(1, 10), 19, 20, 21]
    assert sets["C"]["trajectories"] == list(range(10, 19))
    assert sets["E"]["trajectories"] == sorted(run["cbf"][2]["kept"])
    for name in ("A", "B", "CBF1", "C", "D", "E"):
        assert len(sets[name]["outcomes"]) == 12
        assert sets[name]["success_paper"] == sum(sets[name]["outcomes"][: sets[name]["n_paper"]])
        fit = sets[name]["fit"]
        assert np.array(fit["learn_rate"]).shape == (4, 3)
        # a larger tolerance can only count more samples within it... for the same network;
        # here each tolerance has its own network, so only the range is checked
        assert np.all((np.array(fit["learn_rate"]) >= 0) & (np.array(fit["learn_rate"]) <= 100))
    assert sets["A"]["n_paper"] == 9 and sets["C"]["n_paper"] == 12


def test_tables_and_report(small_results, tmp_path):
    t3 = small_results.table3()
    assert set(t3) == set(PAPER_TABLE3) | {"CBF1", "CBF1-M", "E-M", "CBF1-P", "E-P"}
    t1 = small_results.table1()
    for b in (1, 2):  # the majority rule's Table I entries say what its kept set says
        cbf = small_results.runs[0]["cbf"][b]
        labels = dict(zip(cbf["trajectories"], cbf["labels"]))
        kept = set(cbf["majority"]["kept"])
        assert t1[b]["majority"]["type_ii"] == [
            sum(labels[t] == "bad" and t in kept for t in labels)
        ]
        assert small_results.runs[0]["sets"][SETS[b][3]]["trajectories"] == sorted(kept)
        # the phase distance's rules likewise; the trained set is the configured rule's
        phase = cbf["phase"]
        assert set(phase["rules"]) == {"components", "majority", "outlier", "gamma_null"}
        for rule, entry in phase["rules"].items():
            kept = set(entry["kept"])
            assert entry["type_i"] == sum(labels[t] == "good" and t not in kept for t in labels)
            assert t1[b]["phase"][rule]["type_ii"] == [
                sum(labels[t] == "bad" and t in kept for t in labels)
            ]
        trained = small_results.runs[0]["sets"][SETS[b][4]]["trajectories"]
        assert trained == sorted(phase["rules"]["majority"]["kept"])
        d = np.asarray(phase["distance"])
        assert d.shape == (12, 12) and np.allclose(d, d.T)
        assert 0 <= small_results.score_ranking()[b]["phase_auroc_mean"] <= 1
    out = write_remy2009_report(small_results, tmp_path / "report")
    names = sorted(p.name for p in (out / "figures").iterdir())
    for fig in ("fig05", "fig06", "fig12", "fig13", "fig14", "fig15"):
        assert any(n.startswith(fig) for n in names)
    md = (out / "README.md").read_text()
    assert "Table I" in md and "Table II" in md and "Table III" in md
    assert "7/9 = 78%" in md  # the paper's number printed beside ours
    assert "majority rule: Type II" in md
    assert "Table I with the phase distance" in md and "majority (trained)" in md
    html = (out / "index.html").read_text()
    assert "data:image/png;base64," in html and "<img src='figures" not in html
    data = json.loads((out / "results.json").read_text())
    assert data["table1"]["1"]["n_good"] == 9
    with pytest.raises(FileExistsError):
        write_remy2009_report(small_results, out)
    # the report can be re-rendered from results.json alone
    from demosift.experiments.remy2009_report import load_remy2009_results

    again = load_remy2009_results(out)
    assert again.table1() == small_results.table1()
    assert again.table3() == small_results.table3()
    assert again.score_ranking() == small_results.score_ranking()
    write_remy2009_report(again, out, overwrite=True)
    # results written before a rule was added still load and report the rules they have
    for run in data["runs"]:
        for entry in run["cbf"].values():
            del entry["phase"]["rules"]["gamma_null"]
    older = Remy2009Results.from_dict(data)
    assert set(older.table1()[1]["phase"]) == {"components", "majority", "outlier"}
    assert "gamma null" not in table1_phase_text(older)
    assert "gamma null" in table1_phase_text(small_results)


def test_same_config_same_results():
    cfg = Remy2009Config(seeds=(3,), epochs=1, rollouts=12, max_steps=60, alpha_ablation=None)
    a, b = run_remy2009(cfg), run_remy2009(cfg)
    assert a.runs[0]["cbf"] == b.runs[0]["cbf"]
    assert a.runs[0]["sets"]["E"]["outcomes"] == b.runs[0]["sets"]["E"]["outcomes"]


def test_wilson_interval():
    low, high = wilson_interval(7, 9)
    assert 0.4 < low < 0.78 < high < 0.97
    assert wilson_interval(0, 10)[0] == pytest.approx(0.0, abs=1e-12)


def test_cli_quick(tmp_path):
    from demosift.cli import app

    out = tmp_path / "rep"
    result = CliRunner().invoke(app, ["reproduce", "remy2009", "-o", str(out), "--quick"])
    assert result.exit_code == 0, result.output
    assert (out / "index.html").exists() and "Table III" in result.output


@pytest.mark.slow
def test_full_run(tmp_path):
    results = run_remy2009(Remy2009Config())
    out = write_remy2009_report(results, tmp_path / "full")
    t1 = results.table1()
    assert all(0 <= t1[b]["type_i_mean"] <= 9 for b in (1, 2))
    assert (out / "README.md").exists()


# ------------------------------------------------------------------ the paper's learner
def _line_demos():
    """Demos whose increments are smooth functions of the state, for the per-axis networks."""
    from demosift.data.demonstrations import Demonstrations

    rng = np.random.default_rng(0)
    states = rng.uniform(-1, 1, size=(400, 6))
    actions = np.c_[
        0.5 * np.tanh(states[:, 0]),
        -0.3 * states[:, 1],
        0.2 * np.sin(states[:, 2]),
        -np.ones(400),
    ]
    actions[[99, 199, 299, 399], 3] = 1.0
    return Demonstrations(actions, [100, 200, 300, 400], observations={"state": states})


def test_axis_nets_learn_and_report_table2(tmp_path):
    from demosift.experiments.remy2009_nets import AxisNets

    demos = _line_demos()
    net = AxisNets(epochs=25, n_hidden=8, seed=1)
    fit = net.fit(demos)
    mse = np.array(fit.mse)
    assert mse.shape == (4, 3) and np.all(mse < 0.01)  # well below the targets' variance
    # the learn rate is what it says: the share of samples within the tolerance
    pred = net.predict(demos.observations["state"], tolerance=0.05)
    within = (np.abs(pred - demos.actions[:, :3]) <= 0.05).mean(axis=0) * 100
    assert np.allclose(within, fit.learn_rate[2])
    assert fit.chosen == [fit.tolerances[int(np.argmin(mse[:, a]))] for a in range(3)]
    # the grasp rule fires at the demonstrated grasp views, not at a far-off one
    state = demos.observations["state"]
    assert net.wants_grasp(state[99])
    assert not net.wants_grasp(np.r_[state[99][:3], -50, -50, -50])
    act = net.act({"state": np.r_[state[0][:3], 5.0, 5.0, 5.0]})
    assert act.shape == (4,) and act[3] == -1.0
    loaded = AxisNets.load(net.save(tmp_path / "nets.npz"))
    assert np.array_equal(loaded.predict(state[:10]), net.predict(state[:10]))
    # seeded: the same seed gives the same networks
    again = AxisNets(epochs=25, n_hidden=8, seed=1)
    again.fit(demos)
    assert np.array_equal(again.predict(state[:10]), net.predict(state[:10]))


def test_axis_nets_tolerance_zeroes_small_errors():
    from demosift.experiments.remy2009_nets import AxisNets

    demos = _line_demos()
    loose = AxisNets(epochs=8, tolerances=(0.5,), seed=0)
    tight = AxisNets(epochs=8, tolerances=(0.0,), seed=0)
    # with a 0.5 error limit almost every sample is "learnt" and barely moves the weights
    assert np.mean(loose.fit(demos).mse) > np.mean(tight.fit(demos).mse)


def test_axis_nets_restarts_keep_the_lowest_error(tmp_path):
    """Several seeded restarts: the first is the single network, the kept one has the least MSE."""
    from demosift.experiments.remy2009_nets import AxisNets

    demos = _line_demos()
    state = demos.observations["state"]
    single = AxisNets(epochs=10, n_hidden=4, seed=3)
    one = single.fit(demos)
    many = AxisNets(epochs=10, n_hidden=4, seed=3, n_restarts=4)
    fit = many.fit(demos)
    every = np.array(fit.mse_restarts)  # (tolerance, axis, restart)
    assert every.shape == (4, 3, 4)
    # restart 0 is exactly the single network (same draws, same sample order)
    assert np.array_equal(every[:, :, 0], np.array(one.mse))
    # Table II reports each (tolerance, axis)'s best restart; the controller uses the best overall
    assert np.array_equal(np.array(fit.mse), every.min(axis=2))
    assert np.array_equal(np.array(fit.restart), every.argmin(axis=2))
    err = many.predict(state) - demos.actions[:, :3]
    assert np.allclose((err**2).mean(axis=0), every.min(axis=(0, 2)))
    single_err = single.predict(state) - demos.actions[:, :3]
    assert np.all((err**2).mean(axis=0) <= (single_err**2).mean(axis=0))
    # restarts differ from each other (their own initial weights)
    assert len(np.unique(every[0, 0])) == 4
    # per-tolerance prediction uses that tolerance's best restart, and survives save / load
    loaded = AxisNets.load(many.save(tmp_path / "nets.npz"))
    for tol in (None, 0.05):
        assert np.array_equal(loaded.predict(state[:20], tol), many.predict(state[:20], tol))


def test_axis_nets_heldout_selection_scores_unseen_demonstrations():
    """select_by='heldout' picks by the error on demonstrations each fold did not train on."""
    from demosift.errors import ConfigError
    from demosift.experiments.remy2009_nets import AxisNets

    demos = _line_demos()
    net = AxisNets(epochs=6, n_hidden=4, seed=2, n_restarts=3, select_by="heldout")
    fit = net.fit(demos)
    heldout, train = np.array(fit.heldout_mse), np.array(fit.mse)
    assert heldout.shape == train.shape == (4, 3)
    # held-out frames were not trained on: their error is the larger one (on average)
    assert heldout.mean() > train.mean()
    # the controller's tolerance per axis is the held-out error's argmin
    assert fit.chosen == [fit.tolerances[int(np.argmin(heldout[:, a]))] for a in range(3)]
    # deterministic
    again = AxisNets(epochs=6, n_hidden=4, seed=2, n_restarts=3, select_by="heldout")
    assert again.fit(demos).heldout_mse == fit.heldout_mse
    with pytest.raises(ConfigError, match="select_by"):
        AxisNets(select_by="validation")
    with pytest.raises(ConfigError, match="cannot be combined"):
        AxisNets(select_by="rollout", combine="mean")


def test_merge_results_joins_seeds(small_results):
    from dataclasses import replace

    from demosift.errors import ConfigError
    from demosift.experiments.remy2009 import Remy2009Results, merge_results

    other = Remy2009Results(
        replace(small_results.config, seeds=(5,)),
        [{**small_results.runs[0], "seed": 5}],
        dict(small_results.timings),
    )
    merged = merge_results([small_results, other])
    assert merged.config.seeds == (0, 5) and len(merged.runs) == 2
    assert merged.timings["cbf"] == pytest.approx(2 * small_results.timings["cbf"])
    assert merged.table1()[1]["type_i"] == 2 * small_results.table1()[1]["type_i"]
    with pytest.raises(ConfigError, match="seed appears"):
        merge_results([small_results, small_results])
    with pytest.raises(ConfigError, match="epochs"):
        merge_results([small_results, replace(other, config=replace(other.config, epochs=9))])


def test_axis_nets_rollout_selection_keeps_the_restart_that_grasps_most():
    """select_by='rollout' rolls each restart out from the training episodes' own situations."""
    from demosift.errors import DatasetError
    from demosift.experiments.remy2009_nets import AxisNets, rollout
    from demosift.sim.reach_grasp_operator import simulate_reach_grasp_demos

    demos = simulate_reach_grasp_demos(2, 0, seed=4)
    demos = demos.select(np.flatnonzero(demos.meta_column("behaviour") == 2))
    net = AxisNets(epochs=4, seed=1, n_restarts=3, select_by="rollout", n_own_starts=1)
    fit = net.fit(demos)
    own = fit.own_successes
    assert len(own) == 3 and all(0 <= k <= 2 * demos.n_episodes for k in own)
    total_mse = np.array(fit.mse_restarts).min(axis=0).sum(axis=0)  # per restart
    best = min(range(3), key=lambda r: (-own[r], total_mse[r]))
    assert np.all(np.array(fit.restart) == best)
    # the kept controller is the one that was counted: replaying the episodes' own situations
    own_only = sum(
        rollout(net, 2, target=m["target"], start=m["start"], seed=2 * i).success
        for i, m in enumerate(demos.episode_meta)
    )
    assert own_only <= own[best]
    from demosift.data.demonstrations import Demonstrations

    bare = Demonstrations(
        demos.actions, demos.episode_ends, observations={"state": demos.frames("state")}
    )
    with pytest.raises(DatasetError, match="select_by='rollout' needs"):
        AxisNets(epochs=1, n_restarts=2, select_by="rollout").fit(bare)


def test_axis_nets_mean_combines_every_restart(tmp_path):
    from demosift.experiments.remy2009_nets import AxisNets

    demos = _line_demos()
    state = demos.observations["state"][:30]
    best = AxisNets(epochs=5, n_hidden=4, seed=5, n_restarts=3)
    mean = AxisNets(epochs=5, n_hidden=4, seed=5, n_restarts=3, combine="mean")
    best.fit(demos)
    fit = mean.fit(demos)
    every = np.array(fit.mse_restarts)  # (tolerance, axis, restart)
    # by hand: each restart's own lowest-MSE tolerance per axis, outputs averaged
    n_tol = every.shape[0]
    by_hand = np.zeros((len(state), 3))
    for r in range(3):
        best._chosen = np.array(
            [r * 3 * n_tol + a * n_tol + np.argmin(every[:, a, r]) for a in range(3)]
        )
        by_hand += best.predict(state) / 3
    assert np.allclose(mean.predict(state), by_hand)
    loaded = AxisNets.load(mean.save(tmp_path / "mean.npz"))
    assert np.array_equal(loaded.predict(state), mean.predict(state))


def test_the_paper_filter_stays_the_ks_statistic():
    """The experiment reads the KS arrays of its paper filter; the phase arm has its own switch."""
    from demosift.errors import ConfigError

    with pytest.raises(ConfigError, match="phase_statistic"):
        Remy2009Config(cbf={"statistic": "phase"})
