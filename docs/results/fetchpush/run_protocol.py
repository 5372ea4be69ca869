"""The FetchPush protocol run of issue 10 item 7: one data seed at a time (the cache keeps each
finished job, so a stop resumes and every added data seed reuses the ones before).

The data seeds' demonstrations come from /tmp/fetch/presim.py (the same task.simulate call the
run's cache makes, run beforehand so simulation overlaps the first seed's training); each file
is copied into the run's cache folder before that seed starts.
"""

import json
import shutil
import sys
import time
from pathlib import Path

from demosift.experiments.chuck2017 import run_chuck2017
from demosift.experiments.chuck2017_report import write_report
from demosift.experiments.fetchpush import fetchpush_config

treatments = tuple(sys.argv[1].split(","))
seeds = [int(s) for s in sys.argv[2].split(",")]
out, cache = sys.argv[3], sys.argv[4]
t = time.time()


def progress(done, total, what):
    print(f"[{time.time() - t:7.0f}s] {done}/{total} {what}", flush=True)


for k in range(1, len(seeds) + 1):
    cfg = fetchpush_config(
        "paper",
        data_seeds=tuple(seeds[:k]),
        train_seeds=(0,),
        treatments=treatments,
        cutoff_sweep=(),
        n_jobs=1,
    )
    folder = Path(cache) / cfg.fingerprint()
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"demos_d{seeds[k - 1]}.h5"
    pre = Path(f"/tmp/fetch/sim/demos_d{seeds[k - 1]}.h5")
    if not target.exists():
        while not pre.exists():
            time.sleep(10)
        shutil.copy(pre, folder / "tmp_copy.h5")
        (folder / "tmp_copy.h5").rename(target)
    print("fingerprint", cfg.fingerprint(), "data seeds", cfg.data_seeds, flush=True)
    res = run_chuck2017(cfg, cache_dir=cache, progress=progress)
    res.save(f"{out}/seeds{k}")
    summary = write_report(res, f"{out}/seeds{k}")
    print(
        "wall",
        time.time() - t,
        json.dumps(
            {n: round(100 * v["mean"], 1) for n, v in summary["difference_to_baseline"].items()}
        ),
        flush=True,
    )
