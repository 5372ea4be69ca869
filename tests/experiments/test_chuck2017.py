"""The Chuck et al. experiment at a tiny size: structure, provenance of every number, caching."""

import json

import numpy as np
import pytest

from demosift.errors import ConfigError
from demosift.experiments.chuck2017 import Chuck2017Config, Chuck2017Results, run_chuck2017
from demosift.experiments.chuck2017_report import summarize, write_report


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("chuck")
    config = Chuck2017Config.tiny()
    calls = []
    results = run_chuck2017(
        config, cache_dir=root / "cache", progress=lambda d, t, s: calls.append((d, t))
    )
    summary = write_report(results, root / "report")
    return config, results, summary, root, calls


def test_every_treatment_operator_and_seed_was_run(tiny_run):
    config, results, _, _, calls = tiny_run
    expected = {
        (d, op, t, s)
        for d in config.data_seeds
        for op in range(config.n_operators)
        for t in config.all_treatments
        for s in config.train_seeds
    }
    got = {
        (r["data_seed"], r["operator_index"], r["treatment"], r["train_seed"]) for r in results.runs
    }
    assert got == expected
    for r in results.runs:
        assert len(r["successes"]) == config.n_test_states
        assert r["success_rate"] == pytest.approx(np.mean(r["successes"]))
        assert np.isfinite(r["training_error"])
    assert calls[-1][0] == calls[-1][1]  # progress reached its total


def test_treatments_change_what_they_say(tiny_run):
    _, results, _, _, _ = tiny_run
    by = {(r["operator_index"], r["treatment"]): r for r in results.runs}
    ops = {o["operator_index"]: o for o in results.operators}
    for op in (0, 1):
        flagged = ops[op]["lcc_detection"]["flagged"]
        assert flagged > 0
        assert by[(op, "baseline")]["frames_changed"] == 0
        assert by[(op, "baseline")]["frames_removed"] == 0
        assert by[(op, "jitter")]["frames_changed"] > 0
        assert by[(op, "jitter")]["frames_removed"] == 0
        assert by[(op, "oracle")]["frames_changed"] > flagged
        # remove-all drops exactly the flagged frames and changes no control
        assert by[(op, "lcc_remove")]["frames_removed"] == flagged
        assert by[(op, "lcc_remove")]["frames_changed"] == 0
        # robot and expert replace at most the flagged frames, remove none
        for t in ("lcc_robot", "lcc"):
            assert 0 < by[(op, t)]["frames_changed"] <= flagged
            assert by[(op, t)]["frames_removed"] == 0
        # the reviewer removes a subset of the flagged frames
        assert 0 <= by[(op, "lcc_select")]["frames_removed"] <= flagged
        assert by[(op, "cbf")]["frames_changed"] == 0


def test_one_threshold_over_all_operators(tiny_run):
    """The paper applies one threshold to every frame, so operators get different shares."""
    _, results, _, _, _ = tiny_run
    thresholds = {o["lcc_detection"]["threshold"] for o in results.operators}
    assert len(thresholds) == 1
    shares = [o["lcc_detection"]["flagged_share"] for o in results.operators]
    assert shares[0] != shares[1]


def test_report_numbers_come_from_the_runs(tiny_run):
    _, results, summary, root, _ = tiny_run
    report = root / "report"
    for name in (
        "README.md",
        "index.html",
        "results.json",
        "curves.npz",
        "fig1_differences.png",
        "fig4_cv_error.png",
        "fig5_jitter_change.png",
    ):
        assert (report / name).exists(), name
    doc = json.loads((report / "results.json").read_text())
    assert doc["summary"]["n_units"] == 2
    # recompute the baseline mean from the raw runs
    rates = {}
    for r in doc["runs"]:
        if r["treatment"] == "baseline":
            rates.setdefault(r["operator"], []).append(r["success_rate"])
    mean = np.mean([np.mean(v) for v in rates.values()])
    assert doc["summary"]["success"]["baseline"]["mean"] == pytest.approx(mean)
    text = (report / "README.md").read_text()
    assert "Small-sample run" in text
    assert f"{100 * mean:.1f}" in text
    html = (report / "index.html").read_text()
    assert "data:image/png;base64," in html and "<table>" in html


