"""Training seed 0 of this run against session 3's conv run (same data): rollouts identical?"""
import json, sys
import numpy as np
new = json.load(open(sys.argv[1]))
old = json.load(open("/work/main/docs/results/chuck2017-conv-auto/results.json"))
def key(r): return (r["data_seed"], r["operator"], r["treatment"], r["train_seed"])
o = {key(r): r for r in old["runs"]}
for t in sorted({r["treatment"] for r in new["runs"]}):
    same = diff = 0; d = []
    for r in new["runs"]:
        if r["treatment"] != t or r["train_seed"] != 0: continue
        k = key(r)
        if k not in o: continue
        if r["successes"] == o[k]["successes"]: same += 1
        else: diff += 1; d.append(np.mean(r["successes"]) - np.mean(o[k]["successes"]))
    print(t, "units identical", same, "differ", diff, "mean diff", np.mean(d) if d else 0)
