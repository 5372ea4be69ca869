"""Detection quality of low-confidence correction vs cleanlab, against planted ground truth.

On simulated operators (``demosift.sim``'s ``simulate_demonstrations``, whose ``mistake``
annotation labels every obstructive frame) -- or, until the simulator is available or with
``--source synthetic``, on ``make_demos`` data with planted reversed segments -- this measures,
over the same frames (the frames LCC scores, i.e. not the held-out test fold):

- **LCC** (``LowConfidenceCorrection``: an ``MLPPolicy`` on ``state``, episode folds per
  operator, K = ``--folds``): precision, recall and F1 of the frames flagged by the absolute
  0.65 rule, the top-5% quantile and the knee; AUROC of the normalised CV error; and the
  same 0.65 on the alternative box normalisation (``(high - low)^2`` scale);
- **cleanlab** (``cleanlab.regression.learn.CleanLearning``, a benchmark-only dependency:
  ``pip install cleanlab``): its ``find_label_issues`` per operator and per action dimension on the
  same ``state`` features (a frame is flagged when any dimension is; its score is ``1 - min``
  label quality over dimensions); precision/recall of its own decision and of its top 5%, and
  AUROC. Its cross-validation splits *frames* at random (it has no group argument), so
  neighbouring frames of the same episode leak between folds -- that difference is part of
  what is measured.

Positives are frames labelled ``obstructive``. Wall times are printed side by side (the machine
may be shared: compare them, do not quote them alone).

Run: ``python benchmarks/bench_detection.py`` (defaults: 8 operators x 60 episodes, K = 11).
Quick look: ``python benchmarks/bench_detection.py --operators 2 --episodes 24 --folds 5``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from demosift.clean import LowConfidenceCorrection, rethreshold
from demosift.clean.confidence import action_scale, normalised_squared_error
from demosift.data.labels import MISTAKE_OBSTRUCTIVE
from demosift.experiments.stats import auroc, precision_recall
from demosift.stats.thresholds import AbsoluteThreshold, KneeThreshold, QuantileThreshold, flag


def load_data(source: str, operators: int, episodes: int, seed: int):
    """Simulated operators when available (or asked), else planted synthetic data."""
    if source in ("auto", "sim"):
        simulate = None
        try:
            from demosift.sim.operators import simulate_demonstrations as simulate
        except ImportError:
            try:
                from demosift.sim import simulate_demonstrations as simulate
            except ImportError:
                if source == "sim":
                    raise SystemExit(
                        "the simulator (demosift.sim.operators) is not available"
                    ) from None
        if simulate is not None:
            demos = simulate(
                n_operators=operators, n_episodes=episodes, seed=seed, obs_mode="state"
            )
            return demos, "simulated operators (demosift.sim)"
    from demosift.data.synthetic import make_demos

    demos = make_demos(
        operators * episodes,
        (40, 80),
        state_dim=6,
        n_operators=operators,
        outlier_fraction=0.05,
        seed=seed,
    )
    return demos, "make_demos (planted reversed segments, 5% of frames)"


def run_lcc(demos, folds: int, iterations: int, seed: int):
    lcc = LowConfidenceCorrection(
        n_folds=folds,
        threshold=0.65,
        treatment="none",
        make_policy="mlp",
        train_kwargs={"iterations": iterations},
        seed=seed,
    )
    t0 = time.perf_counter()
    report = lcc.score(demos)
    return report, time.perf_counter() - t0


def run_cleanlab(demos, model_name: str, seed: int, threads: int):
    from cleanlab.regression.learn import CleanLearning
    from sklearn.ensemble import HistGradientBoostingRegressor
    from sklearn.linear_model import LinearRegression

    def make_model():
        if model_name == "linear":
            return LinearRegression()
        return HistGradientBoostingRegressor(max_iter=50, random_state=seed)

    from threadpoolctl import threadpool_limits

    state = demos.frames("state").astype(np.float64)
    flagged = np.zeros(demos.n_frames, dtype=bool)
    quality = np.ones(demos.n_frames)
    t0 = time.perf_counter()
    for _, episodes in demos.group_indices("operator").items():
        rows = np.concatenate(
            [
                np.arange(s, e)
                for s, e in zip(demos.episode_starts[episodes], demos.episode_ends[episodes])
            ]
        )
        for j in range(demos.action_dim):
            cl = CleanLearning(make_model(), cv_n_folds=5, seed=seed)
            with threadpool_limits(limits=threads):  # OpenMP oversubscription is ruinous here
                issues = cl.find_label_issues(state[rows], demos.actions[rows, j].astype(float))
            flagged[rows] |= issues["is_label_issue"].to_numpy()
            quality[rows] = np.minimum(quality[rows], issues["label_quality"].to_numpy())
    return flagged, 1.0 - quality, time.perf_counter() - t0


def top_share(scores: np.ndarray, mask: np.ndarray, share: float) -> np.ndarray:
    """Flag the ``share`` highest scores among ``mask`` rows."""
    out = np.zeros(len(scores), dtype=bool)
    rows = np.flatnonzero(mask)
    n = int(np.ceil(share * len(rows)))
    out[rows[np.argsort(-scores[rows], kind="stable")[:n]]] = True
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", choices=("auto", "sim", "synthetic"), default="auto")
    parser.add_argument("--operators", type=int, default=8)
    parser.add_argument("--episodes", type=int, default=60, help="episodes per operator")
    parser.add_argument("--folds", type=int, default=11)
    parser.add_argument("--iterations", type=int, default=1000)
    parser.add_argument("--cleanlab-model", choices=("hgb", "linear"), default="hgb")
    parser.add_argument("--no-cleanlab", action="store_true")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=2, help="torch / OpenMP threads")
    parser.add_argument("--json", type=Path, help="also write the results here")
    parser.add_argument("--save-scores", type=Path, help="write the LCC scores file here")
    args = parser.parse_args()

    import torch

    torch.set_num_threads(args.threads)
    demos, described = load_data(args.source, args.operators, args.episodes, args.seed)
    truth = np.asarray(demos.annotations["mistake"]) == MISTAKE_OBSTRUCTIVE
    print(
        f"data: {described}: {demos.n_episodes} episodes, {demos.n_frames} frames, "
        f"{truth.mean():.1%} obstructive"
    )

    report, lcc_seconds = run_lcc(demos, args.folds, args.iterations, args.seed)
    scored = np.isfinite(report.scores)
    print(
        f"LCC scored {scored.sum()} frames ({(~scored).sum()} in test folds); positives among "
        f"them: {truth[scored].sum()}"
    )
    rows = []

    def add(method, rule, flagged, scores, seconds):
        pr = precision_recall(flagged[scored], truth[scored])
        rows.append(
            {
                "method": method,
                "rule": rule,
                **pr,
                "auroc": auroc(scores[scored], truth[scored]),
                "seconds": seconds,
            }
        )

    for rule in (AbsoluteThreshold(0.65), QuantileThreshold(0.95), KneeThreshold()):
        r = rethreshold(report, rule)
        add(
            "LCC",
            f"{rule.describe()} (tau={r.info['threshold']:.3g})",
            r.is_issue,
            report.scores,
            lcc_seconds,
        )
    # the alternative normalisation (declared action box) at the same 0.65, for comparison
    preds = report.arrays["heldout_predictions"]
    box_scale = action_scale(
        demos.actions, method="box", low=demos.action_low, high=demos.action_high
    )
    box = normalised_squared_error(preds, demos.actions, box_scale)
    add("LCC, box-normalised", "absolute 0.65", flag(box, 0.65), box, lcc_seconds)
    print(
        f"mean normalised CV error: {np.nanmean(report.scores):.3f} (std scale "
        f"{np.round(report.info['scale'], 3).tolist()}), {np.nanmean(box):.4f} (box scale "
        f"{box_scale.tolist()})"
    )
    if args.save_scores:
        report.save(args.save_scores)
    if not args.no_cleanlab:
        try:
            flagged, cl_scores, cl_seconds = run_cleanlab(
                demos, args.cleanlab_model, args.seed, args.threads
            )
        except ImportError:
            print("cleanlab is not installed (pip install cleanlab); skipping it")
        else:
            add(
                f"cleanlab ({args.cleanlab_model})",
                "its is_label_issue",
                flagged,
                cl_scores,
                cl_seconds,
            )
            add(
                f"cleanlab ({args.cleanlab_model})",
                "top 5% of 1 - label quality",
                top_share(cl_scores, scored, 0.05),
                cl_scores,
                cl_seconds,
            )

    print(
        f"{'method':<22}{'rule':<44}{'flagged':>8}{'prec':>7}{'recall':>7}{'F1':>7}"
        f"{'AUROC':>7}{'s':>8}"
    )
    for r in rows:
        print(
            f"{r['method']:<22}{r['rule']:<44}{r['flagged']:>8}{r['precision']:>7.3f}"
            f"{r['recall']:>7.3f}{r['f1']:>7.3f}{r['auroc']:>7.3f}{r['seconds']:>8.1f}"
        )
    if args.json:
        args.json.write_text(json.dumps({"data": described, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
