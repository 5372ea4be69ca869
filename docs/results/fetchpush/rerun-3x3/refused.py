"""JC targeted's paired difference as run, and with every refused unit at its exact 0 (what the
Chuck runner computes since a25bd10: a refused repair returns the baseline's very dataset).

``python refused.py results.json [TREATMENT]``
"""

import json
import sys

import numpy as np

from demosift.experiments.stats import paired_difference

s = json.load(open(sys.argv[1]))
name = sys.argv[2] if len(sys.argv) > 2 else "jitter_targeted"
succ: dict = {}
for r in s["runs"]:
    succ.setdefault((r["data_seed"], r["operator"], r["treatment"]), []).append(r["success_rate"])
info = {(o["data_seed"], o["operator"]): o.get(name) or {} for o in s["operators"]}
units = sorted({(d, o) for d, o, t in succ if t == name})
treated = np.array([np.mean(succ[(*u, name)]) for u in units])
base = np.array([np.mean(succ[(*u, "baseline")]) for u in units])
refused = np.array([bool(info[u].get("refused")) for u in units])
for label, values in (
    ("as run", treated),
    ("refused units at 0", np.where(refused, base, treated)),
):
    e = paired_difference(values, base)
    ci = f"[{100 * e.ci_low:+.1f}, {100 * e.ci_high:+.1f}]"
    print(f"{label:20s} {100 * e.mean:+.1f} ± {100 * e.se:.1f} {ci}")
points = np.round(100 * (treated - base), 1)
print("units", len(units), "refused", int(refused.sum()), "their points as run", points[refused])
print("applied units' points", points[~refused])
