"""The scoring network chosen per group from the folds' held-out loss (scorer_capacity)."""

import dataclasses
import json

import numpy as np
import pytest

import demosift.clean.scoring as scoring
from demosift.clean.confidence import LowConfidenceCorrection
from demosift.clean.scoring import choose_capacity, paired_excess, select_capacity
from demosift.cli import main
from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError, DemosiftError
from demosift.policies import cross_val_predict

SMALL, BIG = ((8,), 600), ((64, 64), 600)


def planted(kind: str, n_episodes: int = 24, length: int = 40, operators: int = 1):
    """Random walks in [-1, 1]^2; ``"hard"``: a wiggly control field that 8 hidden units
    underfit (held-out loss 0.43-0.52 against 0.05-0.12 for 64 x 64, seeds 0-1); ``"easy"``: a
    linear field under heavy noise, which 8 units fit as well as 64 x 64 (0.17-0.19 both).
    """
    seed = 0
    rng = np.random.default_rng(seed)
    states, actions = [], []
    for _ in range(n_episodes):
        x = np.clip(rng.uniform(-1, 1, 2) + np.cumsum(rng.normal(0, 0.15, (length, 2)), 0), -1, 1)
        if kind == "hard":
            a = 0.8 * np.stack(
                [np.sin(2 * np.pi * x[:, 0]) * np.cos(2 * np.pi * x[:, 1]),
                 np.cos(2 * np.pi * x[:, 1] + 2 * x[:, 0])], axis=1,
            )  # fmt: skip
        else:
            a = x @ np.array([[0.5, 0.2], [-0.3, 0.4]]) + rng.normal(0, 0.3, (length, 2))
        states.append(x.astype(np.float32))
        actions.append(np.clip(a, -1, 1).astype(np.float32))
    return Demonstrations(
        actions=np.concatenate(actions),
        episode_ends=np.cumsum([length] * n_episodes),
        observations={"state": np.concatenate(states)},
        episode_meta=[{"operator": f"op{i % operators}"} for i in range(n_episodes)],
        action_low=-np.ones(2),
        action_high=np.ones(2),
    )


# ------------------------------------------------------------------------------ the rule
def test_rule_prefers_the_smaller_network_on_a_near_tie():
    rng = np.random.default_rng(0)
    episode = np.repeat(np.arange(10), 20)
    base = rng.gamma(2.0, 0.1, size=200)
    noise = rng.normal(0, 0.02, size=200)
    clearly_better = base * 0.5
    near_tie = base - 0.001 + noise  # lower on average, within its noise
    assert choose_capacity(np.stack([base, clearly_better]), episode)["chosen"] == 1
    got = choose_capacity(np.stack([base, near_tie]), episode)
    assert got["best"] == 1 and got["chosen"] == 0
    assert got["excess"][0] <= got["excess_se"][0]
    assert choose_capacity(np.stack([base, base]), episode)["chosen"] == 0  # exact tie


def test_rule_never_chooses_a_diverged_network():
    episode = np.repeat(np.arange(3), 2)
    diverged = np.array([np.nan, 1.0, 1.0, 1.0, 1.0, 1.0])
    fits = np.full(6, 0.5)
    worse = np.full(6, 2.0)
    got = choose_capacity(np.stack([diverged, fits, worse]), episode)
    assert got["chosen"] == 1 and got["best"] == 1
    assert choose_capacity(np.stack([fits, diverged]), episode)["chosen"] == 0
    with pytest.raises(DemosiftError, match="diverged"):
        choose_capacity(np.stack([diverged, np.full(6, np.inf)]), episode)


def test_paired_excess_counts_episodes_not_frames():
    episode = np.repeat(np.arange(4), 50)
    shift = np.repeat([1.0, -1.0, 1.0, -1.0], 50)  # constant within an episode
    mean, se = paired_excess(shift, np.zeros(200), episode)
    assert mean == pytest.approx(0.0)
    # four independent units of +-1: SE = sqrt(4/3 * 4 * 50^2) / 200 = 0.577, not 1/sqrt(200)
    assert se == pytest.approx(np.sqrt(4 / 3 * 4 * 50**2) / 200)


