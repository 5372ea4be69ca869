"""NPZ: one uncompressed-or-compressed numpy archive, for small datasets and tests.

Layout: ``actions``, ``episode_ends``, ``frame_ids``, ``episode_ids`` (stable ids; absent in
older files, then ``arange``), ``obs/<key>``, ``ann/<key>``, and ``meta`` (a 0-d unicode
array holding JSON: dataset metadata, episode metadata, filter keys, ``format_version``). Read
with ``allow_pickle=False``: nothing in the file can run code.

``meta`` also declares every array (``arrays``: name -> shape and dtype); the reader checks the
archive against it, so a missing, extra or reshaped array is refused (files without the
declaration are read as before). Before anything is allocated, each member's ``.npy`` header is
read and its declared size checked against the member's stored size, so a few bytes declaring a
huge array are refused without allocating it.
"""

from __future__ import annotations

import ast
import json
import zipfile
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from demosift.data.atomic import atomic_file
from demosift.data.frames import as_numpy
from demosift.data.metadata import dataset_meta_from_json, dataset_meta_to_json
from demosift.errors import DatasetError, FormatError

if TYPE_CHECKING:
    from demosift.data.demonstrations import Demonstrations

NAME = "npz"
EXTENSIONS = (".npz",)
FORMAT_VERSION = 1
MAX_HEADER_BYTES = 10_000
DEFLATE_MAX_RATIO = 1100
"""Deflate decodes at most ~1032 bytes per stored byte; a member claiming more is corrupt."""
_IDS = ("frame_ids", "episode_ids")


def detect(path: Path) -> bool:
    if not path.is_file() or not zipfile.is_zipfile(path):
        return False
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
    except (zipfile.BadZipFile, OSError, ValueError):
        return False  # the reader (chosen by extension) says what is wrong
    return {"actions.npy", "episode_ends.npy", "meta.npy"} <= names


def save(demos: Demonstrations, path: Path, *, compress: bool = True, **_: Any) -> Path:
    """Write ``demos`` atomically (an existing file is replaced only once the new one is whole;
    ``overwrite`` and other options of the directory format are accepted and not needed).
    """
    arrays: dict[str, np.ndarray] = {
        "actions": np.asarray(demos.actions),
        "episode_ends": np.asarray(demos.episode_ends),
        "frame_ids": np.asarray(demos.frame_ids),
        "episode_ids": np.asarray(demos.episode_ids),
    }
    for k, v in demos.observations.items():
        arrays[f"obs/{k}"] = as_numpy(v)
    for k, v in demos.annotations.items():
        arrays[f"ann/{k}"] = np.asarray(v)
    meta = dataset_meta_to_json(demos, FORMAT_VERSION)
    meta["arrays"] = {
        name: {"shape": list(a.shape), "dtype": a.dtype.str} for name, a in arrays.items()
    }
    arrays["meta"] = np.array(json.dumps(meta))
    writer = np.savez_compressed if compress else np.savez
    with atomic_file(path) as tmp, open(tmp, "wb") as fh:
        writer(fh, **arrays)
    return path


def _check_members(zf: zipfile.ZipFile, path: Path) -> None:
    """Every member's declared array fits its stored bytes (before anything is allocated)."""
    for info in zf.infolist():
        name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
        if info.compress_type == zipfile.ZIP_DEFLATED:
            limit = max(info.compress_size, 1) * DEFLATE_MAX_RATIO + 4096
        else:
            limit = info.compress_size
        if info.file_size > limit:
            raise FormatError(
                f"member {info.filename} claims {info.file_size} bytes from {info.compress_size} "
                "stored; the archive is corrupt",
                path=path,
                key=name,
            )
        with zf.open(info) as fh:
            try:
                version = np.lib.format.read_magic(fh)
                header = fh.read(4 if version != (1, 0) else 2)
                length = int.from_bytes(header, "little")
                if length > MAX_HEADER_BYTES:
                    raise ValueError(f"header of {length} bytes")
                text = fh.read(length).decode("latin1" if version != (3, 0) else "utf8")
                fields = ast.literal_eval(text)
                shape = tuple(int(s) for s in fields["shape"])
                dtype = np.dtype(fields["descr"])
            except (ValueError, SyntaxError, KeyError, TypeError, zlib.error, EOFError) as exc:
                raise FormatError(
                    f"member {info.filename} is not a readable .npy array ({exc})",
                    path=path,
                    key=name,
                ) from None
        if dtype.hasobject:
            raise FormatError(
                f"member {info.filename} holds Python objects; demosift reads only numbers, "
                "bools and strings",
                path=path,
                key=name,
            )
        declared = int(np.prod(shape, dtype=object)) * dtype.itemsize if shape else dtype.itemsize
        if declared > info.file_size:
            raise FormatError(
                f"{name!r} declares shape {shape} ({declared} bytes) but the archive stores "
                f"{info.file_size} bytes for it; the file is corrupt or truncated",
                path=path,
                key=name,
            )


