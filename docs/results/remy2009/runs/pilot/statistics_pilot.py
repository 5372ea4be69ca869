"""Pilot of episode-coherence statistics on the pilot seeds (0-9; never the report seeds 10-14).

    OMP_NUM_THREADS=1 PYTHONPATH=src nice -n 10 python \
        docs/results/remy2009/runs/pilot/statistics_pilot.py --seeds 0-9

No learner: per seed and behaviour, the 12 demonstrations (9 good, 3 bad) are scored by each
candidate statistic (an E x E dissimilarity; the episode score is its mean to the others) and
ranked against the expert's labels. Printed per statistic and behaviour: the mean AUROC of bad
vs good, the seeds where all 3 bad score above every good one ("exact split exists"), the seeds
where at least 2 of 3 do (the best cut with the labels meets Type I 0 / Type II <= 1), and the
seeds where each set rule meets Type I 0 and Type II <= 1: the paper's median graph
(components), the majority rule, and median + 3 MAD on the episode score (k fixed a priori).
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def seeds_arg(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def auroc(score: np.ndarray, bad: np.ndarray) -> float:
    b, g = score[bad], score[~bad]
    return float(((b[:, None] > g[None, :]) + 0.5 * (b[:, None] == g[None, :])).mean())


def errors(kept: np.ndarray, bad: np.ndarray) -> tuple[int, int]:
    return int((~kept & ~bad).sum()), int((kept & bad).sum())


def main() -> None:
    from demosift.clean.coherence import (
        CoherenceFilter,
        candidate_sets,
        choose_candidate_set,
        coherence_graph,
    )
    from demosift.experiments.remy2009 import paper_cbf_filter_params
    from demosift.sim.reach_grasp_operator import simulate_reach_grasp_demos
    from demosift.stats.ks2d import ks2d_pairwise

    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", default="0-9")
    parser.add_argument("--only", default="", help="comma-separated statistic names")
    parser.add_argument("--k", type=float, default=3.0)
    args = parser.parse_args()
    seeds = seeds_arg(args.seeds)
    assert not set(seeds) & set(range(10, 15)), "pilot seeds only"

    def std_cols(x: np.ndarray) -> np.ndarray:
        s = x.std(axis=0)
        return (x - x.mean(axis=0)) / np.where(s > 0, s, 1.0)

    def ks_matrix(points: list[np.ndarray]) -> np.ndarray:
        return ks2d_pairwise(points, n_jobs=1).statistic

    def phase_resample(x: np.ndarray, n: int = 50) -> np.ndarray:
        t = np.linspace(0, 1, len(x))
        u = np.linspace(0, 1, n)
        return np.stack([np.interp(u, t, x[:, c]) for c in range(x.shape[1])], axis=1)

    def dtw(a: np.ndarray, b: np.ndarray) -> float:
        from scipy.spatial.distance import cdist

        c = cdist(a, b)
        n, m = c.shape
        acc = np.full((n + 1, m + 1), np.inf)
        acc[0, 0] = 0.0
        for i in range(1, n + 1):
            row = acc[i - 1]
            ci = c[i - 1]
            cur = acc[i]
            for j in range(1, m + 1):
                cur[j] = ci[j - 1] + min(row[j], row[j - 1], cur[j - 1])
        return float(acc[n, m] / (n + m))

    results: dict[str, dict[int, list]] = {}

    def record(name: str, b: int, seed: int, mat: np.ndarray, bad: np.ndarray) -> None:
        e = len(mat)
        score = np.nansum(mat, axis=1) / (e - 1)
        a = auroc(score, bad)
        top = np.sort(score[bad])
        exact = bool(top[0] > score[~bad].max())
        two = bool(top[1] > score[~bad].max())
        adj, _ = coherence_graph(mat, None, "median")
        out = {}
        for rule in ("components", "majority"):
            sets = candidate_sets(adj, rule, mat)
            best, _ = choose_candidate_set(sets, mat)
            kept = np.zeros(e, bool)
            kept[sets[best]] = True
            out[rule] = errors(kept, bad)
        med = np.median(score)
        mad = 1.4826 * np.median(np.abs(score - med))
        kept = score <= med + args.k * mad
        out["mad"] = errors(kept, bad)
        # margin: the lowest bad score over the highest good one, in robust z units
        z = (score - med) / (mad if mad > 0 else 1.0)
        margin = float(z[bad].min() - z[~bad].max())
        results.setdefault(name, {}).setdefault(b, []).append(
            {"seed": seed, "auroc": a, "exact": exact, "two": two, "margin": margin, **out}
        )

    only = set(filter(None, args.only.split(",")))

    def want(name: str) -> bool:
        return not only or name in only

    for seed in seeds:
        demos = simulate_reach_grasp_demos(9, 3, seed=seed)
        behaviour = demos.meta_column("behaviour")
        labels = demos.meta_column("label")
        for b in (1, 2):
            members = np.flatnonzero(behaviour == b)
            sub = demos.select(members)
            bad = labels[members] == "bad"
            state = np.asarray(sub.frames("state"), dtype=np.float64)
            actions = np.asarray(sub.actions, dtype=np.float64)
            t = sub.frame_in_episode.astype(np.float64)
            if want("ks_paper"):
                cbf = CoherenceFilter(**paper_cbf_filter_params(), n_jobs=1)
                pts, _ = cbf.point_sets(sub)
                record("ks_paper", b, seed, ks_matrix(pts), bad)
            for n_points in (20, 50, 100):
                name = "cbf_phase" + ("" if n_points == 50 else str(n_points))
                if want(name):  # the library's statistic, on the paper's CBF features
                    params = {**paper_cbf_filter_params(), "statistic": "phase"}
                    cbf = CoherenceFilter(**params, n_phase_points=n_points, n_jobs=1)
                    record(name, b, seed, cbf.score(sub).arrays["phase_distance"], bad)
            if want("ks_paper_thin10") or want("ks_paper_thin35"):
                cbf = CoherenceFilter(**paper_cbf_filter_params(), n_jobs=1)
                pts, _ = cbf.point_sets(sub)
                for k in (10, 35):
                    thin = [p[k // 2 :: k] for p in pts]
                    record(f"ks_paper_thin{k}", b, seed, ks_matrix(thin), bad)
            # per-axis projections: (image coordinate, matching action), (time, action)
            img = state[:, 3:6]
            pairs = {
                "x": (img[:, 0], actions[:, 0]),
                "y": (img[:, 1], actions[:, 1]),
                "w": (img[:, 2], actions[:, 2]),
            }
            tpairs = {f"t{c}": (t, actions[:, c]) for c in range(3)}
            if want("ks_axes_mean") or want("ks_axes_max") or want("ks_axes_time_mean"):
                mats = {}
                for name, (s, a) in {**pairs, **tpairs}.items():
                    mats[name] = ks_matrix(sub.split_by_episode(np.c_[s, a]))
                ax = np.stack([mats[k] for k in pairs])
                al = np.stack(list(mats.values()))
                record("ks_axes_mean", b, seed, ax.mean(0), bad)
                record("ks_axes_max", b, seed, ax.max(0), bad)
                record("ks_axes_time_mean", b, seed, al.mean(0), bad)
            # time-respecting distances
            feats = std_cols(np.c_[img, actions[:, :3]])
            per = sub.split_by_episode(feats)
            if want("phase_l2") or want("phase_l1"):
                res = np.stack([phase_resample(p) for p in per])
                e = len(res)
                l2 = np.zeros((e, e))
                l1 = np.zeros((e, e))
                for i in range(e):
                    diff = res - res[i]
                    l2[i] = np.sqrt((diff**2).sum(axis=2).mean(axis=1))
                    l1[i] = np.abs(diff).sum(axis=2).mean(axis=1)
                record("phase_l2", b, seed, l2, bad)
                record("phase_l1", b, seed, l1, bad)
            for part, cols in (("state", slice(0, 3)), ("action", slice(3, 6))):
                if want(f"phase_l2_{part}"):
                    res = np.stack([phase_resample(p[:, cols]) for p in per])
                    d = np.sqrt(((res[:, None] - res[None, :]) ** 2).sum(axis=3).mean(axis=2))
                    record(f"phase_l2_{part}", b, seed, d, bad)
            if want("length"):
                ln = np.log(sub.episode_lengths.astype(np.float64))
                record("length", b, seed, np.abs(ln[:, None] - ln[None, :]), bad)
            if want("dtw"):
                e = len(per)
                dm = np.zeros((e, e))
                for i in range(e):
                    for j in range(i + 1, e):
                        dm[i, j] = dm[j, i] = dtw(per[i], per[j])
                record("dtw", b, seed, dm, bad)
            # cross-episode action residual: i's actions predicted from j's nearest sensing
            if want("nn_residual"):
                from scipy.spatial import cKDTree

                sens = std_cols(img)
                sp = sub.split_by_episode(sens)
                ap = sub.split_by_episode(actions[:, :3])
                e = len(sp)
                r = np.zeros((e, e))
                for j in range(e):
                    tree = cKDTree(sp[j])
                    for i in range(e):
                        if i == j:
                            continue
                        _, idx = tree.query(sp[i])
                        r[i, j] = np.abs(ap[i] - ap[j][idx]).sum(axis=1).mean()
                record("nn_residual", b, seed, (r + r.T) / 2, bad)
    for name, per_b in results.items():
        line = [f"{name:22s}"]
        for b, rows in per_b.items():
            n = len(rows)
            met = {
                rule: sum(r[rule][0] == 0 and r[rule][1] <= 1 for r in rows)
                for rule in ("components", "majority", "mad")
            }
            line.append(
                f"b{b} auc {np.mean([r['auroc'] for r in rows]):.3f} "
                f"exact {sum(r['exact'] for r in rows)}/{n} two {sum(r['two'] for r in rows)}/{n} "
                f"met comp {met['components']} maj {met['majority']} mad{args.k:g} {met['mad']} "
                f"margin(z) min {min(r['margin'] for r in rows):+.1f}"
            )
        print("  |  ".join(line), flush=True)
    with open("/tmp/remy_stat_pilot.json", "w") as fh:
        json.dump(results, fh)


if __name__ == "__main__":
    main()
