"""``load`` and ``save``: pick a dataset format by flag, extension or content.

Each format lives in :mod:`demosift.data.formats` as a module with ``NAME``, ``EXTENSIONS``,
``detect(path) -> bool``, ``load(path, **options)`` and ``save(demos, path, **options)``.
Saving is always atomic (see :mod:`demosift.data.atomic`); loading never modifies a file.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

from demosift.errors import FormatError, did_you_mean

if TYPE_CHECKING:
    from demosift.data.demonstrations import Demonstrations

# name -> module; the order is the order of content detection.
FORMATS = {
    "hdf5": "demosift.data.formats.hdf5",
    "lerobot": "demosift.data.formats.lerobot",
    "npz": "demosift.data.formats.npz",
}


def format_module(name: str) -> ModuleType:
    """Return the module implementing format ``name``."""
    if name not in FORMATS:
        raise FormatError(
            f"unknown format {name!r}; choose one of {sorted(FORMATS)}."
            + did_you_mean(name, FORMATS)
        )
    return importlib.import_module(FORMATS[name])


def detect_format(path: str | Path) -> str:
    """Name the format of an existing file or directory.

    The extension decides when the content agrees with it; when the content matches another
    format that one wins; when nothing matches, the extension's format is returned anyway so
    that its reader can say what is wrong (e.g. a truncated ``.h5`` file). Files with an unknown
    extension are detected by content.
    """
    path = Path(path)
    if not path.exists():
        raise FormatError("no such file or directory", path=path)
    suffix = path.suffix.lower()
    modules = {name: format_module(name) for name in FORMATS}
    by_extension = [name for name, mod in modules.items() if suffix in mod.EXTENSIONS]
    for name in by_extension:
        if modules[name].detect(path):
            return name
    for name, mod in modules.items():
        if mod.detect(path):
            return name
    if by_extension and path.is_file():
        return by_extension[0]
    known = ", ".join(f"{n} ({'/'.join(m.EXTENSIONS) or 'directory'})" for n, m in modules.items())
    kind = "directory" if path.is_dir() else "file"
    raise FormatError(
        f"not a dataset demosift can read (known formats: {known}); the {kind} may be corrupt "
        "or of another kind",
        path=path,
    )


def format_for_output(path: str | Path, format: str | None = None) -> str:
    """Name the format to write ``path`` in: ``format`` if given, else by extension."""
    if format is not None:
        format_module(format)
        return format
    suffix = Path(path).suffix.lower()
    for name in FORMATS:
        if suffix in format_module(name).EXTENSIONS:
            return name
    if suffix == "":
        return "lerobot"  # a directory
    raise FormatError(
        f"cannot tell the format from extension {suffix!r}; pass format= "
        f"(one of {sorted(FORMATS)}) or use .h5/.hdf5, .npz, or a directory",
        path=path,
    )


def load(path: str | Path, format: str | None = None, **options: Any) -> Demonstrations:
    """Read a dataset; ``format`` is detected when not given.

    Parameters
    ----------
    path
        A robomimic-style HDF5 file (``.h5``/``.hdf5``), a LeRobot v2.1/v3 directory, or ``.npz``.
    format
        ``"hdf5"``, ``"lerobot"`` or ``"npz"`` to skip detection.
    options
        Passed to the format's reader (e.g. ``lazy=False`` for HDF5).
    """
    name = format or detect_format(path)
    return format_module(name).load(Path(path), **options)


def save(
    demos: Demonstrations, path: str | Path, format: str | None = None, **options: Any
) -> Path:
    """Write ``demos`` atomically; returns the path written.

    ``overwrite=True`` is accepted by every format: a LeRobot directory is replaced only with it
    (default: refuse an existing one); HDF5 and NPZ files are always replaced atomically.
    """
    name = format_for_output(path, format)
    return format_module(name).save(demos, Path(path), **options)


def close(demos: Demonstrations) -> None:
    """Release the files a lazily loaded dataset keeps open (HDF5); nothing to do otherwise.

    Every dataset derived from ``demos`` shares those files: reading their lazy arrays
    afterwards raises :class:`~demosift.errors.FormatError`. Without this call the file is
    closed when the last dataset using it is garbage-collected.
    """
    from demosift.data.formats import hdf5

    hdf5.close(demos)
