"""``demosift demo``: the main job — a small Chuck et al. reproduction end to end.

Simulates a few operators on the part-extraction task, cleans their demonstrations with every
method, trains and rolls out a policy per treatment, prints the results table and the path of
the report. Opens nothing.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import typer
from rich.table import Table

from demosift.cli.progress import progress_bar


def register(app: typer.Typer) -> None:
    app.command("demo")(demo)


def run_and_report(config, out: Path, cache: Path, backend: Any = "local") -> dict:
    """Run a Chuck et al. configuration with a progress bar, write the report, print tables.

    ``backend`` runs the experiment's jobs (:func:`~demosift.experiments.run_chuck2017`).
    """
    from demosift.cli import console
    from demosift.experiments.chuck2017 import run_chuck2017
    from demosift.experiments.chuck2017_report import (
        HEADLINE_COLUMNS,
        findings,
        headline_rows,
        write_report,
    )

    start = time.perf_counter()
    with progress_bar("simulate, clean, train, evaluate") as progress:
        results = run_chuck2017(config, cache_dir=cache, progress=progress, backend=backend)
    summary = write_report(results, out)
    table = Table(
        title=f"Success on {config.n_test_states} test states "
        f"({summary['n_units']} operator x seed units)"
    )
    for col in HEADLINE_COLUMNS:
        table.add_column(col, justify="left" if col == "treatment" else "right")
    for row in headline_rows(summary):
        table.add_row(*row)
    console.print(table)
    for line in findings(summary):
        console.print(f"- {line}")
    console.print(f"expert success: {100 * (summary['expert_success'] or 0):.1f}%")
    console.print(f"report: {(out / 'index.html').resolve()}  (and README.md, results.json)")
    console.print(f"wall time: {time.perf_counter() - start:.1f} s")
    return summary


def demo(
    out: Path = typer.Option(Path("report/demo"), "-o", "--out", help="Report directory."),
    jobs: int = typer.Option(2, "--jobs", "-j", help="Parallel worker processes."),
    fresh: bool = typer.Option(False, help="Ignore cached results from an earlier demo run."),
) -> None:
    """Run a small Chuck et al. reproduction end to end (a few minutes) and print the results."""
    import shutil

    from demosift.experiments.chuck2017 import Chuck2017Config

    cache = out / "cache"
    if fresh and cache.exists():
        shutil.rmtree(cache)
    run_and_report(Chuck2017Config.demo(n_jobs=jobs), out, cache)
