"""LeRobot v3.0 directories: the reader and the writer (layout in :mod:`.lerobot`)."""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from demosift.data.atomic import atomic_directory
from demosift.data.formats import lerobot_stats, lerobot_video
from demosift.data.formats.lerobot import (
    DEMOSIFT_FORMAT_VERSION,
    DEMOSIFT_META,
    EPISODE_ID_COLUMN,
    EPISODE_ID_FEATURE,
    FRAME_ID_FEATURE,
    ID_FEATURES,
    OBSERVATION_PREFIX,
    PARENT_EPISODE_FEATURE,
    PARENT_FRAMES_FEATURE,
    STANDARD_COLUMNS,
    RawDataset,
    RawEpisode,
)
from demosift.data.formats.lerobot_media import encode_png
from demosift.data.frames import ConcatFrames
from demosift.data.metadata import dataset_meta_to_json, to_jsonable
from demosift.data.validation import DatasetWarning
from demosift.errors import DatasetError, FormatError

if TYPE_CHECKING:
    import pyarrow as pa

    from demosift.data.demonstrations import Demonstrations

CODEBASE_VERSION = "v3.0"
VALID_SUFFIX = ".valid"
"""Feature ``<name>.valid`` (bool) marks the frames where annotation ``<name>`` has a value."""
OPERATOR_COLUMN = "demosift.operator"
"""Per-frame copy of each episode's operator, which survives lerobot's dataset tools."""
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"


