"""The experiments' job cache: one folder per configuration, one JSON file per finished job.

A run keys its folder by a hash of its configuration and of demosift's own source
(:func:`code_fingerprint`), so changing either starts afresh while an interrupted run resumes
where it stopped. Damaged entries are recomputed, never trusted. Writes are atomic.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from demosift.data.atomic import atomic_file
from demosift.data.metadata import to_jsonable

T = TypeVar("T")


def code_fingerprint() -> str:
    """Hash of demosift's own source files: a code change invalidates cached results."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


def config_fingerprint(values: dict[str, Any], version: int) -> str:
    """A 12-hex-digit hash of ``values``, the cache ``version`` and :func:`code_fingerprint`."""
    text = json.dumps(
        {"v": version, **values, "code": code_fingerprint()}, sort_keys=True, default=str
    )
    return hashlib.sha256(text.encode()).hexdigest()[:12]


class JobCache:
    """A folder of cached job results, or nothing at all when ``root`` is None.

    Parameters
    ----------
    root
        The cache directory of the experiment (``None``: cache nothing).
    key
        The configuration's fingerprint; entries live under ``root / key``.
    config
        JSON-able configuration, written as ``config.json`` beside the entries.
    """

    def __init__(self, root: str | Path | None, key: str, config: dict[str, Any]) -> None:
        self.directory = None if root is None else Path(root) / key
        if self.directory is not None:
            self.directory.mkdir(parents=True, exist_ok=True)
            with atomic_file(self.directory / "config.json") as tmp:
                tmp.write_text(json.dumps(to_jsonable(config), indent=1))

    def path(self, name: str) -> Path | None:
        """Where entry ``name`` lives (``None`` when nothing is cached)."""
        return None if self.directory is None else self.directory / name

    def read_json(self, name: str) -> Any | None:
        """The cached JSON entry ``name``, or None when it is absent or damaged."""
        path = self.path(name)
        if path is None or not path.exists():
            return None
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError:  # a damaged cache entry is recomputed, never trusted
            return None

    def write_json(self, name: str, value: Any) -> None:
        """Store ``value`` (numpy values converted) as entry ``name``, atomically."""
        path = self.path(name)
        if path is None:
            return
        with atomic_file(path) as tmp:
            tmp.write_text(json.dumps(to_jsonable(value)))

    def load_or_compute(
        self,
        name: str,
        compute: Callable[[], T],
        load: Callable[[Path], T],
        save: Callable[[T, Path], Any],
    ) -> T:
        """Entry ``name`` read with ``load``, or ``compute()``-d and written with ``save``.

        A file that ``load`` cannot read is deleted and recomputed.
        """
        path = self.path(name)
        if path is not None and path.exists():
            try:
                return load(path)
            except Exception:  # noqa: BLE001 - a damaged cache file is recomputed
                path.unlink(missing_ok=True)
        value = compute()
        if path is not None:
            save(value, path)
        return value
