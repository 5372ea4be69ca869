"""robomimic-style HDF5: demosift's native format.

Layout (one group per episode, the layout robomimic and many robot-learning codebases read)::

    data/                       attrs: format_version (int), total (frames), demosift_meta (JSON)
      demo_0/                   attrs: num_samples (int), meta (JSON: operator, index, ...),
                                       episode_id (int64, the stable episode id)
        actions                 T x d float32
        frame_ids               T int64, the stable frame ids
        obs/<key>               T x ... (``state``, ``image`` T x H x W x 3 uint8, ...)
        annotations/<key>       T x ... (``mistake``, ``original_actions``, ``cv_error``, ...)
      demo_1/ ...
    mask/<name>                 robomimic filter key: demo names (bytes), an episode subset

``demosift_meta`` holds the dataset fields (``control_hz``, action bounds and names,
``provenance``, ``attrs``) as JSON, encoded by :mod:`demosift.data.metadata`.

Reading
-------
Episode groups are ordered numerically (``demo_2`` before ``demo_10``). Every episode is
checked on its own before the flat arrays are built, so an error names the episode as stored
(``demo_7``). With ``lazy=True`` (the default) frame-like observations (two or more dimensions
per frame, e.g. images) stay on disk behind a :class:`~demosift.data.frames.ConcatFrames`; the
file stays open read-only for as long as any dataset derived from it is alive (close it early
with :func:`close`). Actions, low-dimensional observations and annotations are read into memory.
Loading adds ``name`` (the stored group name) to each episode's metadata.

Checksums: demosift stores a CRC-32 of every array it writes (attribute ``demosift_crc32`` of
the dataset, over the array's bytes as read back) and of the metadata of the file and of each
episode (``demosift_crc32`` of ``data`` and of each episode group, over the JSON text, the group
name and the ids). HDF5 as h5py writes it checksums nothing, so a flipped bit would otherwise
read back as different data; with them a corrupt file is refused. Array checksums are verified
whenever a whole array is read (every eager read, a lazy episode read in full, ``info
--check``); rows read one batch at a time are not verified. Files without them (robomimic's,
older demosift's) are read as before.

Stable ids (``episode_id`` attribute, ``frame_ids`` array) are read when every episode has
them and assigned ``arange`` when none has (files of other tools, older demosift files).

Files written by robomimic itself (no ``format_version``) are read too: ``env_args`` goes to
``attrs["env_args"]``, and other per-episode arrays (``rewards``, ``dones``, ``states``,
``next_obs/<key>``) become annotations of the same name.

Writing
-------
Frame-like arrays are stored chunked (a few frames per chunk, about ``chunk_bytes`` each) and
compressed (``lzf`` by default; ``compression="gzip"`` for files any HDF5 tool reads without a
plugin, at about a third of the write speed and a fifth of the read speed on camera-like images:
see ``benchmarks/bench_io.py``); other arrays
are stored contiguous and uncompressed. A lazy source is written episode by episode in blocks,
never all at once. Saving is atomic (a temporary file beside the target, renamed into place);
saving onto the very file a lazy dataset is reading from is safe on POSIX systems: the reader
keeps the old file's contents until it is closed.

Episode groups keep their stored names when those still sort into the dataset's order (so a
subset keeps ``demo_0, demo_3, demo_7``); otherwise they are renumbered ``demo_0 ..``.
"""

from __future__ import annotations

import json
import re
import shutil
import warnings
import zlib
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from demosift.data.atomic import atomic_file
from demosift.data.frames import ConcatFrames
from demosift.data.metadata import dataset_meta_from_json, dataset_meta_to_json, to_jsonable
from demosift.data.validation import DatasetWarning, check_episode_arrays
from demosift.errors import DatasetError, FormatError

if TYPE_CHECKING:
    import h5py

    from demosift.data.demonstrations import Demonstrations

NAME = "hdf5"
EXTENSIONS = (".h5", ".hdf5")
FORMAT_VERSION = 1
"""Version of the layout above; files with a higher ``format_version`` are refused."""

DEFAULT_COMPRESSION = "lzf"
"""lzf: measured 3x faster to write and up to 7x faster to read than gzip-4 (bench_io.py), for
5% more bytes on camera-like images; h5py always ships it, other HDF5 readers need the plugin."""
DEFAULT_COMPRESSION_OPTS = 4
DEFAULT_CHUNK_BYTES = 512 * 1024
WRITE_BLOCK_BYTES = 64 * 1024 * 1024
"""At most this many bytes of one frame-like array are held in memory while writing."""

_DEMO_NAME = re.compile(r"^demo_(\d+)$")
CRC_ATTR = "demosift_crc32"
_EPISODE_ATTRS = ("num_samples", "meta", "episode_id", CRC_ATTR)
_RESERVED_DEMO_ITEMS = {"actions", "obs", "annotations", "frame_ids"}


# ---------------------------------------------------------------------------- helpers
def natural_key(name: str) -> tuple:
    """Sort key that orders embedded numbers numerically (``demo_2`` before ``demo_10``)."""
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name))


def is_frame_like(shape: Sequence[int]) -> bool:
    """True for arrays with two or more dimensions per frame (images, depth maps, ...)."""
    return len(shape) >= 3


class DatasetPool:
    """The open file behind a lazy dataset, and a few of its datasets kept open.

    HDF5 gives every open dataset its own chunk cache (8 MiB by default in HDF5 2.0), so
    keeping one open per episode would grow memory with the number of episodes read. The pool
    keeps at most ``size`` datasets open (least recently used first out), which bounds the
    caches while frame-by-frame reads within an episode still hit the cache.
    """

    def __init__(self, file: h5py.File, size: int = 4) -> None:
        self.file = file
        self.size = size
        self.file_size = int(file.id.get_filesize())
        self._open: OrderedDict[str, h5py.Dataset] = OrderedDict()

    def get(self, name: str) -> h5py.Dataset:
        ds = self._open.pop(name, None)
        if ds is None:
            ds = self.file[name]
            while len(self._open) >= self.size:
                self._open.popitem(last=False)
        self._open[name] = ds
        return ds

    @property
    def valid(self) -> bool:
        return bool(self.file.id.valid)

    def close(self) -> None:
        self._open.clear()
        if self.valid:
            self.file.close()


