"""The Remy et al. report run, one data seed per process (each under 10 min on a shared machine).

    PYTHONPATH=src python docs/results/remy2009/runs/run_by_seed.py run SEED PART.json [OPTIONS]
    PYTHONPATH=src python docs/results/remy2009/runs/run_by_seed.py report OUT_DIR PART.json...

``run`` runs :func:`demosift.experiments.remy2009.run_remy2009` on one seed with the report's
configuration (``--restarts``, ``--combine``, ``--select-by`` as in ``demosift reproduce
remy2009``) and writes its results; ``report`` merges the parts
(:func:`~demosift.experiments.remy2009.merge_results`) and writes the report folder.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")


def main() -> None:
    from demosift.data.atomic import atomic_file
    from demosift.data.metadata import to_jsonable
    from demosift.experiments.remy2009 import (
        Remy2009Config,
        Remy2009Results,
        merge_results,
        run_remy2009,
    )
    from demosift.experiments.remy2009_report import write_remy2009_report

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run")
    run.add_argument("seed", type=int)
    run.add_argument("part", type=Path)
    run.add_argument("--restarts", type=int, default=1)
    run.add_argument("--combine", default="best")
    run.add_argument("--select-by", default="train")
    report = sub.add_parser("report")
    report.add_argument("out", type=Path)
    report.add_argument("parts", type=Path, nargs="+")
    args = parser.parse_args()
    if args.command == "run":
        config = Remy2009Config(
            seeds=(args.seed,),
            n_restarts=args.restarts,
            combine=args.combine,
            select_by=args.select_by,
            n_jobs=1,
        )
        t0 = time.perf_counter()
        results = run_remy2009(config)
        with atomic_file(args.part) as tmp:
            tmp.write_text(json.dumps(to_jsonable(results.to_dict())))
        print(f"seed {args.seed}: {time.perf_counter() - t0:.0f} s, {results.timings}")
    else:
        parts = [Remy2009Results.from_dict(json.loads(p.read_text())) for p in args.parts]
        path = write_remy2009_report(merge_results(parts), args.out, overwrite=True)
        print(f"report written to {path}")


if __name__ == "__main__":
    main()
