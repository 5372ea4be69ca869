"""``demosift reproduce chuck2017``: the Chuck et al. 2017 experiment end to end."""

from __future__ import annotations

from pathlib import Path

import typer

from demosift.cli.reproduce import reproduce_app


def register(app: typer.Typer) -> None:
    reproduce_app.command("chuck2017")(chuck2017)


def _parse_floats(text: str) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split(",") if v.strip())


def _parse_ints(text: str) -> tuple[int, ...]:
    return tuple(int(v) for v in text.split(",") if v.strip())


def chuck2017(
    out: Path = typer.Option(Path("report/chuck2017"), "-o", "--out", help="Report directory."),
    scale: str = typer.Option("paper", help="Preset: paper (8 x 60), demo (small) or tiny."),
    policy: str = typer.Option(None, help="conv (images, the paper's) or mlp (state)."),
    image_size: int = typer.Option(None, help="Camera image side in pixels (paper: 250)."),
    operators: int = typer.Option(None, help="Number of simulated operators."),
    episodes: int = typer.Option(None, help="Demonstrations per operator."),
    test_states: int = typer.Option(None, help="Test initial states per policy."),
    data_seeds: str = typer.Option(None, help="Comma-separated data-generation seeds."),
    train_seeds: str = typer.Option(None, help="Comma-separated training seeds."),
    iterations: int = typer.Option(None, help="Training iterations per policy."),
    cutoff_sweep: str = typer.Option(None, help="Comma-separated extra JC cutoffs (Hz)."),
    jobs: int = typer.Option(2, "--jobs", "-j", help="Parallel worker processes."),
    cache: Path = typer.Option(None, help="Cache directory (default: OUT/cache)."),
) -> None:
    """Run the paper's treatments per operator, evaluate on the test states, write a report."""
    from demosift.cli.demo import run_and_report
    from demosift.experiments.chuck2017 import Chuck2017Config

    changes = {
        "policy": policy,
        "image_size": image_size,
        "n_operators": operators,
        "n_episodes": episodes,
        "n_test_states": test_states,
        "data_seeds": None if data_seeds is None else _parse_ints(data_seeds),
        "train_seeds": None if train_seeds is None else _parse_ints(train_seeds),
        "iterations": iterations,
        "cutoff_sweep": None if cutoff_sweep is None else _parse_floats(cutoff_sweep),
        "n_jobs": jobs,
    }
    config = Chuck2017Config.preset(scale, **{k: v for k, v in changes.items() if v is not None})
    run_and_report(config, out, cache if cache is not None else out / "cache")
