"""Per-operator paired differences of a Chuck run's ``results.json`` (issue 11's table).

Run: ``python per_operator.py RESULTS.json [TREATMENT ...]``. Per operator: the paired
difference to the baseline over data seeds x test states (each averaged over training seeds),
with a 95% bootstrap interval over those pairs; the targeted repair's refusals per unit.
"""

import json
import sys
from collections import defaultdict

import numpy as np

from demosift.experiments.stats import paired_difference


def main() -> None:
    results = json.loads(open(sys.argv[1]).read())
    treatments = sys.argv[2:] or ["jitter", "jitter_targeted", "oracle"]
    runs = defaultdict(list)  # (operator, data seed, treatment) -> successes per training seed
    for r in results["runs"]:
        runs[(r["operator"], r["data_seed"], r["treatment"])].append(r["successes"])
    ops = sorted({r["operator"] for r in results["runs"]})
    seeds = sorted({r["data_seed"] for r in results["runs"]})
    share = defaultdict(list)
    refused = defaultdict(int)
    for o in results["operators"]:
        share[o["operator"]].append(o["share_jitter"])
        refused[o["operator"]] += bool(o.get("jitter_targeted", {}).get("refused", False))
    head = " | ".join(treatments)
    print(f"| operator | jitter share | {head} | targeted refused |")
    print("|---|---|" + "---|" * len(treatments) + "---|")
    for op in ops:
        cells = []
        for t in treatments:
            base, treated = [], []
            for d in seeds:
                if (op, d, t) not in runs:
                    continue
                base.append(np.mean(runs[(op, d, "baseline")], axis=0))
                treated.append(np.mean(runs[(op, d, t)], axis=0))
            if not base:
                cells.append("-")
                continue
            e = paired_difference(np.concatenate(treated), np.concatenate(base))
            cells.append(f"{100 * e.mean:+.1f} [{100 * e.ci_low:+.1f}, {100 * e.ci_high:+.1f}]")
        row = " | ".join(cells)
        print(f"| {op} | {100 * np.mean(share[op]):.1f}% | {row} | {refused[op]} of {len(seeds)} |")


if __name__ == "__main__":
    main()