# ------------------------------------------------------------------------------ selection
def test_selection_takes_the_bigger_network_where_the_small_one_underfits():
    demos = planted("hard")
    sel = select_capacity(demos, candidates=[SMALL, BIG], n_folds=4, seed=0)
    assert sel.applied and sel.group_names == ["op0"] and sel.folds == (0, 1)
    (choice,) = sel.choices
    assert choice["chosen"] == 1, choice
    assert choice["heldout_loss"][1] < 0.8 * choice["heldout_loss"][0]
    assert choice["frames"] == 40 * choice["episodes"]  # the episodes of folds 0 and 1
    assert 6 <= choice["episodes"] <= 18
    assert sel.info()["groups"]["op0"]["chosen_name"] == "64x64/600"


def test_selection_keeps_the_small_network_where_it_fits():
    demos = planted("easy")
    sel = select_capacity(demos, candidates=[SMALL, BIG], n_folds=4, seed=0)
    assert [c["chosen"] for c in sel.choices] == [0], sel.choices


def test_no_ladder_for_image_or_callable_policies():
    demos = planted("easy")
    sel = select_capacity(demos, make_policy="conv", candidates=[SMALL, BIG])
    assert not sel.applied and "default kept" in sel.info()["reason"]


def test_folds_subset_trains_the_same_fold_models():
    demos = planted("easy", operators=2)
    kw = dict(n_folds=4, seed=3, groups="operator", holdout_test_fold=False,
              train_kwargs={"iterations": 60}, training="sequential")  # fmt: skip
    full = cross_val_predict(demos, "mlp", **kw)
    part = cross_val_predict(demos, "mlp", folds=[1], **kw)
    in_fold = full.frame_fold == 1
    np.testing.assert_allclose(part.cv_error[in_fold], full.cv_error[in_fold], rtol=1e-5)
    assert np.isnan(part.cv_error[~in_fold]).all()
    assert np.isnan(part.heldout_errors[:, [0, 2, 3]]).all()
    with pytest.raises(ConfigError, match="training folds"):
        cross_val_predict(demos, "mlp", folds=[4], **kw)


def _one_stage_each(calls):
    """The (done, total) calls of each stage, and check each: one total, never back, ends there."""
    stages: dict[str, list[tuple[int, int]]] = {}
    for done, total, *stage in calls:
        stages.setdefault(stage[0] if stage else "", []).append((done, total))
    for name, seq in stages.items():
        assert len({t for _, t in seq}) == 1, (name, seq)
        done = [d for d, _ in seq]
        assert done == sorted(done) and done[-1] == seq[0][1], (name, seq)
    return stages


def test_selection_progress_holds_whatever_units_the_fold_models_report(monkeypatch):
    import demosift.policies

    demos = planted("easy", n_episodes=12, operators=2)
    candidates = [((8,), 20), ((16,), 50)]
    # the real path: several tasks per candidate (one fold model each), counted in model steps
    calls = []
    select_capacity(demos, candidates=candidates, n_folds=3, max_ensemble=1,
                    progress=lambda *a: calls.append(a))  # fmt: skip
    stages = _one_stage_each(calls)
    assert list(stages) == [scoring.SELECTION_STAGE]
    assert stages[scoring.SELECTION_STAGE][0][1] == 2 * 2 * (20 + 50)  # 2 groups x 2 folds
    # fold models reporting in other units (a share in percent, once each) keep the stage whole
    real = demosift.policies.cross_val_predict

    def in_percent(*args, progress=None, **kwargs):
        seen = []
        out = real(*args, progress=lambda d, t, *s: seen.append(round(100 * d / t)), **kwargs)
        for p in seen:
            progress(p, 100)
        return out

    monkeypatch.setattr(demosift.policies, "cross_val_predict", in_percent)
    calls = []
    select_capacity(demos, candidates=candidates, n_folds=3, progress=lambda *a: calls.append(a))
    assert list(_one_stage_each(calls)) == [scoring.SELECTION_STAGE]


