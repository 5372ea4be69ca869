"""Per-unit figures of the FetchPush rerun: differences to baseline and the jitter check's verdicts.

``python per_unit.py results.json``
"""

import json
import sys

import numpy as np

s = json.load(open(sys.argv[1]))
succ: dict = {}
for r in s["runs"]:
    succ.setdefault((r["data_seed"], r["operator"], r["treatment"]), []).append(r["success_rate"])
units = sorted({(d, o) for d, o, _ in succ})
treatments = sorted({t for _, _, t in succ} - {"baseline"})


def diff(unit, name):
    return np.mean(succ[(*unit, name)]) - np.mean(succ[(*unit, "baseline")])


print("units", len(units))
for t in treatments:
    d = np.array([diff(u, t) for u in units])
    se = d.std(ddof=1) / np.sqrt(len(d))
    counts = f"better {(d > 0).sum()} worse {(d < 0).sum()}"
    print(f"{t:24s} {100 * d.mean():+.1f} ± {100 * se:.1f}  {counts}")
info = {(o["data_seed"], o["operator"]): o.get("jitter_targeted") for o in s["operators"]}
if any(info.values()):
    print("\njitter_targeted per unit: refused, flagged, changed, check difference, AUROC, points")
    for u in units:
        jt = info[u]
        print(*u, jt["refused"], jt["flagged"], jt["frames_changed"],
              f"{jt['check_difference']:.4f}", f"{jt['auroc_vs_jitter']:.3f}",
              f"{100 * diff(u, 'jitter_targeted'):+.1f}")  # fmt: skip