class H5Frames:
    """One episode's rows of an HDF5 dataset, read on demand for :class:`ConcatFrames`.

    Read errors from HDF5 (a corrupt or truncated chunk) become a :class:`FormatError` naming
    the file, the episode and the key.
    """

    def __init__(
        self,
        pool: DatasetPool,
        name: str,
        dataset: h5py.Dataset,
        path: Path,
        episode: str,
        key: str,
    ) -> None:
        self.pool = pool
        self.name = name
        self.path = path
        self.episode = episode
        self.key = key
        self.shape = tuple(dataset.shape)
        self.dtype = dataset.dtype
        crc = dataset.attrs.get(CRC_ATTR)
        self.crc = None if crc is None else int(crc)

    def __len__(self) -> int:
        return self.shape[0]

    def _read_rows(self, dataset: h5py.Dataset, rows: np.ndarray) -> np.ndarray:
        # h5py's point selection is slow (one hyperslab per row); read covering slices instead:
        # the whole span when it is dense, else one slice per run of consecutive rows.
        if rows.size == 0:
            return dataset[0:0]
        lo, hi = int(rows[0]), int(rows[-1]) + 1
        if hi - lo <= 2 * rows.size:
            return dataset[lo:hi][rows - lo]
        breaks = np.flatnonzero(np.diff(rows) != 1) + 1
        runs = np.split(rows, breaks)
        return np.concatenate([dataset[int(r[0]) : int(r[-1]) + 1] for r in runs])

    def __getitem__(self, index: Any) -> np.ndarray:
        if not self.pool.valid:
            raise FormatError(
                "the file behind this lazily read dataset was closed; load it again",
                path=self.path,
                episode=self.episode,
                key=self.key,
            )
        try:
            dataset = self.pool.get(self.name)
            if isinstance(index, (list, np.ndarray)) and np.asarray(index).dtype != bool:
                rows = np.asarray(index, dtype=np.int64)
                if rows.ndim == 1 and (rows.size < 2 or np.all(np.diff(rows) > 0)):
                    return self._read_rows(dataset, rows)
            values = dataset[index]
        except (OSError, RuntimeError, KeyError) as exc:
            raise FormatError(
                f"cannot read frames ({exc}); the file may be corrupt or truncated",
                path=self.path,
                episode=self.episode,
                key=self.key,
            ) from None
        if (
            self.crc is not None
            and isinstance(index, slice)
            and range(*index.indices(len(self))) == range(len(self))
            and array_crc(values) != self.crc
        ):
            raise FormatError(
                "frames do not match the checksum demosift stored with them: the file is "
                f"corrupt, or was edited by another tool (if the edit was meant, delete that "
                f"array's {CRC_ATTR} attribute)",
                path=self.path,
                episode=self.episode,
                key=self.key,
            )
        return values


def array_crc(values: np.ndarray, crc: int = 0) -> int:
    """CRC-32 of an array's bytes in C order (continuing ``crc``); byte and object strings by
    their text (h5py reads fixed-length bytes back as ``str`` objects).
    """
    values = np.ascontiguousarray(values)
    if values.dtype.kind in "OS":
        text = "\0".join(_attr_str(v) for v in values.reshape(-1).tolist())
        return zlib.crc32(text.encode("utf-8", "surrogatepass"), crc)
    return zlib.crc32(values.view(np.uint8).reshape(-1) if values.size else b"", crc)


def meta_crc(*parts: Any) -> int:
    """CRC-32 of metadata: the parts' text joined by NUL."""
    return zlib.crc32("\0".join(str(p) for p in parts).encode("utf-8", "surrogatepass"))


def _verify(dataset: h5py.Dataset, values: np.ndarray, path: Path, episode: Any, key: str) -> None:
    stored = dataset.attrs.get(CRC_ATTR)
    if stored is not None and int(stored) != array_crc(values):
        raise FormatError(
            f"{key!r} does not match the checksum demosift stored with it: the file is corrupt, "
            f"or was edited by another tool (if the edit was meant, delete that array's "
            f"{CRC_ATTR} attribute)",
            path=path,
            episode=episode,
            key=key,
        )


def _require_h5py() -> Any:
    import h5py

    return h5py


def detect(path: Path) -> bool:
    """True if ``path`` is an HDF5 file (robomimic-style or not; :func:`load` says which)."""
    if not path.is_file():
        return False
    h5py = _require_h5py()
    try:
        return bool(h5py.is_hdf5(path))
    except OSError:
        return False


def _open(path: Path) -> h5py.File:
    h5py = _require_h5py()
    if not path.exists():
        raise FormatError("no such file", path=path)
    if path.is_dir():
        raise FormatError("is a directory, not an HDF5 file", path=path)
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        reason = str(exc).split("(")[-1].rstrip(")") if "(" in str(exc) else str(exc)
        raise FormatError(
            f"not a readable HDF5 file ({reason}); the file may be truncated, corrupt or of "
            "another kind",
            path=path,
        ) from None


def _attr_str(value: Any) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


CONTROL_RATE_ATTRS = ("control_hz", "control_freq", "fps", "frequency")
"""Attributes of ``data`` that other tools use for the control rate in Hz."""


