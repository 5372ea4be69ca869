"""Conv Chuck run, session 6: the episode rules downstream on planted wrong-goal data (issue 10).

Run: ``python run.py baseline,auto_noep,auto,auto_coherent CACHE OUT [DATA_SEEDS]`` from a
frozen copy of the code (staterun 5a31373: Chuck2017Config.p_wrong_goal, the auto_noep /
auto_coherent variants).
10% of each operator's episodes demonstrate toward a misread goal (``p_wrong_goal=0.1``); the
rest is the conv protocol of ``rerun-3x3/run.py`` (8 x 60 at 64 x 64, DrQ shift 4, 30 test
states, 3 training seeds).
"""

import json
import sys
import time

import torch

from demosift.experiments.chuck2017 import Chuck2017Config, run_chuck2017
from demosift.experiments.chuck2017_report import write_report


def main() -> None:
    torch.set_num_threads(1)
    treatments, cache, out = sys.argv[1:4]
    seeds = tuple(int(s) for s in (sys.argv[4] if len(sys.argv) > 4 else "0,1,2").split(","))
    cfg = Chuck2017Config.paper(
        policy="conv",
        data_seeds=seeds,
        train_seeds=(0, 1, 2),
        treatments=tuple(treatments.split(",")),
        cutoff_sweep=(),
        random_shift=4,
        p_wrong_goal=0.1,
        n_jobs=2,
    )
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
