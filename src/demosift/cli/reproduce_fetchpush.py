"""``demosift reproduce fetchpush``: the Chuck et al. protocol on the second task, FetchPush."""

from __future__ import annotations

from pathlib import Path

import typer

from demosift.cli.options import with_configs
from demosift.cli.reproduce import ProtocolOptions, cache_option, out_option, reproduce_app


def register(app: typer.Typer) -> None:
    reproduce_app.command("fetchpush")(fetchpush)


@with_configs(protocol=ProtocolOptions)
def fetchpush(
    out: Path = out_option("report/fetchpush"),
    scale: str = typer.Option("paper", help="Preset: paper (8 x 60), demo (small) or tiny."),
    cache: Path = cache_option(),
    *,
    protocol: ProtocolOptions,
) -> None:
    """Run the Chuck et al. treatments on gymnasium-robotics' FetchPush (needs the fetch extra)."""
    from demosift.cli.demo import run_and_report
    from demosift.experiments.fetchpush import fetchpush_config

    config = fetchpush_config(scale, **protocol.changes())
    run_and_report(config, out, cache if cache is not None else out / "cache")
