"""The recommended pipeline: segments, the expert queue under a budget, rounds."""

import numpy as np
import pytest

from demosift.clean.auto import TREATMENT_CODES, AutoClean
from demosift.clean.confidence import LowConfidenceCorrection
from demosift.data.labels import MISTAKE_OBSTRUCTIVE
from demosift.data.synthetic import make_demos
from demosift.errors import ConfigError


class TruthExpert:
    """Knows the planted data's intended controls (planted mistakes negate the control)."""

    def __init__(self):
        self.asked = 0

    def correct(self, demos, rows):
        rows = np.asarray(rows)
        self.asked += len(rows)
        acts = np.array(demos.actions[rows], dtype=np.float64)
        wrong = np.asarray(demos.annotations["mistake"])[rows] == MISTAKE_OBSTRUCTIVE
        acts[wrong] *= -1
        return acts


@pytest.fixture(scope="module")
def planted():
    return make_demos(24, 40, outlier_fraction=0.08, seed=3)


def _report(demos, only_centre=False, seed=0):
    """Scores as a policy that learned the intended controls would give them."""
    rng = np.random.default_rng(seed)
    truth = TruthExpert().correct(demos, np.arange(demos.n_frames))
    preds = truth + rng.normal(0, 0.05, truth.shape)
    if only_centre:  # the policy sees only each run's middle frame as wrong
        wrong = np.asarray(demos.annotations["mistake"]) == MISTAKE_OBSTRUCTIVE
        starts = np.flatnonzero(wrong & ~np.r_[False, wrong[:-1]])
        stops = np.flatnonzero(wrong & ~np.r_[wrong[1:], False]) + 1
        keep = np.ones(len(preds), bool)
        keep[((starts + stops) // 2)] = False
        preds[wrong & keep] = np.asarray(demos.actions)[wrong & keep]
    fold = np.zeros(demos.n_frames, np.int64)
    return LowConfidenceCorrection(group_by=None).report_from_predictions(demos, preds, fold)


def test_without_an_expert_flagged_segments_are_removed(planted):
    before = planted.actions.copy()
    result = AutoClean(max_rounds=1).clean(planted, first_report=_report(planted))
    assert np.array_equal(planted.actions, before)
    report = result.report
    wrong = np.asarray(planted.annotations["mistake"]) == MISTAKE_OBSTRUCTIVE
    removed = report.arrays["treatment"] == TREATMENT_CODES["removed"]
    assert removed[wrong].mean() > 0.95  # the planted runs go
    assert removed[~wrong].mean() < 0.05  # little else does
    assert result.demos.n_frames == planted.n_frames - removed.sum()
    assert report.summary["frames_scored"] == planted.n_frames
    assert report.summary["queries"] == 0 and len(report.segments) > 0
    kept = ~removed
    np.testing.assert_array_equal(result.demos.frame_ids, planted.frame_ids[kept])
    assert report.info["rounds"][0]["frames_removed"] == removed.sum()


def test_the_expert_queue_keeps_to_its_budget_and_corrects_whole_segments(planted):
    expert = TruthExpert()
    result = AutoClean(budget=0.03, expert=expert, max_rounds=1, expert_answers="correct").clean(
        planted, first_report=_report(planted)
    )
    s = result.report.summary
    assert 0 < s["queries"] <= 0.03 * planted.n_frames and expert.asked == s["queries"]
    treatment = result.report.arrays["treatment"]
    corrected = treatment == TREATMENT_CODES["expert"]
    agreed = treatment == TREATMENT_CODES["expert_kept"]
    assert (corrected | agreed).sum() == s["queries"] and corrected.any()
    # the rest of the flagged segments fell back to removal
    assert (treatment == TREATMENT_CODES["removed"]).any()
    kept = treatment != TREATMENT_CODES["removed"]
    out = result.demos
    truth = TruthExpert().correct(planted, np.flatnonzero(corrected))
    np.testing.assert_allclose(out.actions[corrected[kept]], truth, atol=1e-6)
    np.testing.assert_array_equal(
        out.annotations["original_actions"][corrected[kept]], planted.actions[corrected]
    )
    # where the expert agreed, the demonstrated control stays
    np.testing.assert_array_equal(out.actions[agreed[kept]], planted.actions[agreed])


def test_the_experts_disagreement_at_an_edge_extends_the_segment(planted):
    report = _report(planted, only_centre=True)
    wrong = np.asarray(planted.annotations["mistake"]) == MISTAKE_OBSTRUCTIVE
    found = {}
    for extend in (False, True):
        result = AutoClean(
            budget=0.5, expert=TruthExpert(), extend=extend, max_rounds=1, expert_answers="correct"
        ).clean(planted, first_report=report)
        asked = np.isin(result.report.arrays["treatment"], [1, 7])  # corrected or kept
        found[extend] = asked[wrong].mean()
    assert found[False] < 0.5 < 0.9 < found[True]


def test_auto_budget_stops_when_the_expert_stops_disagreeing():
    demos = make_demos(40, 40, outlier_fraction=0.05, seed=4)
    rng = np.random.default_rng(1)
    report = _report(demos)
    wrong = np.asarray(demos.annotations["mistake"]) == MISTAKE_OBSTRUCTIVE
    report.scores[:] = rng.gamma(0.6, 0.1, len(report.scores))
    report.scores[wrong] = 10.0  # the real mistakes head the queue
    # then false alarms: high scores on correct frames
    fake = rng.choice(np.flatnonzero(~wrong), 200, replace=False)
    report.scores[fake] = 3.0 - 1e-3 * np.arange(200)

    class ShiftExpert(TruthExpert):  # disagrees clearly on every mistake frame
        def correct(self, demos, rows):
            acts = np.array(demos.actions[rows], dtype=np.float64)
            return acts + 3.0 * wrong[np.asarray(rows)][:, None]

    result = AutoClean(
        budget="auto", expert=ShiftExpert(), max_rounds=1, max_grow=0, expert_answers="correct"
    ).clean(demos, first_report=report)
    asked = np.isin(result.report.arrays["treatment"], [1, 7])
    assert asked[wrong].mean() > 0.95  # it asked about the real mistakes
    assert asked[fake].mean() < 0.5  # and stopped in the false alarms


def test_rounds_rescore_the_cleaned_data_and_stop(planted):
    method = AutoClean(
        max_rounds=3, group_by=None, n_folds=3, train_kwargs={"iterations": 40}, fallback="robot"
    )
    result = method.clean(planted)
    rounds = result.report.info["rounds"]
    assert 1 <= len(rounds) <= 3 and len(result.reports) == len(rounds) + 1
    assert [r["round"] for r in rounds] == list(range(1, len(rounds) + 1))
    assert result.report.summary["frames_scored"] == planted.n_frames  # every frame scored
    assert result.demos.n_frames == planted.n_frames  # robot keeps every frame
    if len(rounds) < 3:
        assert result.report.info["stop_reason"] == "flags stopped changing"
    for round_report, info in zip(result.reports[:-1], rounds, strict=True):
        # each round's report counts the segments it holds (auto's, not its scorer's own)
        assert round_report.summary["segments"] == len(round_report.segments) == info["segments"]
        in_segments = int((round_report.arrays["segment"] >= 0).sum())
        assert round_report.summary["frames_in_segments"] == in_segments


def test_bad_settings_fail_before_any_training(planted):
    with pytest.raises(ConfigError, match="needs an expert"):
        AutoClean(budget=0.1).clean(planted)
    with pytest.raises(ConfigError, match="Did you mean 'robot'"):
        AutoClean(fallback="robt").clean(planted)
    with pytest.raises(ConfigError, match="budget must be"):
        AutoClean(budget=1.5, expert=TruthExpert()).clean(planted)


def test_removed_runs_split_their_episodes_unless_joined(planted):
    report = _report(planted)
    split = AutoClean(max_rounds=1).clean(planted, first_report=report).demos
    joined = AutoClean(max_rounds=1, gaps="join").clean(planted, first_report=report).demos
    np.testing.assert_array_equal(split.frame_ids, joined.frame_ids)
    np.testing.assert_array_equal(split.actions, joined.actions)
    assert joined.n_episodes == planted.n_episodes < split.n_episodes
    parents = {m.get("parent_episode_id") for m in split.episode_meta} - {None}
    assert parents and parents <= set(planted.episode_ids.tolist())


def test_the_uncertain_queue_asks_about_the_lowest_scored_segments_first(planted):
    report = _report(planted)
    asked = {}
    for order in ("score", "uncertain"):
        result = AutoClean(
            budget=0.02,
            expert=TruthExpert(),
            max_rounds=1,
            queue_order=order,
            extend=False,
            expert_answers="correct",
        ).clean(planted, first_report=report)
        segs = result.report.segments
        seg_of = result.report.arrays["segment"]
        code = result.report.arrays["treatment"]
        hit = np.unique(seg_of[np.isin(code, [1, 7]) & (seg_of >= 0)])
        asked[order] = segs["score"][hit].mean()
    assert asked["uncertain"] < asked["score"]


def test_one_progress_bar_runs_across_the_rounds(planted):
    calls = []
    method = AutoClean(
        max_rounds=3,
        group_by=None,
        n_folds=3,
        train_kwargs={"iterations": 40},
        progress=lambda done, total, stage="": calls.append((done, total, stage)),
    )
    result = method.clean(planted)
    rounds = len(result.report.info["rounds"])
    sized = [c for c in calls if c[1]]
    assert sized and len({t for _, t, _ in sized}) == 1  # one bar, one total
    done = [d for d, _, _ in sized]
    assert done == sorted(done)  # never restarts
    assert sized[-1][0] == sized[-1][1]  # ends full
    assert sized[-1][2].startswith(f"{rounds} round(s): ")
    seen = {s.split(":")[0] for _, _, s in sized[:-1]}
    assert seen == {f"round {r}/3" for r in range(1, rounds + 1)}


def test_by_default_the_expert_finds_where_each_mistake_ends_and_the_fallback_acts_there(planted):
    # the scores see only each planted run's middle frame: the segments are too short
    report = _report(planted, only_centre=True)
    wrong = np.asarray(planted.annotations["mistake"]) == MISTAKE_OBSTRUCTIVE
    alone = AutoClean(max_rounds=1).clean(planted, first_report=report)
    expert = TruthExpert()
    helped = AutoClean(budget=0.5, expert=expert, max_rounds=1).clean(planted, first_report=report)
    gone = {}
    for name, result in (("alone", alone), ("helped", helped)):
        kept = np.zeros(planted.n_frames, bool)
        kept[planted.rows_of(result.demos.frame_ids)] = True
        gone[name] = ~kept
    assert gone["alone"][wrong].mean() < 0.5 < 0.9 < gone["helped"][wrong].mean()
    assert gone["helped"][~wrong].mean() < 0.05  # where it agreed, the frames stay
    code = helped.report.arrays["treatment"]
    segment = helped.report.arrays["segment"]
    asked = np.isin(code, [TREATMENT_CODES[k] for k in ("expert_kept", "expert_removed")])
    # only frames outside the segments were asked, and every one of them counted
    assert expert.asked == helped.report.summary["queries"] == asked.sum() > 0
    assert not (asked & (segment >= 0)).any()
    # the kept frames keep their demonstrated controls (nothing relabelled)
    np.testing.assert_array_equal(helped.demos.actions, planted.actions[~gone["helped"]])


def test_edge_questions_keep_to_the_budget(planted):
    report = _report(planted, only_centre=True)
    expert = TruthExpert()
    result = AutoClean(budget=0.01, expert=expert, max_rounds=1).clean(planted, first_report=report)
    assert 0 < expert.asked == result.report.summary["queries"] <= 0.01 * planted.n_frames


def test_a_budget_that_never_stopped_a_question_gives_what_any_larger_one_gives(planted):
    report = _report(planted, only_centre=True)
    results = {
        b: AutoClean(budget=b, expert=TruthExpert(), max_rounds=1).clean(
            planted, first_report=report
        )
        for b in (0.01, 0.5, 0.9)
    }
    assert results[0.01].report.info["budget_limited"] is True
    assert results[0.5].report.info["budget_limited"] is False
    np.testing.assert_array_equal(results[0.5].demos.frame_ids, results[0.9].demos.frame_ids)
    np.testing.assert_array_equal(
        results[0.5].report.arrays["treatment"], results[0.9].report.arrays["treatment"]
    )


def test_auto_clean_takes_and_passes_on_every_scoring_parameter_of_lcc():
    import inspect

    from demosift.clean.confidence import SCORING_PARAMETERS

    auto = inspect.signature(AutoClean).parameters
    lcc = inspect.signature(LowConfidenceCorrection).parameters
    for name in SCORING_PARAMETERS:  # one list: the same names, the same defaults
        assert auto[name].default == lcc[name].default, name
    # every one reaches the scoring method, none lost on the way
    given = dict(
        n_folds=4, group_by="who", make_policy="mlp", train_kwargs={"iterations": 7},
        normalisation="box", holdout_test_fold=True, seed=9, n_jobs=2, progress=print,
        backend="ray", device="cuda", scorer_capacity="auto",
    )  # fmt: skip
    assert set(given) == set(SCORING_PARAMETERS)
    scorer = AutoClean(**given)._scorer()
    assert {k: v for k, v in scorer.get_params(deep=False).items() if k in given} == given
    assert (scorer.threshold, scorer.treatment) == ("null", "none")
