"""``demosift reproduce <paper>``: the papers' experiments. Each paper's command is added to
:data:`reproduce_app` by its own module (``reproduce_chuck``, ``reproduce_remy``).
"""

from __future__ import annotations

import typer

reproduce_app = typer.Typer(
    help="Reproduce a paper's experiments and write a report.", no_args_is_help=True
)


def register(app: typer.Typer) -> None:
    app.add_typer(reproduce_app, name="reproduce")
