"""``demosift reproduce chuck2017``: the Chuck et al. 2017 experiment end to end."""

from __future__ import annotations

from pathlib import Path

import typer

from demosift.backends.config import ClusterConfig
from demosift.cli.options import with_configs
from demosift.cli.reproduce import ProtocolOptions, cache_option, out_option, reproduce_app


def register(app: typer.Typer) -> None:
    reproduce_app.command("chuck2017")(chuck2017)


@with_configs(protocol=ProtocolOptions, cluster=ClusterConfig)
def chuck2017(
    out: Path = out_option("report/chuck2017"),
    scale: str = typer.Option("paper", help="Preset: paper (8 x 60), demo (small) or tiny."),
    policy: str = typer.Option(None, help="conv (images, the paper's) or mlp (state)."),
    image_size: int = typer.Option(None, help="Camera image side in pixels (paper: 250)."),
    cache: Path = cache_option(),
    *,
    protocol: ProtocolOptions,
    cluster: ClusterConfig,
) -> None:
    """Run the paper's treatments per operator, evaluate on the test states, write a report.

    With --backend ray the jobs (treat, train and evaluate one operator) run on a Ray cluster.
    """
    from demosift.cli.demo import run_and_report
    from demosift.experiments.chuck2017 import Chuck2017Config

    changes = {"policy": policy, "image_size": image_size, **protocol.changes()}
    config = Chuck2017Config.preset(scale, **{k: v for k, v in changes.items() if v is not None})
    backend = "local" if cluster.backend == "local" else cluster.make_backend()
    try:
        run_and_report(config, out, cache if cache is not None else out / "cache", backend=backend)
    finally:
        if backend != "local":
            backend.close()  # a Ray instance this command started; a cluster it joined stays
