"""Configuration dataclasses: one declaration per setting, read by the library and the CLI.

A configuration is a frozen dataclass validated in ``__post_init__``. A field that the command
line exposes carries its option in its metadata (:func:`option`): the flag, the help text and,
where the field's type is not what the command line parses, the CLI type. The CLI turns every
such field into an option of the commands that take the configuration
(:func:`demosift.cli.options.with_configs`), so adding an option is adding one field.

>>> from dataclasses import dataclass, field
>>> @dataclass(frozen=True)
... class Example(Config):
...     folds: int = field(default=11, metadata=option("--folds", "K training folds."))
>>> Example.from_dict({"folds": 3})
Example(folds=3)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, TypeVar

from demosift.errors import ConfigError, did_you_mean

C = TypeVar("C", bound="Config")


@dataclass(frozen=True)
class CliOption:
    """How a configuration field appears on the command line.

    Attributes
    ----------
    flags
        Option names, e.g. ``("--folds",)`` or ``("--holdout-test-fold/--no-test-fold",)``.
    help
        The help text (names CLI options, never Python parameters).
    type
        The type the CLI parses when it differs from the field's (``list[str]`` for a tuple).
    needs
        When the option acts, in every command that has it: clauses that must all hold, each
        alternatives joined by ``|``, an alternative a flag (given) or ``--flag=value``
        (``("--jitter-detector=lead",)``). A user who types the option without them gets an
        error (:func:`demosift.cli.options.check_needed`).
    """

    flags: tuple[str, ...]
    help: str
    type: Any = None
    needs: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        """The Python name of the option, from its first flag (``--a/--no-b`` is ``a``)."""
        return self.flags[0].split("/")[0].lstrip("-").replace("-", "_")


def option(
    *flags: str, help: str, type: Any = None, needs: tuple[str, ...] = ()
) -> dict[str, CliOption]:
    """Field metadata exposing the field as a CLI option: ``field(metadata=option(...))``."""
    if not flags:
        raise ValueError("an option needs at least one flag")
    return {"cli": CliOption(tuple(flags), help, type, tuple(needs))}


def cli_option(f: dataclasses.Field) -> CliOption | None:
    """The :class:`CliOption` of a dataclass field, or None when the CLI does not expose it."""
    return f.metadata.get("cli")


@dataclass(frozen=True)
class Config:
    """Base of the configuration dataclasses: dict round trip, unknown keys fail."""

    def to_dict(self) -> dict[str, Any]:
        """Every setting as a plain dict (tuples stay tuples)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls: type[C], values: dict[str, Any]) -> C:
        """Build from a dict; an unknown key raises :class:`ConfigError` with a "did you mean"."""
        names = [f.name for f in dataclasses.fields(cls)]
        for key in values:
            if key not in names:
                raise ConfigError(
                    f"unknown {cls.__name__} setting {key!r}." + did_you_mean(key, names)
                )
        return cls(**values)

    def replace(self: C, **changes: Any) -> C:
        """A copy with some settings changed (validated again)."""
        return dataclasses.replace(self, **changes)
