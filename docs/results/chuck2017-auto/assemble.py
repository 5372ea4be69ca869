"""Build the report from the final run's cache: every finished job (a partial run too).

    PYTHONPATH=src python docs/results/chuck2017-auto/assemble.py CACHE_KEY_DIR OUT [WALL_S]

Jobs are whole units (one operator of one data seed, every treatment and training seed), so a
partial run is still paired per unit; the report's configuration lists the data seeds whose
units are in it, and NOTES.md says which units are missing.
"""

import json
import sys
from pathlib import Path

import numpy as np

from demosift.experiments.chuck2017 import Chuck2017Config, Chuck2017Results
from demosift.experiments.chuck2017.run import expert_success
from demosift.experiments.chuck2017_report import write_report

cache, out = Path(sys.argv[1]), sys.argv[2]
cfg = Chuck2017Config.from_dict(json.loads((cache / "config.json").read_text()))
res = Chuck2017Results(config=cfg.to_dict())
jobs = sorted(cache.glob("job_*.json"))
for f in jobs:
    j = json.loads(f.read_text())
    res.runs.extend(j["runs"])
    res.operators.append(j["operator"])
    for k, v in j["curves"].items():
        res.curves[k] = np.asarray(v, dtype=np.float32)
res.config["data_seeds"] = sorted({o["data_seed"] for o in res.operators})
res.cached_jobs = len(jobs)
res.expert = expert_success(cfg)
res.wall_seconds = float(sys.argv[3]) if len(sys.argv) > 3 else 0.0
summary = write_report(res, out)
print(
    len(jobs),
    "jobs;",
    {k: round(100 * v["mean"], 1) for k, v in summary["difference_to_baseline"].items()},
)