# ------------------------------------------------------------------------------ the method
def test_lcc_auto_scores_with_the_chosen_networks(monkeypatch):
    # a ladder of the default network alone: the group_models path must give the default's
    # scores exactly (the same fold models from the same seeds)
    monkeypatch.setattr(scoring, "SCORER_LADDER", (((64, 64), 500),))
    demos = planted("easy", operators=2)
    kw = dict(n_folds=4, group_by="operator", make_policy="mlp", treatment="none")
    default = LowConfidenceCorrection(**kw).score(demos)
    auto = LowConfidenceCorrection(scorer_capacity="auto", **kw).score(demos)
    info = auto.info["scorer_capacity"]
    assert default.info["scorer_capacity"] == {"mode": "default"}
    assert info["applied"] and info["candidates"] == ["64x64/500"]
    assert {g: c["chosen_name"] for g, c in info["groups"].items()} == {
        "op0": "64x64/500",
        "op1": "64x64/500",
    }
    assert info["groups"]["op0"]["frames"] > 0 and info["folds"] == [0, 1]
    assert "group_models" in auto.info["cross_validation"]
    np.testing.assert_array_equal(auto.scores, default.scores)
    json.dumps(auto.info)  # the choice is saved with the scores
    with pytest.raises(ConfigError, match="scorer_capacity"):
        LowConfidenceCorrection(scorer_capacity="big", **kw).score(demos)


# ------------------------------------------------------------------------------ the CLI
def test_cli_score_with_scorer_capacity(tmp_path, monkeypatch, capsys, run_cli):
    from demosift.clean.base import IssueReport

    monkeypatch.setattr(scoring, "SCORER_LADDER", (SMALL, BIG))
    path = planted("hard").save(tmp_path / "demos.npz")
    out = tmp_path / "s.h5"
    assert run_cli(["score", path, "-o", out, "--folds", "4", "--scorer-capacity", "auto"]) == 0
    saved = IssueReport.load(out).info
    assert saved["scorer_capacity"]["groups"]["op0"]["chosen_name"] == "64x64/600"
    assert "op0 64x64/600" in " ".join(capsys.readouterr().out.split())  # printed, too
    network = saved["cross_validation"]["group_models"]["op0"]  # what scored the frames
    assert network["policy"]["hidden_sizes"] == [64, 64] and network["train"]["iterations"] == 600
    capsys.readouterr()
    assert run_cli(["score", path, "-o", tmp_path / "t.h5", "--scorer-capacity", "huge"]) == 2
    err = capsys.readouterr().err
    assert "--scorer-capacity" in err and "Traceback" not in err
    with pytest.raises(SystemExit):
        main(["clean", "--help"])
    assert "--scorer-capacity" in capsys.readouterr().out


def test_cli_iterations_beside_the_ladder_is_an_error_not_ignored(tmp_path, capsys, run_cli):
    path = planted("easy", n_episodes=8).save(tmp_path / "demos.npz")
    args = ["score", path, "-o", tmp_path / "s.h5", "--folds", "2", "--policy", "mlp"]
    assert run_cli([*args, "--scorer-capacity", "auto", "--iterations", "50"]) == 2
    err = " ".join(capsys.readouterr().err.split())
    assert "--iterations 50 would have no effect" in err and "--scorer-capacity" in err, err
    assert not (tmp_path / "s.h5").exists()


