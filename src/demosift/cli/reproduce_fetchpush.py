"""``demosift reproduce fetchpush``: the Chuck et al. protocol on the second task, FetchPush."""

from __future__ import annotations

from pathlib import Path

import typer

from demosift.cli.reproduce import reproduce_app


def register(app: typer.Typer) -> None:
    reproduce_app.command("fetchpush")(fetchpush)


def _parse_floats(text: str) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split(",") if v.strip())


def _parse_ints(text: str) -> tuple[int, ...]:
    return tuple(int(v) for v in text.split(",") if v.strip())


def fetchpush(
    out: Path = typer.Option(Path("report/fetchpush"), "-o", "--out", help="Report directory."),
    scale: str = typer.Option("paper", help="Preset: paper (8 x 60), demo (small) or tiny."),
    operators: int = typer.Option(None, help="Number of simulated operators."),
    episodes: int = typer.Option(None, help="Demonstrations per operator."),
    test_states: int = typer.Option(None, help="Test starts per policy."),
    max_steps: int = typer.Option(None, help="Steps per test rollout (default 200)."),
    data_seeds: str = typer.Option(None, help="Comma-separated data-generation seeds."),
    train_seeds: str = typer.Option(None, help="Comma-separated training seeds."),
    iterations: int = typer.Option(None, help="Training iterations per policy."),
    treatments: str = typer.Option(None, help="Comma-separated treatments (default: all)."),
    cutoff_sweep: str = typer.Option(None, help="Comma-separated extra JC cutoffs (Hz)."),
    jobs: int = typer.Option(2, "--jobs", "-j", help="Parallel worker processes."),
    cache: Path = typer.Option(None, help="Cache directory (default: OUT/cache)."),
) -> None:
    """Run the Chuck et al. treatments on gymnasium-robotics' FetchPush (needs the fetch extra)."""
    from demosift.cli.demo import run_and_report
    from demosift.experiments.fetchpush import fetchpush_config

    changes = {
        "n_operators": operators,
        "n_episodes": episodes,
        "n_test_states": test_states,
        "max_steps": max_steps,
        "data_seeds": None if data_seeds is None else _parse_ints(data_seeds),
        "train_seeds": None if train_seeds is None else _parse_ints(train_seeds),
        "iterations": iterations,
        "treatments": None
        if treatments is None
        else tuple(t.strip() for t in treatments.split(",") if t.strip()),
        "cutoff_sweep": None if cutoff_sweep is None else _parse_floats(cutoff_sweep),
        "n_jobs": jobs,
    }
    config = fetchpush_config(scale, **{k: v for k, v in changes.items() if v is not None})
    run_and_report(config, out, cache if cache is not None else out / "cache")
