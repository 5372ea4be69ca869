"""How many good demonstrations each CBF setting drops when there is nothing to drop.

    OMP_NUM_THREADS=1 PYTHONPATH=src nice -n 10 python \
        docs/results/remy2009/runs/pilot/clean_sets_pilot.py --seeds 0-9

Pilot seeds only: per seed and behaviour, the 9 good demonstrations alone are filtered with the
2-D KS statistic and with the phase distance, under the paper's rule, the majority rule and the
outlier rule; printed: good demonstrations dropped per seed (a rule that splits clean data
costs demonstrations on every dataset without mistakes).
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> None:
    from demosift.clean.coherence import CoherenceFilter
    from demosift.experiments.remy2009 import paper_cbf_filter_params
    from demosift.sim.reach_grasp_operator import simulate_reach_grasp_demos

    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", default="0-9")
    args = parser.parse_args()
    a, b = (int(x) for x in args.seeds.split("-"))
    seeds = list(range(a, b + 1))
    assert not set(seeds) & set(range(10, 15)), "pilot seeds only"
    dropped: dict[tuple[str, str, int], list[int]] = {}
    for seed in seeds:
        demos = simulate_reach_grasp_demos(9, 3, seed=seed)
        behaviour, label = demos.meta_column("behaviour"), demos.meta_column("label")
        for beh in (1, 2):
            good = demos.select(np.flatnonzero((behaviour == beh) & (label == "good")))
            for statistic in ("ks2d", "phase"):
                for rule in ("components", "majority", "outlier"):
                    params = {**paper_cbf_filter_params(), "statistic": statistic}
                    report = CoherenceFilter(**params, set_rule=rule, n_jobs=1).score(good)
                    key = (statistic, rule, beh)
                    dropped.setdefault(key, []).append(int(report.is_issue.sum()))
    for (statistic, rule, beh), d in dropped.items():
        print(
            f"{statistic:6s} {rule:11s} behaviour {beh}: good dropped of 9 per seed {d}, "
            f"mean {np.mean(d):.1f}, seeds with none dropped {sum(x == 0 for x in d)}/{len(d)}"
        )


if __name__ == "__main__":
    main()
