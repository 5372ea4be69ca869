"""Pilot of the per-axis networks' settings on the good sets (A, C) of pilot seeds (not 10-14).

    PYTHONPATH=src python docs/results/remy2009/runs/pilot/pilot_learner.py \
        --seeds 0,1,2,3,4,5 --restarts 1,10 --select-by train --combine mean --rollouts 40

One JSON line per (seed, behaviour, restarts): grasps out of ``--rollouts`` random targets (the
experiment's own target and start draws, ``default_rng([seed, behaviour, 2009])``), out-of-view
and timeout counts, the chosen networks' training MSE per axis, seconds. The ``*.jsonl`` files
beside this script were written by its first version (the same loop, one setting per call).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main() -> None:
    from demosift.experiments.remy2009_nets import AxisNets, AxisNetsConfig, rollout
    from demosift.sim.reach_grasp import sample_start, sample_target
    from demosift.sim.reach_grasp_operator import simulate_reach_grasp_demos

    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", default="0,1,2,3,4,5")
    parser.add_argument("--restarts", default="1,10")
    parser.add_argument("--select-by", default="train")
    parser.add_argument("--combine", default="best")
    parser.add_argument("--rollouts", type=int, default=40)
    args = parser.parse_args()
    for seed in (int(s) for s in args.seeds.split(",")):
        demos = simulate_reach_grasp_demos(9, 3, seed=seed)
        behaviour, label = demos.meta_column("behaviour"), demos.meta_column("label")
        for b in (1, 2):
            rng = np.random.default_rng([seed, b, 2009])
            targets = [sample_target(rng) for _ in range(args.rollouts)]
            starts = [sample_start(b, t, rng) for t in targets]
            good = demos.select(np.flatnonzero((behaviour == b) & (label == "good")))
            for restarts in (int(r) for r in args.restarts.split(",")):
                t0 = time.perf_counter()
                config = AxisNetsConfig(
                    n_hidden=5,
                    epochs=200,
                    batch_size=8,
                    seed=seed,
                    grasp_rule="box",
                    n_restarts=restarts,
                    select_by=args.select_by,
                    combine=args.combine,
                )
                net = AxisNets(config)
                fit = net.fit(good)
                t1 = time.perf_counter()
                outs = [
                    rollout(net, b, target=t, start=s, seed=k, max_steps=300)
                    for k, (t, s) in enumerate(zip(targets, starts))
                ]
                kinds = [o.outcome for o in outs]
                record = {
                    "seed": seed,
                    "b": b,
                    "R": restarts,
                    "sel": args.select_by,
                    "comb": args.combine,
                    "success": sum(o.success for o in outs),
                    "n": args.rollouts,
                    "oov": kinds.count("out_of_view"),
                    "timeout": kinds.count("timeout"),
                    "mse": [min(x) for x in zip(*fit.mse)],
                    "train_s": round(t1 - t0, 1),
                    "roll_s": round(time.perf_counter() - t1, 1),
                }
                print(json.dumps(record), flush=True)


if __name__ == "__main__":
    main()
