"""FetchPush rerun at main 5d5837e: 3 data seeds x 3 training seeds, with the edges expert rule
and the jitter treatments. Demonstrations reused from the earlier run's cache (the simulator is
bit-identical, pinned by tests/sim).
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
        train_seeds=(0, 1, 2),
        treatments=treatments,
        cutoff_sweep=(),
        n_jobs=2,
    )
    folder = Path(cache) / cfg.fingerprint()
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"demos_d{seeds[k - 1]}.h5"
    pre = Path(f"/tmp/fetch/sim/demos_d{seeds[k - 1]}.h5")
    if not target.exists():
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
