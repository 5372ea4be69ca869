"""One report from two Chuck runs on the same data (the variants run beside the state run).

Run: ``python merge.py CACHE_A CACHE_B OUT`` (each a ``cache/<key>`` folder). A unit (operator x
data seed) enters the report only when both runs finished it. Every treatment the two runs share
(the baseline at least) must agree rollout for rollout (training is seeded, so a difference
means the runs are not comparable) and is kept once; the other treatments, the operators'
per-treatment records and the curves are joined. (docs/results/chuck2017-conv-auto/merge_runs.py
does the same for two runs that share only the baseline.)
"""

import json
import sys
from pathlib import Path

import numpy as np

from demosift.experiments.chuck2017 import Chuck2017Config, Chuck2017Results
from demosift.experiments.chuck2017.run import expert_success
from demosift.experiments.chuck2017_report import write_report


def jobs(folder: Path) -> dict[str, dict]:
    return {p.name: json.loads(p.read_text()) for p in sorted(folder.glob("job_d*_op*.json"))}


def outcomes(job: dict, treatment: str) -> list:
    return [(r["train_seed"], r["successes"]) for r in job["runs"] if r["treatment"] == treatment]


def main() -> None:
    first, second, out = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
    config = json.loads((first / "config.json").read_text())
    extra = json.loads((second / "config.json").read_text())
    shared = [t for t in extra["treatments"] if t in config["treatments"]]
    config["treatments"] += [t for t in extra["treatments"] if t not in config["treatments"]]
    a, b = jobs(first), jobs(second)
    common = sorted(set(a) & set(b), key=lambda n: (a[n]["data_seed"], a[n]["operator_index"]))
    results = Chuck2017Results(config=config)
    for name in common:
        ja, jb = a[name], b[name]
        for t in shared:
            if outcomes(ja, t) != outcomes(jb, t):
                raise SystemExit(f"{name}: the two runs' {t} rollouts differ; not comparable")
        results.runs.extend(ja["runs"])
        results.runs.extend(r for r in jb["runs"] if r["treatment"] not in shared)
        operator = dict(ja["operator"])
        for key, value in jb["operator"].items():  # per-treatment records: join their entries
            if isinstance(value, dict) and isinstance(operator.get(key), dict):
                operator[key] = {**value, **operator[key]}
            else:
                operator.setdefault(key, value)
        results.operators.append(operator)
        for curves in (ja["curves"], jb["curves"]):
            for key, arr in curves.items():
                results.curves[key] = np.asarray(arr, dtype=np.float32)
    config["data_seeds"] = sorted({a[n]["data_seed"] for n in common})
    results.expert = expert_success(Chuck2017Config.from_dict(config))
    results.cached_jobs = len(common)
    results.save(out)
    summary = write_report(results, out)
    print(len(common), "units in both runs; agreeing rollout for rollout:", shared)
    diffs = summary["difference_to_baseline"]
    print(json.dumps({k: round(100 * v["mean"], 1) for k, v in diffs.items()}, indent=1))


if __name__ == "__main__":
    main()
