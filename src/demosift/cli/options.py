"""Configuration dataclasses as CLI options, and the options every data command shares.

:func:`with_configs` adds every field of a configuration dataclass that carries
:func:`demosift.config.option` metadata as an option of a typer command, and hands the command
one validated instance per configuration. A flag that several configurations declare (``--seed``,
``--normalisation``) becomes one option feeding all of them. So a new option is one new field
in its configuration (and, where the configuration builds a method, one argument passed on).
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any

import typer

from demosift.config import cli_option
from demosift.errors import ConfigError


def with_configs(**config_types: type) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorate a typer command so that it takes configurations instead of loose options.

    ``@with_configs(scoring=ScoringConfig)`` on ``def score(data, ..., scoring)`` gives the
    command one option per CLI field of :class:`~demosift.clean.config.ScoringConfig` and calls
    it with ``scoring=ScoringConfig(...)`` built from them (validated by the dataclass).
    """

    def decorate(func: Callable[..., Any]) -> Callable[..., Any]:
        signature = inspect.signature(func)
        own = [p for name, p in signature.parameters.items() if name not in config_types]
        added: dict[str, inspect.Parameter] = {}
        defaults: dict[str, Any] = {}
        targets: dict[str, list[tuple[str, str]]] = {}
        for keyword, cls in config_types.items():
            hints = typing.get_type_hints(cls)
            for f in dataclasses.fields(cls):
                opt = cli_option(f)
                if opt is None:
                    continue
                default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
                if opt.name in added:
                    if defaults[opt.name] != default:
                        raise TypeError(
                            f"{opt.flags[0]} has different defaults in the configurations of "
                            f"{func.__name__} ({defaults[opt.name]!r} and {default!r})"
                        )
                else:
                    annotation = opt.type if opt.type is not None else hints[f.name]
                    cli_default = list(default) if isinstance(default, tuple) else default
                    added[opt.name] = inspect.Parameter(
                        opt.name,
                        inspect.Parameter.KEYWORD_ONLY,
                        default=typer.Option(cli_default, *opt.flags, help=opt.help),
                        annotation=annotation,
                    )
                    defaults[opt.name] = default
                targets.setdefault(opt.name, []).append((keyword, f.name))
        clash = set(added) & {p.name for p in own}
        if clash:
            raise TypeError(f"{func.__name__} declares {sorted(clash)} twice")

        @functools.wraps(func)
        def command(**kwargs: Any) -> Any:
            values: dict[str, dict[str, Any]] = {keyword: {} for keyword in config_types}
            for name, fields in targets.items():
                value = kwargs.pop(name)
                if isinstance(value, list):
                    value = tuple(value)
                for keyword, field_name in fields:
                    values[keyword][field_name] = value
            configs = {k: cls(**values[k]) for k, cls in config_types.items()}
            return func(**kwargs, **configs)

        params = own + list(added.values())
        command.__signature__ = signature.replace(parameters=params)  # type: ignore[attr-defined]
        annotations = {k: v for k, v in func.__annotations__.items() if k not in config_types}
        annotations.update({p.name: p.annotation for p in added.values()})
        command.__annotations__ = annotations
        return command

    return decorate


# ------------------------------------------------------------------ options of every data command
def data_argument() -> Any:
    """The input dataset argument."""
    return typer.Argument(..., help="Dataset: .h5/.hdf5, .npz, or a LeRobot directory.")


def overwrite_option() -> Any:
    """``--overwrite``."""
    return typer.Option(False, "--overwrite", help="Replace an existing output.")


def plots_option(what: str) -> Any:
    """``--plots DIR``: where the command writes ``what``."""
    return typer.Option(None, "--plots", help=f"Write {what} here.")


def check_output(data: Path, output: Path, overwrite: bool) -> None:
    """Refuse to write over the input, or over an existing output without ``--overwrite``."""
    if output.resolve() == data.resolve():
        raise ConfigError(
            f"the output {output} is the input dataset; demosift never modifies its input, "
            "choose another -o path"
        )
    if output.exists() and not overwrite:
        raise FileExistsError(f"{output} exists; pass --overwrite or choose another -o path")


# ------------------------------------------------------------------ messages in the CLI's words
#: Method parameters whose CLI option has another name than a configuration field.
PARAMETER_ALIASES = {"make_policy": "--policy", "zero_phase": "--causal"}


def _config_classes() -> list[type]:
    from demosift.config import Config

    found, todo = [], list(Config.__subclasses__())
    while todo:
        cls = todo.pop()
        found.append(cls)
        todo.extend(cls.__subclasses__())
    return found


def cli_names() -> dict[str, str]:
    """Python parameter name -> CLI flag, for every configuration field the CLI exposes."""
    names = dict(PARAMETER_ALIASES)
    for cls in _config_classes():
        for f in dataclasses.fields(cls):
            opt = cli_option(f)
            if opt is not None:
                names.setdefault(f.name, opt.flags[0].split("/")[0])
    return names


def in_cli_words(message: str) -> str:
    """Rewrite a library message's Python parameter names as the CLI's options.

    ``n_folds=11`` becomes ``--folds 11``, ``group_by=None`` ``--group-by none``, a bare
    ``n_folds`` ``--folds`` and ``'n_folds' parameter`` ``'--folds' option``. Names without an
    underscore are rewritten only in the ``name=`` and quoted forms (a bare ``threshold`` is
    also an English word).
    """
    import re

    for name, flag in sorted(cli_names().items(), key=lambda kv: -len(kv[0])):
        message = re.sub(rf"(?<![\w-]){name}=None\b", f"{flag} none", message)
        message = re.sub(rf"(?<![\w-]){name}=", f"{flag} ", message)
        message = re.sub(rf"'{name}' parameter", f"'{flag}' option", message)
        if "_" in name:
            message = re.sub(rf"(?<![\w/.-]){name}(?![\w/.])", flag, message)
    return message
