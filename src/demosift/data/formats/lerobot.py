"""LeRobot dataset directories: read v3.0 and v2.0/v2.1, write v3.0.

Layout (v3.0, what :func:`save` writes)::

    meta/info.json                         codebase_version, fps, features, totals, paths
    meta/stats.json                        per-feature statistics of all written frames
    meta/tasks.parquet                     task strings (pandas index) -> task_index
    meta/episodes/chunk-000/file-000.parquet
                                           one row per episode: episode_index, tasks, length,
                                           data/chunk_index, data/file_index,
                                           dataset_from_index, dataset_to_index, stats/<f>/<s>
    data/chunk-000/file-000.parquet        frames: features + timestamp, frame_index,
                                           episode_index, index, task_index
    meta/demosift.json                     what LeRobot has no place for (see below)

v2.1 (read only) keeps ``meta/episodes.jsonl``, ``meta/tasks.jsonl`` and one parquet file per
episode (``data/chunk-000/episode_000007.parquet``).

Mapping to :class:`~demosift.data.demonstrations.Demonstrations`
---------------------------------------------------------------
``action``                 -> ``actions`` (``names`` -> ``action_names``)
``observation.<name>``     -> ``observations[<name>]`` (``observation.state`` -> ``state``,
                              ``observation.images.top`` -> ``images.top``); ``image`` features
                              (PNG in parquet) are decoded lazily, ``video`` features (mp4) are
                              decoded lazily one episode at a time with PyAV (see
                              :mod:`demosift.data.formats.lerobot_video`)
other features             -> ``annotations[<name>]`` (e.g. ``next.reward``)
``fps``                    <-> ``control_hz``
``tasks``                  -> ``episode_meta[i]["tasks"]``; ``episode_index`` and ``name``
                              (``episode_000007``) are added to each episode's metadata
``demosift.frame_id``       <-> ``frame_ids`` (an int64 feature; absent -> ``arange``)
``demosift/episode_id``    <-> ``episode_ids`` (a column of ``meta/episodes``; absent ->
                              the frames' ``demosift.episode_id``; absent -> ``arange``).
                              LeRobot's own ``index``, ``episode_index`` and
                              ``frame_index`` stay contiguous ``0..`` as its loader needs.
``demosift.parent_episode_id``, ``demosift.parent_frames``
                           <-> a split part's ``parent_episode_id`` / ``parent_frames`` (per
                              frame, so they survive lerobot's ``delete_episodes`` and
                              ``split_dataset``, which drop the ``demosift/meta`` column)
``timestamp``, ``frame_index``, ``index``, ``task_index`` are rebuilt on writing; timestamps
that do not equal ``frame_index / fps`` are kept as the annotation ``source_timestamp``.

The original feature names are kept in ``attrs["lerobot"]`` so that writing back restores them.
``meta/demosift.json`` carries the dataset fields LeRobot has no place for (exact
``control_hz``, action bounds, provenance, attrs, filter keys as episode lists), and the
episodes parquet a ``demosift/meta`` column (each episode's metadata as JSON); LeRobot ignores
both.

Writing
-------
A written dataset is one LeRobot's loader accepts: episode indices ``0..E-1``, frame indices
``0..T-1`` per episode, global ``index`` ``0..N-1``, timestamps ``frame_index / fps``,
per-episode lengths and ``dataset_from_index`` / ``dataset_to_index`` rewritten, and
``meta/stats.json`` recomputed from the written frames (see
:mod:`demosift.data.formats.lerobot_stats`). Video features stay video: episodes that are
unchanged runs of a source episode are copied packet by packet, the others encoded with the
source's codec, pixel format and keyframe interval (:mod:`~demosift.data.formats.lerobot_video`);
other images are written as PNG in parquet (``video=True`` encodes them as video too).
The target is written beside itself and renamed into place
(:func:`~demosift.data.atomic.atomic_directory`); an existing directory is replaced only with
``overwrite=True``, and never the directory a dataset was read from.
"""

from __future__ import annotations

import json
import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from demosift.data.formats.lerobot_media import EncodedFrames
from demosift.data.frames import ConcatFrames
from demosift.data.validation import DatasetWarning, check_episode_arrays
from demosift.errors import DatasetError, FormatError, did_you_mean

if TYPE_CHECKING:
    import pyarrow as pa

    from demosift.data.demonstrations import Demonstrations

