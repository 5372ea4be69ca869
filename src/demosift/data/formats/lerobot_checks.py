"""Validation of LeRobot directories (v3.0 and v2.x), used by both readers before they build.

Everything a LeRobot directory declares is checked for its JSON type and range, then against
what the files hold: ``meta/info.json`` (``fps``, ``features`` with their dtypes and shapes,
totals, path templates, ``chunks_size``), the episode rows (``meta/episodes`` or
``episodes.jsonl``), the tasks, and the frames (declared vs stored column types and widths,
``episode_index`` / ``frame_index`` / ``index`` / ``timestamp`` consistency). Parquet files are
checked against their own footers before they are decoded, so a small file cannot make the
reader allocate gigabytes. Each failure is one :class:`~demosift.errors.DatasetError` line
naming the directory (or file), the episode, the frame and the key.
"""

from __future__ import annotations

import math
import string
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from demosift.data.metadata import check_rate, is_integer
from demosift.errors import DatasetError, FormatError

if TYPE_CHECKING:
    import pyarrow as pa

NUMERIC_DTYPES = (
    "bool",
    "float16",
    "float32",
    "float64",
    "int8",
    "int16",
    "int32",
    "int64",
    "uint8",
    "uint16",
    "uint32",
    "uint64",
)
KNOWN_DTYPES = (*NUMERIC_DTYPES, "string", "image", "video")
REQUIRED_FEATURES = ("timestamp", "frame_index", "episode_index")
MAX_FRAME_VALUES = 2**31
"""Most values one frame of a feature may declare (an 8-bit 32k x 32k x 3 image is 3 GB)."""
PARQUET_MAX_RATIO = 1100
"""Most bytes one stored parquet byte can decode to (deflate's limit, the loosest codec's)."""
TEMPLATE_FIELDS = {
    "v3": {
        "data_path": {"chunk_index", "file_index"},
        "video_path": {"video_key", "chunk_index", "file_index"},
    },
    "v2": {
        "data_path": {"episode_chunk", "episode_index"},
        "video_path": {"episode_chunk", "video_key", "episode_index"},
    },
}


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _count(info: dict[str, Any], key: str, root: Path, *, minimum: int = 0) -> int | None:
    value = info.get(key)
    if value is None:
        return None
    if not is_integer(value) or value < minimum:
        raise FormatError(
            f"meta/info.json {key} is {_short(value)}; it must be an integer >= {minimum}",
            path=root,
            key=key,
        )
    return int(value)


def check_template(template: Any, fields: set[str], key: str, root: Path) -> str:
    """A path template naming only ``fields``, relative, inside the dataset."""
    if not isinstance(template, str):
        raise FormatError(
            f"meta/info.json {key} is {_short(template)}; expected a path template string",
            path=root,
            key=key,
        )
    try:
        used = {name for _, name, _, _ in string.Formatter().parse(template) if name is not None}
    except ValueError as exc:
        raise FormatError(
            f"meta/info.json {key} {template!r} is not a valid template ({exc})",
            path=root,
            key=key,
        ) from None
    unknown = sorted(used - fields)
    if unknown:
        raise FormatError(
            f"meta/info.json {key} {template!r} uses unknown fields {unknown}; it may use "
            f"{sorted(fields)}",
            path=root,
            key=key,
        )
    parts = Path(template).parts
    if Path(template).is_absolute() or ".." in parts:
        raise FormatError(
            f"meta/info.json {key} {template!r} points outside the dataset", path=root, key=key
        )
    return template


