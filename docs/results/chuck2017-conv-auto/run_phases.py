"""The conv Chuck run of issue 10/11, session 3, in two phases on the same data.

Run: ``python run_phases.py TREATMENTS DATA_SEEDS CACHE OUT [SOURCE_CACHE]`` (comma-separated
lists; one training seed, DrQ random shift 4, two workers). Phase 1 was
``baseline,oracle,auto,jitter_targeted`` with the simulated datasets of the previous conv run
as ``SOURCE_CACHE`` (the simulator is unchanged: its hash tests); phase 2 was
``baseline,lcc,auto_b10,jitter`` with phase 1's cache folder as ``SOURCE_CACHE``, so it reuses
its datasets and every-frame scores. ``merge_runs.py`` joins the two into the report here.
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
    treatments, data_seeds, cache, out = sys.argv[1:5]
    cfg = Chuck2017Config.paper(
        policy="conv",
        data_seeds=tuple(int(x) for x in data_seeds.split(",")),
        train_seeds=(0,),
        treatments=tuple(treatments.split(",")),
        cutoff_sweep=(),
        random_shift=4,
        n_jobs=2,
    )
    key = Path(cache) / cfg.fingerprint()
    key.mkdir(parents=True, exist_ok=True)
    if len(sys.argv) > 5:  # reuse datasets (and every-frame scores) of a run on the same data
        source = Path(sys.argv[5])
        for f in [*source.glob("demos_d*.h5"), *source.glob("scoresall_d*.h5")]:
            if not (key / f.name).exists():
                shutil.copy2(f, key / f.name)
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
