"""Simulate FetchPush dev data seed 100 (8 operators x 60), the protocol's own call."""
import time
import torch
torch.set_num_threads(1)
from pathlib import Path
from demosift.experiments.tasks import get_task
p = Path("/tmp/scorer/fp_dev_d100.h5")
t = time.time()
d = get_task("fetch_push").simulate(8, 60, 16, 100, 1)
tmp = p.with_name("tmp_" + p.name)
d.save(tmp); tmp.rename(p)
print(100, d.n_frames, f"{time.time()-t:.0f}s", flush=True)