def check_info(info: Any, root: Path) -> dict[str, Any]:
    """Types and ranges of ``meta/info.json`` (totals are checked against the files later)."""
    if not isinstance(info, dict):
        raise FormatError(
            f"meta/info.json holds {type(info).__name__}; expected a JSON object", path=root
        )
    if "features" not in info or "fps" not in info:
        raise FormatError("meta/info.json lacks 'features' or 'fps'", path=root)
    version = info.get("codebase_version")
    if version is not None and not isinstance(version, str):
        raise FormatError(
            f"meta/info.json codebase_version is {_short(version)}; expected a string like 'v3.0'",
            path=root,
            key="codebase_version",
        )
    check_rate(info["fps"], path=root, key="fps")
    features = info["features"]
    if not isinstance(features, dict) or not features:
        raise FormatError(
            f"meta/info.json features is {_short(features)}; expected an object of feature "
            "name -> {dtype, shape, names}",
            path=root,
            key="features",
        )
    for name, spec in features.items():
        check_feature(name, spec, root)
    missing = [f for f in REQUIRED_FEATURES if f not in features]
    if missing:
        raise FormatError(
            f"meta/info.json features lack {missing}; every LeRobot dataset declares them",
            path=root,
            key="features",
        )
    for key in ("total_episodes", "total_frames", "total_tasks", "total_chunks", "total_videos"):
        _count(info, key, root)
    _count(info, "chunks_size", root, minimum=1)
    family = "v3" if str(version or "").startswith("v3") else "v2"
    if family == "v3" or version in ("v2.0", "v2.1"):  # other versions are refused by name
        for key, fields in TEMPLATE_FIELDS[family].items():
            if info.get(key) is not None:
                check_template(info[key], fields, key, root)
    return info


def check_feature(name: str, spec: Any, root: Path) -> None:
    """One feature: a known dtype and a shape of positive integers of a sane size."""
    if not isinstance(spec, dict):
        raise FormatError(
            f"feature {name!r} is {_short(spec)}; expected an object with dtype and shape",
            path=root,
            key=name,
        )
    dtype, shape = spec.get("dtype"), spec.get("shape")
    if dtype not in KNOWN_DTYPES:
        raise FormatError(
            f"feature {name!r} has dtype {_short(dtype)}; LeRobot dtypes are "
            f"{', '.join(KNOWN_DTYPES)}",
            path=root,
            key=name,
        )
    if not isinstance(shape, list) or not all(is_integer(s) and s >= 1 for s in shape):
        raise FormatError(
            f"feature {name!r} has shape {_short(shape)}; expected a list of positive integers",
            path=root,
            key=name,
        )
    if math.prod(shape) > MAX_FRAME_VALUES:
        raise FormatError(
            f"feature {name!r} declares {math.prod(shape)} values per frame (shape {shape}); "
            "the file is corrupt",
            path=root,
            key=name,
        )
    if dtype in ("image", "video") and len(shape) != 3:
        raise FormatError(
            f"feature {name!r} is an {dtype} of shape {shape}; images are [height, width, "
            "channels]",
            path=root,
            key=name,
        )
    if dtype not in ("image", "video") and len(shape) > 1:
        raise FormatError(
            f"feature {name!r} has shape {shape}; demosift reads scalars, vectors and images",
            path=root,
            key=name,
        )


def check_column_type(name: str, spec: dict[str, Any], kind: pa.DataType, where: Path) -> None:
    """The stored arrow type of a column matches the feature's declared dtype and shape."""
    import pyarrow as pa

    dtype, shape = spec["dtype"], spec["shape"]
    if dtype == "image":
        ok = pa.types.is_struct(kind) and kind.get_field_index("bytes") >= 0
        expected = "a struct {bytes, path} (PNG bytes)"
    elif dtype == "string":
        ok = pa.types.is_string(kind) or pa.types.is_large_string(kind)
        expected = "strings"
    else:
        width = shape[0] if shape else 1
        value_type = pa.from_numpy_dtype(np.dtype(dtype))
        if pa.types.is_fixed_size_list(kind):
            ok = kind.value_type == value_type and kind.list_size == width
        elif pa.types.is_list(kind) or pa.types.is_large_list(kind):
            ok = kind.value_type == value_type  # row widths are checked when read
        else:
            ok = kind == value_type and width == 1
        expected = f"{dtype} x {width}" if width != 1 else f"{dtype} scalars"
    if not ok:
        raise DatasetError(
            f"feature {name!r} is declared as {dtype} {shape} in meta/info.json but stored as "
            f"{kind}; expected {expected}",
            path=where,
            key=name,
        )


