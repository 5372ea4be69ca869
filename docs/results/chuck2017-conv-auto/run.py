"""The conv Chuck run of issues 10 and 11 (8 x 60, 30 test states, the conv recipe).

Run: ``nice -n 8 python run.py TREATMENTS TRAIN_SEEDS DATA_SEEDS RANDOM_SHIFT CACHE OUT``
(comma-separated lists). Jobs are cached under CACHE (keyed by the configuration and the code),
so a stopped run resumes, and a report over the data seeds finished so far is written by giving
fewer DATA_SEEDS (their jobs come from the cache).
"""

import json
import sys
import time

from demosift.experiments.chuck2017 import Chuck2017Config, run_chuck2017
from demosift.experiments.chuck2017_report import write_report

treatments, train_seeds, data_seeds, shift, cache, out = sys.argv[1:7]
cfg = Chuck2017Config.paper(
    policy="conv",
    data_seeds=tuple(int(x) for x in data_seeds.split(",")),
    train_seeds=tuple(int(x) for x in train_seeds.split(",")),
    treatments=tuple(treatments.split(",")),
    cutoff_sweep=(),
    random_shift=int(shift),
    n_jobs=1,
)
t = time.time()


def progress(done, total, what):
    print(f"[{time.time() - t:7.0f}s] {done}/{total} {what}", flush=True)


res = run_chuck2017(cfg, cache_dir=cache, progress=progress)
res.save(out)
summary = write_report(res, out)
print("wall", time.time() - t)
print(json.dumps({k: v["mean"] for k, v in summary["difference_to_baseline"].items()}, indent=1))