def test_rerun_uses_cache_and_a_fresh_run_gives_the_same_numbers(tiny_run, tmp_path):
    config, results, _, root, _ = tiny_run
    again = run_chuck2017(config, cache_dir=root / "cache")
    assert again.cached_jobs == config.n_operators * len(config.data_seeds)
    assert [r["successes"] for r in again.runs] == [r["successes"] for r in results.runs]
    # recomputed from scratch, the jobs run through a backend (tasks, not the joblib pool)
    from demosift.backends import LocalBackend

    fresh = run_chuck2017(config, cache_dir=tmp_path / "fresh", backend=LocalBackend(n_jobs=1))
    assert fresh.cached_jobs == 0
    key = lambda r: (r["operator"], r["treatment"], r["train_seed"])  # noqa: E731
    got = {key(r): (r["successes"], r["training_error"]) for r in fresh.runs}
    want = {key(r): (r["successes"], r["training_error"]) for r in results.runs}
    assert got == want
    reloaded = Chuck2017Results.load(root / "report")
    assert summarize(reloaded)["success"] == summarize(results)["success"]


def test_config_rejects_unknown_names():
    with pytest.raises(ConfigError, match="Did you mean 'jitter'"):
        Chuck2017Config(treatments=("jiter",))
    with pytest.raises(ConfigError, match="unknown setting"):
        Chuck2017Config.from_dict({"n_operator": 3})
    with pytest.raises(ConfigError, match="Nyquist"):
        Chuck2017Config(cutoff_hz=2.0)


def test_several_data_seeds_in_parallel_workers(tmp_path):
    """Each data seed is simulated and scored outside the job pool (a nested pool deadlocked)."""
    config = Chuck2017Config.tiny(
        data_seeds=(0, 1), n_jobs=2, treatments=("baseline", "lcc"), cutoff_sweep=()
    )
    results = run_chuck2017(config, cache_dir=tmp_path)
    assert {(r["data_seed"], r["operator_index"]) for r in results.runs} == {
        (d, op) for d in (0, 1) for op in (0, 1)
    }


def test_auto_treatments_report_their_queries_rounds_and_budget_sweep(tiny_run):
    config, results, summary, root, _ = tiny_run
    auto = summary["auto"]
    assert set(auto["variants"]) >= {"seg_remove", "auto", "auto_b10", "auto_bauto"}
    for o in results.operators:
        info = o["auto"]
        assert info["auto"]["query_share"] == 0.0  # no expert, no query
        assert info["auto_b10"]["query_share"] <= 0.10 + 1e-9  # within the budget
        assert info["auto_b30"]["query_share"] >= info["auto_b10"]["query_share"]
        assert info["seg_remove"]["summary"]["rounds"] == 1
        assert 1 <= info["auto"]["summary"]["rounds"] <= 3
    by = {(r["operator_index"], r["treatment"]): r for r in results.runs}
    for op in range(config.n_operators):
        flagged = results.operators[op]["auto"]["seg_remove"]["summary"]["frames_removed"]
        assert by[(op, "seg_remove")]["frames_removed"] == flagged
    assert [row["budget"] for row in auto["budget_sweep"]] == [0.0, 0.05, 0.10, 0.20, 0.30]
    text = (root / "report" / "README.md").read_text()
    assert "Expert budget sweep" in text and "vs. no expert" in text