def _read_parquet(path: Path, root: Path, columns: list[str] | None = None) -> pa.Table:
    """A parquet file, footer checked first (declared sizes against the file's bytes)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from demosift.data.formats.lerobot_checks import check_parquet_footer

    if not path.is_file():
        raise FormatError(
            f"{path.relative_to(root)} is missing; the dataset is incomplete", path=root
        )
    check_parquet_footer(path, root)
    try:
        table = pq.read_table(path, columns=columns, page_checksum_verification=True)
    except (pa.ArrowException, OSError, ValueError, UnicodeDecodeError) as exc:
        raise FormatError(
            f"cannot read parquet ({exc}); the file may be truncated or corrupt", path=path
        ) from None
    return table.replace_schema_metadata(None)


def concat_data(tables: list[pa.Table], root: Path) -> pa.Table:
    """Concatenate the frames of several data files (their column types must agree)."""
    import pyarrow as pa

    try:
        return pa.concat_tables(tables)
    except (pa.ArrowInvalid, pa.ArrowTypeError) as exc:
        raise FormatError(
            f"the data files disagree on their columns ({exc}); the dataset is inconsistent",
            path=root,
        ) from None


def read_tasks(root: Path) -> dict[int, str]:
    """``meta/tasks.parquet``: task_index -> task (the task is the pandas index)."""
    import pyarrow as pa

    table = _read_parquet(root / "meta" / "tasks.parquet", root)
    names = table.column_names
    text_col = next((c for c in ("task", "__index_level_0__") if c in names), None)
    if "task_index" not in names or text_col is None:
        raise FormatError(
            f"meta/tasks.parquet has columns {names}; expected task_index and task", path=root
        )
    index_type, text_type = table.schema.field("task_index").type, table.schema.field(text_col).type
    if not pa.types.is_integer(index_type) or not (
        pa.types.is_string(text_type) or pa.types.is_large_string(text_type)
    ):
        raise FormatError(
            f"meta/tasks.parquet holds task_index as {index_type} and task as {text_type}; "
            "expected integers and strings",
            path=root,
        )
    indices = table.column("task_index").to_pylist()
    texts = table.column(text_col).to_pylist()
    if None in indices or None in texts or len(set(indices)) != len(indices):
        raise FormatError("meta/tasks.parquet has missing or repeated tasks", path=root)
    return dict(zip(indices, texts))


def _episode_file_key(row: dict[str, Any], root: Path) -> tuple[int, int]:
    label = f"episode_{row['episode_index']:06d}"
    for key in ("data/chunk_index", "data/file_index"):
        if row.get(key) is None:
            raise FormatError(
                f"meta/episodes lacks column {key!r}", path=root, episode=label, key=key
            )
    return int(row["data/chunk_index"]), int(row["data/file_index"])


def read(root: Path, info: dict[str, Any]) -> RawDataset:
    """Read a v3.0 directory into a :class:`~.lerobot.RawDataset`.

    Every episode row, task and data file is checked (see
    :mod:`~demosift.data.formats.lerobot_checks`); frames of episodes that ``meta/episodes``
    does not list are an error, never dropped.
    """
    import pyarrow as pa

    from demosift.data.formats import lerobot_checks as checks

    episode_files = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    if not episode_files:
        raise FormatError(
            "meta/episodes/chunk-*/file-*.parquet is missing; not a complete LeRobot v3 dataset",
            path=root,
        )
    tables = []
    for f in episode_files:
        t = _read_parquet(f, root)
        tables.append(t.select([c for c in t.column_names if not c.startswith("stats/")]))
    try:
        rows = pa.concat_tables(tables, promote_options="default").to_pylist()
    except (pa.ArrowInvalid, pa.ArrowTypeError) as exc:
        raise FormatError(
            f"the meta/episodes files disagree on their columns ({exc})", path=root
        ) from None
    if not rows:
        raise DatasetError("the dataset has no episodes", path=root)
    rows = [checks.check_episode_row(row, root, "meta/episodes") for row in rows]
    checks.check_unique_episodes((r["episode_index"] for r in rows), root, "meta/episodes")
    tasks = read_tasks(root)
    checks.check_tasks(tasks, info, (r.get("tasks") or [] for r in rows), root)
    features = info["features"]
    video_keys = [k for k, spec in features.items() if spec.get("dtype") == "video"]
    video_path = info.get("video_path") or VIDEO_PATH
    data_path = info.get("data_path") or DATA_PATH
    episodes, files = [], []
    for row in rows:
        index = int(row["episode_index"])
        label = f"episode_{index:06d}"
        file_key = _episode_file_key(row, root)
        videos = {}
        for key in video_keys:
            try:
                file = video_path.format(
                    video_key=key,
                    chunk_index=int(row[f"videos/{key}/chunk_index"]),
                    file_index=int(row[f"videos/{key}/file_index"]),
                )
                start = float(row[f"videos/{key}/from_timestamp"])
            except (KeyError, TypeError, ValueError):
                raise FormatError(
                    f"meta/episodes lacks the video columns of {key!r}", path=root, episode=label
                ) from None
            if not np.isfinite(start) or start < 0:
                raise FormatError(
                    f"videos/{key}/from_timestamp is {start}; expected a time >= 0",
                    path=root,
                    episode=label,
                    key=key,
                )
            videos[key] = (root / file, start)
        meta = row.get("demosift/meta")
        if meta is not None and not isinstance(meta, str):
            raise FormatError(
                "the demosift/meta column must hold JSON strings",
                path=root,
                episode=label,
                key="demosift/meta",
            )
        try:
            parsed = json.loads(meta) if meta else None
        except json.JSONDecodeError as exc:
            raise FormatError(
                f"the demosift/meta column is not valid JSON ({exc})",
                path=root,
                episode=label,
                key="demosift/meta",
            ) from None
        episode_id = row.get(EPISODE_ID_COLUMN)
        if episode_id is not None and not isinstance(episode_id, int):
            raise FormatError(
                f"{EPISODE_ID_COLUMN} must be an integer",
                path=root,
                episode=label,
                key=EPISODE_ID_COLUMN,
            )
        episodes.append(
            RawEpisode(
                episode_index=index,
                length=int(row["length"]),
                tasks=list(row.get("tasks") or []),
                meta=parsed,
                videos=videos,
                episode_id=episode_id,
            )
        )
        if file_key not in files:
            files.append(file_key)
    columns = [k for k in features if k not in video_keys]
    data = []
    for chunk, file in files:
        path = root / data_path.format(chunk_index=chunk, file_index=file)
        table = _read_parquet(path, root)
        missing = [c for c in columns if c not in table.column_names]
        if missing:
            raise FormatError(f"data file lacks the columns {missing}", path=path)
        data.append(table.select(columns))
    table = concat_data(data, root)
    if "task_index" in table.column_names:
        _check_task_index(table, tasks, root)
        _tasks_from_frames(episodes, table, tasks)
    return RawDataset(root=root, info=info, episodes=episodes, table=table)


def _check_task_index(table: pa.Table, tasks: dict[int, str], root: Path) -> None:
    import pyarrow as pa

    column = table.column("task_index")
    if not pa.types.is_integer(column.type):
        return  # the declared-vs-stored type check names it
    values = set(np.unique(column.to_numpy(zero_copy_only=False)).tolist())
    unknown = sorted(values - set(tasks))
    if unknown:
        raise DatasetError(
            f"frames name task_index {unknown[0]}, which meta/tasks.parquet does not list",
            path=root,
            key="task_index",
        )


def _tasks_from_frames(episodes: list[RawEpisode], table: pa.Table, tasks: dict[int, str]) -> None:
    """Fill the tasks of episodes whose metadata lists none from their frames' ``task_index``.

    ``meta/episodes`` written by some tools has no ``tasks`` column; the frames always carry
    ``task_index`` into ``meta/tasks.parquet``.
    """
    missing = [e for e in episodes if not e.tasks]
    if not missing or "task_index" not in table.column_names:
        return
    ep = np.asarray(table.column("episode_index").to_numpy(), dtype=np.int64)
    task = np.asarray(table.column("task_index").to_numpy(), dtype=np.int64)
    for e in missing:
        found = [
            tasks[t] for t in dict.fromkeys(task[ep == e.episode_index].tolist()) if t in tasks
        ]
        e.tasks = found


# ---------------------------------------------------------------------------- writing
@dataclass
class _Feature:
    name: str
    source: str  # "action", "observation", "annotation", "standard" or "frame_id"
    key: str | None
    dtype: str
    shape: tuple[int, ...]
    names: Any
    stats: str | None  # "vector", "image" or None (no statistics)

    def arrow_type(self) -> pa.DataType:
        import pyarrow as pa

        if self.dtype == "image":
            return pa.struct([("bytes", pa.binary()), ("path", pa.string())])
        if self.dtype == "string":
            return pa.string()
        value = pa.from_numpy_dtype(np.dtype(self.dtype))
        return value if self.shape == (1,) else pa.list_(value, self.shape[0])

    def hf_feature(self) -> dict[str, Any]:
        if self.dtype == "image":
            return {"_type": "Image"}
        value = {"dtype": self.dtype, "_type": "Value"}
        if self.shape == (1,):
            return value
        return {"feature": value, "length": self.shape[0], "_type": "List"}

    def info(self) -> dict[str, Any]:
        return {"dtype": self.dtype, "shape": list(self.shape), "names": self.names}

    def to_arrow(self, values: Any, start_frame: int = 0) -> pa.Array:
        import pyarrow as pa

        if self.dtype == "image":
            images = np.asarray(values)
            data = pa.array([encode_png(img) for img in images], type=pa.binary())
            paths = pa.array(
                [f"frame-{start_frame + i:06d}.png" for i in range(len(images))], type=pa.string()
            )
            return pa.StructArray.from_arrays([data, paths], names=["bytes", "path"])
        values = np.asarray(values)
        if self.dtype == "string":
            return pa.array(values.tolist(), type=pa.string())
        values = values.astype(np.dtype(self.dtype), copy=False)
        if self.shape == (1,):
            return pa.array(values.reshape(-1))
        flat = pa.array(np.ascontiguousarray(values).reshape(-1))
        return pa.FixedSizeListArray.from_arrays(flat, self.shape[0])


def _int_or(value: Any, default: int) -> int:
    return default if value is None else int(value)


def _parent_frames(meta: dict[str, Any]) -> list[int]:
    """A split part's ``parent_frames`` (``[start, stop)``), ``[-1, -1]`` when it has none."""
    frames = meta.get("parent_frames")
    if meta.get("parent_episode_id") is None or frames is None:
        return [-1, -1]
    start, stop = (int(v) for v in frames)
    return [start, stop]


