"""``demosift reproduce remy2009 -o report/``: the coherence-based filtering experiment."""

from __future__ import annotations

from pathlib import Path

import typer

from demosift.cli.reproduce import reproduce_app, split_values


def register(app: typer.Typer) -> None:
    """Add ``remy2009`` to the ``reproduce`` group."""
    reproduce_app.command("remy2009")(remy2009)


def remy2009(
    out: Path = typer.Option(..., "-o", "--out", help="Report folder to write."),
    seeds: str = typer.Option(
        "10,11,12,13,14", help="Comma-separated seeds of data generation (one run each)."
    ),
    rollouts: int = typer.Option(200, help="Rollouts per set and seed (the first 9/12 = paper)."),
    epochs: int = typer.Option(200, help="Training epochs of the per-axis networks."),
    restarts: int = typer.Option(
        10, help="Seeded networks trained per axis and tolerance (see --combine, --select-by)."
    ),
    select_by: str = typer.Option(
        "train",
        help="Error that picks the kept network: 'train' (training MSE, the paper) or "
        "'heldout' (MSE on folds of demonstrations left out) or 'rollout' (closed-loop grasps "
        "from the training demonstrations' own situations).",
    ),
    combine: str = typer.Option(
        "mean",
        help="'mean' (each axis: the mean of every restart's network) or 'best' (the one "
        "network of lowest error, the paper's choice).",
    ),
    quick: bool = typer.Option(
        False, "--quick", help="A seconds-long run (1 seed, 3 epochs, 12 rollouts): a smoke test."
    ),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing report."),
) -> None:
    """Reproduce Remy et al.: CBF on simulated reach-to-grasp demos, Tables I-III, figures."""
    from demosift.cli import console
    from demosift.cli.progress import progress_bar
    from demosift.experiments.remy2009 import Remy2009Config, run_remy2009
    from demosift.experiments.remy2009_report import table1, table3, write_remy2009_report

    if out.exists() and not overwrite:
        raise FileExistsError(f"{out} exists; pass --overwrite or choose another folder")
    if quick:
        config = Remy2009Config.small()
    else:
        config = Remy2009Config(
            seeds=split_values(seeds, int, "--seeds"),
            rollouts=rollouts,
            epochs=epochs,
            n_restarts=restarts,
            select_by=select_by,
            combine=combine,
        )
    with progress_bar("remy2009", per_stage=True) as progress:
        results = run_remy2009(config, progress=progress)
    path = write_remy2009_report(results, out, overwrite=overwrite)
    from rich.table import Table

    for title, (header, rows) in (
        ("Table I (ours vs paper)", table1(results)),
        ("Table III (ours vs paper)", table3(results)),
    ):
        t = Table(title=title)
        for h in header:
            t.add_column(h)
        for r in rows:
            t.add_row(*r)
        console.print(t)
    console.print(f"report written to {path / 'index.html'} and {path / 'README.md'}")
