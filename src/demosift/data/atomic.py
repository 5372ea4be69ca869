"""Atomic writes: write beside the target under a temporary name, then rename into place.

An exception or a kill during the write leaves any previous file at the target untouched; only
a leftover temporary can remain after a kill, never a half-written target. Temporaries are
named ``.demosift-tmp-<name>-<pid>-<random>`` (the writer's process id), so they are
recognisable, and the next atomic write to the same target removes those whose process is gone
(with a :class:`StaleTemporaryWarning` naming each). :func:`stale_temporaries` lists them.
An old directory moved aside while a replacement is renamed in
(``.demosift-old-<name>-<pid>-<random>``) is removed once the target exists, and otherwise
kept and reported: a kill between the two renames leaves the previous output only there.

The rename is atomic on POSIX file systems (``os.replace``). File contents are flushed to disk
(``fsync``) before the rename and the directory entry after it, so a power loss, too, leaves
either the old or the new file. The new file gets the permissions an ordinary ``open`` would
give it (``0o666`` less the umask), or keeps those of the file it replaces.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import stat
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path

TMP_PREFIX = ".demosift-tmp-"
OLD_PREFIX = ".demosift-old-"


class StaleTemporaryWarning(UserWarning):
    """A leftover of an interrupted write was found beside a target (and removed, or kept)."""


def temporary_prefix(target: Path, kind: str = TMP_PREFIX) -> str:
    """``.demosift-tmp-<name>-<pid>-``: recognisable, and tells whose it is."""
    return f"{kind}{target.name}-{os.getpid()}-"


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's live process
    return True


def _owner(path: Path, prefix: str) -> int | None:
    match = re.match(r"(\d+)-", path.name[len(prefix) :])
    return int(match.group(1)) if match else None


def _size(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def clean_stale_temporaries(target: str | Path) -> list[Path]:
    """Remove the leftovers of killed writes to ``target``; returns what was removed.

    A temporary is stale when the process that made it is gone. Each removal is reported with a
    :class:`StaleTemporaryWarning`; an old directory moved aside is kept (and reported) while
    ``target`` does not exist, because it may be the only copy of the previous output.
    """
    target = Path(target)
    removed = []
    for path in stale_temporaries(target):
        is_old = path.name.startswith((OLD_PREFIX, f".{target.name}.old-"))
        if is_old and not target.exists():
            warnings.warn(
                f"{path} holds the previous {target.name} left by an interrupted write; move it "
                f"back to {target} or delete it",
                StaleTemporaryWarning,
                stacklevel=3,
            )
            continue
        size = _size(path)
        _remove(path)
        removed.append(path)
        warnings.warn(
            f"removed {path.name} ({size} bytes) beside {target}: left by an interrupted write",
            StaleTemporaryWarning,
            stacklevel=3,
        )
    return removed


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
    clean_stale_temporaries(target)
    fd, tmp_name = tempfile.mkstemp(prefix=temporary_prefix(target), dir=target.parent)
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
    clean_stale_temporaries(target)
    tmp = Path(tempfile.mkdtemp(prefix=temporary_prefix(target), dir=target.parent))
    try:
        yield tmp
        _fsync_tree(tmp)
        os.chmod(tmp, _default_mode(directory=True))
        if target.exists():
            aside = Path(
                tempfile.mkdtemp(prefix=temporary_prefix(target, OLD_PREFIX), dir=target.parent)
            )
            os.replace(target, aside / "old")
            os.replace(tmp, target)
            shutil.rmtree(aside, ignore_errors=True)
        else:
            os.replace(tmp, target)
        _fsync_directory(target.parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def temporaries(target: str | Path) -> list[Path]:
    """Every temporary beside ``target`` (of writes in progress too), oldest names included."""
    target = Path(target)
    if not target.parent.is_dir():
        return []
    found: set[Path] = set()
    for prefix in (TMP_PREFIX, OLD_PREFIX):
        found.update(target.parent.glob(f"{prefix}{glob_escape(target.name)}-*"))
    for pattern in (f".{target.name}.tmp-*", f".{target.name}.old-*"):
        found.update(target.parent.glob(glob_escape_pattern(pattern)))
    return sorted(found)


def stale_temporaries(target: str | Path) -> list[Path]:
    """Leftovers of interrupted atomic writes to ``target``: temporaries whose writer is gone.

    Names of older demosift versions (``.<name>.tmp-*``, ``.<name>.old-*``, no process id) are
    listed too.
    """
    target = Path(target)
    stale = []
    for p in temporaries(target):
        prefix = next((k for k in (TMP_PREFIX, OLD_PREFIX) if p.name.startswith(k)), None)
        owner = _owner(p, f"{prefix}{target.name}-") if prefix else None
        if owner is None or not _pid_alive(owner):
            stale.append(p)
    return stale


def glob_escape(name: str) -> str:
    """``name`` with glob metacharacters escaped."""
    return re.sub(r"([*?\[])", r"[\1]", name)


def glob_escape_pattern(pattern: str) -> str:
    head, star, tail = pattern.rpartition("*")
    return glob_escape(head) + star + tail
