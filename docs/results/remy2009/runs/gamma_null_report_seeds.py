"""Table I on the report seeds (10-14) for every phase-distance set rule, the Gamma null included.

    OMP_NUM_THREADS=1 PYTHONPATH=src nice -n 10 python \
        docs/results/remy2009/runs/gamma_null_report_seeds.py docs/results/remy2009/results.json

Run once, after the rule was chosen on the pilot seeds and committed. No learner: per report seed
and behaviour the experiment's demonstrations are simulated again (the same seeds, so the same
data as the report), filtered with the phase distance under each set rule of
:data:`demosift.experiments.remy2009.PHASE_RULES`, and scored against the expert's labels, on the
mixed set (9 good + 3 bad, Table I) and on the clean set (the 9 good alone). The rules the report
ran are checked against its ``results.json`` (the same kept sets, or the script stops), and
whether each kept set is the good set is printed: where it is, Table III for that rule is the
good set's (the same networks, seeds and targets) and needs no training.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def main() -> None:
    from demosift.clean.coherence import CoherenceFilter
    from demosift.experiments.remy2009 import PHASE_RULES, paper_cbf_filter_params
    from demosift.sim.reach_grasp_operator import simulate_reach_grasp_demos

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path, help="the report's results.json")
    args = parser.parse_args()
    report = json.loads(args.results.read_text())
    seeds = [int(r["seed"]) for r in report["runs"]]
    params = {**paper_cbf_filter_params(), "statistic": "phase"}
    rows: dict[tuple[int, str], list[tuple[int, int, int, bool]]] = {}
    print(f"# report seeds {seeds}; rules {PHASE_RULES}; phase distance, the paper's features")
    for run in report["runs"]:
        seed = int(run["seed"])
        demos = simulate_reach_grasp_demos(9, 3, seed=seed)
        behaviour, label = demos.meta_column("behaviour"), demos.meta_column("label")
        trajectory = demos.meta_column("trajectory")
        for b in (1, 2):
            members = np.flatnonzero(behaviour == b)
            good = np.flatnonzero((behaviour == b) & (label == "good"))
            stored = run["cbf"][str(b)]["phase"]["rules"]
            for rule in PHASE_RULES:
                cbf = CoherenceFilter(**params, set_rule=rule)
                mixed = cbf.score(demos.select(members))
                kept = trajectory[members[~mixed.is_issue]].tolist()
                if rule in stored and sorted(stored[rule]["kept"]) != sorted(kept):
                    raise SystemExit(f"seed {seed} behaviour {b} {rule}: not the report's set")
                lab = label[members]
                t1 = int((mixed.is_issue & (lab == "good")).sum())
                t2 = int((~mixed.is_issue & (lab == "bad")).sum())
                clean_dropped = int(cbf.score(demos.select(good)).is_issue.sum())
                is_good_set = sorted(kept) == sorted(trajectory[good].tolist())
                rows.setdefault((b, rule), []).append((t1, t2, clean_dropped, is_good_set))
                dropped = sorted(set(trajectory[members].tolist()) - set(kept))
                print(
                    f"seed {seed} behaviour {b} {rule:10s}: type I {t1}, type II {t2}, "
                    f"dropped {dropped}; clean set: {clean_dropped} of 9 dropped; "
                    f"kept = good set: {is_good_set}"
                )
    print()
    print(
        "| Behaviour | set rule | Type I of 9 (per seed) | Type II of 3 (per seed) | exact split "
        "| Type I 0 and Type II <= 1 | clean set: good dropped of 9 (per seed) | kept = good set |"
    )
    print("|---|---|---|---|---|---|---|---|")
    n = len(seeds)
    for (b, rule), r in rows.items():
        a = np.array([x[:3] for x in r])
        same = sum(x[3] for x in r)
        exact = int(((a[:, 0] == 0) & (a[:, 1] == 0)).sum())
        met = int(((a[:, 0] == 0) & (a[:, 1] <= 1)).sum())
        print(
            f"| {b} | {rule} | {a[:, 0].mean():.1f} ({', '.join(map(str, a[:, 0]))}) | "
            f"{a[:, 1].mean():.1f} ({', '.join(map(str, a[:, 1]))}) | {exact} of {n} | "
            f"{met} of {n} | {a[:, 2].mean():.1f} ({', '.join(map(str, a[:, 2]))}) | "
            f"{same} of {n} |"
        )


if __name__ == "__main__":
    main()