def _numpy_dtype_name(dtype: np.dtype, where: str) -> str:
    if dtype.kind == "U":
        return "string"
    if dtype.kind in "biuf":
        return np.dtype(dtype).name
    raise DatasetError(f"{where} has dtype {dtype}, which LeRobot cannot store")


def _plan_features(demos: Demonstrations, video: bool | None = None) -> list[_Feature]:
    lerobot = demos.attrs.get("lerobot") or {}
    source_video = lerobot.get("video") or {}
    keys = lerobot.get("keys") or {}
    source_names = lerobot.get("names") or {}
    obs_names = keys.get("observations") or {}
    ann_names = keys.get("annotations") or {}
    action_name = keys.get("action") or "action"
    taken = {action_name, *ID_FEATURES, *STANDARD_COLUMNS}
    features = [
        _Feature(
            action_name,
            "action",
            None,
            "float32",
            (demos.action_dim,),
            list(demos.action_names),
            "vector",
        )
    ]
    for key, arr in demos.observations.items():
        name = obs_names.get(key) or OBSERVATION_PREFIX + key
        shape = tuple(int(s) for s in arr.shape[1:])
        if len(shape) == 3:
            if arr.dtype != np.uint8 or shape[2] != 3:
                raise DatasetError(
                    f"observation {key!r} has frames of shape {shape} and dtype {arr.dtype}; "
                    "LeRobot stores images as H x W x 3 uint8. Save it as .h5 instead",
                    key=key,
                )
            as_video = name in source_video if video is None else video
            features.append(
                _Feature(
                    name,
                    "observation",
                    key,
                    "video" if as_video else "image",
                    shape,
                    ["height", "width", "channels"],
                    "image",
                )
            )
            continue
        if len(shape) > 1:
            raise DatasetError(
                f"observation {key!r} has frames of shape {shape}; LeRobot stores scalars, "
                "vectors and images. Save it as .h5 instead",
                key=key,
            )
        dtype = _numpy_dtype_name(np.dtype(arr.dtype), f"observation {key!r}")
        names = source_names.get(name)
        if key == "state" and isinstance(demos.attrs.get("state_names"), list):
            names = demos.attrs["state_names"]
        width = shape[0] if shape else 1
        if not (isinstance(names, list) and len(names) == width):
            names = source_names.get(name) if shape else None
        features.append(
            _Feature(
                name,
                "observation",
                key,
                dtype,
                shape or (1,),
                names,
                None if dtype == "string" else "vector",
            )
        )
    for key, arr in demos.annotations.items():
        name = ann_names.get(key) or key
        shape = tuple(int(s) for s in arr.shape[1:])
        if name.startswith(OBSERVATION_PREFIX) or len(shape) > 1:
            raise DatasetError(
                f"annotation {key!r} (frames of shape {shape}) cannot be stored in LeRobot; "
                "annotations must be scalars or vectors and must not start with 'observation.'",
                key=key,
            )
        dtype = _numpy_dtype_name(np.dtype(arr.dtype), f"annotation {key!r}")
        features.append(
            _Feature(
                name,
                "annotation",
                key,
                dtype,
                shape or (1,),
                source_names.get(name),
                None if dtype == "string" else "vector",
            )
        )
        if np.dtype(arr.dtype).kind == "f" and np.isnan(arr).any():
            # NaN (frames not scored) is written as 0 plus a mask: pandas-based tools turn NaN
            # into nulls, which lerobot then cannot load
            features.append(
                _Feature(name + VALID_SUFFIX, "valid", key, "bool", shape or (1,), None, "vector")
            )
    if any(m.get("operator") is not None for m in demos.episode_meta):
        # lerobot's dataset tools keep frame columns but drop demosift's episode metadata
        features.append(_Feature(OPERATOR_COLUMN, "operator", None, "string", (1,), None, None))
    seen: set[str] = set()
    for f in features:
        if f.name in seen or (f.source != "action" and f.name in taken):
            raise DatasetError(
                f"two arrays would be stored as the LeRobot feature {f.name!r}; rename one",
                key=f.key,
            )
        seen.add(f.name)
    order = {n: i for i, n in enumerate(source_names)}
    if order:
        features.sort(key=lambda f: order.get(f.name, len(order)))
    else:  # LeRobot's habit: state, action, images, then the rest
        rank = {"observation": 0, "action": 1, "annotation": 3, "valid": 3, "operator": 3}
        features.sort(key=lambda f: rank[f.source] + (2 if f.stats == "image" else 0))
    # the stable frame ids: a declared feature (LeRobot's loader casts to the declared ones)
    features.append(_Feature(FRAME_ID_FEATURE, "frame_id", None, "int64", (1,), None, "vector"))
    # the episode's id and a split part's parent, per frame: lerobot's dataset tools renumber
    # episodes and drop demosift's episode columns, but keep frame columns
    features.append(_Feature(EPISODE_ID_FEATURE, "episode_id", None, "int64", (1,), None, "vector"))
    if any(m.get("parent_episode_id") is not None for m in demos.episode_meta):
        for name, shape in ((PARENT_EPISODE_FEATURE, (1,)), (PARENT_FRAMES_FEATURE, (2,))):
            features.append(_Feature(name, "parent", None, "int64", shape, None, "vector"))
    for name, dtype in zip(STANDARD_COLUMNS, ("float32", "int64", "int64", "int64", "int64")):
        features.append(_Feature(name, "standard", None, dtype, (1,), None, "vector"))
    return features