NAME = "lerobot"
EXTENSIONS: tuple[str, ...] = ()
DEMOSIFT_META = "meta/demosift.json"
DEMOSIFT_FORMAT_VERSION = 1
STANDARD_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
FRAME_ID_FEATURE = "demosift.frame_id"
"""Data column (declared in ``info.json``'s features) holding each frame's stable id."""
EPISODE_ID_FEATURE = "demosift.episode_id"
"""Data column: each frame's episode's stable id (lerobot's tools keep frame columns but drop
``meta/episodes``' demosift columns and renumber episodes)."""
PARENT_EPISODE_FEATURE = "demosift.parent_episode_id"
"""Data column: the episode a split part came from (``parent_episode_id``), -1 for none."""
PARENT_FRAMES_FEATURE = "demosift.parent_frames"
"""Data column: ``[start, stop)`` of the part's frames within its parent, ``[-1, -1]`` for none."""
ID_FEATURES = (FRAME_ID_FEATURE, EPISODE_ID_FEATURE, PARENT_EPISODE_FEATURE, PARENT_FRAMES_FEATURE)
"""demosift's id columns: read into ids and episode metadata, never into annotations."""
EPISODE_ID_COLUMN = "demosift/episode_id"
"""Column of ``meta/episodes`` holding each episode's stable id."""
OBSERVATION_PREFIX = "observation."
TIMESTAMP_TOLERANCE_S = 1e-4
"""LeRobot's default tolerance between a timestamp and ``frame_index / fps``."""


@dataclass
class RawEpisode:
    """One episode as a LeRobot directory describes it (before conversion)."""

    episode_index: int
    length: int
    tasks: list[str]
    meta: dict[str, Any] | None = None
    videos: dict[str, tuple[Path, float]] = field(default_factory=dict)
    """video key -> (mp4 file, time of the episode's first frame in it)."""
    episode_id: int | None = None
    """The stable episode id demosift stored, or None."""


@dataclass
class RawDataset:
    """A LeRobot directory read by a version-specific reader (lerobot_v3, lerobot_v21)."""

    root: Path
    info: dict[str, Any]
    episodes: list[RawEpisode]
    table: pa.Table
    """Every frame of ``episodes``; feature columns as stored."""


def detect(path: Path) -> bool:
    """True for a directory with ``meta/info.json``."""
    return path.is_dir() and (path / "meta" / "info.json").is_file()


