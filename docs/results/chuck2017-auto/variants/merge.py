"""One report from two Chuck runs on the same data (the variants run beside the state run).

Run: ``python merge.py CACHE_A CACHE_B OUT [TREATMENTS]`` (each a ``cache/<key>`` folder;
TREATMENTS: comma-separated, the treatments of run B to add, default all it has that A lacks).
A unit (operator x data seed) enters the report only when both runs finished it. The baseline
must agree rollout for rollout (training is seeded, so a difference means the runs are not
comparable); every other treatment both runs trained is kept from run A, and the share of its
(unit, training seed) runs whose rollouts agree with run B's is printed (models at another place
of the batched ensemble differ in their last bits, which rollouts can amplify). The operators'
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


def outcomes(job: dict, treatment: str) -> dict[int, list]:
    return {r["train_seed"]: r["successes"] for r in job["runs"] if r["treatment"] == treatment}


def main() -> None:
    first, second, out = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
    config = json.loads((first / "config.json").read_text())
    extra = json.loads((second / "config.json").read_text())
    shared = [t for t in extra["treatments"] if t in config["treatments"]]
    added = [t for t in extra["treatments"] if t not in config["treatments"]]
    if len(sys.argv) > 4:
        added = [t for t in sys.argv[4].split(",") if t in added]
    config["treatments"] += added
    a, b = jobs(first), jobs(second)
    common = sorted(set(a) & set(b), key=lambda n: (a[n]["data_seed"], a[n]["operator_index"]))
    results = Chuck2017Results(config=config)
    agree = {t: [0, 0] for t in shared}
    for name in common:
        ja, jb = a[name], b[name]
        if outcomes(ja, "baseline") != outcomes(jb, "baseline"):
            raise SystemExit(f"{name}: the two runs' baseline rollouts differ; not comparable")
        for t in shared:
            oa, ob = outcomes(ja, t), outcomes(jb, t)
            agree[t][0] += sum(oa[s] == ob.get(s) for s in oa)
            agree[t][1] += len(oa)
        results.runs.extend(ja["runs"])
        results.runs.extend(r for r in jb["runs"] if r["treatment"] in added)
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
    print(len(common), "units in both runs; added from run B:", added)
    print("rollouts agreeing with run B (runs):", {t: f"{k} of {n}" for t, (k, n) in agree.items()})
    diffs = summary["difference_to_baseline"]
    print(json.dumps({k: round(100 * v["mean"], 1) for k, v in diffs.items()}, indent=1))


if __name__ == "__main__":
    main()