def _read_sources(demos: Demonstrations) -> list[Path]:
    sources = [Path(demos.source)] if demos.source else []
    for arr in demos.observations.values():
        if isinstance(arr, ConcatFrames):
            for part in arr.parts:
                for attr in ("path", "_path", "_root"):
                    value = getattr(part, attr, None)
                    if isinstance(value, Path):
                        sources.append(value)
    return sources


def _refuse_source(demos: Demonstrations, target: Path) -> None:
    resolved = target.resolve()
    for src in _read_sources(demos):
        src = src.resolve()
        if resolved == src or src.is_relative_to(resolved) or resolved.is_relative_to(src):
            raise DatasetError(
                f"refusing to write over the dataset being read ({src}); choose another "
                "directory (demosift never modifies its input)",
                path=target,
            )


def _video_settings(demos: Demonstrations, feature: _Feature) -> lerobot_video.VideoSettings:
    """The source's video settings (codec, pixel format, keyframes, stated crf) or LeRobot's."""
    record = ((demos.attrs.get("lerobot") or {}).get("video") or {}).get(feature.name)
    if not record:
        return lerobot_video.VideoSettings()
    return lerobot_video.VideoSettings(
        codec=record.get("codec", "av1"),
        pix_fmt=record.get("pix_fmt", "yuv420p"),
        gop=record.get("gop", 2),
        crf=record.get("crf"),
    )