def control_rate(attrs: Any, env_args: Any) -> float | None:
    """The control rate a file states: a ``data`` attribute, else robosuite's ``control_freq``.

    robomimic keeps the environment's constructor arguments as JSON in ``data.attrs
    ["env_args"]``; for robosuite environments ``env_kwargs["control_freq"]`` is the rate.
    """
    for name in CONTROL_RATE_ATTRS:
        if name in attrs:
            try:
                value = float(np.asarray(attrs[name]).reshape(-1)[0])
            except (TypeError, ValueError, IndexError):
                continue
            if np.isfinite(value) and value > 0:
                return value
    if isinstance(env_args, Mapping):
        kwargs = env_args.get("env_kwargs")
        value = kwargs.get("control_freq") if isinstance(kwargs, Mapping) else None
        if isinstance(value, (int, float)) and value > 0:
            return float(value)
    return None


def _json_attr(attrs: Any, name: str, path: Path, where: str) -> Any:
    if name not in attrs:
        return None
    try:
        return json.loads(_attr_str(attrs[name]))
    except (json.JSONDecodeError, TypeError) as exc:
        raise FormatError(
            f"attribute {name!r} of {where} is not valid JSON ({exc})", path=path
        ) from None


MAX_COMPRESSION_RATIO = {None: 1.0, "lzf": 100.0, "gzip": 1100.0}
"""Most bytes one stored byte can decode to (measured on all-zero chunks: lzf 88, gzip 1002);
a dataset declaring more than this is refused before anything is allocated."""
UNKNOWN_FILTER_RATIO = 1100.0


