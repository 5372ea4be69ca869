"""NPZ: one uncompressed-or-compressed numpy archive, for small datasets and tests.

Layout: ``actions``, ``episode_ends``, ``frame_ids``, ``episode_ids`` (stable ids; absent in
older files, then ``arange``), ``obs/<key>``, ``ann/<key>``, and ``meta`` (a 0-d unicode
array holding JSON: dataset metadata, episode metadata, filter keys, ``format_version``). Read
with ``allow_pickle=False``: nothing in the file can run code.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from demosift.data.atomic import atomic_file
from demosift.data.frames import as_numpy
from demosift.data.metadata import dataset_meta_from_json, dataset_meta_to_json
from demosift.errors import FormatError

if TYPE_CHECKING:
    from demosift.data.demonstrations import Demonstrations

NAME = "npz"
EXTENSIONS = (".npz",)
FORMAT_VERSION = 1


def detect(path: Path) -> bool:
    if not path.is_file() or not zipfile.is_zipfile(path):
        return False
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
    return {"actions.npy", "episode_ends.npy", "meta.npy"} <= names


def save(demos: Demonstrations, path: Path, *, compress: bool = True) -> Path:
    arrays: dict[str, np.ndarray] = {
        "actions": np.asarray(demos.actions),
        "episode_ends": np.asarray(demos.episode_ends),
        "frame_ids": np.asarray(demos.frame_ids),
        "episode_ids": np.asarray(demos.episode_ids),
        "meta": np.array(json.dumps(dataset_meta_to_json(demos, FORMAT_VERSION))),
    }
    for k, v in demos.observations.items():
        arrays[f"obs/{k}"] = as_numpy(v)
    for k, v in demos.annotations.items():
        arrays[f"ann/{k}"] = np.asarray(v)
    writer = np.savez_compressed if compress else np.savez
    with atomic_file(path) as tmp, open(tmp, "wb") as fh:
        writer(fh, **arrays)
    return path


def load(path: Path, **_: Any) -> Demonstrations:
    from demosift.data.demonstrations import Demonstrations

    try:
        with np.load(path, allow_pickle=False) as z:
            files = list(z.files)  # stored order: keys keep their order
            missing = {"actions", "episode_ends", "meta"} - set(files)
            if missing:
                raise FormatError(
                    f"missing arrays {sorted(missing)}; not a demosift NPZ", path=path
                )
            meta = json.loads(str(z["meta"]))
            arrays = {name: z[name] for name in files}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        if isinstance(exc, FormatError):
            raise
        raise FormatError(
            f"cannot read NPZ archive ({exc}); the file may be truncated", path=path
        ) from None
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise FormatError(
            f"NPZ format_version {version!r} is not supported "
            f"(this demosift reads {FORMAT_VERSION}); upgrade demosift",
            path=path,
        )
    return Demonstrations(
        actions=arrays["actions"],
        episode_ends=arrays["episode_ends"],
        observations={n[4:]: a for n, a in arrays.items() if n.startswith("obs/")},
        annotations={n[4:]: a for n, a in arrays.items() if n.startswith("ann/")},
        frame_ids=arrays.get("frame_ids"),
        episode_ids=arrays.get("episode_ids"),
        source=path,
        **dataset_meta_from_json(meta),
    )
