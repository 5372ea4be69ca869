"""The state runs of the auto variants (issue 10, session 6): 8 x 60, the chuck2017-auto recipe.

Run (from a frozen copy of the source, one worker, one thread)::

    OMP_NUM_THREADS=1 nice -n 10 python run.py TREATMENTS TRAIN_SEEDS DATA_SEEDS P_WRONG_GOAL \
        CACHE OUT [DEMOS_FROM]

(comma-separated lists). The configuration is the chuck2017-auto state run's (``final.py`` in
the folder above: ``Chuck2017Config.paper(policy="mlp", cutoff_sweep=())``) with ``n_jobs=1``
and ``p_wrong_goal`` (0: the normal data; 0.1: a tenth of each operator's episodes demonstrate
a misread goal from start to end). Jobs are cached under CACHE (keyed by the configuration and
the code), so a stopped run resumes. DEMOS_FROM: a cache folder whose simulated datasets
(``demos_d*.h5``) are copied in first (the chuck2017-auto run's, for the normal data: the
simulator's default operators are pinned bit-identical by tests/sim's hash); scores are always
recomputed.
"""

import json
import shutil
import sys
import time
from pathlib import Path

import torch

from demosift.experiments.chuck2017 import Chuck2017Config, run_chuck2017
from demosift.experiments.chuck2017_report import write_report

torch.set_num_threads(1)
treatments, train_seeds, data_seeds, p_wrong_goal, cache, out = sys.argv[1:7]
cfg = Chuck2017Config.paper(
    policy="mlp",
    data_seeds=tuple(int(x) for x in data_seeds.split(",")),
    train_seeds=tuple(int(x) for x in train_seeds.split(",")),
    treatments=tuple(treatments.split(",")),
    cutoff_sweep=(),
    n_jobs=1,
    p_wrong_goal=float(p_wrong_goal),
)
if len(sys.argv) > 7:
    key = Path(cache) / cfg.fingerprint()
    key.mkdir(parents=True, exist_ok=True)
    for d in cfg.data_seeds:
        source = Path(sys.argv[7]) / f"demos_d{d}.h5"
        if not (key / source.name).exists():
            shutil.copy2(source, key / source.name)
t = time.time()


def progress(done, total, what):
    print(f"[{time.time() - t:7.0f}s] {done}/{total} {what}", flush=True)


res = run_chuck2017(cfg, cache_dir=cache, progress=progress)
res.save(out)
summary = write_report(res, out)
print("wall", time.time() - t)
print(json.dumps({k: v["mean"] for k, v in summary["difference_to_baseline"].items()}, indent=1))
