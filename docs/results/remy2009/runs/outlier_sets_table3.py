"""Table III for the phase distance's outlier rule, on the sets where it differs from the good set.

    OMP_NUM_THREADS=1 PYTHONPATH=src nice -n 10 python \
        docs/results/remy2009/runs/outlier_sets_table3.py docs/results/remy2009/results.json

Reads the report's ``results.json``; for every seed and behaviour whose outlier-rule kept set
(``cbf.phase.rules.outlier.kept``) is not the good set, trains the report's networks on it
(the same configuration and seed as every set of the report) and rolls them out on the same
200 targets and starts, then prints its grasps beside the good set's, paired. Where the kept set
is the good set, its rollouts are the good set's (the report's cache does the same).
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def main() -> None:
    from demosift.experiments.remy2009 import SETS, Remy2009Results
    from demosift.experiments.remy2009_nets import AxisNets, rollout
    from demosift.policies.runtime import torch_threads
    from demosift.sim.reach_grasp import sample_start, sample_target
    from demosift.sim.reach_grasp_operator import simulate_reach_grasp_demos

    parser = argparse.ArgumentParser()
    parser.add_argument("results")
    args = parser.parse_args()
    with open(args.results) as fh:
        res = Remy2009Results.from_dict(json.load(fh))
    cfg = res.config
    total = {1: [0, 0, 0], 2: [0, 0, 0]}  # outlier grasps, good grasps, rollouts
    with torch_threads(1):
        for run in res.runs:
            seed = run["seed"]
            demos = None
            for b in (1, 2):
                good_name = SETS[b][0]
                good = run["sets"][good_name]
                kept = sorted(run["cbf"][b]["phase"]["rules"]["outlier"]["kept"])
                if kept == sorted(good["trajectories"]):
                    outcomes = good["outcomes"]
                    note = "= the good set"
                else:
                    t0 = time.perf_counter()
                    if demos is None:
                        demos = simulate_reach_grasp_demos(cfg.n_good, cfg.n_bad, seed=seed)
                    trajectories = demos.meta_column("trajectory")
                    episodes = np.flatnonzero(np.isin(trajectories, kept))
                    net = AxisNets(cfg.nets_config(seed))  # the run's own networks
                    net.fit(demos.select(episodes))
                    rng = np.random.default_rng([seed, b, 2009])
                    targets = [sample_target(rng) for _ in range(cfg.rollouts)]
                    starts = [sample_start(b, t, rng) for t in targets]
                    outcomes = [
                        bool(
                            rollout(
                                net, b, target=t, start=s, seed=k, max_steps=cfg.max_steps
                            ).success
                        )
                        for k, (t, s) in enumerate(zip(targets, starts))
                    ]
                    note = f"trained ({time.perf_counter() - t0:.0f} s)"
                diff = np.asarray(outcomes, float) - np.asarray(good["outcomes"], float)
                total[b][0] += int(sum(outcomes))
                total[b][1] += int(sum(good["outcomes"]))
                total[b][2] += len(outcomes)
                print(
                    f"seed {seed} behaviour {b}: outlier set {kept} {note}: "
                    f"{sum(outcomes)} of {len(outcomes)} grasps, {good_name} "
                    f"{sum(good['outcomes'])}; paired difference {100 * diff.mean():+.1f} pts",
                    flush=True,
                )
    for b, (o, g, n) in total.items():
        print(
            f"behaviour {b}: outlier sets {100 * o / n:.1f}% of {n}, good set {100 * g / n:.1f}%"
            f", difference {100 * (o - g) / n:+.1f} pts"
        )


if __name__ == "__main__":
    main()
