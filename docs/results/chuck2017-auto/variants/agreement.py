"""How far a rerun reproduces another run of the same configuration, unit by unit.

Run: ``python agreement.py CACHE_A CACHE_B TREATMENT [TREATMENT ...]`` (each a ``cache/<key>``
folder). Per treatment: the (unit, training seed) runs whose 30 rollouts agree exactly, and for
the auto treatments whether the cleaned data agree (frames, segments and flagged frames of every
round, frames removed).
"""

import json
import sys
from pathlib import Path

first, second, names = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3:]
counts = {t: [0, 0] for t in names}
same_data = {t: [0, 0] for t in names}
for path in sorted(first.glob("job_d*_op*.json")):
    other = second / path.name
    if not other.exists():
        continue
    a, b = json.loads(path.read_text()), json.loads(other.read_text())
    for t in names:
        ra = {r["train_seed"]: r for r in a["runs"] if r["treatment"] == t}
        rb = {r["train_seed"]: r for r in b["runs"] if r["treatment"] == t}
        for s, r in ra.items():
            counts[t][1] += 1
            counts[t][0] += r["successes"] == rb[s]["successes"]
            if r["successes"] != rb[s]["successes"]:
                err = r["training_error"] - rb[s]["training_error"]
                print(
                    f"{path.name} {t} seed {s}: {r['success_rate']:.3f} against "
                    f"{rb[s]['success_rate']:.3f} (training error {err:+.1e})"
                )
        ia, ib = a["operator"].get("auto", {}).get(t), b["operator"].get("auto", {}).get(t)
        if ia and ib:
            key = lambda i: (  # noqa: E731
                [(x["frames"], x["segments"], x["frames_flagged"]) for x in i["rounds"]],
                i["summary"]["frames_removed"],
            )
            same_data[t][1] += 1
            same_data[t][0] += key(ia) == key(ib)
for t in names:
    line = f"{t}: rollouts agree on {counts[t][0]} of {counts[t][1]} runs"
    if same_data[t][1]:
        line += f"; cleaned data agree on {same_data[t][0]} of {same_data[t][1]} units"
    print(line)
