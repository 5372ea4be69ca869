"""hdf5 format (being written by the formats work of issue 2)."""

from __future__ import annotations

from pathlib import Path

from demosift.errors import FormatError

NAME = "hdf5"
EXTENSIONS: tuple[str, ...] = (".h5", ".hdf5") if NAME == "hdf5" else ()


def detect(path: Path) -> bool:
    return False


def load(path: Path, **_):
    raise FormatError("the hdf5 reader is not written yet", path=path)


def save(demos, path: Path, **_):
    raise FormatError("the hdf5 writer is not written yet", path=path)
