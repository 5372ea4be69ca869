"""Build the Chuck report (this branch's report code) from the finished jobs of the final run's
cache (commit f0d2592 ran them): every job, or those done when the session had to stop."""
import glob, json, sys
import numpy as np
from demosift.experiments.chuck2017 import Chuck2017Config, Chuck2017Results
from demosift.experiments.chuck2017.run import expert_success
from demosift.experiments.chuck2017_report import write_report
out = sys.argv[1]
cache = sorted(glob.glob("/tmp/repair/final_cache/*/config.json"))[0].rsplit("/", 1)[0]
cfg_dict = json.load(open(f"{cache}/config.json"))
jobs = sorted(glob.glob(f"{cache}/job_*.json"))
res = Chuck2017Results(config=dict(cfg_dict))
for f in jobs:
    j = json.load(open(f))
    res.runs.extend(j["runs"]); res.operators.append(j["operator"])
    for k, v in j["curves"].items():
        res.curves[k] = np.asarray(v, dtype=np.float32)
done = sorted({(o["data_seed"], o["operator_index"]) for o in res.operators})
res.config["data_seeds_planned"] = res.config["data_seeds"]
res.config["data_seeds"] = sorted({d for d, _ in done})
res.config["units_finished"] = len(done)
cfg = Chuck2017Config.from_dict({k: v for k, v in cfg_dict.items() if k in Chuck2017Config.__dataclass_fields__})
res.expert = expert_success(cfg)
res.wall_seconds = float(sys.argv[2]) if len(sys.argv) > 2 else 0.0
res.save(out)
s = write_report(res, out)
print(len(jobs), "jobs;", json.dumps({k: round(100 * v["mean"], 1) for k, v in s["difference_to_baseline"].items()}))
