"""The targeted repair's held-out check applied to the paper's global filter (no frame untouched:
every held-out frame is scored against its demonstrated control). Data only, no rollouts.

python global_check.py DEMOS.h5 CUTOFF_HZ [ops]
"""

import json
import sys
import time

import numpy as np

from demosift.clean.action_error import action_scale
from demosift.clean.jitter import JitterCorrection
from demosift.clean.jitter_targeted import heldout_check
from demosift.data import load

path, cutoff = sys.argv[1], float(sys.argv[2])
demos = load(path, lazy=False)
groups = demos.group_indices("operator")
out = {}
for name, eps in sorted(groups.items()):
    t = time.time()
    op = demos.select(eps)
    filtered = JitterCorrection(order=5, cutoff_hz=cutoff).clean(op).demos
    scale = action_scale(op.actions, method="std", low=op.action_low, high=op.action_high)
    c = heldout_check(op, np.asarray(filtered.actions), np.zeros(op.n_frames, bool), scale,
                      obs_key="state")  # fmt: skip
    out[name] = {k: c[k] for k in ("verdict", "p_worse", "p_better", "error_without", "error_with")}
    print(name, c["verdict"], f"without {c['error_without']:.4f} with {c['error_with']:.4f}",
          f"p_worse {c['p_worse']:.3g}", f"{time.time() - t:.1f}s", flush=True)  # fmt: skip
print(json.dumps(out))