def read_json(path: Path, root: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FormatError(
            f"{path.relative_to(root)} is missing; not a complete LeRobot dataset", path=root
        ) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FormatError(f"not valid JSON ({exc})", path=path) from None


def read_info(path: str | Path) -> dict[str, Any]:
    """The dataset's ``meta/info.json``."""
    root = Path(path)
    from demosift.data.formats.lerobot_checks import check_info

    return check_info(read_json(root / "meta" / "info.json", root), root)


# ---------------------------------------------------------------------------- reading
def load(
    path: Path,
    *,
    lazy: bool = True,
    action_key: str = "action",
    filter_key: str | None = None,
    **_: Any,
) -> Demonstrations:
    """Read a LeRobot v3.0 or v2.0/v2.1 dataset directory.

    Parameters
    ----------
    path
        The dataset's root directory (holding ``meta/info.json``).
    lazy
        Keep parquet images PNG-encoded in memory and decode rows on demand (default);
        ``False`` decodes every image at once.
    action_key
        The feature holding the actions.
    filter_key
        Read only the episodes of a filter key stored by demosift in ``meta/demosift.json``.

    Raises
    ------
    FormatError
        Missing or corrupt metadata or parquet files, an unsupported ``codebase_version``.
    MissingDependencyError
        The dataset has video features and PyAV is not installed.
    DatasetError
        An episode is inconsistent (lengths, NaN or inf, ...), named as ``episode_000007``.
    """
    from demosift.data.formats import lerobot_v3, lerobot_v21

    root = Path(path)
    if not root.is_dir():
        raise FormatError("a LeRobot dataset is a directory; this is a file", path=root)
    info = read_info(root)
    version = str(info.get("codebase_version", ""))
    if re.fullmatch(r"v3\.\d+", version):
        raw = lerobot_v3.read(root, info)
    elif version in ("v2.0", "v2.1"):
        raw = lerobot_v21.read(root, info)
    else:
        raise FormatError(
            f"LeRobot codebase_version {version or 'missing'!r} is not supported (demosift reads "
            "v2.0, v2.1 and v3.0); convert it with LeRobot's conversion scripts",
            path=root,
        )
    demos = _to_demonstrations(raw, lazy=lazy, action_key=action_key)
    if filter_key is not None:
        demos = demos.filter(filter_key)
    return demos


def _column_array(column: pa.ChunkedArray, name: str, raw: RawDataset) -> np.ndarray:
    import pyarrow as pa

    array = column.combine_chunks()
    if array.null_count:
        row = int(np.flatnonzero(np.asarray(array.is_null()))[0])
        raise DatasetError(
            f"feature {name!r} has missing values (first at flat row {row})",
            path=raw.root,
            key=name,
        )
    kind = array.type
    if pa.types.is_fixed_size_list(kind) or pa.types.is_list(kind) or pa.types.is_large_list(kind):
        if pa.types.is_fixed_size_list(kind):
            width = kind.list_size
        else:
            lengths = np.diff(np.asarray(array.offsets))
            width = int(lengths[0]) if len(lengths) else 0
            if np.any(lengths != width):
                row = int(np.flatnonzero(lengths != width)[0])
                raise DatasetError(
                    f"feature {name!r} has rows of different lengths ({width} and "
                    f"{int(lengths[row])}, flat row {row})",
                    path=raw.root,
                    key=name,
                )
        values = array.flatten()
        if pa.types.is_list(values.type) or pa.types.is_fixed_size_list(values.type):
            raise DatasetError(
                f"feature {name!r} is nested more than one level; demosift reads scalars, vectors "
                "and images",
                path=raw.root,
                key=name,
            )
        return np.asarray(values.to_numpy(zero_copy_only=False)).reshape(len(array), width)
    if pa.types.is_string(kind) or pa.types.is_large_string(kind):
        return np.asarray(array.to_pylist(), dtype=str)
    return np.asarray(array.to_numpy(zero_copy_only=False))


def _names(spec: dict[str, Any]) -> list[str] | None:
    names = spec.get("names")
    if isinstance(names, dict) and len(names) == 1:
        names = next(iter(names.values()))
    if isinstance(names, list) and all(isinstance(n, str) for n in names):
        return list(names)
    return None


def _to_demonstrations(raw: RawDataset, *, lazy: bool, action_key: str) -> Demonstrations:
    from demosift.data.demonstrations import Demonstrations
    from demosift.data.metadata import dataset_meta_from_json

    root, info, table = raw.root, raw.info, raw.table
    features: dict[str, dict[str, Any]] = info["features"]
    if action_key not in features:
        raise DatasetError(
            f"no feature {action_key!r} for the actions; features: {sorted(features)}."
            + did_you_mean(action_key, features)
            + " Pass action_key= to choose another.",
            path=root,
        )
    from demosift.data.formats import lerobot_checks as checks

    fps = float(info["fps"])
    episodes = sorted(raw.episodes, key=lambda e: e.episode_index)
    names = [f"episode_{e.episode_index:06d}" for e in episodes]
    checks.check_unique_episodes((e.episode_index for e in episodes), root, "the episode list")
    checks.check_totals(info, len(episodes), table.num_rows, root)
    for name, spec in features.items():
        if spec["dtype"] != "video" and name in table.column_names:
            checks.check_column_type(name, spec, table.schema.field(name).type, root)

    # rows in episode order, then frame order
    ep_col = _column_array(table.column("episode_index"), "episode_index", raw).astype(np.int64)
    frame_col = _column_array(table.column("frame_index"), "frame_index", raw).astype(np.int64)
    position = {e.episode_index: i for i, e in enumerate(episodes)}
    unknown = sorted(set(np.unique(ep_col).tolist()) - set(position))
    if unknown:
        raise FormatError(
            f"frames name episodes {unknown[:5]} that meta/episodes does not list", path=root
        )
    sorted_indices = np.array([e.episode_index for e in episodes], dtype=np.int64)
    ep_pos = np.searchsorted(sorted_indices, ep_col)  # episodes are sorted by episode_index
    order = np.lexsort((frame_col, ep_pos))
    if np.array_equal(order, np.arange(len(order))):
        order = None
    counts = np.bincount(ep_pos, minlength=len(episodes))
    for i, e in enumerate(episodes):
        if counts[i] != e.length:
            raise DatasetError(
                f"the episode metadata says {e.length} frames but the data files hold "
                f"{int(counts[i])}; the dataset is incomplete or inconsistent",
                path=root,
                episode=names[i],
            )
    ends = np.cumsum(counts)
    slices = [slice(int(s), int(t)) for s, t in zip(np.concatenate([[0], ends[:-1]]), ends)]

    def ordered(values: np.ndarray) -> np.ndarray:
        return values if order is None else values[order]

    labels = [(names[i], f) for i, sl in enumerate(slices) for f in range(sl.stop - sl.start)]
    frames_in_ep = np.concatenate([np.arange(sl.stop - sl.start) for sl in slices])
    checks.check_frame_columns(
        frame_index=ordered(frame_col),
        frames_in_episode=frames_in_ep,
        timestamps=ordered(_column_array(table.column("timestamp"), "timestamp", raw)),
        index=(
            ordered(_column_array(table.column("index"), "index", raw))
            if "index" in table.column_names
            else None
        ),
        fps=fps,
        labels=names,
        episode_of_row=np.repeat(np.arange(len(episodes)), counts),
        root=root,
    )
    actions = ordered(_column_array(table.column(action_key), action_key, raw))
    if actions.ndim == 1:
        actions = actions[:, None]
    observations: dict[str, Any] = {}
    annotations: dict[str, np.ndarray] = {}
    keys: dict[str, Any] = {"action": action_key, "observations": {}, "annotations": {}}
    video_keys = []
    frame_ids = None
    if FRAME_ID_FEATURE in features and FRAME_ID_FEATURE in table.column_names:
        frame_ids = ordered(_column_array(table.column(FRAME_ID_FEATURE), FRAME_ID_FEATURE, raw))
        if frame_ids.ndim == 2 and frame_ids.shape[1] == 1:
            frame_ids = frame_ids[:, 0]
        if frame_ids.ndim != 1 or frame_ids.dtype.kind not in "iu":
            raise FormatError(
                f"feature {FRAME_ID_FEATURE!r} must hold one integer per frame, got "
                f"{frame_ids.dtype} of shape {frame_ids.shape[1:]}",
                path=root,
                key=FRAME_ID_FEATURE,
            )
    stored_episode_ids = [e.episode_id for e in episodes]
    if all(i is None for i in stored_episode_ids):
        episode_ids = None
    elif any(i is None for i in stored_episode_ids):
        raise FormatError(
            f"meta/episodes column {EPISODE_ID_COLUMN!r} is missing for some episodes",
            path=root,
            episode=names[stored_episode_ids.index(None)],
            key=EPISODE_ID_COLUMN,
        )
    else:
        episode_ids = np.array(stored_episode_ids, dtype=np.int64)
    edited = str(info.get("codebase_version", "")).startswith("v3") and episode_ids is None
    per_episode = {
        name: _per_episode_column(raw, name, ordered, slices, names)
        for name in (EPISODE_ID_FEATURE, PARENT_EPISODE_FEATURE, PARENT_FRAMES_FEATURE)
        if name in features and name in table.column_names
    }
    if episode_ids is None and EPISODE_ID_FEATURE in per_episode:
        episode_ids = per_episode[EPISODE_ID_FEATURE]  # meta/episodes was rewritten
    frame_ids, episode_ids = _unique_or_none(frame_ids, episode_ids, root)
    for name, spec in features.items():
        if name == action_key or name in STANDARD_COLUMNS or name in ID_FEATURES:
            continue
        dtype = spec.get("dtype")
        is_obs = name.startswith(OBSERVATION_PREFIX)
        key = name[len(OBSERVATION_PREFIX) :] if is_obs else name
        if dtype == "video":
            video_keys.append((name, key))
            keys["observations"][key] = name
            continue
        if name not in table.column_names:
            raise FormatError(f"feature {name!r} is declared but not in the data files", path=root)
        if dtype == "image":
            column = table.column(name).combine_chunks()
            images = column.field("bytes").to_pylist()
            paths = column.field("path").to_pylist()
            if order is not None:
                images, paths = [images[r] for r in order], [paths[r] for r in order]
            checks.check_first_image(images, spec["shape"], labels, root, name)
            frames = EncodedFrames(
                images, spec["shape"], paths=paths, root=root, labels=labels, path=root, key=name
            )
            observations[key] = ConcatFrames([frames]) if lazy else frames[:]
            keys["observations"][key] = name
            continue
        values = ordered(_column_array(table.column(name), name, raw))
        if (
            values.ndim == 2
            and tuple(spec.get("shape") or ()) in ((1,), ())
            and values.shape[1] == 1
        ):
            values = values[:, 0]
        if is_obs:
            observations[key] = values
            keys["observations"][key] = name
        else:
            annotations[key] = values
            keys["annotations"][key] = name
    operators = _written_columns(annotations, keys)
    video_settings: dict[str, dict[str, Any]] = {}
    if video_keys:
        timestamps = ordered(_column_array(table.column("timestamp"), "timestamp", raw))
        for name, key in video_keys:
            observations[key], video_settings[name] = _video_frames(
                raw, name, episodes, names, [timestamps[sl] for sl in slices], fps, lazy
            )

    timestamps = ordered(_column_array(table.column("timestamp"), "timestamp", raw))
    expected = (frames_in_ep / fps).astype(np.float32)
    if not np.array_equal(timestamps.astype(np.float32), expected):
        annotations["source_timestamp"] = timestamps
        if np.any(np.abs(timestamps - expected) > TIMESTAMP_TOLERANCE_S):
            warnings.warn(
                f"file {root}: timestamps are not frame_index / fps; they are kept as the "
                "annotation 'source_timestamp' and rewritten on saving",
                DatasetWarning,
                stacklevel=3,
            )

    for i, sl in enumerate(slices):
        check_episode_arrays(
            actions[sl],
            {k: v[sl] for k, v in observations.items() if isinstance(v, np.ndarray)},
            {k: v[sl] for k, v in annotations.items()},
            path=root,
            episode=names[i],
        )

    stored = _read_demosift_meta(root)
    if stored is None and (frame_ids is not None or episode_ids is not None) and not edited:
        # meta/episodes is still demosift's (its demosift/episode_id column is there; v2.x is
        # never rewritten by lerobot's current tools): the file went missing
        raise FormatError(
            f"{DEMOSIFT_META} is missing, but the frames carry demosift's ids: the dataset was "
            "written by demosift and has lost its metadata (bounds, provenance, filter keys)",
            path=root,
            key=DEMOSIFT_META,
        )
    if stored is None and frame_ids is not None and edited:
        # meta/episodes rewritten without demosift's columns: lerobot's own tools
        # (delete_episodes, split_dataset, merge_datasets) do that. Read on with what
        # survives (frame ids, operators) and say what was lost.
        warnings.warn(
            f"file {root}: {DEMOSIFT_META} and demosift's episode columns are missing, but the "
            "frames carry demosift's ids: the dataset was written by demosift and edited by "
            "another tool (lerobot's delete_episodes or split_dataset drop them). Frame and "
            "episode ids, split parts' parents and operators are recovered from the frame "
            "columns; other episode metadata, action bounds, provenance, filter keys and the "
            "exact control_hz are lost",
            DatasetWarning,
            stacklevel=3,
        )
    lerobot_attrs = {
        "codebase_version": info.get("codebase_version"),
        "robot_type": info.get("robot_type"),
        "keys": keys,
        "names": {n: spec.get("names") for n, spec in features.items() if n not in ID_FEATURES},
        "fps": info["fps"],
        "video": video_settings,
    }
    episode_meta = []
    for i, e in enumerate(episodes):
        if e.meta is not None and not isinstance(e.meta, dict):
            raise FormatError(
                f"the demosift/meta column holds {type(e.meta).__name__}; expected a JSON object",
                path=root,
                episode=names[i],
                key="demosift/meta",
            )
        meta = dict(e.meta or {})
        if operators is not None and meta.get("operator") is None and operators[slices[i].start]:
            meta["operator"] = str(operators[slices[i].start])
        parent = per_episode.get(PARENT_EPISODE_FEATURE)
        if e.meta is None and parent is not None and parent[i] >= 0:
            meta["parent_episode_id"] = int(parent[i])
            if PARENT_FRAMES_FEATURE in per_episode:
                meta["parent_frames"] = [int(v) for v in per_episode[PARENT_FRAMES_FEATURE][i]]
        meta.update({"name": names[i], "episode_index": e.episode_index, "tasks": e.tasks})
        episode_meta.append(meta)
    if stored is not None:
        fields = dataset_meta_from_json(stored, path=root / DEMOSIFT_META)
        fields.pop("episode_meta", None)
        for k, v in fields["filter_keys"].items():
            unknown = [j for j in v if j not in position]
            if unknown:
                raise DatasetError(
                    f"filter key {k!r} names episode_index {unknown[0]}, which the dataset "
                    "does not hold",
                    path=root / DEMOSIFT_META,
                    key=k,
                )
        fields["filter_keys"] = {
            k: [position[j] for j in v] for k, v in fields["filter_keys"].items()
        }
        hz = fields.get("control_hz")
        if hz is not None and abs(hz - fps) > 1e-6 * fps:
            raise DatasetError(
                f"meta/info.json fps {info['fps']} disagrees with control_hz {hz} in "
                f"{DEMOSIFT_META}",
                path=root,
                key="fps",
            )
    else:
        state_names = _names(features.get("observation.state", {}))
        fields = {
            "control_hz": fps,
            "action_names": _names(features[action_key]),
            "attrs": {"state_names": state_names} if state_names else {},
        }
    attrs = dict(fields.get("attrs") or {})
    attrs["lerobot"] = lerobot_attrs
    fields["attrs"] = attrs
    if fields.get("action_names") is not None and len(fields["action_names"]) != actions.shape[1]:
        fields["action_names"] = None
    return Demonstrations(
        actions=actions,
        episode_ends=ends,
        observations=observations,
        annotations=annotations,
        episode_meta=episode_meta,
        source=root,
        frame_ids=frame_ids,
        episode_ids=episode_ids,
        **fields,
    )


def _per_episode_column(
    raw: RawDataset,
    name: str,
    ordered: Callable[[np.ndarray], np.ndarray],
    slices: list[slice],
    names: list[str],
) -> np.ndarray:
    """A per-frame integer column that is constant within each episode, one value per episode.

    ``E`` values (``E x k`` for a vector column); a :class:`FormatError` names the episode and
    frame where the value changes inside an episode.
    """
    values = ordered(_column_array(raw.table.column(name), name, raw))
    if values.ndim == 2 and values.shape[1] == 1:
        values = values[:, 0]
    if values.dtype.kind not in "iu" or values.ndim > 2:
        raise FormatError(
            f"feature {name!r} must hold integers, got {values.dtype} of shape {values.shape[1:]}",
            path=raw.root,
            key=name,
        )
    values = values.astype(np.int64, copy=False)
    firsts = values[[sl.start for sl in slices]]
    for i, sl in enumerate(slices):
        differs = np.flatnonzero(np.any((values[sl] != firsts[i]).reshape(len(values[sl]), -1), 1))
        if differs.size:
            raise FormatError(
                f"feature {name!r} changes inside an episode (it holds one value per episode)",
                path=raw.root,
                episode=names[i],
                frame=int(differs[0]),
                key=name,
            )
    return firsts


def _unique_or_none(
    frame_ids: np.ndarray | None, episode_ids: np.ndarray | None, root: Path
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Ids that repeat (datasets of separate origins merged by lerobot) -> fresh ones, warned."""
    out = []
    for ids, what in ((frame_ids, "frame"), (episode_ids, "episode")):
        if ids is not None and len(np.unique(ids)) < len(ids):
            warnings.warn(
                f"file {root}: demosift's {what} ids repeat (datasets of separate origins "
                f"merged, e.g. by lerobot's merge_datasets); fresh {what} ids 0.. are assigned",
                DatasetWarning,
                stacklevel=4,
            )
            ids = None
        out.append(ids)
    return out[0], out[1]


def _written_columns(annotations: dict[str, np.ndarray], keys: dict[str, Any]) -> np.ndarray | None:
    """Undo what the writer stores for lerobot's sake; returns the per-frame operator column.

    ``<name>.valid`` masks become NaN in ``<name>`` again (see ``lerobot_v3.VALID_SUFFIX``);
    the ``demosift.operator`` column is taken out of the annotations.
    """
    from demosift.data.formats.lerobot_v3 import OPERATOR_COLUMN, VALID_SUFFIX

    for name in [k for k in annotations if k.endswith(VALID_SUFFIX)]:
        base = name[: -len(VALID_SUFFIX)]
        valid, values = annotations[name], annotations.get(base)
        if (
            values is None
            or valid.dtype != bool
            or values.dtype.kind != "f"
            or valid.shape != values.shape
        ):
            continue
        annotations[base] = np.where(valid, values, np.nan).astype(values.dtype)
        del annotations[name]
        keys["annotations"].pop(name, None)
    operators = annotations.pop(OPERATOR_COLUMN, None)
    keys["annotations"].pop(OPERATOR_COLUMN, None)
    return operators


def _video_frames(
    raw: RawDataset,
    name: str,
    episodes: list[RawEpisode],
    labels: list[str],
    timestamps: list[np.ndarray],
    fps: float,
    lazy: bool,
) -> tuple[Any, dict[str, Any]]:
    """One video feature's frames: lazy per-episode views (or decoded), and its settings."""
    from demosift.data.formats.lerobot_video import VideoEpisode, VideoFile

    spec = raw.info["features"][name]
    hint = (spec.get("info") or {}).get("video.codec")
    files: dict[Path, VideoFile] = {}
    parts = []
    for e, label, times in zip(episodes, labels, timestamps):
        if name not in e.videos:
            raise FormatError(
                f"no video file recorded for feature {name!r}", path=raw.root, episode=label
            )
        file, start = e.videos[name]
        if file not in files:
            files[file] = VideoFile.probe(file, hint)
        parts.append(
            VideoEpisode(
                files[file],
                start,
                times,
                tolerance_s=max(TIMESTAMP_TOLERANCE_S, 0.5 / fps),
                path=raw.root,
                episode=label,
                key=name,
            )
        )
    settings = next(iter(files.values())).settings
    frames: Any = ConcatFrames(parts)
    if not lazy:  # one array filled episode by episode (no second copy for concatenating)
        out = np.empty(frames.shape, dtype=np.uint8)
        start = 0
        for part in parts:
            out[start : start + len(part)] = part[:]
            start += len(part)
        frames = out
    record = {
        "codec": settings.codec,
        "pix_fmt": settings.pix_fmt,
        "gop": settings.gop,
        "crf": settings.crf,  # None where the stream does not state it (AV1)
    }
    return frames, record


def _read_demosift_meta(root: Path) -> dict[str, Any] | None:
    path = root / DEMOSIFT_META
    if not path.is_file():
        return None
    meta = read_json(path, root)
    if not isinstance(meta, dict):
        raise FormatError(f"{DEMOSIFT_META} must hold a JSON object", path=root)
    version = meta.get("format_version")
    if version != DEMOSIFT_FORMAT_VERSION or isinstance(version, bool):
        raise FormatError(
            f"{DEMOSIFT_META} has format_version {version!r}; this demosift reads "
            f"{DEMOSIFT_FORMAT_VERSION}; upgrade demosift",
            path=root,
        )
    return meta


# ---------------------------------------------------------------------------- writing
def save(
    demos: Demonstrations,
    path: Path,
    *,
    overwrite: bool = False,
    task: str | None = None,
    robot_type: str | None = None,
    data_file_mb: float = 100.0,
    chunks_size: int = 1000,
    progress: Callable[[int, int], None] | None = None,
    video: bool | None = None,
    **_: Any,
) -> Path:
    """Write ``demos`` as a LeRobot v3.0 directory (see the module docstring).

    Parameters
    ----------
    demos
        The dataset; lazy images are read and encoded one episode at a time.
    path
        The target directory; written beside itself and renamed into place.
    overwrite
        Replace an existing directory (never the one ``demos`` was read from).
    task
        Task string for episodes whose metadata has no ``tasks``; default
        ``attrs["task"]``, else ``attrs["env_id"]``, else ``"demonstration"``.
    robot_type
        ``robot_type`` in ``meta/info.json``; default the source's, else None.
    data_file_mb
        Start a new ``data/chunk-XXX/file-YYY.parquet`` once a file reaches this size.
    chunks_size
        Files per ``chunk-XXX`` directory.
    progress
        Called as ``progress(episodes_written, n_episodes)``.
    video
        Image observations as mp4 video features (True), as PNG in parquet (False), or as
        the source stored them (None, default: video features stay video).
    """
    from demosift.data.formats import lerobot_v3

    return lerobot_v3.write(
        demos,
        Path(path),
        overwrite=overwrite,
        task=task,
        robot_type=robot_type,
        data_file_bytes=int(data_file_mb * 1024 * 1024),
        chunks_size=chunks_size,
        progress=progress,
        video=video,
    )
