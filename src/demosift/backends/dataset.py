"""A dataset named by its file, so that workers read it themselves: :class:`DatasetRef`.

Workers on other nodes never receive a dataset through the object store: a task carries a
:class:`DatasetRef` (path, format, fingerprint) and the rows it needs, opens the file (lazily:
images are read row by row, only those rows) and checks the fingerprint, so a file changed
since the driver looked at it fails loudly instead of giving other results.
"""

from __future__ import annotations

import functools
import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from demosift.errors import ConfigError, DatasetError


def content_fingerprint(demos: Any) -> str:
    """A short hash of what a worker reads besides the frames: episode ends, current actions.

    Observation frames are not hashed (images may be gigabytes); their keys, shapes and dtypes
    are. (Unlike :func:`demosift.clean.corrections.dataset_fingerprint`, which hashes the
    *original* actions so that corrections survive a repair, this one changes with any change
    of the actions: a worker must read exactly the data the driver holds.)
    """
    h = hashlib.blake2b(digest_size=12)
    h.update(np.ascontiguousarray(demos.episode_ends, dtype=np.int64).tobytes())
    acts = np.asarray(demos.actions, dtype=np.float32)
    for start in range(0, len(acts), 1 << 20):
        h.update(np.ascontiguousarray(acts[start : start + (1 << 20)]).tobytes())
    for key in sorted(demos.observations):
        arr = demos.observations[key]
        h.update(f"{key}:{tuple(arr.shape)}:{np.dtype(arr.dtype).str}".encode())
    return h.hexdigest()


@functools.lru_cache(maxsize=2)
def _open(path: str, format: str | None, mtime_ns: int) -> Any:
    from demosift.data.io import load

    return load(path, format=format)


@dataclass(frozen=True)
class DatasetRef:
    """Where a worker finds a dataset: its file, plus a fingerprint to check it against.

    Attributes
    ----------
    path
        The dataset's file or directory, as every node sees it (shared storage).
    format
        ``"hdf5"``, ``"lerobot"``, ``"npz"`` or None (detected).
    fingerprint
        :func:`content_fingerprint` of the dataset the driver is working on.
    """

    path: str
    format: str | None
    fingerprint: str

    @classmethod
    def of(cls, demos: Any, format: str | None = None) -> DatasetRef:
        """A reference to the file ``demos`` was loaded from, checked to hold the same data.

        Raises :class:`ConfigError` when ``demos`` has no file or differs from it (a dataset
        derived in memory: episodes selected, actions changed); save it and load the saved
        file first.
        """
        if not demos.source:
            raise ConfigError(
                "a distributed backend reads the dataset from its file on shared storage, and "
                "this dataset was built in memory; save it (demos.save(path)), load it back, "
                "and pass the loaded dataset (or use backend='local')"
            )
        ref = cls(str(Path(demos.source).resolve()), format, content_fingerprint(demos))
        on_disk = ref.load(check=False)
        if content_fingerprint(on_disk) != ref.fingerprint:
            raise ConfigError(
                f"this dataset differs from its file {demos.source} ({demos.n_frames} frames in "
                f"memory, {on_disk.n_frames} in the file, or changed actions): it was derived "
                "in memory; save it to a new file and load that before using a distributed "
                "backend",
            )
        return ref

    def load(self, *, check: bool = True) -> Any:
        """Open the dataset (lazily; cached per worker process while the file is unchanged)."""
        try:
            mtime = os.stat(self.path).st_mtime_ns
        except OSError as exc:
            raise DatasetError(
                f"worker cannot read the dataset: {exc}; every node must see the same path "
                "(shared storage)",
                path=self.path,
            ) from None
        demos = _open(self.path, self.format, mtime)
        if check and content_fingerprint(demos) != self.fingerprint:
            raise DatasetError(
                "the dataset file changed since the run started (fingerprint differs)",
                path=self.path,
            )
        return demos