def _fps(demos: Demonstrations) -> float | int:
    """The ``fps`` to declare: the source's value (and type) when the rate is unchanged.

    LeRobot types ``fps`` as an integer; a rate that is not one (the part-extraction
    simulator's one step per 0.35 s) is written exactly, so that timestamps stay true, with a
    warning that says what lerobot's own tools will do with it.
    """
    if demos.control_hz is None:
        raise DatasetError(
            "LeRobot needs the frame rate (fps) and this dataset states no control rate; pass "
            "--control-hz HZ on the command line, or demos.with_meta(control_hz=...) in Python",
            path=demos.source,
        )
    hz = float(demos.control_hz)
    source = (demos.attrs.get("lerobot") or {}).get("fps")
    if isinstance(source, (int, float)) and float(source) == hz:
        return source
    if hz.is_integer():
        return int(hz)
    warnings.warn(
        f"the control rate {hz:.6g} Hz is not a whole number of frames per second; it is "
        "written exactly (timestamps stay frame_index / fps), but LeRobot types fps as an "
        f"integer: its loader reads the dataset, while lerobot's video encoding rounds the rate "
        f"down to {int(hz)} fps. Resample the data to an integer rate (demos.with_meta("
        "control_hz=...) only relabels time) if you need lerobot's video tools",
        DatasetWarning,
        stacklevel=4,
    )
    return hz


