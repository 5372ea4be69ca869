"""Conv Chuck run, session 6: segments only and budgets 20% / 30%, 3 x 3 (issue 10).

Run: ``python run.py baseline,seg_remove,auto_b20,auto_b30 CACHE OUT SOURCE_CACHE`` from a frozen
copy of main (31cb69a); ``../../merge_runs.py`` joins it with the session-5 runs (``..`` and
``../budgets``) into this folder's report.

The simulated datasets and every-frame scores are those of session 3's conv run (SOURCE_CACHE):
the simulator and the default scorer are unchanged since (tests/sim pin the simulator; the
scorer's default path is unchanged by the capacity ladder), and the baseline's training seed 0
must reproduce session 3's baseline rollout for rollout (checked after the run).
"""

import json
import shutil
import sys
import time
from pathlib import Path

import torch

from demosift.experiments.chuck2017 import Chuck2017Config, run_chuck2017
from demosift.experiments.chuck2017_report import write_report


def main() -> None:
    torch.set_num_threads(1)
    treatments, cache, out, source = sys.argv[1:5]
    cfg = Chuck2017Config.paper(
        policy="conv",
        data_seeds=(0, 1, 2),
        train_seeds=(0, 1, 2),
        treatments=tuple(treatments.split(",")),
        cutoff_sweep=(),
        random_shift=4,
        n_jobs=2,
    )
    key = Path(cache) / cfg.fingerprint()
    key.mkdir(parents=True, exist_ok=True)
    for f in [*Path(source).glob("demos_d*.h5"), *Path(source).glob("scoresall_d*.h5")]:
        if not (key / f.name).exists():
            shutil.copy2(f, key / f.name)
    print("fingerprint", cfg.fingerprint(), flush=True)
    t = time.time()

    def progress(done, total, what):
        print(f"[{time.time() - t:7.0f}s] {done}/{total} {what}", flush=True)

    res = run_chuck2017(cfg, cache_dir=cache, progress=progress)
    res.save(out)
    summary = write_report(res, out)
    print("wall", time.time() - t)
    print(json.dumps({k: v["mean"] for k, v in summary["difference_to_baseline"].items()}))


if __name__ == "__main__":
    main()
