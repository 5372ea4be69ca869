"""Candidate set rules whose cut comes from the data's own spread, on the pilot seeds (0-9) only.

    OMP_NUM_THREADS=1 PYTHONPATH=src nice -n 10 python \
        docs/results/remy2009/runs/pilot/set_rules_pilot.py --seeds 0-9 > set_rules_pilot.txt

No learner. Per seed and behaviour, two datasets are scored: the **clean set** (the 9 good
demonstrations alone, as ``clean_sets_pilot.py`` builds it: ``demos.select`` of the good ones,
so the features are scaled over those 9) and the **mixed set** (9 good + 3 bad, as Table I).
Every rule turns the E x E dissimilarity (the phase distance, and the 2-D KS D for comparison)
into a kept set. Printed per statistic, rule and behaviour: good demonstrations dropped from the
clean sets (mean of 10, seeds with none dropped), Type I / Type II on the mixed sets (means), the
seeds meeting Table I's target (Type I 0 and Type II <= 1) and the seeds split exactly.

Every rule's constant was fixed before this script was first run, none tuned on its output:
``alpha = 0.05`` is the family-wise chance that a clean set of E demonstrations loses any of
them under the rule's stated null; ``k = 3`` is the existing outlier rule's. The rules:

- ``components``, ``majority``, ``outlier``: the library's (the paper's median graph and its
  connected components; the same graph + majority; median + 3 MAD of the mean distance), for
  reference (``components`` added to the table after the choice, for the report).
- ``esd``: Rosner's (1983) generalized ESD test, one-sided, on the mean distance to the others
  (null: the scores are normal; up to (E - 1) // 2 outliers, at family-wise alpha).
- ``esd_rescore``: the same, but after each removal every remaining demonstration's score is its
  mean distance to the remaining ones (a removed demonstration no longer inflates the scores).
- ``gamma_null`` (the library's ``set_rule="gamma_null"``, adopted):
  :func:`demosift.stats.null.fit_gamma_null` on the mean distances (fitted to their lower
  half), an episode set apart when its p-value is below ``alpha / E`` (Bonferroni).
- ``medoid3``, ``medoid_esd``: the distance to the medoid (the demonstration of least total
  distance), cut by median + 3 MAD, or by the generalized ESD (the medoid itself always kept).
- ``two_stage``: Grubbs's test (the ESD's first step) decides whether any outlier exists at
  family-wise alpha; if so, the outlier rule (k = 3) runs on each demonstration's mean distance
  to the core (the half of lowest mean distance).

Added after the first run had shown that no rule above keeps every clean set whole (the same
alpha, the same null; other scores): ``gamma_centre`` (the Gamma null on each demonstration's
squared distance to the centroid, ``|x_i - c|^2`` from the distances alone, a scaled chi-square
for Gaussian noise), ``gamma_nn1`` and ``mad3_nn1`` (the Gamma null / median + 3 MAD on the
distance to the nearest other demonstration), ``gamma_nn1_and_mean`` (set apart only when both
the mean and the nearest distance are improbable).

How the rule was chosen, on these seeds only and before the report seeds were looked at: the
first run (the first list, phase distance only) showed that no rule keeps every clean set whole;
the second list was tried then. Of the rules meeting Table I's target in 10 of 10 mixed seeds for
both behaviours on the phase distance (majority, outlier, gamma_null), gamma_null keeps the fewest
bad demonstrations (Type II 0.0 / 0.1, exact splits 10 and 9; outlier 0.1 / 0.4, 9 and 6) and
drops 0.4 / 0.4 of 9 from clean sets (outlier 0.4 / 0.0, majority 3.3 / 2.7). Type II was weighed
above the clean-set drops because one bad demonstration left in a set of nine cost this learner
27-71 points of grasp success and one good one dropped 3.5 (``runs/outlier_sets_table3.py``).
"""

from __future__ import annotations

import argparse

import numpy as np

ALPHA = 0.05
K = 3.0


