"""Low-confidence scoring at paper scale, and concurrent vs one-after-another fold training.

Run: ``python benchmarks/bench_crossval.py`` (about 30 minutes on 2 shared cores; add
``--save-data sim.h5`` once and ``--data sim.h5`` afterwards to skip the simulation).
Quick look: ``python benchmarks/bench_crossval.py --quick`` (2 operators, 100 steps).

Data: the paper's shape, 8 operators x 60 episodes of ``demosift/PartExtraction-v0`` at 64 x 64
pixels (``simulate_demonstrations``, about 30,000 frames; ``--data PATH`` reuses a saved copy,
``--save-data PATH`` writes one). Without the simulator, or with ``--synthetic``, it uses
``make_demos(480, (50, 75), image_size=64, n_operators=8, outlier_fraction=0.05)``: the same
shapes.

It measures, in one run:

(a) **training speed** of one model (``train``) for ``ConvPolicy`` (images) and ``MLPPolicy``
    (state vectors): frames per second through forward + backward passes, 1 thread;
(b) **the K = 11 fold models of one operator** (60 episodes, 12 folds of 5, the last held out)
    trained by ``cross_val_predict`` with each backend, same iterations, same seeds:
    ``sequential`` (one after another), ``ensemble`` (one batched model), and ``sequential`` /
    ``ensemble`` in 2 joblib worker processes (1 torch thread each), and with ``--two-threads``
    ``sequential`` with 2 torch threads in one process. ``--fold-iterations`` steps (default
    100) in every setup. Each configuration runs ``--repeats`` times, interleaved, and
    the minimum is kept; the ratio printed is sequential time / that configuration's time
    (> 1: faster than one after another);
(c) **paper-scale scoring**: ``cross_val_predict(groups="operator", n_folds=11)`` over all
    operators (8 x 11 = 88 fold models) with the default backend, both policies: wall time, and
    as a sanity check the AUROC of the raw cross-validation error against the simulator's
    ``obstructive`` labels.

The machine's 2 cores are shared with other work while this runs: absolute times are under
contention and vary run to run; the ratios, measured side by side, are the result.

Measured when written (torch 2.13 CPU, 2 shared cores, load average 5-8; simulated 8 x 60
episodes = 26,053 frames; 500 steps x 64 frames, lr 3e-3):

- (b), 100 steps, min of 2: conv sequential 18.1 s, ensemble 25.3 s (x0.72), 2 workers
  sequential 32.9 s (x0.55), 2 workers ensemble 25.6 s (x0.71); MLP sequential 2.5 s, ensemble
  1.0 s (x2.41), 2 workers 3.0 s (x0.83) / 1.3 s (x1.89). A ``--quick`` run gave conv ensemble
  x0.92, MLP ensemble x6.26, and with 2 torch threads x0.11 (conv) and x0.05 (MLP): hence the
  defaults (conv: sequential, MLP: ensemble, 1 thread, n_jobs=1).
- (c): conv 373 s (88 models, AUROC 0.870 against ``obstructive`` frames), MLP 7.6 s (AUROC
  0.925).
- (a): conv 3,000-6,300 frames/s, MLP 58,000-67,000 frames/s (three runs each, 1 thread).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from demosift.data.labels import MISTAKE_OBSTRUCTIVE
from demosift.policies import TrainConfig, build_policy, cross_val_predict, train


def load_data(args: argparse.Namespace):
    from demosift.data import load

    if args.data:
        return load(args.data), f"loaded {args.data}"
    n_ops = 2 if args.quick else 8
    if not args.synthetic:
        try:
            from demosift.sim.operators import simulate_demonstrations
        except ImportError:
            simulate_demonstrations = None
        if simulate_demonstrations is not None:
            start = time.perf_counter()
            demos = simulate_demonstrations(n_ops, 60, image_size=64, seed=0, n_jobs=args.sim_jobs)
            source = (
                f"simulated {n_ops} operators x 60 episodes in {time.perf_counter() - start:.0f} s"
            )
            if args.save_data:
                demos.save(args.save_data)
            return demos, source
    from demosift.data.synthetic import make_demos

    demos = make_demos(
        60 * n_ops, (50, 75), image_size=64, state_dim=2, n_operators=n_ops,
        outlier_fraction=0.05, seed=0,
    )  # fmt: skip
    return demos, "synthetic make_demos (simulator not available)"


def auroc(scores: np.ndarray, positive: np.ndarray) -> float:
    from sklearn.metrics import roc_auc_score

    if positive.all() or not positive.any():
        return float("nan")
    return float(roc_auc_score(positive, scores))


def time_backends(
    demos, kind: str, config: TrainConfig, repeats: int, two_threads: bool
) -> dict[str, Any]:
    """Fold models of one operator with every backend, interleaved; min wall time of each."""
    op0 = demos.select(demos.group_indices("operator")[demos.episode_meta[0]["operator"]])
    setups = {
        "sequential, 1 thread": dict(training="sequential", n_jobs=1, num_threads=1),
        "ensemble, 1 thread": dict(training="ensemble", n_jobs=1, num_threads=1),
        "sequential, 2 workers x 1 thread": dict(training="sequential", n_jobs=2, num_threads=1),
        "ensemble, 2 workers x 1 thread": dict(training="ensemble", n_jobs=2, num_threads=1),
    }
    if two_threads:
        setups["sequential, 2 threads"] = dict(training="sequential", n_jobs=1, num_threads=2)
    times: dict[str, list[float]] = {name: [] for name in setups}
    predictions: dict[str, np.ndarray] = {}
    for _ in range(repeats):
        for name, setup in setups.items():
            start = time.perf_counter()
            cv = cross_val_predict(op0, kind, n_folds=11, seed=0, train_kwargs=config, **setup)
            times[name].append(time.perf_counter() - start)
            predictions[name] = cv.heldout_predictions
    base = min(times["sequential, 1 thread"])
    ref = predictions["sequential, 1 thread"]
    rows = {}
    for name, ts in times.items():
        diff = np.nanmax(np.abs(predictions[name] - ref))
        rows[name] = {
            "min_s": min(ts),
            "median_s": statistics.median(ts),
            "speedup_vs_sequential": base / min(ts),
            "max_abs_prediction_difference": float(diff),
        }
    return {"frames": op0.n_frames, "episodes": op0.n_episodes, "models": 11, "setups": rows}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="a saved dataset to use instead of simulating")
    parser.add_argument("--save-data", help="write the simulated dataset here for reuse")
    parser.add_argument("--synthetic", action="store_true", help="use make_demos, not the sim")
    parser.add_argument("--quick", action="store_true", help="2 operators, 100 steps")
    parser.add_argument(
        "--iterations", type=int, help="steps in (a) and (c) (default: TrainConfig)"
    )
    parser.add_argument("--fold-iterations", type=int, default=100, help="steps in (b)")
    parser.add_argument("--repeats", type=int, default=2, help="runs per backend in (b)")
    parser.add_argument(
        "--two-threads", action="store_true", help="(b) also: sequential with 2 torch threads"
    )
    parser.add_argument("--sim-jobs", type=int, default=2, help="simulation worker processes")
    parser.add_argument("--skip-full", action="store_true", help="skip (c)")
    parser.add_argument("--policies", default="conv,mlp", help="comma-separated kinds")
    parser.add_argument("--json", help="also write the results as JSON here")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)

    iterations = args.iterations or (100 if args.quick else None)
    config = TrainConfig().replace(iterations=iterations)
    demos, source = load_data(args)
    kinds = [k.strip() for k in args.policies.split(",") if k.strip()]
    results: dict[str, Any] = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs "
        "(shared with other work: absolute times under contention)",
        "torch": torch.__version__,
        "data": source,
        "dataset": {"episodes": demos.n_episodes, "frames": demos.n_frames},
        "train_config": config.to_dict(),
    }
    print(f"data: {source}: {demos.n_episodes} episodes, {demos.n_frames} frames")
    print(f"training: {config.iterations} steps x {config.batch_size} frames, lr {config.lr:g}")

    print("\n(a) training speed, one model, 1 thread")
    results["training_speed"] = {}
    op0 = demos.select(demos.group_indices("operator")[demos.episode_meta[0]["operator"]])
    for kind in kinds:
        policy = build_policy(kind, op0)
        result = train(policy, op0, config=config, num_threads=1)
        results["training_speed"][kind] = {
            "frames_per_second": result.frames_per_second,
            "seconds": result.seconds,
            "training_error": result.training_error,
        }
        print(
            f"  {kind:5s} {result.frames_per_second:9,.0f} frames/s  "
            f"({result.seconds:.1f} s for {config.iterations} steps; "
            f"training error {result.training_error:.4f})"
        )

    fold_config = config.replace(iterations=args.fold_iterations)
    print(
        f"\n(b) 11 fold models of one operator ({op0.n_episodes} episodes), "
        f"{fold_config.iterations} steps each in every setup"
    )
    results["fold_training"] = {"iterations": fold_config.iterations}
    for kind in kinds:
        timing = time_backends(demos, kind, fold_config, args.repeats, args.two_threads)
        results["fold_training"][kind] = timing
        print(f"  {kind} ({timing['frames']} frames):")
        for name, row in timing["setups"].items():
            print(
                f"    {name:34s} {row['min_s']:7.1f} s (median {row['median_s']:6.1f})  "
                f"x{row['speedup_vs_sequential']:.2f} vs sequential  "
                f"(max |diff| {row['max_abs_prediction_difference']:.1e})"
            )

    if not args.skip_full:
        n_ops = len(demos.group_indices("operator"))
        print(f"\n(c) paper-scale scoring: {n_ops} operators x 11 fold models, default backend")
        results["paper_scale"] = {}
        labels = demos.annotations.get("mistake")
        for kind in kinds:
            start = time.perf_counter()
            cv = cross_val_predict(demos, kind, n_folds=11, seed=0, train_kwargs=config,
                                   groups="operator")  # fmt: skip
            seconds = time.perf_counter() - start
            scored = ~cv.is_test
            score_auroc = (
                auroc(cv.cv_error[scored], labels[scored] == MISTAKE_OBSTRUCTIVE)
                if labels is not None
                else float("nan")
            )
            results["paper_scale"][kind] = {
                "seconds": seconds,
                "training": cv.training,
                "models": int(cv.train_errors.size),
                "scored_frames": int(scored.sum()),
                "mean_train_error": float(np.nanmean(cv.train_errors)),
                "mean_test_error": float(np.nanmean(cv.test_errors)),
                "auroc_obstructive": score_auroc,
            }
            print(
                f"  {kind:5s} {seconds:7.1f} s  training={cv.training}  "
                f"{cv.train_errors.size} models, {int(scored.sum())} frames scored; "
                f"train error {np.nanmean(cv.train_errors):.4f}, "
                f"test error {np.nanmean(cv.test_errors):.4f}, "
                f"AUROC(cv error, obstructive) {score_auroc:.3f}"
            )
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    print("\nabsolute times are under contention (2 shared cores); compare the ratios.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
