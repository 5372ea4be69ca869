"""The Chuck et al. protocol on the second task (FetchPush): wiring, report, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

pytest.importorskip(
    "gymnasium_robotics", reason="the FetchPush task needs the [fetch] extra (gymnasium-robotics)"
)

from demosift.cli import app  # noqa: E402
from demosift.errors import ConfigError  # noqa: E402
from demosift.experiments.fetchpush import (  # noqa: E402
    CUTOFF_SWEEP_HZ,
    JITTER_CUTOFF_HZ,
    POLICY_HIDDEN_SIZES,
    POLICY_ITERATIONS,
    fetchpush_config,
)


@pytest.fixture(scope="module")
def tiny_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("fetchpush") / "report"
    result = CliRunner().invoke(
        app,
        ["reproduce", "fetchpush", "-o", str(out), "--scale", "tiny", "--test-states", "2"],
        catch_exceptions=False,
    )
    assert result.exit_code == 0, result.output
    return out, json.loads((out / "results.json").read_text()), result.output


def test_reproduce_lists_the_task_beside_the_papers():
    result = CliRunner().invoke(app, ["reproduce", "--help"])
    assert result.exit_code == 0
    for name in ("chuck2017", "remy2009", "fetchpush"):
        assert name in result.output


def test_presets_carry_the_task_settings():
    paper = fetchpush_config("paper")
    assert (paper.task, paper.policy, paper.max_steps) == ("fetch_push", "mlp", 200)
    assert (paper.n_operators, paper.n_episodes, paper.n_test_states) == (8, 60, 30)
    assert paper.cutoff_hz == pytest.approx(1.75) == pytest.approx(JITTER_CUTOFF_HZ)
    assert paper.cutoff_sweep == CUTOFF_SWEEP_HZ and max(CUTOFF_SWEEP_HZ) < 12.5
    with pytest.raises(ConfigError, match="scale"):
        fetchpush_config("huge")
    with pytest.raises(ConfigError, match="Nyquist"):
        fetchpush_config("tiny", cutoff_hz=13.0)


def test_presets_carry_the_policy_recipe_but_score_with_the_library_defaults():
    from demosift.policies.config import DEFAULT_ITERATIONS

    paper = fetchpush_config("paper")
    assert (paper.hidden_sizes, paper.iterations) == (POLICY_HIDDEN_SIZES, POLICY_ITERATIONS)
    # the detector's fold models are not tuned to the task: default steps, rate and batch
    assert paper.scoring_iterations == DEFAULT_ITERATIONS
    assert paper.lr is None and paper.batch_size is None
    assert fetchpush_config("tiny").hidden_sizes == POLICY_HIDDEN_SIZES
    with pytest.raises(ConfigError, match="hidden_sizes"):
        fetchpush_config("tiny", policy="conv")
    with pytest.raises(ConfigError, match="hidden_sizes"):
        fetchpush_config("tiny", hidden_sizes=(0,))


def test_every_treatment_ran_on_the_fetch_task(tiny_report):
    _, doc, _ = tiny_report
    config = doc["config"]
    assert config["task"] == "fetch_push"
    assert tuple(config["hidden_sizes"]) == POLICY_HIDDEN_SIZES
    expected = {(op, t) for op in ("op0", "op1") for t in fetchpush_config("tiny").all_treatments}
    assert {(r["operator"], r["treatment"]) for r in doc["runs"]} == expected
    by = {(r["operator"], r["treatment"]): r for r in doc["runs"]}
    # one threshold over both operators' frames (the paper's), so one of them may get none
    assert sum(o["lcc_detection"]["flagged"] for o in doc["operators"]) > 0
    for o in doc["operators"]:
        op, flagged = o["operator"], o["lcc_detection"]["flagged"]
        assert 0 < o["share_jitter"] + o["share_obstructive"] < 1
        assert by[(op, "lcc_remove")]["frames_removed"] == flagged
        assert 0 <= by[(op, "lcc")]["frames_changed"] <= flagged
        assert (by[(op, "lcc")]["frames_changed"] > 0) == (flagged > 0)
        # the oracle relabels (nearly) every frame with the FetchPush expert's control
        assert by[(op, "oracle")]["frames_changed"] > 0.9 * by[(op, "oracle")]["n_frames"]
        for r in (by[(op, t)] for t in ("baseline", "oracle")):
            assert len(r["successes"]) == 2 and max(r["lengths"]) <= 60


def test_report_is_about_this_task_not_the_papers(tiny_report):
    out, doc, output = tiny_report
    text = (out / "README.md").read_text()
    assert "FetchPush" in text.splitlines()[0]
    assert "Where our numbers differ from the paper's" not in text
    assert "62.5" not in text  # the paper's part-extraction baseline is not set beside ours
    assert doc["summary"]["task"] == "fetch_push"
    assert doc["summary"]["paper"]["success"] == {}
    assert (out / "index.html").exists() and (out / "fig1_differences.png").exists()
    assert "Success on 2 test states" in output


@pytest.mark.slow
def test_demo_scale_expert_and_operators(tmp_path):
    from demosift.experiments.chuck2017 import run_chuck2017

    config = fetchpush_config("demo", n_jobs=1)
    results = run_chuck2017(config, cache_dir=tmp_path)
    assert results.expert["success_rate"] >= 0.95
    success = {o["operator"]: o["demo_success"] for o in results.operators}
    assert np.mean(list(success.values())) >= 0.8
    assert {r["treatment"] for r in results.runs} == set(config.all_treatments)


def test_targets_are_checked_against_the_run_and_the_reference(tiny_report):
    from demosift.experiments.fetchpush import TARGET_SHARES, target_rows, targets_section

    _, doc, _ = tiny_report
    summary = doc["summary"]
    rows = {r["target"]: r for r in target_rows(summary, summary)}
    diffs = summary["difference_to_baseline"]
    variants = summary["auto"]["variants"]
    auto_ci = rows["auto, no expert: gain with its 95% CI above 0"]
    assert auto_ci["holds"] == (diffs["auto"]["ci_low"] > 0)
    assert auto_ci["fetchpush"] == auto_ci["part_extraction"]  # the run is its own reference
    share = rows["auto + expert 10%: at least 70% of the oracle's gain"]
    expected = variants["auto_b10"]["share_of_oracle_gain"]
    if diffs["oracle"]["mean"] <= 0:
        expected = None  # no share of a gain the oracle does not make
    assert share["holds"] == (None if expected is None else expected >= TARGET_SHARES["auto_b10"])
    budget = rows["expert 10%: queries within the budget (share of frames asked)"]
    assert budget["holds"] == (variants["auto_b10"]["query_share"] <= 0.10 + 1e-9)
    # without a reference the part-extraction column is empty, the checks stay
    bare = {r["target"]: r for r in target_rows(summary)}
    assert bare[auto_ci["target"]]["part_extraction"] == "-"
    assert bare[auto_ci["target"]]["holds"] == auto_ci["holds"]
    section = targets_section(summary, None, ["why"])
    assert section.blocks[-1].items == ["why"]


def test_report_takes_a_task_s_own_sections(tiny_report, tmp_path):
    from demosift.experiments.chuck2017 import Chuck2017Results
    from demosift.experiments.chuck2017_report import write_report
    from demosift.experiments.document import Section
    from demosift.experiments.fetchpush import recipe_section

    out, _, _ = tiny_report
    results = Chuck2017Results.load(out)
    candidate = dict(
        hidden_sizes=[8, 8],
        iterations=10,
        lr=3e-3,
        batch_size=64,
        train_seed=0,
        train_success=0.5,
        validation_success=0.25,
        final_loss=0.01,
    )
    seen = []

    def extra(summary):
        seen.append(summary["n_units"])
        return [Section("Task section", ["text"]), recipe_section([candidate])]

    write_report(results, tmp_path, sections=extra)
    text = (tmp_path / "README.md").read_text()
    titles = [line for line in text.splitlines() if line.startswith("## ")]
    assert titles[1:3] == ["## What the numbers say", "## Task section"]
    assert "| 8x8 | 10 |" in text and "50%" in text and "25%" in text
    assert seen == [2] and "Task section" in (tmp_path / "index.html").read_text()


def _difference(mean, low, high):
    return {"mean": mean, "se": 0.01, "ci_low": low, "ci_high": high}


def _summary(oracle):
    auto = {"share_of_oracle_gain": 0.10 / oracle, "precision": 0.4, "recall": 0.9}
    b10 = {
        "share_of_oracle_gain": 0.05 / oracle,
        "precision": 0.2,
        "recall": 0.95,
        "query_share": 0.098,
        "versus_auto": _difference(-0.05, -0.09, -0.01),
    }
    return {
        "difference_to_baseline": {
            "oracle": _difference(oracle, oracle - 0.05, oracle + 0.05),
            "lcc": _difference(0.01, -0.02, 0.04),
            "auto": _difference(0.10, 0.05, 0.15),
            "auto_b10": _difference(0.05, -0.01, 0.11),
        },
        "auto": {"variants": {"auto": auto, "auto_b10": b10}, "auroc_all_frames": 0.81},
    }


def test_targets_on_a_made_up_summary():
    from demosift.experiments.fetchpush import target_rows

    rows = {r["target"]: r for r in target_rows(_summary(0.25))}
    assert rows["auto, no expert: gain with its 95% CI above 0"]["holds"] is True
    assert rows["auto, no expert: at least 60% of the oracle's gain"]["holds"] is False  # 40%
    assert rows["auto, no expert: at least 60% of the oracle's gain"]["fetchpush"] == "40%"
    assert rows["auto + expert 10%: gain with its 95% CI above 0"]["holds"] is False
    assert rows["paper LCC (5%): gain with its 95% CI above 0"]["holds"] is False
    worth = "expert 10%: each query worth more than a deletion (gain over auto, CI above 0)"
    assert rows[worth]["holds"] is False
    assert rows["expert 10%: queries within the budget (share of frames asked)"]["holds"] is True
    assert rows["auto + expert 10%: flagged frames vs obstructive labels"]["fetchpush"] == (
        "P 0.20, R 0.95"
    )
    # where relabelling every frame loses, a share of the oracle's gain is undefined
    worse = {r["target"]: r for r in target_rows(_summary(-0.2))}
    share = worse["auto, no expert: at least 60% of the oracle's gain"]
    assert share["holds"] is None and "does not gain" in share["fetchpush"]
    assert worse["oracle relabel: gain with its 95% CI above 0"]["holds"] is False