def _default_task(demos: Demonstrations, task: str | None) -> str:
    if task:
        return task
    for key in ("task", "env_id"):
        if isinstance(demos.attrs.get(key), str) and demos.attrs[key]:
            return demos.attrs[key]
    return "demonstration"


def _tasks_table(tasks: list[str]) -> pa.Table:
    import pyarrow as pa

    pandas_meta = {
        "index_columns": ["__index_level_0__"],
        "column_indexes": [
            {
                "name": None,
                "field_name": None,
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": {"encoding": "UTF-8"},
            }
        ],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": None,
                "field_name": "__index_level_0__",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],
        "attributes": {},
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.0",
    }
    schema = pa.schema(
        [("task_index", pa.int64()), ("__index_level_0__", pa.string())],
        metadata={"pandas": json.dumps(pandas_meta)},
    )
    return pa.table(
        [pa.array(range(len(tasks)), pa.int64()), pa.array(tasks, pa.string())], schema=schema
    )


def _stats_type(feature: _Feature, stat: str) -> pa.DataType:
    import pyarrow as pa

    if stat == "count":
        return pa.list_(pa.int64())
    if feature.stats == "image":
        return pa.list_(pa.list_(pa.list_(pa.float64())))
    if stat in ("min", "max") and feature.dtype.startswith(("int", "uint", "bool")):
        return pa.list_(pa.int64())
    return pa.list_(pa.float64())


