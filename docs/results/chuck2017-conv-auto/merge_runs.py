"""One report from two conv runs on the same data that trained different treatments.

Run: ``python merge_runs.py CACHE_A CACHE_B OUT`` (each ``cache/<key>`` of a run). Both runs use
the same code, data seeds, operators, training seeds and every-frame scores; a unit (operator x
data seed) enters the report only when both runs finished it. The baseline is trained in both:
the merge checks that the two agree rollout for rollout (training is seeded, so a difference
means the runs are not comparable) and keeps one copy. The other treatments, the operators'
per-treatment records and the curves are joined.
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


def main() -> None:
    first, second, out = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
    config = json.loads((first / "config.json").read_text())
    extra = json.loads((second / "config.json").read_text())
    config["treatments"] += [t for t in extra["treatments"] if t not in config["treatments"]]
    a, b = jobs(first), jobs(second)
    common = sorted(set(a) & set(b))
    results = Chuck2017Results(config=config)
    for name in sorted(common, key=lambda n: (a[n]["data_seed"], a[n]["operator_index"])):
        ja, jb = a[name], b[name]
        base_a = [r["successes"] for r in ja["runs"] if r["treatment"] == "baseline"]
        base_b = [r["successes"] for r in jb["runs"] if r["treatment"] == "baseline"]
        if base_a != base_b:
            raise SystemExit(f"{name}: the two runs' baselines differ; not comparable")
        results.runs.extend(ja["runs"])
        results.runs.extend(r for r in jb["runs"] if r["treatment"] != "baseline")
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
    print(len(common), "units in both runs")
    diffs = summary["difference_to_baseline"]
    print(json.dumps({k: round(100 * v["mean"], 1) for k, v in diffs.items()}, indent=1))


if __name__ == "__main__":
    main()
