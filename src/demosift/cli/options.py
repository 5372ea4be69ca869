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
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import typer

from demosift.config import cli_option
from demosift.errors import ConfigError


def with_configs(
    needs: Mapping[str, tuple[str, ...]] | None = None, **config_types: type
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorate a typer command so that it takes configurations instead of loose options.

    ``@with_configs(scoring=ScoringConfig)`` on ``def score(data, ..., scoring)`` gives the
    command one option per CLI field of :class:`~demosift.clean.config.ScoringConfig` and calls
    it with ``scoring=ScoringConfig(...)`` built from them (validated by the dataclass).

    ``needs`` says when options act (:func:`check_needed`): a configuration's keyword gives the
    clauses every option of that configuration needs in this command
    (``{"coherence": ("--cbf",)}``), a flag those of one option, in place of its
    configurations' (``{"--jitter-first": ("--jitter|--jitter-targeted", "--lcc")}``). A
    field's own ``needs`` (:func:`demosift.config.option`) holds as well. An option several
    configurations share acts when any of them does.
    """
    needs = dict(needs or {})

    def decorate(func: Callable[..., Any]) -> Callable[..., Any]:
        signature = inspect.signature(func)
        own = [p for name, p in signature.parameters.items() if name not in config_types]
        added: dict[str, inspect.Parameter] = {}
        defaults: dict[str, Any] = {}
        targets: dict[str, list[tuple[str, str]]] = {}
        rules: dict[str, list[tuple[str, ...]]] = {}  # option -> each consumer's clauses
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
                rules.setdefault(opt.name, []).append(tuple(needs.get(keyword, ())) + opt.needs)
        clash = set(added) & {p.name for p in own}
        if clash:
            raise TypeError(f"{func.__name__} declares {sorted(clash)} twice")
        overrides = {k: tuple(v) for k, v in needs.items() if k.startswith("-")}
        unknown = set(needs) - set(overrides) - set(config_types)
        if unknown:
            raise TypeError(f"{func.__name__}: needs names no configuration {sorted(unknown)}")

        @functools.wraps(func)
        def command(ctx: typer.Context, **kwargs: Any) -> Any:
            check_needed(ctx, kwargs, rules, overrides)
            values: dict[str, dict[str, Any]] = {keyword: {} for keyword in config_types}
            for name, fields in targets.items():
                value = kwargs.pop(name)
                if isinstance(value, list):
                    value = tuple(value)
                for keyword, field_name in fields:
                    values[keyword][field_name] = value
            configs = {k: cls(**values[k]) for k, cls in config_types.items()}
            return func(**kwargs, **configs)

        context = inspect.Parameter("ctx", inspect.Parameter.KEYWORD_ONLY, annotation=typer.Context)
        params = own + list(added.values()) + [context]
        command.__signature__ = signature.replace(parameters=params)  # type: ignore[attr-defined]
        annotations = {k: v for k, v in func.__annotations__.items() if k not in config_types}
        annotations.update({p.name: p.annotation for p in added.values()}, ctx=typer.Context)
        command.__annotations__ = annotations
        return command

    return decorate


def check_needed(
    ctx: Any,
    values: Mapping[str, Any],
    rules: Mapping[str, list[tuple[str, ...]]],
    overrides: Mapping[str, tuple[str, ...]] | None = None,
) -> None:
    """Refuse an option the user typed where it would not act (one error naming what it needs).

    Only options given on the command line count (click's ``ParameterSource.COMMANDLINE``):
    defaults never trip the check.

    Parameters
    ----------
    ctx
        The command's click context.
    values
        The command's parameter values by name.
    rules
        Option name -> one entry per consumer (a configuration that reads it), each a tuple
        of clauses that must all hold; a clause is alternatives joined by ``|``, each a flag
        that is set (true, or any value but None), ``--flag=value``, or ``!--flag`` (not
        set). The option acts when every clause of some consumer holds; an option without
        rules always acts.
    overrides
        Flag -> clauses, in place of all of that option's ``rules``.
    """
    params = {p.name: p for p in ctx.command.params}
    by_flag = {f: p.name for p in ctx.command.params for f in (*p.opts, *p.secondary_opts)}
    rules = dict(rules)
    for flag, clauses in (overrides or {}).items():
        if flag not in by_flag:
            raise TypeError(f"{ctx.info_name} has no option {flag}")
        rules[by_flag[flag]] = [clauses]

    def holds(alternative: str) -> bool:
        if alternative.startswith("!"):
            return not holds(alternative[1:])
        flag, _, wanted = alternative.partition("=")
        value = values.get(by_flag[flag])
        if wanted:
            return str(value) == wanted
        return value is not None and value is not False and value != [] and value != ()

    def words(alternative: str) -> str:
        return alternative.replace("=", " ").replace("!", "no ")

    for name, consumers in rules.items():
        source = ctx.get_parameter_source(name)
        if source is None or source.name != "COMMANDLINE":
            continue
        unmet = [
            [c for c in clauses if not any(holds(a) for a in c.split("|"))] for clauses in consumers
        ]
        if any(not u for u in unmet):
            continue
        flag = _typed_flag(params[name], values.get(name))
        alternatives = [a for u in unmet for c in u for a in c.split("|")]
        if all(a.startswith("!") for a in alternatives):  # only an option it cannot act beside
            raise ConfigError(
                f"{flag} has no effect with {_either([a[1:] for a in dict.fromkeys(alternatives)])}"
                f"; drop {flag}"
            )

        def clause(c: str) -> str:  # positives first: "--cbf or no --scores"
            return _either([words(a) for a in sorted(c.split("|"), key=lambda a: a[0] == "!")])

        if all(len(u) == 1 for u in unmet):  # one clause each: any of their alternatives
            positives_first = sorted(dict.fromkeys(alternatives), key=lambda a: a[0] == "!")
            needed = _either([words(a) for a in positives_first])
        else:
            needed = _either([", and ".join(clause(c) for c in u) for u in unmet])
        raise ConfigError(f"{flag} needs {needed} (it has no effect otherwise; or drop {flag})")


def _typed_flag(param: Any, value: Any) -> str:
    """The flag the user typed: ``--no-test-fold`` (a false ``--holdout-test-fold/--no-test-fold``
    flag) is named as typed, not as the option's first flag.
    """
    if value is False and getattr(param, "secondary_opts", None):
        return param.secondary_opts[0]
    return param.opts[0]


def _either(items: list[str]) -> str:
    """``a``, ``a or b``, ``a, b or c``."""
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " or " + items[-1]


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
