"""CoherenceFilter: separates behaviours, reports the graph, never mutates its input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from demosift.clean.base import IssueReport
from demosift.clean.coherence import (
    CoherenceFilter,
    choose_candidate_set,
    coherence_graph,
    downsample_images,
    quantize,
    reduce_to_1d,
)
from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError


def _two_behaviours(n_good=9, n_bad=3, seed=0, length=(60, 90), image_size=None):
    """Good episodes act a = tanh(1.5 u), the last ``n_bad`` the opposite, -tanh(1.5 u).

    States are fast sinusoids (several periods per episode), so every episode visits the same
    state distribution and only the sensing-action mapping tells the behaviours apart.
    """
    rng = np.random.default_rng(seed)
    bad = np.arange(n_good, n_good + n_bad)
    episodes_s, episodes_a, meta = [], [], []
    for i in range(n_good + n_bad):
        t = np.arange(rng.integers(*length))
        u = np.sin(rng.uniform(0.3, 0.6) * t + rng.uniform(0, 2 * np.pi))
        v = np.sin(rng.uniform(0.3, 0.6) * t + rng.uniform(0, 2 * np.pi))
        s = np.c_[u, 0.8 * u + 0.2 * v, v]  # the first principal component follows u
        a = np.c_[np.tanh(1.5 * u), 0.5 * np.tanh(1.5 * u)]
        if i in bad:  # the opposite reaction to the same sensing
            a = -a
        a = a + rng.normal(0, 0.02, a.shape)
        episodes_s.append(s)
        episodes_a.append(a)
        meta.append({"operator": "op0", "label": "bad" if i in bad else "good"})
    state = np.concatenate(episodes_s).astype(np.float32)
    obs = {"state": state}
    if image_size is not None:
        from demosift.data.synthetic import _draw_squares

        obs["image"] = _draw_squares(state, image_size)
    demos = Demonstrations(
        np.concatenate(episodes_a),
        np.cumsum([len(a) for a in episodes_a]),
        observations=obs,
        episode_meta=meta,
    )
    return demos, bad


def test_separates_clearly_different_behaviours():
    demos, bad = _two_behaviours()
    result = CoherenceFilter().clean(demos)
    report = result.report
    assert report.level == "episode" and report.method == "coherence"
    assert np.flatnonzero(report.is_issue).tolist() == bad.tolist()
    assert result.demos.n_episodes == 9
    assert [m["label"] for m in result.demos.episode_meta] == ["good"] * 9
    # the bad episodes score higher (less coherent) than every good one
    assert report.scores[bad].min() > np.delete(report.scores, bad).max()
    assert report.info["groups"][0]["kept_episodes"] == list(range(9))
    assert "largest" in report.info["groups"][0]["why"]


def test_report_contents_and_roundtrip(tmp_path):
    demos, _ = _two_behaviours(seed=1)
    report = CoherenceFilter(threshold="alpha", alpha=0.01).score(demos)
    d, p, adj = (report.arrays[k] for k in ("ks_statistic", "p_value", "adjacency"))
    assert d.shape == p.shape == adj.shape == (12, 12)
    assert np.allclose(d, d.T) and np.all(np.diag(d) == 0)
    assert np.array_equal(adj, (p >= 0.01) & ~np.eye(12, dtype=bool))
    sets = report.info["candidate_sets"]
    assert sorted(i for s in sets for i in s) == list(range(12))
    for k, s in enumerate(sets):
        assert np.all(report.arrays["candidate_set"][s] == k)
    loaded = IssueReport.load(report.save(tmp_path / "coherence.h5"))
    assert loaded.info["candidate_sets"] == sets
    assert np.array_equal(loaded.arrays["adjacency"], adj)


def test_median_rule_is_the_papers():
    rng = np.random.default_rng(0)
    d = rng.uniform(size=(6, 6))
    d = np.triu(d, 1) + np.triu(d, 1).T
    adj, value = coherence_graph(d, None, "median")
    assert value == pytest.approx(np.median(d[np.triu_indices(6, 1)]))
    assert adj.sum() // 2 == 8  # 15 pairs, distinct values: 8 at or below the median
    with pytest.raises(ConfigError, match="alpha"):
        coherence_graph(d, None, "alpha")


def test_choose_breaks_ties_by_coherence():
    d = np.zeros((4, 4))
    d[0, 1] = d[1, 0] = 0.5
    d[2, 3] = d[3, 2] = 0.1
    best, why = choose_candidate_set([[0, 1], [2, 3]], d)
    assert best == 1 and "tied" in why
    d[0, 2] = d[2, 0] = 0.3
    best, why = choose_candidate_set([[0], [1], [2], [3]], d)
    assert best == 3 and "most central" in why  # mean D to the others: 0.8/3, 0.5/3, 0.4/3, 0.1/3


def test_input_not_mutated_and_mark_mode():
    demos, bad = _two_behaviours(seed=2)
    before = demos.actions.copy()
    result = CoherenceFilter(mode="mark", filter_key="cbf").clean(demos)
    assert np.array_equal(demos.actions, before)
    assert result.demos.n_episodes == demos.n_episodes
    assert sorted(result.demos.filter_keys["cbf"].tolist()) == sorted(set(range(12)) - set(bad))
    assert "cbf_set0" in result.demos.filter_keys
    assert result.demos.provenance[-1]["step"] == "coherence_filter"
    assert demos.filter_keys == {}


def test_group_by_runs_each_group_alone():
    a, bad_a = _two_behaviours(seed=3)
    b, bad_b = _two_behaviours(seed=4)
    a = a.with_meta(episode_meta=[{**m, "behaviour": 1} for m in a.episode_meta])
    b = b.with_meta(episode_meta=[{**m, "behaviour": 2} for m in b.episode_meta])
    both = Demonstrations.concatenate([a, b])
    report = CoherenceFilter(group_by="behaviour").score(both)
    assert np.flatnonzero(report.is_issue).tolist() == [*bad_a, *(bad_b + 12)]
    assert np.isnan(report.arrays["ks_statistic"][0, 12])
    assert len(report.info["groups"]) == 2


def test_cleaned_dataset_saves_with_its_provenance(tmp_path):
    demos, _ = _two_behaviours(seed=8)
    f = CoherenceFilter(reducer=lambda x: x[:, 0], threshold=0.5)
    out = f.clean(demos).demos
    path = out.save(tmp_path / "kept.npz")
    from demosift.data.io import load

    again = load(path)
    assert again.provenance[-1]["step"] == "coherence_filter"
    assert again.provenance[-1]["params"]["threshold"] == 0.5


def test_split_gives_one_dataset_per_set():
    demos, _ = _two_behaviours(seed=5)
    f = CoherenceFilter()
    parts = f.split(demos)
    assert sum(p.n_episodes for p in parts) == 12
    assert parts[0].n_episodes == 9


def test_images_through_the_feature_extractor():
    demos, bad = _two_behaviours(seed=6, image_size=24)
    report = CoherenceFilter(sensing="image", image_size=8, image_components=4).score(demos)
    assert report.info["groups"][0]["sensing_features"][0] == "image[pc0]"
    assert np.flatnonzero(report.is_issue).tolist() == bad.tolist()


def test_sensing_columns_time_and_levels():
    demos, bad = _two_behaviours(seed=7)
    demos = demos.with_meta(attrs={**demos.attrs, "state_names": ["p", "q", "r"]})
    f = CoherenceFilter(sensing_columns=["p", 2], include_time=True, levels=(100, 25))
    report = f.score(demos)
    assert report.info["groups"][0]["sensing_features"] == ["p", "r", "time_step"]
    points, _ = f.point_sets(demos)
    assert all(np.array_equal(p, np.round(p)) for p in points)
    assert points[0][:, 1].max() <= 24
    with pytest.raises(ConfigError, match="no column 'x'"):
        CoherenceFilter(sensing_columns=["x"]).score(demos)


def test_clear_errors():
    demos, _ = _two_behaviours()
    with pytest.raises(ConfigError, match="sensing='stat': no such observation.*mean 'state'"):
        CoherenceFilter(sensing="stat").score(demos)
    with pytest.raises(ConfigError, match="Did you mean 'median'"):
        CoherenceFilter(threshold="medain").score(demos)
    with pytest.raises(ConfigError, match="mode"):
        CoherenceFilter(mode="delete").score(demos)


def test_pure_helpers():
    x = np.c_[np.arange(10.0), 2 * np.arange(10.0) + 1]
    v, info = reduce_to_1d(x)
    assert info["explained_variance_ratio"] == pytest.approx(1.0)
    assert np.all(np.diff(v) > 0)  # sign fixed: increasing with the features
    assert np.array_equal(quantize(np.linspace(0, 1, 5), 4), [0, 1, 2, 3, 3])
    assert np.array_equal(reduce_to_1d(x, lambda m: m[:, 1])[0], x[:, 1])
    from sklearn.decomposition import PCA

    assert reduce_to_1d(x, PCA(n_components=1))[0].shape == (10,)
    imgs = np.zeros((3, 10, 10, 3), np.uint8)
    imgs[:, :5, :5] = 255
    small = downsample_images(imgs, 2)
    assert small.shape == (3, 4) and small[0, 0] == pytest.approx(255) and small[0, 3] == 0


@pytest.mark.parametrize("threshold", ["median", "alpha"])
def test_keeps_exactly_the_good_set_over_seeds(threshold):
    exact = 0
    for seed in range(10):
        demos, bad = _two_behaviours(seed=100 + seed)
        report = CoherenceFilter(threshold=threshold).score(demos)
        exact += np.flatnonzero(report.is_issue).tolist() == bad.tolist()
    assert exact >= 9


def test_majority_rule_keeps_out_a_demonstration_the_papers_rule_lets_in():
    # seed 0, behaviour 1 of the simulated reach-to-grasp task: one bad demonstration joins the
    # good set through a single close good one under the paper's rule; the majority rule (every
    # member coherent with half its set) keeps it out and keeps all nine good ones
    from demosift.experiments.remy2009 import paper_cbf_filter_params
    from demosift.sim.reach_grasp_operator import simulate_reach_grasp_demos

    demos = simulate_reach_grasp_demos(9, 3, seed=0)
    demos = demos.select(np.flatnonzero(demos.meta_column("behaviour") == 1))
    bad = demos.meta_column("label") == "bad"
    paper = CoherenceFilter(**paper_cbf_filter_params()).score(demos)
    majority = CoherenceFilter(**paper_cbf_filter_params(), set_rule="majority").score(demos)
    assert (~paper.is_issue & bad).sum() >= 1
    assert (~majority.is_issue & bad).sum() == 0
    assert (majority.is_issue & ~bad).sum() == 0
    assert majority.info["set_rule"] == "majority"
    # the episode-level scores other methods can use: robust z of the mean D, coherent share
    z, share = majority.arrays["robust_z"], majority.arrays["coherent_share"]
    assert z[bad].mean() > z[~bad].mean() and share[bad].mean() < share[~bad].mean()
    assert np.all((share >= 0) & (share <= 1))


def test_unknown_set_rule_is_a_clear_error():
    demos, _ = _two_behaviours(n_good=3, n_bad=1)
    with pytest.raises(ConfigError, match="majority"):
        CoherenceFilter(set_rule="majorty").score(demos)


def _reaches_with_extra_motions(n_good=9, n_bad=3, seed=0):
    """Good episodes follow one half-circle reach at their own pace (60-120 frames); the last
    ``n_bad`` add an extra excursion (out and back) somewhere in the middle of the reach."""
    rng = np.random.default_rng(seed)
    episodes_s, episodes_a, meta = [], [], []
    for i in range(n_good + n_bad):
        n = int(rng.integers(60, 121))
        u = np.linspace(0, 1, n)
        s = np.c_[np.cos(np.pi * u), np.sin(np.pi * u), u] + rng.normal(0, 0.02, (n, 3))
        if i >= n_good:
            centre, width = rng.uniform(0.35, 0.65), rng.uniform(0.08, 0.15)
            s[:, rng.integers(0, 2)] += (
                rng.choice([-1, 1]) * 1.0 * np.exp(-(((u - centre) / width) ** 2))
            )
        a = np.gradient(s[:, :2], axis=0) * 30 + rng.normal(0, 0.05, (n, 2))
        episodes_s.append(s)
        episodes_a.append(a)
        meta.append({"label": "bad" if i >= n_good else "good"})
    return (
        Demonstrations(
            np.concatenate(episodes_a).astype(np.float32),
            np.cumsum([len(a) for a in episodes_a]),
            observations={"state": np.concatenate(episodes_s).astype(np.float32)},
            episode_meta=meta,
        ),
        np.arange(n_good, n_good + n_bad),
    )


@pytest.mark.parametrize("set_rule", ["components", "majority", "outlier"])
def test_phase_statistic_ranks_planted_extra_motions_above_every_coherent_demo(set_rule):
    exact = 0
    for seed in range(5):
        demos, bad = _reaches_with_extra_motions(seed=seed)
        report = CoherenceFilter(statistic="phase", set_rule=set_rule).score(demos)
        good = np.setdiff1d(np.arange(demos.n_episodes), bad)
        assert report.scores[bad].min() > report.scores[good].max()
        exact += np.flatnonzero(report.is_issue).tolist() == bad.tolist()
    # the paper's union of sets lets a bad one in through a single close neighbour
    assert exact >= (4 if set_rule == "components" else 5)
    assert report.info["statistic"] == "phase" and report.info["set_rule"] == set_rule
    d = report.arrays["phase_distance"]
    assert d.shape == (12, 12) and np.allclose(d, d.T) and "ks_statistic" not in report.arrays


def test_phase_statistic_leaves_out_the_time_step_and_checks_its_settings():
    demos, bad = _reaches_with_extra_motions(seed=7)
    cbf = CoherenceFilter(statistic="phase", include_time=True, sensing_columns=[0, 1])
    trajectories, info = cbf.phase_trajectories(demos)
    assert info["sensing_features"] == ["state[0]", "state[1]"]
    assert trajectories[0].shape == (demos.episode_lengths[0], 4)  # 2 sensing + 2 actions
    report = cbf.score(demos)
    assert report.scores[bad].min() > np.delete(report.scores, bad).max()
    with pytest.raises(ConfigError, match="p-value"):
        CoherenceFilter(statistic="phase", threshold="alpha").score(demos)
    with pytest.raises(ConfigError, match="knn"):
        CoherenceFilter(statistic="phase", graph="knn").score(demos)
    with pytest.raises(ConfigError, match="graph='all'"):  # knn's sets are components only
        CoherenceFilter(graph="knn", set_rule="outlier").score(demos)
    with pytest.raises(ConfigError, match="time step"):
        CoherenceFilter(statistic="phase", sensing=[], include_time=True).score(demos)
    with pytest.raises(ConfigError, match="phase"):
        CoherenceFilter(statistic="phases").score(demos)


def test_outlier_sets_set_apart_robust_outliers_only():
    from demosift.clean.coherence import outlier_sets

    points = np.r_[np.linspace(-1, 1, 20), [12.0, -15.0]]
    d = np.abs(points[:, None] - points[None, :])
    sets = outlier_sets(d, k=3.0)
    assert sets[0] == list(range(20)) and sets[1:] == [[20], [21]]
    assert outlier_sets(d, k=1e9) == [list(range(22))]
    assert outlier_sets(np.zeros((2, 2))) == [[0, 1]]


def test_cli_cbf_statistic_phase(tmp_path, capsys, run_cli):
    # seed 0 (a pilot seed), behaviour 1 of the simulated reach-to-grasp task: the phase
    # distance with the majority rule keeps exactly the nine good demonstrations
    from demosift.data import load
    from demosift.sim.reach_grasp_operator import simulate_reach_grasp_demos

    demos = simulate_reach_grasp_demos(9, 3, seed=0)
    demos = demos.select(np.flatnonzero(demos.meta_column("behaviour") == 1))
    path = demos.save(tmp_path / "b1.npz")
    out = tmp_path / "kept.npz"
    cbf = ["--cbf", "--cbf-statistic", "phase", "--cbf-rule", "majority"]
    assert run_cli(["clean", path, "-o", out, *cbf]) == 0
    kept = load(out)
    assert [m["label"] for m in kept.episode_meta] == ["good"] * 9
    assert kept.provenance[-1]["params"]["statistic"] == "phase"
    capsys.readouterr()
    assert (
        run_cli(["clean", path, "-o", tmp_path / "x.npz", "--cbf", "--cbf-statistic", "phse"]) == 2
    )
    assert "phase" in capsys.readouterr().err
    for wrong in (["--cbf-statistic", "phase"], ["--cbf-rule", "outlier"]):
        assert run_cli(
            ["clean", path, "-o", tmp_path / "y.npz", "--cbf", "--cbf-graph", "knn", *wrong]
        )
        assert "--cbf-graph" in capsys.readouterr().err


def test_outlier_rule_without_outliers_does_not_speak_of_a_connected_graph():
    demos, _ = _reaches_with_extra_motions(n_good=8, n_bad=0, seed=1)
    report = CoherenceFilter(statistic="phase", set_rule="outlier").score(demos)
    assert not report.is_issue.any()
    why = report.info["groups"][0]["why"]
    assert "no episode is an outlier" in why and "connected" not in why
    # the paper's rule keeps its wording
    assert "connected" in choose_candidate_set([[0, 1, 2]], np.zeros((3, 3)))[1]


# ------------------------------------------------------------- the gamma-null set rule
def test_gamma_null_keeps_planted_clean_sets_whole_where_the_majority_rule_splits_them():
    whole, dropped = 0, 0
    for seed in range(10):
        demos, _ = _reaches_with_extra_motions(n_good=12, n_bad=0, seed=seed)
        report = CoherenceFilter(statistic="phase", set_rule="gamma_null").score(demos)
        whole += not report.is_issue.any()
        dropped += int(report.is_issue.sum())
        majority = CoherenceFilter(statistic="phase", set_rule="majority").score(demos)
        assert majority.is_issue.sum() >= 3  # the median threshold rejects half of all pairs
    # family-wise alpha 0.05 per set; the planted goods' spread is not exactly Gamma
    assert whole >= 8 and dropped <= 2


def test_gamma_null_rejects_a_single_planted_incoherent_demo():
    exact = 0
    for seed in range(10):
        demos, bad = _reaches_with_extra_motions(n_good=9, n_bad=1, seed=seed)
        report = CoherenceFilter(statistic="phase", set_rule="gamma_null").score(demos)
        assert report.is_issue[bad].all()
        exact += np.flatnonzero(report.is_issue).tolist() == bad.tolist()
        group = report.info["groups"][0]
        rule = group["gamma_null"]
        assert rule["alpha"] == 0.05 and rule["p_cut"] == pytest.approx(0.05 / 10)
        p = report.arrays["null_p_value"]
        assert np.array_equal(report.is_issue, p < rule["p_cut"])
        assert np.array_equal(report.is_issue, report.scores > rule["score_cut"])
    assert exact >= 9
    assert report.info["set_rule"] == "gamma_null" and report.info["null_alpha"] == 0.05


def test_gamma_null_on_the_simulated_reach_grasp_pilot_seeds():
    # pilot seed 1 (never a report seed), behaviour 2: the outlier rule (median + 3 MAD) keeps a
    # bad demonstration, the gamma-null rule rejects all three and keeps the nine good ones;
    # seed 0, behaviour 1, the nine good ones alone: the majority rule drops four, the outlier
    # rule one, the gamma-null rule none (docs/results/remy2009/runs/pilot/set_rules_pilot.txt:
    # it drops good ones from 7 of the 20 pilot clean sets too)
    from demosift.experiments.remy2009 import paper_cbf_filter_params
    from demosift.sim.reach_grasp_operator import simulate_reach_grasp_demos

    params = {**paper_cbf_filter_params(), "statistic": "phase"}
    demos = simulate_reach_grasp_demos(9, 3, seed=1)
    b2 = demos.select(np.flatnonzero(demos.meta_column("behaviour") == 2))
    bad = b2.meta_column("label") == "bad"
    outlier = CoherenceFilter(**params, set_rule="outlier").score(b2)
    gamma = CoherenceFilter(**params, set_rule="gamma_null").score(b2)
    assert (~outlier.is_issue & bad).sum() == 1
    assert np.array_equal(gamma.is_issue, bad)
    demos = simulate_reach_grasp_demos(9, 3, seed=0)
    b1 = demos.meta_column("behaviour") == 1
    clean = demos.select(np.flatnonzero(b1 & (demos.meta_column("label") == "good")))
    dropped = {
        rule: int(CoherenceFilter(**params, set_rule=rule).score(clean).is_issue.sum())
        for rule in ("majority", "outlier", "gamma_null")
    }
    assert dropped == {"majority": 4, "outlier": 1, "gamma_null": 0}


def test_gamma_null_sets_pure_function():
    from demosift.clean.coherence import gamma_null_sets, null_p_values

    rng = np.random.default_rng(0)
    points = np.r_[rng.gamma(20.0, 0.05, size=15), [6.0]]  # one far from the rest
    d = np.abs(points[:, None] - points[None, :]) + 1.0
    np.fill_diagonal(d, 0.0)
    sets, info = gamma_null_sets(d, 0.05)
    assert sets == [list(range(15)), [15]]
    assert info["null"]["n"] == 16 and info["p_cut"] == pytest.approx(0.05 / 16)
    assert gamma_null_sets(d, 1e-300)[0] == [list(range(16))]
    # fewer than four episodes: no null to fit, kept whole
    assert (
        gamma_null_sets(d[:3, :3])[0] == [[0, 1, 2]]
        and gamma_null_sets(d[:3, :3])[1]["null"] is None
    )
    p, null = null_p_values([1.0, 2.0, np.nan])
    assert null is None and np.isnan(p).all()


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(4, 15),
    seed=st.integers(0, 2**16),
    scale=st.floats(0.01, 100.0),
    alpha=st.floats(1e-4, 0.5),
)
def test_gamma_null_sets_properties(n, seed, scale, alpha):
    from demosift.clean.coherence import gamma_null_sets, mean_dissimilarity

    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n, 3)) * rng.gamma(1.0, 1.0, size=(n, 1))
    d = np.linalg.norm(x[:, None] - x[None, :], axis=2)
    sets, info = gamma_null_sets(d, alpha)
    assert sorted(i for s in sets for i in s) == list(range(n))  # a partition
    assert all(len(s) == 1 for s in sets[1:])
    # the null's median is the scores' median: every episode at or below it is kept
    score = mean_dissimilarity(d)
    assert set(np.flatnonzero(score <= np.median(score)).tolist()) <= set(sets[0])
    assert gamma_null_sets(d * scale, alpha)[0] == sets  # no units
    assert set(gamma_null_sets(d, alpha / 10)[0][0]) >= set(sets[0])  # stricter: no more out


def test_every_rule_reports_the_episode_null_p_value():
    demos, bad = _reaches_with_extra_motions(seed=3)
    for rule in ("components", "majority", "outlier", "gamma_null"):
        report = CoherenceFilter(statistic="phase", set_rule=rule).score(demos)
        p = report.arrays["null_p_value"]
        assert p.shape == (12,) and np.all((p >= 0) & (p <= 1))
        assert p[bad].max() < np.delete(p, bad).min()
    # other steps read it through the issue contract: a column keyed on the episode ids
    table = report.to_table()
    assert table.column_names[:3] == ["episode_id", "score", "is_issue"]
    assert np.array_equal(table["episode_id"].to_numpy(), demos.episode_ids)
    assert np.allclose(table["null_p_value"].to_numpy(), p)
    small, _ = _reaches_with_extra_motions(n_good=2, n_bad=1, seed=3)
    report = CoherenceFilter(statistic="phase", set_rule="gamma_null").score(small)
    assert not report.is_issue.any() and np.isnan(report.arrays["null_p_value"]).all()
    assert "no episode is an outlier" in report.info["groups"][0]["why"]
    with pytest.raises(ConfigError, match="null_alpha"):
        CoherenceFilter(set_rule="gamma_null", null_alpha=1.5).score(demos)


@pytest.mark.parametrize("rule", ["components", "majority", "outlier", "gamma_null"])
def test_each_groups_mean_dissimilarity_is_computed_once_and_is_the_score(monkeypatch, rule):
    import demosift.clean.coherence as coherence

    one, _ = _reaches_with_extra_motions(seed=3)
    meta = [{**m, "half": i % 2} for i, m in enumerate(one.episode_meta)]
    demos = Demonstrations(one.actions, one.episode_ends, one.observations, episode_meta=meta)
    calls = []
    real = coherence.mean_dissimilarity
    monkeypatch.setattr(coherence, "mean_dissimilarity", lambda d: calls.append(d.shape) or real(d))
    report = CoherenceFilter(statistic="phase", set_rule=rule, group_by="half").score(demos)
    assert calls == [(6, 6), (6, 6)]  # once per group: the score and the rule's input
    for half in (0, 1):
        members = np.arange(half, demos.n_episodes, 2)
        block = report.arrays["phase_distance"][np.ix_(members, members)]
        np.testing.assert_array_equal(report.scores[members], real(block))


def test_the_knn_graph_reports_the_episode_null_p_value_too():
    from demosift.clean.coherence import null_p_values

    demos, bad = _two_behaviours()
    report = CoherenceFilter(graph="knn", n_neighbors=3, n_jobs=1).score(demos)
    p = report.arrays["null_p_value"]  # the review app and the episode rules read it
    assert p.shape == (12,) and np.all((p >= 0) & (p <= 1))
    np.testing.assert_array_equal(p, null_p_values(report.scores)[0])  # of its own scores
    assert p[bad].max() < np.delete(p, bad).min()
    assert np.allclose(report.to_table()["null_p_value"].to_numpy(), p)


def test_cli_cbf_rule_gamma_null(tmp_path, capsys, run_cli):
    from demosift.data import load

    demos, bad = _reaches_with_extra_motions(n_good=9, n_bad=1, seed=2)
    path = demos.save(tmp_path / "reaches.npz")
    out = tmp_path / "kept.npz"
    args = ("clean", path, "-o", out, "--cbf", "--cbf-statistic", "phase")
    assert run_cli([*args, "--cbf-rule", "gamma_null"]) == 0
    kept = load(out)
    assert [m["label"] for m in kept.episode_meta] == ["good"] * 9
    assert kept.provenance[-1]["params"]["set_rule"] == "gamma_null"
    capsys.readouterr()
    assert run_cli(["clean", "--help"]) == 0
    assert "gamma_null" in capsys.readouterr().out
    assert run_cli([*args, "--cbf-rule", "gamma-null"]) == 2
    assert "gamma_null" in capsys.readouterr().err


@pytest.mark.parametrize("graph", ["all", "knn"])
def test_a_group_by_key_no_episode_has_is_an_error_not_one_silent_group(graph):
    # CoherenceFilter(group_by=typo) compared every episode as one group without a word (only
    # incoherent_episodes checked the key); the same check as the low-confidence scores
    import warnings

    from demosift.data import DatasetWarning

    demos, _ = _two_behaviours()
    knn = {"graph": "knn", "n_neighbors": 3, "n_jobs": 1} if graph == "knn" else {}
    with pytest.raises(ConfigError, match="group_by='operatr': no episode has") as exc:
        CoherenceFilter(group_by="operatr", **knn).score(demos)
    assert "Did you mean 'operator'" in str(exc.value)
    meta = [m if i % 2 else {"label": m["label"]} for i, m in enumerate(demos.episode_meta)]
    partial = demos.with_meta(episode_meta=meta)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        CoherenceFilter(group_by="operator", **knn).score(partial)
    found = [w for w in caught if issubclass(w.category, DatasetWarning)]
    assert len(found) == 1 and "6 of 12 episodes have no 'operator'" in str(found[0].message)


@pytest.mark.parametrize("statistic", ["ks2d", "phase"])
def test_a_missing_sensing_key_is_the_one_config_error_of_every_caller(tmp_path, statistic):
    # one check (check_sensing_keys) for CoherenceFilter, clean --cbf and score --method
    # coherence: the library's own said 'to use as sensing' as a DatasetError the CLI could not
    # name --cbf-key in, so both commands carried a copy of their own
    from demosift.clean.episodes import incoherent_episodes
    from demosift.data import load

    demos, _ = _two_behaviours()
    path = demos.save(tmp_path / "two.npz")
    for run in (
        lambda d: CoherenceFilter(sensing="stat", statistic=statistic).score(d),
        lambda d: CoherenceFilter(sensing=["state", "stat"], statistic=statistic).score(d),
        lambda d: incoherent_episodes(d, sensing="stat"),
    ):
        with pytest.raises(ConfigError, match="^sensing='stat': no such observation of ") as exc:
            run(load(path))
        assert str(path) in str(exc.value) and "available: state." in str(exc.value)
        assert "Did you mean 'state'" in str(exc.value)
