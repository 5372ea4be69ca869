"""Simulate the FetchPush protocol's data seeds once (the same call the run's cache makes).

Run beforehand so that simulating data seed k+1 overlaps data seed k's scoring and training;
``run_protocol.py`` copies each file into its cache folder.
``python presim.py 0,1,2`` writes /tmp/fetch/sim/demos_d<seed>.h5.
"""

import sys
import time
from pathlib import Path

from demosift.experiments.tasks import get_task

out = Path("/tmp/fetch/sim")
out.mkdir(exist_ok=True)
for seed in [int(s) for s in sys.argv[1].split(",")]:
    path = out / f"demos_d{seed}.h5"
    if path.exists():
        continue
    start = time.time()
    # the arguments the protocol's simulate_dataset passes (8 x 60, image size unused, n_jobs 1)
    demos = get_task("fetch_push").simulate(8, 60, 16, seed, 1)
    tmp = out / f"tmp_demos_d{seed}.h5"
    demos.save(tmp)
    tmp.rename(path)
    print(seed, demos.n_frames, f"{time.time() - start:.0f}s", flush=True)
