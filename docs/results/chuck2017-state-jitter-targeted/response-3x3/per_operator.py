"""Per-operator paired differences of the targeted repair over 3 data seeds x 30 test states.

Run: ``python per_operator.py results.json`` (each pair averaged over the training seeds; 95%
bootstrap interval over the 90 pairs, as in ``../README.md``'s table).
"""

import collections
import json
import sys

import numpy as np

from demosift.experiments.stats import paired_difference

runs = json.load(open(sys.argv[1]))["runs"]
per = collections.defaultdict(list)  # (treatment, operator, data seed) -> per-state successes
for run in runs:
    key = (run["treatment"], run["operator_index"], run["data_seed"])
    per[key].append(np.asarray(run["successes"], dtype=float))
print("| operator | JC targeted (points, 95% CI over 90 pairs) |\n|---|---|")
for op in sorted({r["operator_index"] for r in runs}):
    seeds = sorted({r["data_seed"] for r in runs if r["operator_index"] == op})
    treated = np.concatenate([np.mean(per[("jitter_targeted", op, d)], axis=0) for d in seeds])
    base = np.concatenate([np.mean(per[("baseline", op, d)], axis=0) for d in seeds])
    e = paired_difference(100 * treated, 100 * base)
    print(f"| op{op} | {e.mean:+.1f} [{e.ci_low:+.1f}, {e.ci_high:+.1f}] |")
