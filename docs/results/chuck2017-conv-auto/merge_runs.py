"""One report from conv runs on the same data that trained different treatments.

Run: ``python merge_runs.py CACHE_A CACHE_B [CACHE_C ...] OUT`` (each ``cache/<key>`` of a run).
The runs use the same data seeds, operators, training seeds and every-frame scores; a unit
(operator x data seed) enters the report only when every run finished it. The baseline is
trained in each: the merge checks that they agree rollout for rollout (training is seeded, so a
difference means the runs are not comparable) and keeps one copy. The other treatments, the
operators' per-treatment records and the curves are joined; a treatment in two runs is taken
from the first.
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
    *caches, out = (Path(a) for a in sys.argv[1:])
    if len(caches) < 2:
        raise SystemExit("usage: merge_runs.py CACHE_A CACHE_B [CACHE_C ...] OUT")
    config = json.loads((caches[0] / "config.json").read_text())
    for cache in caches[1:]:
        extra = json.loads((cache / "config.json").read_text())
        config["treatments"] += [t for t in extra["treatments"] if t not in config["treatments"]]
    runs = [jobs(cache) for cache in caches]
    common = sorted(set.intersection(*(set(r) for r in runs)))
    first = runs[0]
    results = Chuck2017Results(config=config)
    for name in sorted(common, key=lambda n: (first[n]["data_seed"], first[n]["operator_index"])):
        unit = [r[name] for r in runs]
        baselines = [
            [r["successes"] for r in job["runs"] if r["treatment"] == "baseline"] for job in unit
        ]
        if any(b != baselines[0] for b in baselines[1:]):
            raise SystemExit(f"{name}: the runs' baselines differ; not comparable")
        taken: set[str] = set()
        for job in unit:
            new = [r for r in job["runs"] if r["treatment"] not in taken]
            results.runs.extend(new)
            taken |= {r["treatment"] for r in new}
        operator = dict(unit[0]["operator"])
        for job in unit[1:]:
            for key, value in job["operator"].items():  # per-treatment records: join them
                if isinstance(value, dict) and isinstance(operator.get(key), dict):
                    operator[key] = {**value, **operator[key]}
                else:
                    operator.setdefault(key, value)
        results.operators.append(operator)
        for job in reversed(unit):  # the first run's curves win, as its runs do
            for key, arr in job["curves"].items():
                results.curves[key] = np.asarray(arr, dtype=np.float32)
    config["data_seeds"] = sorted({first[n]["data_seed"] for n in common})
    results.expert = expert_success(Chuck2017Config.from_dict(config))
    results.cached_jobs = len(common)
    results.save(out)
    summary = write_report(results, out)
    print(len(common), "units in every run")
    diffs = summary["difference_to_baseline"]
    print(json.dumps({k: round(100 * v["mean"], 1) for k, v in diffs.items()}, indent=1))


if __name__ == "__main__":
    main()
