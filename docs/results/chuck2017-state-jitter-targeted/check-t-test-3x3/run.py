"""Issue 11: the state Chuck run with the t-test held-out check, 3 data x 3 training seeds."""

import time

from demosift.experiments.chuck2017 import Chuck2017Config, run_chuck2017
from demosift.experiments.chuck2017_report import write_report

cfg = Chuck2017Config.paper(
    policy="mlp",
    treatments=("baseline", "jitter", "jitter_targeted"),
    cutoff_sweep=(),
    data_seeds=(0, 1, 2),
    train_seeds=(0, 1, 2),
    n_jobs=2,
)
t = time.time()


def progress(done, total, desc):
    print(f"[{time.time() - t:6.0f}s] {done}/{total} {desc}", flush=True)


res = run_chuck2017(cfg, cache_dir="cache", progress=progress)
write_report(res, "report")
print("done", res.wall_seconds, flush=True)
