"""The final state-MLP run of issue 10, second session (3 data seeds x 3 training seeds).

Run from a frozen copy of the source (PYTHONPATH=/tmp/expert/final_src) so edits to the
worktree cannot reach the workers. The simulated datasets of last session's run are reused
(the simulator is unchanged since that run: no commit touched sim/ since f0d2592, and
tests/sim's hash test shows the default operators' data bit-identical); scores are recomputed
(the scoring code changed: a check on data seed 0 differed by up to 0.25).
"""

import json
import shutil
import sys
import time
from pathlib import Path

from demosift.experiments.chuck2017 import Chuck2017Config, run_chuck2017
from demosift.experiments.chuck2017_report import write_report

TREATMENTS = (
    "baseline",
    "lcc",
    "oracle",
    "auto",
    "auto_b05",
    "auto_b10",
    "auto_b20",
    "auto_b30",
    "auto_bauto",
    "auto_b10_relabel",
)
out = sys.argv[1]
cache = Path("/tmp/expert/final_cache")
cfg = Chuck2017Config.paper(
    policy="mlp",
    data_seeds=(0, 1, 2),
    train_seeds=(0, 1, 2),
    treatments=TREATMENTS,
    cutoff_sweep=(),
    n_jobs=2,
)
key = cache / cfg.fingerprint()
key.mkdir(parents=True, exist_ok=True)
old = Path("/tmp/repair/final_cache/7235ae79557b")
for d in (0, 1, 2):
    if not (key / f"demos_d{d}.h5").exists():
        shutil.copy2(old / f"demos_d{d}.h5", key / f"demos_d{d}.h5")
t = time.time()


def progress(done, total, what):
    print(f"[{time.time() - t:7.0f}s] {done}/{total} {what}", flush=True)


res = run_chuck2017(cfg, cache_dir=cache, progress=progress)
res.save(out)
summary = write_report(res, out)
print("wall", time.time() - t)
print(json.dumps({k: v["mean"] for k, v in summary["difference_to_baseline"].items()}, indent=1))