def write(
    demos: Demonstrations,
    path: Path,
    *,
    overwrite: bool,
    task: str | None,
    robot_type: str | None,
    data_file_bytes: int,
    chunks_size: int,
    progress: Callable[[int, int], None] | None,
    video: bool | None = None,
    video_file_bytes: int = 200 * 1024**2,
) -> Path:
    """Write a v3.0 directory atomically (see :func:`demosift.data.formats.lerobot.save`)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    _refuse_source(demos, path)
    fps = _fps(demos)
    features = _plan_features(demos, video)
    videos = [f for f in features if f.dtype == "video"]
    columns = [f for f in features if f.dtype != "video"]
    schema = pa.schema(
        [(f.name, f.arrow_type()) for f in columns],
        metadata={
            "huggingface": json.dumps(
                {"info": {"features": {f.name: f.hf_feature() for f in columns}}}
            )
        },
    )
    default_task = _default_task(demos, task)
    task_list: list[str] = []
    lerobot = demos.attrs.get("lerobot") or {}
    stats_features = [f for f in features if f.stats]
    episode_rows: list[dict[str, Any]] = []
    all_stats: dict[str, list[dict[str, np.ndarray]]] = {f.name: [] for f in stats_features}

    # per-episode tasks, and the standard columns for all frames at once
    episode_tasks: list[list[str]] = []
    for meta in demos.episode_meta:
        tasks = meta.get("tasks")
        if not (isinstance(tasks, list) and tasks and all(isinstance(t, str) for t in tasks)):
            tasks = [default_task]
        episode_tasks.append(list(tasks))
        task_list.extend(t for t in tasks if t not in task_list)
    lengths = demos.episode_lengths
    frame_index = demos.frame_in_episode
    standard = {
        "timestamp": (frame_index / fps).astype(np.float32),
        "frame_index": frame_index,
        "episode_index": demos.episode_index.astype(np.int64),
        "index": np.arange(demos.n_frames, dtype=np.int64),
        "task_index": np.repeat(
            np.array([task_list.index(t[0]) for t in episode_tasks], dtype=np.int64), lengths
        ),
    }

    derived: dict[str, np.ndarray] = {}  # columns demosift adds for lerobot's tools
    filled: dict[str, np.ndarray] = {}  # annotations with NaN written as 0 (stats skip NaN)
    for f in features:
        if f.source == "valid":
            values = np.asarray(demos.annotations[f.key])
            derived[f.name] = ~np.isnan(values)
            filled[f.name[: -len(VALID_SUFFIX)]] = np.where(np.isnan(values), 0, values)
        elif f.source == "operator":
            operators = [str(m.get("operator") or "") for m in demos.episode_meta]
            derived[f.name] = np.repeat(np.asarray(operators, dtype=str), lengths)
        elif f.source == "episode_id":
            derived[f.name] = np.repeat(demos.episode_ids, lengths)
        elif f.name == PARENT_EPISODE_FEATURE:
            parents = [_int_or(m.get("parent_episode_id"), -1) for m in demos.episode_meta]
            derived[f.name] = np.repeat(np.asarray(parents, dtype=np.int64), lengths)
        elif f.name == PARENT_FRAMES_FEATURE:
            ranges = [_parent_frames(m) for m in demos.episode_meta]
            derived[f.name] = np.repeat(np.asarray(ranges, dtype=np.int64), lengths, axis=0)

    def flat_values(f: _Feature) -> Any:
        if f.name in derived:
            return derived[f.name]
        if f.source == "action":
            return demos.actions
        if f.source == "observation":
            return demos.observations[f.key]
        if f.source == "annotation":
            return demos.annotations[f.key]
        if f.source == "frame_id":
            return demos.frame_ids
        return standard[f.name]

    # statistics of scalar and vector features: every episode at once (image ones per episode)
    for f in stats_features:
        if f.stats == "vector":
            all_stats[f.name] = lerobot_stats.episode_stats(np.asarray(flat_values(f)), lengths)

    with atomic_directory(path, overwrite=overwrite) as tmp:
        video_writers = {
            f.name: lerobot_video.VideoFeatureWriter(
                tmp,
                f.name,
                fps,
                _video_settings(demos, f),
                file_bytes=video_file_bytes,
                chunks_size=chunks_size,
            )
            for f in videos
        }
        chunk, file_index = 0, 0
        writer: pq.ParquetWriter | None = None
        file_path: Path | None = None
        for i, sl in enumerate(demos.episode_slices()):
            length = sl.stop - sl.start
            meta = demos.episode_meta[i]
            tasks = episode_tasks[i]
            arrays = []
            video_columns: dict[str, Any] = {}
            for f in features:
                values = np.asarray(flat_values(f)[sl])
                if f.name in filled:
                    arrays.append(f.to_arrow(filled[f.name][sl]))
                elif f.dtype == "video":
                    source = lerobot_video.source_run(flat_values(f), sl)
                    video_columns.update(video_writers[f.name].write_episode(values, source))
                else:
                    arrays.append(f.to_arrow(values, start_frame=0))
                if f.stats == "image":
                    all_stats[f.name].append(lerobot_stats.feature_stats(values, kind="image"))
            table = pa.Table.from_arrays(arrays, schema=schema)
            if (
                writer is not None
                and file_path is not None
                and os.path.getsize(file_path) >= data_file_bytes
            ):
                writer.close()
                writer = None
                file_index += 1
                if file_index >= chunks_size:
                    chunk, file_index = chunk + 1, 0
            if writer is None:
                file_path = tmp / DATA_PATH.format(chunk_index=chunk, file_index=file_index)
                file_path.parent.mkdir(parents=True, exist_ok=True)
                writer = pq.ParquetWriter(file_path, schema, write_page_checksum=True)
            writer.write_table(table)
            row: dict[str, Any] = {
                "episode_index": i,
                "tasks": list(tasks),
                "length": length,
                "data/chunk_index": chunk,
                "data/file_index": file_index,
                "dataset_from_index": sl.start,
                "dataset_to_index": sl.stop,
                **video_columns,
            }
            for f in stats_features:
                stats = lerobot_stats.to_json(all_stats[f.name][i])
                for k in lerobot_stats.STAT_KEYS:
                    row[f"stats/{f.name}/{k}"] = stats[k]
            row["meta/episodes/chunk_index"] = 0
            row["meta/episodes/file_index"] = 0
            stored = {k: v for k, v in meta.items() if k not in ("name", "episode_index", "tasks")}
            row["demosift/meta"] = json.dumps(to_jsonable(stored))
            row[EPISODE_ID_COLUMN] = int(demos.episode_ids[i])
            episode_rows.append(row)
            if progress is not None:
                progress(i + 1, demos.n_episodes)
        if writer is not None:
            writer.close()
        for w in video_writers.values():
            w.close()

        episode_schema = pa.schema(
            [
                ("episode_index", pa.int64()),
                ("tasks", pa.list_(pa.string())),
                ("length", pa.int64()),
                ("data/chunk_index", pa.int64()),
                ("data/file_index", pa.int64()),
                ("dataset_from_index", pa.int64()),
                ("dataset_to_index", pa.int64()),
                *[
                    (f"videos/{f.name}/{k}", kind)
                    for f in videos
                    for k, kind in (
                        ("chunk_index", pa.int64()),
                        ("file_index", pa.int64()),
                        ("from_timestamp", pa.float64()),
                        ("to_timestamp", pa.float64()),
                    )
                ],
                *[
                    (f"stats/{f.name}/{k}", _stats_type(f, k))
                    for f in stats_features
                    for k in lerobot_stats.STAT_KEYS
                ],
                ("meta/episodes/chunk_index", pa.int64()),
                ("meta/episodes/file_index", pa.int64()),
                ("demosift/meta", pa.string()),
                (EPISODE_ID_COLUMN, pa.int64()),
            ]
        )
        episodes_path = tmp / EPISODES_PATH.format(chunk_index=0, file_index=0)
        episodes_path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(
            pa.Table.from_pylist(episode_rows, schema=episode_schema),
            episodes_path,
            write_page_checksum=True,
        )
        pq.write_table(
            _tasks_table(task_list), tmp / "meta" / "tasks.parquet", write_page_checksum=True
        )
        stats = {
            f.name: lerobot_stats.to_json(lerobot_stats.aggregate(all_stats[f.name]))
            for f in stats_features
        }
        (tmp / "meta" / "stats.json").write_text(json.dumps(stats, indent=4))
        info = {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": robot_type if robot_type is not None else lerobot.get("robot_type"),
            "total_episodes": demos.n_episodes,
            "total_frames": demos.n_frames,
            "total_tasks": len(task_list),
            "chunks_size": chunks_size,
            "data_files_size_in_mb": max(1, round(data_file_bytes / 1024**2)),
            "video_files_size_in_mb": max(1, round(video_file_bytes / 1024**2)),
            "fps": fps,
            "splits": {"train": f"0:{demos.n_episodes}"},
            "data_path": DATA_PATH,
            "video_path": lerobot_video.VIDEO_PATH if videos else None,
            "features": {f.name: f.info() for f in features},
        }
        for f in videos:
            info["features"][f.name]["info"] = video_writers[f.name].info()
        (tmp / "meta" / "info.json").write_text(json.dumps(info, indent=4))
        meta = dataset_meta_to_json(demos, DEMOSIFT_FORMAT_VERSION)
        meta.pop("episode_meta")
        meta["attrs"] = {k: v for k, v in meta["attrs"].items() if k != "lerobot"}
        (tmp / DEMOSIFT_META).write_text(json.dumps(meta, indent=2))
    return path
