"""The auto variants that isolate the episode rules, and planted misread-goal data (tiny runs)."""

import numpy as np
import pytest

from demosift.data.labels import MISTAKE_OBSTRUCTIVE
from demosift.errors import ConfigError
from demosift.experiments.cache import config_fingerprint
from demosift.experiments.chuck2017 import Chuck2017Config, run_chuck2017
from demosift.experiments.chuck2017.config import CACHE_VERSION, main_treatments
from demosift.experiments.chuck2017.run import simulate_dataset
from demosift.experiments.chuck2017.treatments import TreatmentContext
from demosift.experiments.chuck2017_auto import (
    _same_as_auto_before,
    auto_method,
    planted_episodes,
)
from demosift.experiments.chuck2017_report import write_report

VARIANTS = ("baseline", "seg_remove", "auto_noep", "auto", "auto_coherent")


@pytest.fixture(scope="module")
def planted_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("variants")
    config = Chuck2017Config.tiny(treatments=VARIANTS, cutoff_sweep=(), p_wrong_goal=0.3)
    results = run_chuck2017(config, cache_dir=root / "cache")
    summary = write_report(results, root / "report")
    return config, results, summary, root


def test_p_wrong_goal_off_keeps_the_fingerprint_and_is_checked():
    config = Chuck2017Config.tiny()
    values = {k: v for k, v in config.to_dict().items() if k not in ("n_jobs", "data_seeds")}
    del values["p_wrong_goal"]  # a configuration from before the setting
    assert config.fingerprint() == config_fingerprint(values, CACHE_VERSION)
    assert Chuck2017Config.tiny(p_wrong_goal=0.1).fingerprint() != config.fingerprint()
    assert Chuck2017Config.from_dict(config.to_dict()) == config
    for bad in (-0.1, 1.0):
        with pytest.raises(ConfigError, match="p_wrong_goal"):
            Chuck2017Config.tiny(p_wrong_goal=bad)


def test_p_wrong_goal_plants_whole_misread_goal_episodes():
    normal = simulate_dataset(Chuck2017Config.tiny(), 0)
    planted = simulate_dataset(Chuck2017Config.tiny(p_wrong_goal=0.5), 0)
    assert not planted_episodes(normal).any()
    bad = planted_episodes(planted)
    assert 0 < bad.sum() < planted.n_episodes
    obstructive = np.asarray(planted.annotations["mistake"]) == MISTAKE_OBSTRUCTIVE
    share = np.array([obstructive[s].mean() for s in planted.episode_slices()])
    assert share[bad].mean() > 0.5 > share[~bad].mean()  # wrong from start to end


def test_variants_differ_from_auto_only_in_their_episode_rules():
    config = Chuck2017Config.tiny()
    auto = auto_method(config, "auto", 0, {})
    noep = auto_method(config, "auto_noep", 0, {})
    coherent = auto_method(config, "auto_coherent", 0, {})
    segments = auto_method(config, "seg_remove", 0, {})
    assert (auto.drop_episodes, auto.coherent_episodes, auto.max_rounds) == (True, False, 3)
    assert (noep.drop_episodes, noep.coherent_episodes, noep.max_rounds) == (False, False, 3)
    assert (coherent.drop_episodes, coherent.coherent_episodes) == (True, True)
    assert (segments.drop_episodes, segments.max_rounds) == (False, 1)
    assert "auto_noep" not in main_treatments() and "auto_coherent" not in main_treatments()
    assert "auto" in main_treatments()  # the defaults are the same as before


class _Report:
    def __init__(self, dropped):
        self.info = {"rounds": [{"episodes_dropped_by": {"median_error": dropped}}]}


def test_auto_noep_reuses_auto_only_when_no_episode_was_dropped():
    config = Chuck2017Config.tiny(treatments=("auto_noep", "auto"))
    for dropped, same in (([], True), ([3], False)):
        ctx = TreatmentContext(config, None, 0, None, None)
        ctx._memo[("treated", "auto")] = object()
        ctx.reports["auto:auto"] = _Report(dropped)
        assert _same_as_auto_before(ctx, "auto_noep") is same
    alone = Chuck2017Config.tiny(treatments=("auto_noep",))
    assert not _same_as_auto_before(TreatmentContext(alone, None, 0, None, None), "auto_noep")


def test_a_variant_that_cleans_as_auto_shares_its_data_and_rollouts(planted_run, tmp_path):
    config, results, _, _ = planted_run
    by = {(r["operator_index"], r["treatment"], r["train_seed"]): r for r in results.runs}
    for o in results.operators:
        info = o["auto"]
        for name in ("auto_noep", "auto_coherent"):
            if info[name]["same_as"] == "auto":
                assert info[name]["data_digest"] == info["auto"]["data_digest"]
                for s in config.train_seeds:
                    got, want = (
                        by[(o["operator_index"], name, s)],
                        by[(o["operator_index"], "auto", s)],
                    )
                    assert got["successes"] == want["successes"]
    # computed on its own, auto_noep cleans to the very data auto did where auto dropped nothing
    alone = Chuck2017Config.tiny(
        treatments=("baseline", "auto_noep"), cutoff_sweep=(), p_wrong_goal=0.3
    )
    fresh = run_chuck2017(alone, cache_dir=tmp_path)
    for o, f in zip(results.operators, fresh.operators):
        assert f["auto"]["auto_noep"]["same_as"] is None
        if not any(r["episodes_dropped"] for r in o["auto"]["auto"]["rounds"]):
            assert f["auto"]["auto_noep"]["data_digest"] == o["auto"]["auto"]["data_digest"]


def test_the_report_counts_planted_and_good_episodes_and_compares_with_auto(planted_run):
    _, results, summary, root = planted_run
    section = summary["auto"]
    planted = sum(o["auto"]["planted_episodes"] for o in results.operators)
    assert section["planted_episodes"] == planted > 0
    for name in ("seg_remove", "auto_noep", "auto_coherent"):
        row = section["variants"][name]
        assert row["versus_auto"] is not None
        dropped = sum(o["auto"][name]["episodes"]["planted_dropped"] for o in results.operators)
        assert row["planted_dropped"] == dropped
    assert section["variants"]["seg_remove"]["planted_dropped"] == 0  # no episode rule
    assert section["variants"]["auto"]["versus_auto"] is None
    text = (root / "report" / "README.md").read_text()
    assert "Planted demonstrations of a misread goal" in text
    assert "vs. Auto (no expert)" in text


def test_planting_on_a_task_whose_simulate_cannot_plant_is_one_config_error(monkeypatch):
    import dataclasses

    from demosift.experiments.tasks import TASKS, get_task

    def simulate(n_operators, n_episodes, image_size, seed, n_jobs):  # no p_wrong_goal
        raise AssertionError("must not be called with planting on")

    task = dataclasses.replace(get_task("part_extraction"), name="no_planting", simulate=simulate)
    monkeypatch.setitem(TASKS, "no_planting", task)
    config = Chuck2017Config.paper(task="no_planting", p_wrong_goal=0.1)
    with pytest.raises(ConfigError, match="p_wrong_goal=0.1: task 'no_planting'"):
        simulate_dataset(config, 0)