def test_cli_bad_scorer_capacity_is_one_line_naming_the_option_once(tmp_path, capsys, run_cli):
    path = planted("easy", n_episodes=4).save(tmp_path / "demos.npz")
    assert run_cli(["score", path, "-o", tmp_path / "s.h5", "--scorer-capacity", "Auto"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.count("--scorer-capacity") == 1, err  # not "--scorer-capacity: --scorer-capacity"
    assert "Did you mean 'auto'?" in err


def test_help_and_docstring_state_the_one_standard_error_rule():
    from demosift.clean.config import ScoringConfig
    from demosift.config import cli_option

    field = next(f for f in dataclasses.fields(ScoringConfig) if f.name == "scorer_capacity")
    for text in (cli_option(field).help, LowConfidenceCorrection.__doc__):
        text = " ".join(text.split())
        assert "within one standard error of the lowest" in text
        assert "with the lowest held-out loss" not in text  # not what choose_capacity does


def test_auto_clean_takes_the_option_from_the_scoring_settings():
    from demosift.clean.auto import AutoClean, AutoConfig
    from demosift.clean.config import ScoringConfig

    method = AutoConfig().method(ScoringConfig(scorer_capacity="auto"))
    assert method.scorer_capacity == "auto"
    assert method._scorer().scorer_capacity == "auto"  # every round's scoring
    with pytest.raises(ConfigError, match="scorer_capacity"):
        AutoClean(scorer_capacity="large").clean(planted("easy"))  # before any training
    with pytest.raises(ConfigError, match="--scorer-capacity"):
        ScoringConfig(scorer_capacity="wide")


# ------------------------------------------------------------------------------ the saved choice
def test_saved_scores_say_which_network_scored_each_group_and_can_reuse_it(tmp_path, monkeypatch):
    from demosift.clean.base import IssueReport
    from demosift.clean.scoring import CapacitySelection

    monkeypatch.setattr(scoring, "SCORER_LADDER", (SMALL, BIG))
    demos = planted("hard")
    calls = []
    kw = dict(n_folds=4, make_policy="mlp", treatment="none")
    report = LowConfidenceCorrection(
        scorer_capacity="auto", progress=lambda *a: calls.append(a), **kw
    ).score(demos)
    report.save(tmp_path / "s.h5")
    info = IssueReport.load(tmp_path / "s.h5").info
    # the chosen rung (64x64 / 600 steps), not the library default (500 steps)
    assert info["train_kwargs"]["per_group"]["op0"]["iterations"] == 600
    group = info["scorer_capacity"]["groups"]["op0"]
    assert group["hidden_sizes"] == [64, 64] and group["iterations"] == 600
    selection = CapacitySelection.from_info(info["scorer_capacity"])
    assert selection.chosen("op0") == scoring.Candidate((64, 64), 600)
    assert not info["scorer_capacity"]["reused"]
    # reusing the saved choice scores with the same networks and trains no candidate
    calls_again = []
    again = LowConfidenceCorrection(
        scorer_capacity=selection, progress=lambda *a: calls_again.append(a), **kw
    ).score(demos)
    np.testing.assert_array_equal(again.scores, report.scores)
    assert again.info["scorer_capacity"]["reused"]
    assert again.info["scorer_capacity"]["groups"]["op0"]["chosen_name"] == "64x64/600"
    assert not [c for c in calls_again if c[2:] == (scoring.SELECTION_STAGE,)]
    # the progress of the first run: one stage for the whole selection, one for the scoring,
    # each with one total and a count that never goes back
    stages = _one_stage_each(calls)
    assert scoring.SELECTION_STAGE in stages and len(stages) == 2, list(stages)
    # the selection trained both candidates on 2 folds: 2 x (600 + 600) model steps
    assert stages[scoring.SELECTION_STAGE][0][1] == 2 * (600 + 600)


def test_auto_clean_chooses_the_network_once_over_its_rounds(monkeypatch):
    from demosift.clean.auto import AutoClean

    monkeypatch.setattr(scoring, "SCORER_LADDER", (((8,), 60), ((16,), 60)))
    demos = planted("easy", n_episodes=18, operators=2)
    calls = []
    method = AutoClean(
        scorer_capacity="auto", n_folds=3, make_policy="mlp", max_rounds=3,
        thresholds={"high": 1.2, "low": 0.8}, progress=lambda *a: calls.append(a),
    )  # fmt: skip
    result = method.clean(demos)
    summary = result.reports[-1]
    rounds = summary.info["rounds"]
    assert len(rounds) == 3, rounds
    assert [r["scorer_capacity"] for r in rounds] == ["selected", "reused", "reused"]
    scored = [r for r in result.reports if r.method == "low_confidence"]
    assert [r.info["scorer_capacity"]["reused"] for r in scored] == [False, True, True]
    chosen = [
        {g: c["chosen_name"] for g, c in r.info["scorer_capacity"]["groups"].items()}
        for r in scored
    ]
    assert chosen[1] == chosen[2] == {g: chosen[0][g] for g in chosen[1]}
    # and in the cleaned dataset's provenance (nested in the gap split's step when it split)
    steps = [s for p in result.demos.provenance for s in [p, *p.get("rounds", [])]]
    assert [s["scorer_capacity"] for s in steps if s["step"] == "auto_clean_scoring"] == [
        "selected", "reused", "reused"
    ]  # fmt: skip
    # one selection stage in the progress, and the rounds' bar never goes back
    selection = [c for c in calls if len(c) > 2 and c[2].endswith(scoring.SELECTION_STAGE)]
    assert selection and {c[2] for c in selection} == {f"round 1/3: {scoring.SELECTION_STAGE}"}
    rest = [c for c in calls if c not in selection]
    assert len({t for _, t, *_ in rest}) == 1
    assert [d for d, *_ in rest] == sorted(d for d, *_ in rest)


def test_a_selection_without_ladder_is_reused_as_such():
    from demosift.clean.scoring import CapacitySelection

    sel = select_capacity(planted("easy"), make_policy="conv", candidates=[SMALL, BIG])
    again = CapacitySelection.from_info(sel.info()).reuse(["op0"])
    assert not again.applied and again.reused and again.info()["reused"]
    with pytest.raises(ConfigError, match="no choice for group"):
        CapacitySelection(scoring.ladder([SMALL]), ["op0"], [{"chosen": 0}], (0,), 1.0).reuse(
            ["op1"]
        )


def test_cli_auto_clean_says_which_network_scored(tmp_path, monkeypatch, capsys, run_cli):
    monkeypatch.setattr(scoring, "SCORER_LADDER", (((8,), 60), ((16,), 60)))
    path = planted("easy", n_episodes=12).save(tmp_path / "demos.npz")
    args = ["clean", path, "-o", tmp_path / "o.npz", "--auto", "--folds", "3", "--rounds", "1"]
    assert run_cli([*args, "--scorer-capacity", "auto", "--policy", "mlp"]) == 0
    printed = " ".join(capsys.readouterr().out.split())
    assert "scoring network" in printed and "op0 " in printed and "/60" in printed, printed


def test_auto_clean_and_lcc_take_the_same_scoring_settings():
    from demosift.clean.auto import AutoConfig
    from demosift.clean.config import ScoringConfig

    scoring_cfg = ScoringConfig(
        n_folds=5, group_by="none", policy="mlp", iterations=70, lr=0.01, normalisation="box",
        holdout_test_fold=True, seed=4, scorer_capacity="default",
    )  # fmt: skip
    lcc = scoring_cfg.method().get_params()
    auto = AutoConfig().method(scoring_cfg).get_params()
    shared = set(scoring_cfg.scoring_arguments())
    assert {k: auto[k] for k in shared} == {k: lcc[k] for k in shared}
    assert auto["train_kwargs"] == {"iterations": 70, "lr": 0.01} and auto["group_by"] is None