def check_storage(
    ds: h5py.Dataset, path: Path, episode: str | None, key: str, file_size: int | None = None
) -> None:
    """Refuse a dataset whose declared size its stored bytes cannot hold, before reading it.

    A 10 KB file can declare an 8 GB array (chunks never written read as fill values); reading
    it would allocate the declared size. Every chunk must be written, and the declared bytes
    must not exceed the stored bytes times the filter's largest possible expansion. Uses
    HDF5's low-level calls only (this runs for every array of every episode).
    """
    h5py = _require_h5py()
    dsid = ds.id
    shape = dsid.shape
    dtype = dsid.dtype
    declared = int(np.prod(shape, dtype=object)) * dtype.itemsize if shape else 0
    if declared == 0 or dtype.kind == "O" or h5py.check_string_dtype(dtype) is not None:
        return
    where = {"path": path, "episode": episode, "key": key}
    stored = int(dsid.get_storage_size())
    dcpl = dsid.get_create_plist()
    ratio = 1.0
    if dcpl.get_layout() == h5py.h5d.CHUNKED:
        expected = 1
        for size, chunk in zip(shape, dcpl.get_chunk()):
            expected *= -(-size // chunk)
        written = int(dsid.get_num_chunks())
        if written < expected:
            raise FormatError(
                f"{key!r} declares shape {shape} but only {written} of its {expected} chunks were "
                "ever written; the file is truncated or was not finished",
                **where,
            )
        for i in range(dcpl.get_nfilters()):
            name = _attr_str(dcpl.get_filter(i)[3])
            ratio *= {
                "lzf": MAX_COMPRESSION_RATIO["lzf"],
                "deflate": MAX_COMPRESSION_RATIO["gzip"],
                "shuffle": 1.0,
                "fletcher32": 1.0,
            }.get(name, UNKNOWN_FILTER_RATIO)
    elif stored < declared:
        raise FormatError(
            f"{key!r} declares shape {shape} ({declared} bytes) but stores {stored} bytes; the "
            "file is truncated or corrupt",
            **where,
        )
    if file_size is None:
        file_size = path.stat().st_size
    if stored > file_size or declared > max(stored, 1) * ratio + 4096:
        raise FormatError(
            f"{key!r} declares shape {shape} ({declared} bytes), more than its {stored} stored "
            f"bytes can hold (file of {file_size} bytes); the file is corrupt",
            **where,
        )


def _member(group: h5py.Group, name: str, path: Path, episode: str | None, key: str) -> Any:
    """``group[name]`` without following external or dangling links (one error line each)."""
    h5py = _require_h5py()
    try:
        kind = group.id.links.get_info(name.encode()).type
    except (KeyError, ValueError, RuntimeError):
        kind = None
    if kind == h5py.h5l.TYPE_EXTERNAL:
        link = group.get(name, getlink=True)
        raise FormatError(
            f"{key!r} is a link to another file ({link.filename}); demosift reads only data "
            "stored in the file itself (copy it in with h5py or h5copy)",
            path=path,
            episode=episode,
            key=key,
        )
    try:
        return group[name]
    except KeyError:
        link = group.get(name, getlink=True)
        raise FormatError(
            f"{key!r} is a link to {getattr(link, 'path', '?')!r}, which does not exist",
            path=path,
            episode=episode,
            key=key,
        ) from None


def _read_array(
    dataset: h5py.Dataset, path: Path, episode: str, key: str, file_size: int | None = None
) -> np.ndarray:
    check_storage(dataset, path, episode, key, file_size)
    try:
        if dataset.dtype.kind in "OS" and h5py_string(dataset):
            stored = dataset.attrs.get("numpy_dtype")
            values = dataset.asstr()[()]
            values = np.asarray(values, dtype=_attr_str(stored) if stored is not None else None)
        else:
            values = dataset[()]
    except (OSError, RuntimeError, ValueError, TypeError, UnicodeDecodeError) as exc:
        raise FormatError(
            f"cannot read {key!r} ({exc}); the file may be corrupt or truncated",
            path=path,
            episode=episode,
            key=key,
        ) from None
    _verify(dataset, values, path, episode, key)
    return values


def h5py_string(dataset: h5py.Dataset) -> bool:
    h5py = _require_h5py()
    return h5py.check_string_dtype(dataset.dtype) is not None


def _walk_arrays(
    group: h5py.Group, prefix: str = "", *, path: Path, episode: str
) -> dict[str, h5py.Dataset]:
    h5py = _require_h5py()
    out: dict[str, h5py.Dataset] = {}
    for name in group:  # creation order where tracked (demosift writes it), else alphabetical
        item = _member(group, name, path, episode, prefix + name)
        if isinstance(item, h5py.Dataset):
            out[prefix + name] = item
        elif isinstance(item, h5py.Group):
            out.update(_walk_arrays(item, prefix + name + "/", path=path, episode=episode))
    return out


# ---------------------------------------------------------------------------- reading
def load(
    path: Path, *, lazy: bool = True, filter_key: str | None = None, **_: Any
) -> Demonstrations:
    """Read a robomimic-style HDF5 dataset.

    Parameters
    ----------
    path
        The ``.h5`` / ``.hdf5`` file.
    lazy
        Keep frame-like observations (images) on disk, read on demand (default). ``False``
        reads everything into memory and closes the file.
    filter_key
        Read only the episodes of this robomimic filter key (``mask/<name>``).

    Raises
    ------
    FormatError
        The file is not HDF5, is truncated or corrupt, has no ``data`` group, or has an
        unsupported ``format_version``.
    DatasetError
        An episode is inconsistent (missing ``actions``, ragged keys, empty, ...); the message
        names the episode as stored.
    """
    path = Path(path)
    f = _open(path)
    try:
        return _load_open(f, path, lazy=lazy, filter_key=filter_key)
    except (OSError, RuntimeError, KeyError, TypeError) as exc:  # h5py on a corrupt structure
        f.close()
        raise FormatError(
            f"cannot read the HDF5 structure ({type(exc).__name__}: {exc}); the file may be "
            "corrupt or truncated",
            path=path,
        ) from None
    except BaseException:
        f.close()
        raise


def _load_open(f: h5py.File, path: Path, *, lazy: bool, filter_key: str | None) -> Demonstrations:
    from demosift.data.demonstrations import Demonstrations

    h5py = _require_h5py()
    keep_open = False
    try:
        if "data" not in f or not isinstance(f["data"], h5py.Group):
            hint = ""
            if "report" in f:
                hint = (
                    " (it looks like a demosift scores file; pass it to the command reading scores)"
                )
            raise FormatError(
                f"no 'data' group: not a robomimic-style dataset{hint}; top-level groups: "
                f"{sorted(f)}",
                path=path,
            )
        data = f["data"]
        version = data.attrs.get("format_version")
        if version is not None:
            stored = np.asarray(version)
            if stored.shape != () or stored.dtype.kind not in "iu":
                raise FormatError(
                    f"format_version {version!r} is not an integer", path=path, key="format_version"
                )
            version = int(stored)
            if version > FORMAT_VERSION or version < 1:
                raise FormatError(
                    f"format_version {version} is not supported (this demosift reads versions "
                    f"1..{FORMAT_VERSION}); upgrade demosift or re-export the file",
                    path=path,
                )
        _verify_meta(
            data.attrs,
            path,
            None,
            "data",
            lambda a: (
                a.get("format_version"),
                a.get("total"),
                a.get("demosift_meta"),
                a.get("env_args", ""),
            ),
        )
        meta_json = _json_attr(data.attrs, "demosift_meta", path, "group 'data'")
        if meta_json is None and "demosift_meta" not in data.attrs:
            meta_json = {}
        fields = dataset_meta_from_json(meta_json, path=path)
        fields.pop("episode_meta", None)
        fields.pop("filter_keys", None)
        if version is None:  # written by robomimic or another tool
            env_args = _json_attr(data.attrs, "env_args", path, "group 'data'")
            if env_args is not None:
                fields["attrs"] = {**fields["attrs"], "env_args": env_args}
        if fields.get("control_hz") is None:
            fields["control_hz"] = control_rate(data.attrs, fields["attrs"].get("env_args"))

        names = sorted(data.keys(), key=natural_key)
        _check_total(data, names, path)
        masks = _read_masks(f, path, names)
        if filter_key is not None:
            if filter_key not in masks:
                from demosift.errors import did_you_mean

                raise DatasetError(
                    f"no filter key {filter_key!r}; this file has {sorted(masks) or 'none'}."
                    + did_you_mean(filter_key, masks),
                    path=path,
                )
            wanted = set(masks[filter_key])
            selected = [n for n in names if n in wanted]
        else:
            selected = names
        if not selected:
            raise DatasetError(
                "the file has no episodes (no groups under 'data'); record at least one",
                path=path,
            )
        pool = DatasetPool(f)  # frame-like arrays are read through it, now or later
        ours = version is not None
        episodes = [_read_episode(data, name, path, pool, ours=ours) for name in selected]
        _check_across_episodes(episodes, path)

        positions = {name: i for i, name in enumerate(selected)}
        filter_keys = {
            k: np.array([positions[n] for n in v if n in positions], dtype=np.int64)
            for k, v in masks.items()
        }
        lengths = np.array([len(ep["actions"]) for ep in episodes], dtype=np.int64)
        observations: dict[str, Any] = {}
        for key in episodes[0]["obs"]:
            parts = [ep["obs"][key] for ep in episodes]
            if any(isinstance(p, H5Frames) for p in parts) and lazy:
                observations[key] = ConcatFrames(parts)
                keep_open = True
            elif any(isinstance(p, H5Frames) for p in parts):  # eager: one copy, filled in place
                out = np.empty((int(lengths.sum()), *parts[0].shape[1:]), dtype=parts[0].dtype)
                for part, start, stop in zip(
                    parts, np.cumsum(lengths) - lengths, np.cumsum(lengths)
                ):
                    out[start:stop] = part[:]
                observations[key] = out
            else:
                observations[key] = np.concatenate(parts)
        annotations = {
            key: np.concatenate([ep["annotations"][key] for ep in episodes])
            for key in episodes[0]["annotations"]
        }
        demos = Demonstrations(
            actions=np.concatenate([ep["actions"] for ep in episodes]).astype(
                np.float32, copy=False
            ),
            episode_ends=np.cumsum(lengths),
            observations=observations,
            annotations=annotations,
            episode_meta=[ep["meta"] for ep in episodes],
            filter_keys=filter_keys,
            source=path,
            frame_ids=_stored_ids(episodes, "frame_ids", path),
            episode_ids=_stored_ids(episodes, "episode_id", path),
            **fields,
        )
        return demos
    finally:
        if not keep_open:
            f.close()


def episode_problems(path: str | Path) -> list[str]:
    """Every episode's problems, each episode checked on its own (for ``info --check``).

    :func:`load` stops at the first problem; this reads each episode group independently and
    returns one message per failing episode (plus the file-level ones), so a user sees them all.
    """
    h5py = _require_h5py()
    path = Path(path)
    problems: list[str] = []
    try:
        f = _open(path)
    except DatasetError as exc:
        return [str(exc)]
    with f:
        try:
            data = f.get("data")
            if not isinstance(data, h5py.Group):
                return [
                    str(FormatError("no 'data' group: not a robomimic-style dataset", path=path))
                ]
            names = sorted(data.keys(), key=natural_key)
        except (OSError, RuntimeError, KeyError, TypeError) as exc:
            return [str(FormatError(f"cannot read the HDF5 structure ({exc})", path=path))]
        pool = DatasetPool(f)
        episodes = []
        checks: list[Callable[[], Any]] = [
            lambda: _check_total(data, names, path),
            lambda: _read_masks(f, path, names),
        ]
        for name in names:
            ours = "format_version" in data.attrs
            checks.append(
                lambda name=name, ours=ours: episodes.append(
                    _read_episode(data, name, path, pool, ours=ours)
                )
            )
        for check in checks:
            try:
                check()
            except DatasetError as exc:
                problems.append(str(exc))
            except (OSError, RuntimeError, KeyError, TypeError) as exc:
                problems.append(
                    str(FormatError(f"cannot read the HDF5 structure ({exc})", path=path))
                )
        if episodes:
            try:
                _check_across_episodes(episodes, path)
            except DatasetError as exc:
                problems.append(str(exc))
    return problems


def _check_total(data: h5py.Group, names: list[str], path: Path) -> None:
    """``data.attrs["total"]`` (robomimic and demosift write it) equals the episodes' frames."""
    h5py = _require_h5py()
    if "total" not in data.attrs:
        return
    stored = np.asarray(data.attrs["total"])
    if stored.shape != () or stored.dtype.kind not in "iu":
        raise FormatError(
            f"attribute total is {data.attrs['total']!r}; expected an integer frame count",
            path=path,
            key="total",
        )
    frames = 0
    for name in names:  # low-level opens: this visits every episode before any is read
        try:
            actions = h5py.h5o.open(data.id, f"{name}/actions".encode())
        except (KeyError, ValueError, RuntimeError):
            continue  # the episode's own check names what is missing
        if isinstance(actions, h5py.h5d.DatasetID) and actions.shape:
            frames += int(actions.shape[0])
    if frames != int(stored):
        raise DatasetError(
            f"attribute total says {int(stored)} frames but the {len(names)} episodes hold "
            f"{frames}; an episode is missing, extra or cut short",
            path=path,
            key="total",
        )


def _read_masks(f: h5py.File, path: Path, names: list[str]) -> dict[str, list[str]]:
    h5py = _require_h5py()
    if "mask" not in f:
        return {}
    if not isinstance(f["mask"], h5py.Group):
        raise FormatError("'mask' must be a group of filter keys", path=path, key="mask")
    known = set(names)
    masks: dict[str, list[str]] = {}
    for key in sorted(f["mask"], key=natural_key):
        item = _member(f["mask"], key, path, None, f"mask/{key}")
        if not isinstance(item, h5py.Dataset) or item.dtype.kind not in "SUO" or item.ndim != 1:
            raise FormatError(
                "a filter key must be a 1-D array of episode names (bytes), e.g. [b'demo_0']",
                path=path,
                key=f"mask/{key}",
            )
        values = [_attr_str(v) for v in _read_array(item, path, None, f"mask/{key}").reshape(-1)]
        unknown = [v for v in values if v not in known]
        if unknown:
            raise FormatError(
                f"filter key mask/{key} names episodes that are not in 'data': {unknown[:5]}",
                path=path,
                key=f"mask/{key}",
            )
        masks[key] = values
    return masks


def _verify_meta(
    attrs: Any, path: Path, episode: str | None, where: str, parts: Callable[[Any], tuple]
) -> None:
    """Check a group's metadata against the checksum demosift stored with it (if any)."""
    if CRC_ATTR not in attrs:
        return
    stored = np.asarray(attrs[CRC_ATTR])
    values = tuple(_attr_str(v) if isinstance(v, bytes) else v for v in parts(attrs))
    plain = tuple(v.item() if isinstance(v, np.generic) else v for v in values)
    if stored.shape != () or stored.dtype.kind not in "iu" or int(stored) != meta_crc(*plain):
        raise FormatError(
            f"the metadata of {where} does not match the checksum demosift stored with it: the "
            f"file is corrupt, or was edited by another tool (if the edit was meant, delete the "
            f"{CRC_ATTR} attribute of {where})",
            path=path,
            episode=episode,
            key=CRC_ATTR,
        )


def _read_episode(
    data: h5py.Group, name: str, path: Path, pool: DatasetPool, *, ours: bool = False
) -> dict[str, Any]:
    """One episode group; ``ours``: written by demosift (its attributes are all known)."""
    h5py = _require_h5py()
    group = data[name]
    if not isinstance(group, h5py.Group):
        raise FormatError(
            f"data/{name} is a dataset, expected an episode group with 'actions' and 'obs'",
            path=path,
            episode=name,
        )
    members = list(group)  # one listing; every lookup below reuses it
    if "actions" not in members:
        raise DatasetError(
            f"episode has no 'actions' array (it has {sorted(members)}); every episode needs "
            "data/<demo>/actions, T x d",
            path=path,
            episode=name,
            key="actions",
        )
    actions_item = _member(group, "actions", path, name, "actions")
    if not isinstance(actions_item, h5py.Dataset):
        raise FormatError(
            "'actions' is a group; it must be a T x d array", path=path, episode=name, key="actions"
        )
    actions = _read_array(actions_item, path, name, "actions", pool.file_size)
    obs: dict[str, Any] = {}
    for kind in ("obs", "annotations"):
        if kind in members and not isinstance(_member(group, kind, path, name, kind), h5py.Group):
            raise FormatError(
                f"{kind!r} must be a group of arrays", path=path, episode=name, key=kind
            )
    if "obs" in members:
        for key, ds in _walk_arrays(group["obs"], path=path, episode=name).items():
            if is_frame_like(ds.shape):
                check_storage(ds, path, name, f"obs/{key}", pool.file_size)
                obs[key] = H5Frames(pool, ds.name, ds, path, name, key)
            else:
                obs[key] = _read_array(ds, path, name, f"obs/{key}", pool.file_size)
    annotations: dict[str, np.ndarray] = {}
    if "annotations" in members:
        for key, ds in _walk_arrays(group["annotations"], path=path, episode=name).items():
            annotations[key] = _read_array(ds, path, name, f"annotations/{key}", pool.file_size)
    for item_name in sorted(members, key=natural_key):  # robomimic: rewards, dones, next_obs
        if item_name in _RESERVED_DEMO_ITEMS:
            continue
        item = _member(group, item_name, path, name, item_name)
        found = (
            {item_name: item}
            if isinstance(item, h5py.Dataset)
            else _walk_arrays(item, item_name + "/", path=path, episode=name)
        )
        for key, ds in found.items():
            annotations.setdefault(key, _read_array(ds, path, name, key, pool.file_size))
    attrs = dict(group.attrs.items())
    _verify_meta(
        attrs,
        path,
        name,
        f"data/{name}",
        lambda a: (name, a.get("num_samples"), a.get("episode_id"), a.get("meta")),
    )
    meta = _json_attr(attrs, "meta", path, f"data/{name}")
    if meta is None:
        meta = {}
    if not isinstance(meta, dict):
        raise FormatError(
            f"attribute meta is {_attr_str(attrs['meta'])[:40]!r}; expected a JSON object",
            path=path,
            episode=name,
            key="meta",
        )
    for attr, value in attrs.items():  # another tool's attributes become episode metadata
        if attr not in _EPISODE_ATTRS and not ours:
            meta.setdefault(attr, to_jsonable(value))
    meta["name"] = name
    check_episode_arrays(actions, obs, annotations, path=path, episode=name)
    frame_ids, episode_id = _read_ids(
        group, members, attrs, len(actions), path, name, pool.file_size
    )
    if "num_samples" in attrs:
        stored = np.asarray(attrs["num_samples"])
        if stored.shape != () or stored.dtype.kind not in "iu":
            raise FormatError(
                f"attribute num_samples is {attrs['num_samples']!r}; expected an integer",
                path=path,
                episode=name,
                key="num_samples",
            )
    if "num_samples" in attrs and int(attrs["num_samples"]) != len(actions):
        warnings.warn(
            f"file {path}: episode {name}: attribute num_samples = "
            f"{int(attrs['num_samples'])} but actions have {len(actions)} rows; "
            "using the arrays",
            DatasetWarning,
            stacklevel=4,
        )
    return {
        "actions": actions,
        "obs": obs,
        "annotations": annotations,
        "meta": meta,
        "frame_ids": frame_ids,
        "episode_id": episode_id,
    }


def _read_ids(
    group: h5py.Group,
    members: list[str],
    attrs: dict[str, Any],
    length: int,
    path: Path,
    name: str,
    file_size: int | None = None,
) -> tuple[np.ndarray | None, int | None]:
    """The episode's stored ``frame_ids`` and ``episode_id``, or None where absent."""
    h5py = _require_h5py()
    frame_ids = None
    if "frame_ids" in members:
        item = _member(group, "frame_ids", path, name, "frame_ids")
        if not isinstance(item, h5py.Dataset) or item.dtype.kind not in "iu":
            raise FormatError(
                "frame_ids must be an integer array, one id per frame",
                path=path,
                episode=name,
                key="frame_ids",
            )
        if item.shape != (length,):
            raise DatasetError(
                f"frame_ids has shape {item.shape} but the episode has {length} frames",
                path=path,
                episode=name,
                key="frame_ids",
            )
        frame_ids = _read_array(item, path, name, "frame_ids", file_size).astype(np.int64)
    episode_id = None
    if "episode_id" in attrs:
        value = np.asarray(attrs["episode_id"])
        if value.shape != () or value.dtype.kind not in "iu":
            raise FormatError(
                f"attribute episode_id is {attrs['episode_id']!r}; expected one integer",
                path=path,
                episode=name,
                key="episode_id",
            )
        episode_id = int(value)
    return frame_ids, episode_id


def _stored_ids(episodes: list[dict[str, Any]], kind: str, path: Path) -> np.ndarray | None:
    """Every episode's stored ids joined, None when no episode has them; a mix is an error."""
    have = [ep[kind] is not None for ep in episodes]
    if not any(have):
        return None
    if not all(have):
        bad = episodes[have.index(False)]["meta"]["name"]
        raise FormatError(
            f"some episodes store {kind} and this one does not; the file is inconsistent",
            path=path,
            episode=bad,
            key=kind,
        )
    if kind == "episode_id":
        return np.array([ep[kind] for ep in episodes], dtype=np.int64)
    return np.concatenate([ep[kind] for ep in episodes])


def _check_across_episodes(episodes: list[dict[str, Any]], path: Path) -> None:
    first = episodes[0]
    first_name = first["meta"]["name"]
    for ep in episodes[1:]:
        name = ep["meta"]["name"]
        if ep["actions"].dtype != first["actions"].dtype:
            raise DatasetError(
                f"actions have dtype {ep['actions'].dtype} but {first_name}'s have "
                f"{first['actions'].dtype}; every episode needs the same dtype",
                path=path,
                episode=name,
                key="actions",
            )
        if ep["actions"].shape[1] != first["actions"].shape[1]:
            raise DatasetError(
                f"actions have {ep['actions'].shape[1]} dimensions but {first_name}'s have "
                f"{first['actions'].shape[1]}; every episode needs the same action dimension",
                path=path,
                episode=name,
                key="actions",
            )
        for kind in ("obs", "annotations"):
            if set(ep[kind]) != set(first[kind]):
                missing = sorted(set(first[kind]) - set(ep[kind]))
                extra = sorted(set(ep[kind]) - set(first[kind]))
                raise DatasetError(
                    f"{kind} keys differ from {first_name}'s (missing {missing}, extra {extra}); "
                    "every episode needs the same keys",
                    path=path,
                    episode=name,
                )
            for key, arr in ep[kind].items():
                ref = first[kind][key]
                if tuple(arr.shape[1:]) != tuple(ref.shape[1:]) or arr.dtype != ref.dtype:
                    raise DatasetError(
                        f"{kind}/{key} has per-frame shape {tuple(arr.shape[1:])} and dtype "
                        f"{arr.dtype}, but {first_name}'s has {tuple(ref.shape[1:])} and "
                        f"{ref.dtype}",
                        path=path,
                        episode=name,
                        key=key,
                    )


def close(demos: Demonstrations) -> None:
    """Close the HDF5 files behind a lazily loaded dataset (and every dataset derived from it).

    Reading its lazy observations afterwards raises :class:`FormatError`.
    """
    for arr in demos.observations.values():
        if isinstance(arr, ConcatFrames):
            for part in arr.parts:
                if isinstance(part, H5Frames):
                    part.pool.close()


# ---------------------------------------------------------------------------- writing
def _episode_names(demos: Demonstrations) -> list[str]:
    names = [m.get("name") for m in demos.episode_meta]
    numbers = []
    for n in names:
        match = _DEMO_NAME.match(n) if isinstance(n, str) else None
        if match is None:
            break
        numbers.append(int(match.group(1)))
    else:
        if len(set(numbers)) == len(numbers) and all(a < b for a, b in zip(numbers, numbers[1:])):
            return [str(n) for n in names]
    return [f"demo_{i}" for i in range(demos.n_episodes)]


def _check_key(kind: str, key: str, path: Path) -> None:
    if not key or key.startswith("/") or key.endswith("/") or "//" in key:
        raise DatasetError(
            f"{kind} name {key!r} cannot be stored in HDF5; rename it", path=path, key=key
        )


def _chunks(shape: tuple[int, ...], itemsize: int, chunk_bytes: int) -> tuple[int, ...]:
    frame_bytes = max(1, int(np.prod(shape[1:], dtype=np.int64)) * itemsize)
    rows = max(1, min(shape[0], chunk_bytes // frame_bytes))
    return (rows, *shape[1:])


def _write_small(group: h5py.Group, key: str, values: np.ndarray, path: Path) -> None:
    values = np.asarray(values)
    if values.dtype.kind == "U":
        h5py = _require_h5py()
        ds = group.create_dataset(key, data=values.astype(object), dtype=h5py.string_dtype("utf-8"))
        ds.attrs["numpy_dtype"] = values.dtype.str
    elif values.dtype.kind in "OVM" and values.dtype.names is None:
        raise DatasetError(
            f"array of dtype {values.dtype} cannot be stored; use numbers, bools or strings",
            path=path,
            key=key,
        )
    else:
        ds = group.create_dataset(key, data=values)
    ds.attrs[CRC_ATTR] = np.uint32(array_crc(values))


def save(
    demos: Demonstrations,
    path: Path,
    *,
    compression: str | None = DEFAULT_COMPRESSION,
    compression_opts: int | None = None,
    chunk_bytes: int = DEFAULT_CHUNK_BYTES,
    progress: Callable[[int, int], None] | None = None,
    **_: Any,
) -> Path:
    """Write ``demos`` atomically in the layout of the module docstring.

    Parameters
    ----------
    demos
        The dataset; lazy observations are streamed episode by episode.
    path
        Target file; any previous file there stays intact until the new one is complete.
    compression
        Filter for frame-like arrays: ``"lzf"`` (default), ``"gzip"`` (level
        ``compression_opts``, default 4; portable to every HDF5 reader) or None.
    chunk_bytes
        Target size of one chunk of a frame-like array (at least one frame per chunk).
    progress
        Called as ``progress(episodes_written, n_episodes)`` after each episode.
    """
    h5py = _require_h5py()
    path = Path(path)
    if compression not in (None, "gzip", "lzf"):
        raise DatasetError(f"compression must be 'gzip', 'lzf' or None, got {compression!r}")
    if compression == "gzip" and compression_opts is None:
        compression_opts = DEFAULT_COMPRESSION_OPTS
    for key in demos.observations:
        _check_key("observation", key, path)
    for key in demos.annotations:
        _check_key("annotation", key, path)
    names = _episode_names(demos)
    meta = dataset_meta_to_json(demos, FORMAT_VERSION)
    episode_meta = meta.pop("episode_meta")
    meta.pop("filter_keys")
    meta.pop("format_version")
    with atomic_file(path) as tmp, h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        data.attrs["format_version"] = FORMAT_VERSION
        data.attrs["total"] = int(demos.n_frames)
        meta_text = json.dumps(meta)
        data.attrs["demosift_meta"] = meta_text
        env_args = ""
        if isinstance(demos.attrs.get("env_args"), Mapping):
            env_args = json.dumps(to_jsonable(demos.attrs["env_args"]))
            data.attrs["env_args"] = env_args
        data.attrs[CRC_ATTR] = np.uint32(
            meta_crc(FORMAT_VERSION, int(demos.n_frames), meta_text, env_args)
        )
        frame_like = {k for k, v in demos.observations.items() if is_frame_like(v.shape)}
        lazy_small = {
            k: np.asarray(v[:]) if isinstance(v, ConcatFrames) else np.asarray(v)
            for k, v in demos.observations.items()
            if k not in frame_like
        }
        for i, sl in enumerate(demos.episode_slices()):
            g = data.create_group(names[i], track_order=True)
            length = sl.stop - sl.start
            g.attrs["num_samples"] = int(length)
            em = {k: v for k, v in episode_meta[i].items() if k != "name"}
            meta_text = json.dumps(em)
            g.attrs["meta"] = meta_text
            g.attrs["episode_id"] = np.int64(demos.episode_ids[i])
            g.attrs[CRC_ATTR] = np.uint32(
                meta_crc(names[i], int(length), int(demos.episode_ids[i]), meta_text)
            )
            _write_small(g, "actions", np.asarray(demos.actions[sl]), path)
            _write_small(g, "frame_ids", np.asarray(demos.frame_ids[sl]), path)
            obs = g.create_group("obs", track_order=True)
            for key, arr in demos.observations.items():
                if key in frame_like:
                    _write_frames(obs, key, arr, sl, compression, compression_opts, chunk_bytes)
                else:
                    _write_small(obs, key, lazy_small[key][sl], path)
            if demos.annotations:
                ann = g.create_group("annotations", track_order=True)
                for key, arr in demos.annotations.items():
                    _write_small(ann, key, arr[sl], path)
            if progress is not None:
                progress(i + 1, demos.n_episodes)
        if demos.filter_keys:
            mask = f.create_group("mask")
            for key, idx in demos.filter_keys.items():
                _check_key("filter key", key, path)
                _write_small(
                    mask, key, np.array([names[int(j)].encode() for j in idx], dtype="S"), path
                )
    return path


def _write_frames(
    group: h5py.Group,
    key: str,
    array: Any,
    rows: slice,
    compression: str | None,
    compression_opts: int | None,
    chunk_bytes: int,
) -> None:
    length = rows.stop - rows.start
    shape = (length, *array.shape[1:])
    dtype = np.dtype(array.dtype)
    ds = group.create_dataset(
        key,
        shape=shape,
        dtype=dtype,
        chunks=_chunks(shape, dtype.itemsize, chunk_bytes),
        compression=compression,
        compression_opts=compression_opts,
        shuffle=False,
    )
    frame_bytes = max(1, int(np.prod(shape[1:], dtype=np.int64)) * dtype.itemsize)
    block = max(1, WRITE_BLOCK_BYTES // frame_bytes)
    crc = 0
    for start in range(0, length, block):
        stop = min(length, start + block)
        values = np.asarray(array[rows.start + start : rows.start + stop], dtype=dtype)
        ds[start:stop] = values
        crc = array_crc(values, crc)
    ds.attrs[CRC_ATTR] = np.uint32(crc)


# ---------------------------------------------------------------------------- filter keys
def read_filter_keys(path: str | Path) -> dict[str, list[str]]:
    """The robomimic filter keys of a file: name -> demo names, without reading any frames."""
    path = Path(path)
    with _open(path) as f:
        if "data" not in f:
            raise FormatError("no 'data' group: not a robomimic-style dataset", path=path)
        return _read_masks(f, path, list(f["data"].keys()))


def write_filter_key(
    path: str | Path,
    name: str,
    episodes: Any,
    *,
    output: str | Path | None = None,
    overwrite: bool = False,
) -> Path:
    """Add a robomimic filter key (``mask/<name>``) without rewriting the dataset's arrays.

    The file is never edited in place: it is copied to a temporary file beside the target,
    the mask is added to the copy, and the copy is renamed onto ``output`` (default: ``path``
    itself, which replaces it atomically; a kill leaves the original intact). The copy costs
    one sequential read and write of the file, but no decoding or recompression.

    Parameters
    ----------
    path
        An HDF5 dataset.
    name
        The filter key, e.g. ``"clean"``.
    episodes
        Which episodes: positions in the file's numeric episode order, a boolean mask over
        episodes, or stored demo names (``"demo_7"``).
    output
        Where to write the result; default ``path``.
    overwrite
        Replace an existing filter key of that name (default: refuse).

    Returns
    -------
    The path written.
    """
    path = Path(path)
    target = Path(output) if output is not None else path
    with _open(path) as f:
        if "data" not in f:
            raise FormatError("no 'data' group: not a robomimic-style dataset", path=path)
        names = sorted(f["data"].keys(), key=natural_key)
        exists = "mask" in f and name in f["mask"]
    if exists and not overwrite:
        raise DatasetError(
            f"filter key {name!r} exists; pass overwrite=True to replace it", path=path, key=name
        )
    _check_key("filter key", name, path)
    selected = _resolve_episodes(episodes, names, path)
    h5py = _require_h5py()
    with atomic_file(target) as tmp:
        shutil.copyfile(path, tmp)
        with h5py.File(tmp, "r+") as f:
            mask = f.require_group("mask")
            if name in mask:
                del mask[name]
            _write_small(mask, name, np.array([n.encode() for n in selected], dtype="S"), target)
    return target


def _resolve_episodes(episodes: Any, names: list[str], path: Path) -> list[str]:
    values = np.asarray(episodes)
    if values.dtype == bool:
        if values.shape != (len(names),):
            raise DatasetError(
                f"episode mask has shape {values.shape}, expected ({len(names)},)", path=path
            )
        return [names[i] for i in np.flatnonzero(values)]
    if values.dtype.kind in "USO":
        known = set(names)
        out = [_attr_str(v) for v in values.reshape(-1)]
        unknown = [v for v in out if v not in known]
        if unknown:
            raise DatasetError(f"no such episodes in the file: {unknown[:5]}", path=path)
        return out
    idx = values.astype(np.int64).reshape(-1)
    if idx.size and (idx.min() < 0 or idx.max() >= len(names)):
        raise DatasetError(f"episode positions must lie in [0, {len(names)})", path=path)
    return [names[i] for i in idx]