def _check_declared(arrays: dict[str, np.ndarray], declared: Any, path: Path) -> None:
    if declared is None:
        return
    if not isinstance(declared, dict):
        raise FormatError("meta 'arrays' must be an object", path=path, key="arrays")
    actual = {name for name in arrays if name != "meta"}
    for name in sorted(actual ^ set(declared)):
        state = "is missing" if name in declared else "is not declared in meta"
        raise DatasetError(
            f"array {name!r} {state}; the archive was changed after demosift wrote it",
            path=path,
            key=name,
        )
    for name, spec in declared.items():
        a = arrays[name]
        if not isinstance(spec, dict) or (
            spec.get("shape") != list(a.shape) or spec.get("dtype") != a.dtype.str
        ):
            raise DatasetError(
                f"array {name!r} has shape {a.shape} and dtype {a.dtype.str} but meta declares "
                f"{spec!r:.80}",
                path=path,
                key=name,
            )


def load(path: Path, **_: Any) -> Demonstrations:
    from demosift.data.demonstrations import Demonstrations

    try:
        with zipfile.ZipFile(path) as zf:
            _check_members(zf, path)
        with np.load(path, allow_pickle=False) as z:
            files = list(z.files)  # stored order: keys keep their order
            missing = {"actions", "episode_ends", "meta"} - set(files)
            if missing:
                raise FormatError(
                    f"missing arrays {sorted(missing)}; not a demosift NPZ", path=path
                )
            arrays = {name: z[name] for name in files}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, zlib.error) as exc:
        if isinstance(exc, FormatError):
            raise
        raise FormatError(
            f"cannot read NPZ archive ({exc}); the file may be truncated", path=path
        ) from None
    raw = arrays["meta"]
    if raw.shape != () or raw.dtype.kind != "U":
        raise FormatError(
            f"'meta' must be one JSON string, got dtype {raw.dtype} shape {raw.shape}",
            path=path,
            key="meta",
        )
    try:
        meta = json.loads(str(raw))
    except json.JSONDecodeError as exc:
        raise FormatError(f"'meta' is not valid JSON ({exc})", path=path, key="meta") from None
    if not isinstance(meta, dict):
        raise FormatError("'meta' must be a JSON object", path=path, key="meta")
    version = meta.get("format_version")
    if version != FORMAT_VERSION or isinstance(version, bool):
        raise FormatError(
            f"NPZ format_version {version!r} is not supported "
            f"(this demosift reads {FORMAT_VERSION}); upgrade demosift",
            path=path,
        )
    _check_declared(arrays, meta.get("arrays"), path)
    known = {"actions", "episode_ends", "meta", *_IDS}
    unknown = [n for n in arrays if n not in known and not n.startswith(("obs/", "ann/"))]
    if unknown:
        raise FormatError(
            f"unknown arrays {unknown[:5]}; a demosift NPZ holds actions, episode_ends, meta, "
            "ids, obs/<key> and ann/<key>",
            path=path,
            key=unknown[0],
        )
    return Demonstrations(
        actions=arrays["actions"],
        episode_ends=arrays["episode_ends"],
        observations={n[4:]: a for n, a in arrays.items() if n.startswith("obs/")},
        annotations={n[4:]: a for n, a in arrays.items() if n.startswith("ann/")},
        frame_ids=arrays.get("frame_ids"),
        episode_ids=arrays.get("episode_ids"),
        source=path,
        **dataset_meta_from_json(meta, path=path),
    )