def check_parquet_footer(path: Path, root: Path) -> int:
    """Rows of a parquet file, after checking its declared sizes against its bytes."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        meta = pq.ParquetFile(path).metadata
        meta.schema.names  # noqa: B018 - decodes the column names (a flip can break them)
    except (pa.ArrowException, OSError, ValueError, UnicodeDecodeError) as exc:
        raise FormatError(
            f"cannot read parquet ({exc}); the file may be truncated or corrupt", path=path
        ) from None
    declared = sum(meta.row_group(g).total_byte_size for g in range(meta.num_row_groups))
    size = path.stat().st_size
    if declared > size * PARQUET_MAX_RATIO + (1 << 20) or meta.num_rows < 0:
        raise FormatError(
            f"the parquet footer declares {declared} bytes of data in a {size}-byte file; the "
            "file is corrupt",
            path=path,
        )
    return int(meta.num_rows)


def check_episode_row(row: Any, root: Path, source: str) -> dict[str, Any]:
    """One episode entry (v3 ``meta/episodes`` row or v2 ``episodes.jsonl`` line)."""
    if not isinstance(row, dict):
        raise FormatError(f"{source} entry {_short(row)} is not an object", path=root)
    index = row.get("episode_index")
    if not is_integer(index) or index < 0:
        raise FormatError(
            f"{source} has episode_index {_short(index)}; expected an integer >= 0",
            path=root,
            key="episode_index",
        )
    label = f"episode_{index:06d}"
    length = row.get("length")
    if not is_integer(length) or length < 1:
        raise FormatError(
            f"{source} gives length {_short(length)}; expected an integer >= 1",
            path=root,
            episode=label,
            key="length",
        )
    tasks = row.get("tasks")
    if tasks is not None and not (
        isinstance(tasks, list) and all(isinstance(t, str) for t in tasks)
    ):
        raise FormatError(
            f"{source} gives tasks {_short(tasks)}; expected a list of task strings",
            path=root,
            episode=label,
            key="tasks",
        )
    for key in ("data/chunk_index", "data/file_index", "dataset_from_index", "dataset_to_index"):
        value = row.get(key)
        if key in row and value is not None and (not is_integer(value) or value < 0):
            raise FormatError(
                f"{source} gives {key} {_short(value)}; expected an integer >= 0",
                path=root,
                episode=label,
                key=key,
            )
    lo, hi = row.get("dataset_from_index"), row.get("dataset_to_index")
    if is_integer(lo) and is_integer(hi) and hi - lo != length:
        raise DatasetError(
            f"{source} gives dataset_from_index {lo} and dataset_to_index {hi} for an episode "
            f"of length {length}",
            path=root,
            episode=label,
            key="dataset_to_index",
        )
    return row


def check_unique_episodes(indices: Iterable[int], root: Path, source: str) -> None:
    seen: set[int] = set()
    for i in indices:
        if i in seen:
            raise DatasetError(
                f"{source} lists episode_index {i} twice",
                path=root,
                episode=f"episode_{i:06d}",
                key="episode_index",
            )
        seen.add(i)


def check_totals(info: dict[str, Any], n_episodes: int, n_frames: int, root: Path) -> None:
    """``total_episodes`` and ``total_frames`` of info.json equal what the files hold."""
    for key, actual, what in (
        ("total_episodes", n_episodes, "episodes are listed"),
        ("total_frames", n_frames, "frames are stored"),
    ):
        declared = info.get(key)
        if declared is not None and declared != actual:
            raise DatasetError(
                f"meta/info.json says {key} = {declared} but {actual} {what}; an episode or "
                "data file is missing or extra",
                path=root,
                key=key,
            )


def check_tasks(
    tasks: dict[int, str], info: dict[str, Any], episode_tasks: Iterable[list[str]], root: Path
) -> None:
    declared = info.get("total_tasks")
    if declared is not None and declared != len(tasks):
        raise DatasetError(
            f"meta/info.json says total_tasks = {declared} but the tasks file lists {len(tasks)}",
            path=root,
            key="total_tasks",
        )
    known = set(tasks.values())
    for listed in episode_tasks:
        unknown = [t for t in listed if t not in known]
        if unknown:
            raise DatasetError(
                f"an episode names task {unknown[0]!r}, which the tasks file does not list",
                path=root,
                key="tasks",
            )


def check_frame_columns(
    *,
    frame_index: np.ndarray,
    frames_in_episode: np.ndarray,
    timestamps: np.ndarray,
    index: np.ndarray | None,
    fps: float,
    labels: list[str],
    episode_of_row: np.ndarray,
    root: Path,
) -> None:
    """Per-frame bookkeeping in episode order: ``frame_index`` 0..T-1 in each episode,
    ``index`` unique and increasing, timestamps finite, increasing, and within one frame period
    of ``frame_index / fps``.
    """

    def fail(row: int, message: str, key: str) -> None:
        raise DatasetError(
            message,
            path=root,
            episode=labels[int(episode_of_row[row])],
            frame=int(frames_in_episode[row]),
            key=key,
        )

    bad = np.flatnonzero(frame_index != frames_in_episode)
    if bad.size:
        r = int(bad[0])
        fail(
            r,
            f"frame_index is {int(frame_index[r])} where {int(frames_in_episode[r])} is due; "
            "every episode needs frame_index 0, 1, ..., length-1 exactly once",
            "frame_index",
        )
    if index is not None and len(index) > 1:
        bad = np.flatnonzero(np.diff(index) <= 0)
        if bad.size:
            r = int(bad[0]) + 1
            fail(r, "index is not unique and increasing in episode order", "index")
    ts = timestamps.astype(np.float64)
    bad = np.flatnonzero(~np.isfinite(ts) | (ts < 0))
    if bad.size:
        fail(int(bad[0]), f"timestamp is {ts[bad[0]]}; it must be finite and >= 0", "timestamp")
    same_episode = episode_of_row[1:] == episode_of_row[:-1]
    bad = np.flatnonzero(same_episode & (np.diff(ts) <= 0))
    if bad.size:
        r = int(bad[0]) + 1
        fail(r, "timestamps do not increase within the episode", "timestamp")
    off = np.abs(ts - frames_in_episode / fps)
    bad = np.flatnonzero(off > 1.0 / fps)
    if bad.size:
        r = int(bad[0])
        fail(
            r,
            f"timestamp {ts[r]:.6g} s is more than one frame from frame_index / fps = "
            f"{frames_in_episode[r] / fps:.6g} s; the data is not at the declared fps",
            "timestamp",
        )


def check_first_image(
    images: list[bytes | None],
    shape: list[int],
    labels: list[tuple[str, int]],
    root: Path,
    key: str,
) -> None:
    """The first stored image's size (read from its header, not decoded) is the declared one.

    Frames are decoded into arrays of the declared shape, so a declared 20000 x 20000 image over
    8 x 8 PNGs would allocate gigabytes before the first decode could disagree.
    """
    import io

    from PIL import Image

    row = next((i for i, data in enumerate(images) if data is not None), None)
    if row is None:
        return  # images stored as files: each is checked when decoded
    episode, frame = labels[row]
    try:
        with Image.open(io.BytesIO(images[row])) as img:
            width, height = img.size
            channels = 1 if img.mode == "L" else 3
    except Exception as exc:  # noqa: BLE001 - Pillow raises many kinds for corrupt data
        raise FormatError(
            f"cannot read the image header ({exc}); the data may be corrupt",
            path=root,
            episode=episode,
            frame=frame,
            key=key,
        ) from None
    if [height, width, channels] != list(shape):
        raise DatasetError(
            f"image is {height} x {width} x {channels} but meta/info.json declares {list(shape)}",
            path=root,
            episode=episode,
            frame=frame,
            key=key,
        )
