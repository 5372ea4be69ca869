"""A report over the jobs a (stopped or running) conv Chuck run has cached so far.

Run: ``python assemble.py CACHE_FOLDER OUT`` (``CACHE_FOLDER``: the run's ``cache/<key>``). Every
finished job (operator x data seed, all its treatments and training seeds) becomes a unit of the
paired comparison; jobs still running are left out, and the report's configuration lists the data
seeds that contributed. The expert's own success is rolled out again (30 state rollouts).
"""

import json
import sys
from pathlib import Path

import numpy as np

from demosift.experiments.chuck2017 import Chuck2017Config, Chuck2017Results
from demosift.experiments.chuck2017.run import expert_success
from demosift.experiments.chuck2017_report import write_report

cache, out = Path(sys.argv[1]), Path(sys.argv[2])
config = json.loads((cache / "config.json").read_text())
jobs = sorted(cache.glob("job_d*_op*.json"), key=lambda p: p.name)
outputs = [json.loads(p.read_text()) for p in jobs]
config["data_seeds"] = sorted({o["data_seed"] for o in outputs})
results = Chuck2017Results(config=config)
for o in sorted(outputs, key=lambda o: (o["data_seed"], o["operator_index"])):
    results.runs.extend(o["runs"])
    results.operators.append(o["operator"])
    for name, arr in o["curves"].items():
        results.curves[name] = np.asarray(arr, dtype=np.float32)
results.expert = expert_success(Chuck2017Config.from_dict(config))
results.cached_jobs = len(outputs)
results.save(out)
summary = write_report(results, out)
print(len(outputs), "jobs")
print(json.dumps({k: v["mean"] for k, v in summary["difference_to_baseline"].items()}, indent=1))
