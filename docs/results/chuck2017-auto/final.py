"""The final state-MLP run of issue 10 (3 data seeds, 8 x 60, 30 test states)."""

import json
import sys
import time

from demosift.experiments.chuck2017 import Chuck2017Config, run_chuck2017
from demosift.experiments.chuck2017_report import write_report

treatments = tuple(sys.argv[1].split(","))
train_seeds = tuple(int(x) for x in sys.argv[2].split(","))
out = sys.argv[3]
cfg = Chuck2017Config.paper(
    policy="mlp",
    data_seeds=(0, 1, 2),
    train_seeds=train_seeds,
    treatments=treatments,
    cutoff_sweep=(),
    n_jobs=2,
)
t = time.time()


def progress(done, total, what):
    print(f"[{time.time() - t:7.0f}s] {done}/{total} {what}", flush=True)


res = run_chuck2017(cfg, cache_dir="/tmp/repair/final_cache", progress=progress)
res.save(out)
summary = write_report(res, out)
print("wall", time.time() - t)
print(json.dumps({k: v["mean"] for k, v in summary["difference_to_baseline"].items()}, indent=1))