def test_training_options_reach_every_model_the_run_trains():
    """random_shift / weight_decay go to the fold models, the auto rounds and the rollout policy."""
    from demosift.experiments.chuck2017.run import (
        low_confidence_method,
        simulate_dataset,
        train_and_evaluate,
    )
    from demosift.experiments.chuck2017_auto import auto_method

    config = Chuck2017Config.tiny(policy="conv", random_shift=2, weight_decay=1e-3)
    options = {"iterations": 30, "batch_size": 32, "random_shift": 2, "weight_decay": 1e-3}
    assert config.train_options() == options
    assert Chuck2017Config.tiny(scoring_iterations=7).train_options(scoring=True)["iterations"] == 7
    assert "random_shift" not in Chuck2017Config.tiny().train_options()  # unset: TrainConfig's
    assert low_confidence_method(config, 0, None).train_kwargs == options
    assert auto_method(config, "auto", 0, {}).train_kwargs == options
    demos = simulate_dataset(config, 0)
    op = demos.select(demos.group_indices("operator")["op0"])
    op = op.with_annotations(source_row=np.arange(op.n_frames, dtype=np.int64))
    errors = {}
    for shift in (0, 2):
        cfg = Chuck2017Config.tiny(policy="conv", random_shift=shift, n_test_states=1)
        (run,) = train_and_evaluate(cfg, op, {"baseline": op}, 0)
        errors[shift] = run["training_error"]
    assert errors[0] != errors[2]  # the rollout policy trained on shifted images


def test_a_treatment_returning_another_ones_dataset_shares_its_policy(monkeypatch):
    """A refused repair hands back the baseline's dataset: one policy per seed, the same runs.

    Models at different positions of one batched ensemble differ in their weights' last bits,
    and closed-loop rollouts amplify that; an unchanged dataset must give a difference of 0.
    """
    import demosift.policies.training as training
    from demosift.experiments.chuck2017.run import simulate_dataset, train_and_evaluate

    trained = []
    real_fit = training.fit_policies

    def counting_fit(policies, *args, **kwargs):
        trained.append(len(policies))
        return real_fit(policies, *args, **kwargs)

    monkeypatch.setattr(training, "fit_policies", counting_fit)
    config = Chuck2017Config.tiny(
        treatments=("baseline", "jitter_targeted", "oracle"), train_seeds=(0, 1), n_test_states=2
    )
    demos = simulate_dataset(config, 0)
    op = demos.select(demos.group_indices("operator")["op0"])
    op = op.with_annotations(source_row=np.arange(op.n_frames, dtype=np.int64))
    other = op.with_actions(np.clip(op.actions * 0.5, -1, 1), step={"step": "halved"})
    treated = {"baseline": op, "jitter_targeted": op, "oracle": other}
    runs = train_and_evaluate(config, op, treated, 0)
    assert trained == [4]  # (baseline, oracle) x 2 seeds; jitter_targeted trains nothing
    assert [(r["treatment"], r["train_seed"]) for r in runs] == [
        (n, s) for n in ("baseline", "jitter_targeted", "oracle") for s in (0, 1)
    ]
    by = {(r["treatment"], r["train_seed"]): r for r in runs}
    for s in (0, 1):
        same, base = by[("jitter_targeted", s)], by[("baseline", s)]
        assert same["successes"] == base["successes"] and same["lengths"] == base["lengths"]
        assert same["training_error"] == base["training_error"]
    assert by[("oracle", 0)]["training_error"] != by[("baseline", 0)]["training_error"]


def test_a_report_shows_another_runs_budget_sweep_beside_its_cutoff_sweep(tiny_run, tmp_path):
    _, results, summary, root, _ = tiny_run
    write_report(results, tmp_path / "other", budget_sweep_from=root / "report")
    text = (tmp_path / "other" / "README.md").read_text()
    assert text.index("## Cutoff sweep") < text.rindex("## Expert budget sweep")
    assert "that run's own baseline" in text
    assert (tmp_path / "other" / "budget_sweep.png").stat().st_size > 0
    sweep = summary["auto"]["budget_sweep"]
    assert f"{100 * sweep[1]['difference']['mean']:+.1f}" in text
