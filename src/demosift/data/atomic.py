"""Atomic writes: write beside the target under a temporary name, then rename into place.

An exception or a kill during the write leaves any previous file at the target untouched; only
a leftover ``.<name>.tmp-*`` file (or directory) can remain after a kill, never a half-written
target. :func:`stale_temporaries` lists such leftovers so a user can delete them.

The rename is atomic on POSIX file systems (``os.replace``). File contents are flushed to disk
(``fsync``) before the rename and the directory entry after it, so a power loss, too, leaves
either the old or the new file. The new file gets the permissions an ordinary ``open`` would
give it (``0o666`` less the umask), or keeps those of the file it replaces.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path


def _read_umask() -> int:
    # os.umask can only be read by setting it; do that once, at import, before any threads
    # (the review server's) could create files in the window where it is 0.
    umask = os.umask(0)
    os.umask(umask)
    return umask


_UMASK = _read_umask()


def _default_mode(directory: bool) -> int:
    return (0o777 if directory else 0o666) & ~_UMASK


def _fsync_directory(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_file(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path in ``target``'s directory; on success rename it onto ``target``.

    The caller writes the complete file at the yielded path (by name: h5py, numpy, pyarrow all
    work); if the block raises, the temporary file is removed and ``target`` is left as it was.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    if target.is_dir():
        raise IsADirectoryError(f"{target} is a directory; choose a file name")
    mode = (
        stat.S_IMODE(target.stat().st_mode) if target.exists() else _default_mode(directory=False)
    )
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.tmp-", dir=target.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:  # data on disk before the rename makes it visible
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, target)
        _fsync_directory(target.parent)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _fsync_tree(root: Path) -> None:
    for dirpath, _, filenames in os.walk(root):
        for name in filenames:
            with open(os.path.join(dirpath, name), "rb") as fh:
                os.fsync(fh.fileno())
        _fsync_directory(Path(dirpath))


@contextlib.contextmanager
def atomic_directory(target: str | Path, *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary directory beside ``target``; on success move it to ``target``.

    An existing ``target`` is replaced only with ``overwrite=True``: it is renamed aside first,
    the new directory renamed into place, and the old one deleted. (A kill between those two
    renames leaves the old directory complete under ``.<name>.old-*/old``.)
    """
    target = Path(target)
    if target.exists() and not overwrite:
        raise FileExistsError(f"{target} exists; pass overwrite=True or choose another path")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=target.parent))
    try:
        yield tmp
        _fsync_tree(tmp)
        os.chmod(tmp, _default_mode(directory=True))
        if target.exists():
            aside = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
            os.replace(target, aside / "old")
            os.replace(tmp, target)
            shutil.rmtree(aside, ignore_errors=True)
        else:
            os.replace(tmp, target)
        _fsync_directory(target.parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def stale_temporaries(target: str | Path) -> list[Path]:
    """Leftovers of interrupted atomic writes to ``target`` (safe to delete when none runs)."""
    target = Path(target)
    if not target.parent.is_dir():
        return []
    return sorted(
        p
        for pattern in (f".{target.name}.tmp-*", f".{target.name}.old-*")
        for p in target.parent.glob(pattern)
    )