def seeds_arg(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def mean_distance(d: np.ndarray, members: np.ndarray) -> np.ndarray:
    """Each member's mean distance to the other members (len(members),)."""
    sub = d[np.ix_(members, members)]
    return sub.sum(axis=1) / max(len(members) - 1, 1)


def esd_critical(n: int, alpha: float) -> float:
    """Rosner's lambda for a one-sided test of the most extreme of n values."""
    from scipy import stats

    p = 1.0 - alpha / n
    t = stats.t.ppf(p, n - 2)
    return (n - 1) * t / np.sqrt((n - 2 + t**2) * n)


def esd_outliers(d: np.ndarray, alpha: float, rescore: bool, scores: np.ndarray | None = None):
    """Positions set apart by the generalized ESD (one-sided, high)."""
    e = len(d)
    remaining = np.arange(e)
    fixed = mean_distance(d, remaining) if scores is None else scores
    removed, significant = [], 0
    for i in range(1, (e - 1) // 2 + 1):
        x = mean_distance(d, remaining) if rescore else fixed[remaining]
        n = len(x)
        if n < 3:
            break
        sd = x.std(ddof=1)
        top = int(np.argmax(x))
        r = (x[top] - x.mean()) / sd if sd > 0 else 0.0
        if r > esd_critical(n, alpha):
            significant = i
        removed.append(int(remaining[top]))
        remaining = np.delete(remaining, top)
    return removed[:significant]


def robust_z(v: np.ndarray) -> np.ndarray:
    from demosift.clean.coherence import robust_z as rz

    return rz(v)


def rule_kept(name: str, d: np.ndarray) -> np.ndarray:
    from demosift.clean.coherence import candidate_sets, choose_candidate_set, coherence_graph
    from demosift.stats.null import fit_gamma_null, null_quantile

    e = len(d)
    kept = np.ones(e, bool)
    score = mean_distance(d, np.arange(e))
    if name in ("components", "majority", "outlier"):
        adj, _ = coherence_graph(d, None, "median")
        sets = candidate_sets(adj, name, d, K)
        best, _ = choose_candidate_set(sets, d, name)
        kept[:] = False
        kept[sets[best]] = True
    elif name == "esd":
        kept[esd_outliers(d, ALPHA, rescore=False)] = False
    elif name == "esd_rescore":
        kept[esd_outliers(d, ALPHA, rescore=True)] = False
    elif name == "gamma_null":
        from demosift.clean.coherence import gamma_null_sets

        sets, _ = gamma_null_sets(d, ALPHA)
        kept[:] = False
        kept[sets[0]] = True
    elif name in ("gamma_centre", "gamma_nn1", "gamma_nn1_and_mean", "mad3_nn1"):
        nn1 = np.sort(d + np.diag(np.full(e, np.inf)), axis=1)[:, 0]
        d2 = d**2
        centre = d2.mean(axis=1) - 0.5 * d2.mean()
        if name == "mad3_nn1":
            return robust_z(nn1) <= K

        def improbable(s: np.ndarray) -> np.ndarray:
            null = fit_gamma_null(s)
            return s > null_quantile(null, ALPHA / e)

        if name == "gamma_centre":
            kept = ~improbable(np.clip(centre, 0, None))
        elif name == "gamma_nn1":
            kept = ~improbable(nn1)
        else:
            kept = ~(improbable(nn1) & improbable(score))
    elif name in ("medoid3", "medoid_esd"):
        medoid = int(np.argmin(d.sum(axis=1)))
        to_medoid = d[medoid].copy()
        if name == "medoid3":
            others = np.delete(np.arange(e), medoid)
            z = robust_z(to_medoid[others])
            kept[others[z > K]] = False
        else:
            others = np.delete(np.arange(e), medoid)
            # ESD on the fixed medoid distances of the others
            x_all = to_medoid[others]
            remaining = np.arange(len(others))
            removed, significant = [], 0
            for i in range(1, (len(others) - 1) // 2 + 1):
                x = x_all[remaining]
                n = len(x)
                sd = x.std(ddof=1)
                top = int(np.argmax(x))
                r = (x[top] - x.mean()) / sd if sd > 0 else 0.0
                if r > esd_critical(n, ALPHA):
                    significant = i
                removed.append(int(others[remaining[top]]))
                remaining = np.delete(remaining, top)
            kept[removed[:significant]] = False
    elif name == "two_stage":
        sd = score.std(ddof=1)
        g = (score.max() - score.mean()) / sd if sd > 0 else 0.0
        if g > esd_critical(e, ALPHA):
            core = np.argsort(score, kind="stable")[: (e + 1) // 2]
            to_core = np.array([d[i, core[core != i]].mean() for i in range(e)])
            kept = robust_z(to_core) <= K
    else:
        raise ValueError(name)
    return kept


RULES = (
    "components",
    "majority",
    "outlier",
    "esd",
    "esd_rescore",
    "gamma_null",
    "medoid3",
    "medoid_esd",
    "two_stage",
    "gamma_centre",
    "gamma_nn1",
    "mad3_nn1",
    "gamma_nn1_and_mean",
)


def main() -> None:
    from demosift.clean.coherence import CoherenceFilter
    from demosift.experiments.remy2009 import paper_cbf_filter_params
    from demosift.sim.reach_grasp_operator import simulate_reach_grasp_demos

    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", default="0-9")
    parser.add_argument("--statistics", default="phase,ks2d")
    args = parser.parse_args()
    seeds = seeds_arg(args.seeds)
    assert not set(seeds) & set(range(10, 15)), "pilot seeds only"
    statistics = args.statistics.split(",")
    out: dict = {}
    for seed in seeds:
        demos = simulate_reach_grasp_demos(9, 3, seed=seed)
        behaviour, label = demos.meta_column("behaviour"), demos.meta_column("label")
        for b in (1, 2):
            mixed_ix = np.flatnonzero(behaviour == b)
            clean_ix = np.flatnonzero((behaviour == b) & (label == "good"))
            for statistic in statistics:
                params = {**paper_cbf_filter_params(), "statistic": statistic}
                key = "phase_distance" if statistic == "phase" else "ks_statistic"
                for kind, ix in (("clean", clean_ix), ("mixed", mixed_ix)):
                    sub = demos.select(ix)
                    d = CoherenceFilter(**params, n_jobs=1).score(sub).arrays[key]
                    bad = label[ix] == "bad"
                    for rule in RULES:
                        kept = rule_kept(rule, d)
                        t1, t2 = int((~kept & ~bad).sum()), int((kept & bad).sum())
                        out.setdefault((statistic, rule, b, kind), []).append((t1, t2))
    print(f"# alpha = {ALPHA} (family-wise), k = {K}; seeds {seeds}")
    print(
        "statistic rule         beh | clean: dropped of 9 mean (seeds none) |"
        " mixed: type I, type II mean | met | exact | per seed mixed (I, II) / clean dropped"
    )
    for statistic in statistics:
        for rule in RULES:
            for b in (1, 2):
                clean = np.array([t1 for t1, _ in out[(statistic, rule, b, "clean")]])
                mixed = np.array(out[(statistic, rule, b, "mixed")])
                met = int(((mixed[:, 0] == 0) & (mixed[:, 1] <= 1)).sum())
                exact = int(((mixed[:, 0] == 0) & (mixed[:, 1] == 0)).sum())
                print(
                    f"{statistic:6s} {rule:12s} {b}   | {clean.mean():.1f} ({(clean == 0).sum()}/"
                    f"{len(clean)}) | {mixed[:, 0].mean():.1f}, {mixed[:, 1].mean():.1f} | "
                    f"{met}/{len(mixed)} | {exact}/{len(mixed)} | "
                    f"{[tuple(int(v) for v in m) for m in mixed]} / {clean.tolist()}"
                )


if __name__ == "__main__":
    main()
