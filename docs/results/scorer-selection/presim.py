"""Simulate FetchPush dev data seed 100 (8 operators x 60), the protocol's own call.

Usage: ``OMP_NUM_THREADS=1 PYTHONPATH=src python presim.py OUT.h5`` (825 s under load).
"""

import sys
import time
from pathlib import Path

import torch

from demosift.experiments.tasks import get_task

torch.set_num_threads(1)
path = Path(sys.argv[1])
start = time.time()
demos = get_task("fetch_push").simulate(8, 60, 16, 100, 1)
tmp = path.with_name("tmp_" + path.name)
demos.save(tmp)
tmp.rename(path)
print(100, demos.n_frames, f"{time.time() - start:.0f}s", flush=True)
