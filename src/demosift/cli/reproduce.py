"""``demosift reproduce <paper>``: the papers' experiments. Each paper's command is added to
:data:`reproduce_app` by its own module (``reproduce_chuck``, ``reproduce_remy``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import typer

from demosift.config import Config, option
from demosift.errors import ConfigError

reproduce_app = typer.Typer(
    help="Reproduce a paper's experiments and write a report.", no_args_is_help=True
)


def register(app: typer.Typer) -> None:
    app.add_typer(reproduce_app, name="reproduce")


def split_values(text: str | None, kind: type, flag: str) -> tuple | None:
    """``"1,2,3"`` -> ``(1, 2, 3)`` of ``kind``; one error naming ``flag`` for a bad value."""
    if text is None:
        return None
    try:
        return tuple(kind(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ConfigError(
            f"{flag} takes comma-separated {kind.__name__} values, got {text!r}"
        ) from None


@dataclass(frozen=True)
class ProtocolOptions(Config):
    """The Chuck et al. protocol's settings every ``reproduce`` task command shares.

    Unset options (None) keep the preset's value; :meth:`changes` gives the
    :class:`~demosift.experiments.chuck2017.Chuck2017Config` arguments that were set.
    """

    n_operators: int | None = field(
        default=None, metadata=option("--operators", help="Number of simulated operators.")
    )
    n_episodes: int | None = field(
        default=None, metadata=option("--episodes", help="Demonstrations per operator.")
    )
    n_test_states: int | None = field(
        default=None, metadata=option("--test-states", help="Test initial states per policy.")
    )
    max_steps: int | None = field(
        default=None, metadata=option("--max-steps", help="Steps per test rollout.")
    )
    data_seeds: str | None = field(
        default=None, metadata=option("--data-seeds", help="Comma-separated data-generation seeds.")
    )
    train_seeds: str | None = field(
        default=None, metadata=option("--train-seeds", help="Comma-separated training seeds.")
    )
    iterations: int | None = field(
        default=None, metadata=option("--iterations", help="Training iterations per policy.")
    )
    treatments: str | None = field(
        default=None,
        metadata=option("--treatments", help="Comma-separated treatments (default: all)."),
    )
    cutoff_sweep: str | None = field(
        default=None,
        metadata=option("--cutoff-sweep", help="Comma-separated extra JC cutoffs (Hz)."),
    )
    n_jobs: int = field(
        default=2, metadata=option("--jobs", "-j", help="Parallel worker processes.")
    )

    def changes(self) -> dict[str, Any]:
        """The configuration arguments that were set (lists parsed)."""
        values = {
            "n_operators": self.n_operators,
            "n_episodes": self.n_episodes,
            "n_test_states": self.n_test_states,
            "max_steps": self.max_steps,
            "data_seeds": split_values(self.data_seeds, int, "--data-seeds"),
            "train_seeds": split_values(self.train_seeds, int, "--train-seeds"),
            "iterations": self.iterations,
            "treatments": split_values(self.treatments, str.strip, "--treatments"),
            "cutoff_sweep": split_values(self.cutoff_sweep, float, "--cutoff-sweep"),
            "n_jobs": self.n_jobs,
        }
        return {k: v for k, v in values.items() if v is not None}


def out_option(default: str) -> Any:
    """``-o/--out DIR``: the report directory."""
    return typer.Option(Path(default), "-o", "--out", help="Report directory.")


def cache_option() -> Any:
    """``--cache DIR``: the job cache (default OUT/cache)."""
    return typer.Option(None, "--cache", help="Cache directory (default: OUT/cache).")
