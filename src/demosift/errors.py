"""The exception hierarchy: one base class, a few specific subclasses.

Every message names what was being read (file, episode, frame, argument), what was expected,
what was found, and what to do. The CLI prints these without a traceback (exit code 2).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class DemosiftError(Exception):
    """Base class of every error demosift raises on purpose."""


class DatasetError(DemosiftError, ValueError):
    """A dataset file or in-memory dataset is malformed, inconsistent or unsupported.

    Parameters
    ----------
    message
        What is wrong and what to do.
    path, episode, frame, key
        Where it is wrong; each is optional and, when given, is named in the message.
    """

    def __init__(
        self,
        message: str,
        *,
        path: object | None = None,
        episode: int | str | None = None,
        frame: int | None = None,
        key: str | None = None,
    ) -> None:
        message = " ".join(str(message).split())  # one line, always (library texts included)
        self.path = None if path is None else str(path)
        self.episode = episode
        self.frame = frame
        self.key = key
        where = []
        if self.path is not None:
            where.append(f"file {self.path}")
        if episode is not None:
            where.append(f"episode {episode}")
        if frame is not None:
            where.append(f"frame {frame}")
        if key is not None:
            where.append(f"key {key!r}")
        self.message = message
        super().__init__(f"{', '.join(where)}: {message}" if where else message)


class FormatError(DatasetError):
    """The file's format is unknown, corrupt, or a version demosift does not support."""


class ConfigError(DemosiftError, ValueError):
    """A parameter or configuration value is invalid."""


class MissingDependencyError(DemosiftError, ImportError):
    """An optional dependency is needed for this operation; the message says which extra."""


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """Return ``" Did you mean 'x'?"`` for the closest choice, or ``""`` when none is close."""
    close = difflib.get_close_matches(name, list(choices), n=1)
    return f" Did you mean {close[0]!r}?" if close else ""
