"""Issue 11: the state Chuck run with the response detector (the new default), 3 data x 3 seeds.

Same configuration as ``../check-t-test-3x3`` (baseline and the targeted repair with the t-test
held-out check), so the two runs' baselines are identical and the detectors compare unit by unit.
Run from the repository root: ``python docs/results/.../response-3x3/run.py CACHE OUT``.
"""

import sys
import time

from demosift.experiments.chuck2017 import Chuck2017Config, run_chuck2017
from demosift.experiments.chuck2017_report import write_report

cfg = Chuck2017Config.paper(
    policy="mlp",
    treatments=("baseline", "jitter_targeted"),
    cutoff_sweep=(),
    data_seeds=(0, 1, 2),
    train_seeds=(0, 1, 2),
    n_jobs=1,
)
t = time.time()


def progress(done, total, desc):
    print(f"[{time.time() - t:6.0f}s] {done}/{total} {desc}", flush=True)


res = run_chuck2017(cfg, cache_dir=sys.argv[1], progress=progress)
write_report(res, sys.argv[2])
print("done", res.wall_seconds, flush=True)
