"""The extra time of ``scorer_capacity="auto"`` over the default scoring network.

Run: ``python benchmarks/bench_scoring_capacity.py --data DATA.h5 --operators 2`` (a saved
dataset with an ``operator`` per episode and a ``state`` observation; the first
``--operators`` operators are scored). Without ``--data`` it uses
``make_demos(120, (50, 75), n_operators=2)`` (synthetic, the shapes of two part-extraction
operators; its smooth ``tanh(W s)`` controls are easy to fit, so the ladder's small network
tends to win there and the ratio is near its floor).

It scores the same frames with :class:`~demosift.clean.confidence.LowConfidenceCorrection`
(K = 11 folds per operator, every frame scored, state MLP, 1 torch thread) with
``scorer_capacity="default"`` and ``"auto"``, interleaved ``--repeats`` times (the minimum of
each kept), and prints the wall times, their ratio (auto / default), the selection's share of
auto's time and the networks chosen. Auto's cost = the ladder on two folds (64x64/500,
128x128/1000, 256x256/2000: 2 x (1 + 2 + 4) = 14 model-step units of 500 steps, more per step
for the wider ones) + the K fold models of the network chosen. The machine's cores are shared:
absolute times vary, the ratio measured side by side is the result.

Measured: FetchPush dev operator 0 at load 17, default 28 s, auto 82 s (x2.90; selection 56 s;
128x128/1000 chosen); the 8-operator runs in docs/results/scorer-selection/README.md (x2.9-x9.9).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="dataset to score (default: synthetic)")
    parser.add_argument("--operators", type=int, default=2, help="operators scored")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)

    from demosift.clean.confidence import LowConfidenceCorrection

    if args.data:
        from demosift.data.io import load

        full = load(args.data, lazy=False)
        groups = full.group_indices("operator")
        keep = [groups[n] for n in list(groups)[: args.operators]]
        demos = full.select(np.concatenate(keep))
    else:
        from demosift.data.synthetic import make_demos

        demos = make_demos(60 * args.operators, (50, 75), n_operators=args.operators, seed=0)
    print(f"{demos.n_frames} frames, {demos.n_episodes} episodes, {args.operators} operators")
    times: dict[str, list[float]] = {"default": [], "auto": []}
    chosen = selection_seconds = None
    for _ in range(args.repeats):
        for mode in ("default", "auto"):
            method = LowConfidenceCorrection(
                treatment="none", make_policy="mlp", seed=args.seed, scorer_capacity=mode
            )
            start = time.perf_counter()
            report = method.score(demos)
            times[mode].append(time.perf_counter() - start)
            if mode == "auto":
                info = report.info["scorer_capacity"]
                chosen = {g: c["chosen_name"] for g, c in info["groups"].items()}
                selection_seconds = info["seconds"]
    best = {k: min(v) for k, v in times.items()}
    print(f"default {best['default']:.1f} s, auto {best['auto']:.1f} s "
          f"(selection {selection_seconds:.1f} s of it)")  # fmt: skip
    print(f"ratio auto / default: x{best['auto'] / best['default']:.2f}")
    print(f"chosen: {chosen}")


if __name__ == "__main__":
    main()
