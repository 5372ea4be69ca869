"""The ``demosift`` command line: thin wrappers that parse arguments, call the library, print.

One module per command group registers its commands on :data:`app` (``register(app)``), so the
groups can grow independently. Errors that demosift raises on purpose (:class:`DemosiftError`)
print one clear line and exit with code 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import importlib
import sys

import click
import typer
from rich.console import Console

from demosift._version import __version__
from demosift.errors import DemosiftError

app = typer.Typer(
    name="demosift",
    help="Find and repair the mistakes humans make when they demonstrate a task to a robot.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console()
err_console = Console(stderr=True)

# Usage errors (unknown option, bad value, missing argument): click's classes, and those of the
# copy of click that typer >= 0.2x parses with (typer._click, no public name); Exit and Abort
# are typer's own there
_USAGE_ERRORS: tuple[type[Exception], ...] = (click.ClickException,)
_EXITS: tuple[type[Exception], ...] = (click.exceptions.Exit, typer.Exit)
_ABORTS: tuple[type[BaseException], ...] = (click.exceptions.Abort, typer.Abort)
try:
    from typer._click.exceptions import ClickException as _TyperClickException
except ImportError:  # typer < 0.2x: click's classes are the ones raised
    pass
else:
    _USAGE_ERRORS += (_TyperClickException,)

COMMAND_MODULES = (
    "info",
    "simulate",
    "clean",
    "train",
    "reproduce",
    "reproduce_chuck",
    "reproduce_fetchpush",
    "reproduce_remy",
    "demo",
    "review",
)


def _version_callback(value: bool) -> None:
    if value:
        console.print(f"demosift {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False,
        "--version",
        callback=_version_callback,
        is_eager=True,
        help="Print the version and exit.",
    ),
    debug: bool = typer.Option(False, "--debug", help="Show full tracebacks on errors."),
) -> None:
    """Find and repair the mistakes humans make when they demonstrate a task to a robot."""


for _name in COMMAND_MODULES:
    importlib.import_module(f"demosift.cli.{_name}").register(app)


def warn(message: object) -> None:
    """Print one ``warning: ...`` line on stderr (the one style of every CLI warning)."""
    from demosift.cli.options import in_cli_words

    err_console.print(
        f"[yellow]warning:[/] {in_cli_words(str(message))}", highlight=False, soft_wrap=True
    )


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
    """``warnings.showwarning`` for the CLI: a ``warning:`` line, no source line."""
    warn(message)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``demosift`` script."""
    import warnings

    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    previous = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        result = app(args=args, prog_name="demosift", standalone_mode=False)
    except _EXITS as exc:
        sys.exit(exc.exit_code)
    except _USAGE_ERRORS as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except _ABORTS:
        err_console.print("aborted")
        sys.exit(130)
    except (
        DemosiftError,
        FileNotFoundError,
        IsADirectoryError,
        PermissionError,
        FileExistsError,
    ) as exc:
        if debug:
            raise
        from demosift.cli.options import in_cli_words

        message = in_cli_words(str(exc)) if isinstance(exc, DemosiftError) else str(exc)
        err_console.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True)
        err_console.print("(run with --debug for the traceback)", style="dim")
        sys.exit(2)
    finally:
        warnings.showwarning = previous
    sys.exit(result if isinstance(result, int) else 0)
