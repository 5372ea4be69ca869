"""LeRobot v2.0 / v2.1 directories (read only): ``meta/episodes.jsonl``, one parquet per episode.

Layout::

    meta/info.json          codebase_version "v2.1", fps, features, data_path, video_path
    meta/episodes.jsonl     {"episode_index", "tasks", "length"} per line
    meta/tasks.jsonl        {"task_index", "task"} per line
    meta/episodes_stats.jsonl (v2.1) / meta/stats.json (v2.0)   not read: demosift recomputes
    data/chunk-000/episode_000007.parquet
    videos/chunk-000/<video_key>/episode_000007.mp4   (video features; each starts at t = 0)
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from demosift.data.formats import lerobot_checks as checks
from demosift.data.formats.lerobot import RawDataset, RawEpisode
from demosift.data.formats.lerobot_v3 import _read_parquet, concat_data
from demosift.data.metadata import is_integer
from demosift.errors import DatasetError, FormatError

DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
VIDEO_PATH = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"


def _read_jsonl(path: Path, root: Path) -> list[Any]:
    if not path.is_file():
        raise FormatError(
            f"{path.relative_to(root)} is missing; not a complete LeRobot v2 dataset", path=root
        )
    try:
        text = path.read_text()
    except UnicodeDecodeError as exc:
        raise FormatError(f"not UTF-8 text ({exc})", path=path) from None
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError as exc:
            raise FormatError(f"line {number} is not valid JSON ({exc})", path=path) from None
    return rows


def read_tasks(root: Path) -> dict[int, str]:
    """``meta/tasks.jsonl``: task_index -> task."""
    tasks: dict[int, str] = {}
    for row in _read_jsonl(root / "meta" / "tasks.jsonl", root):
        index = row.get("task_index") if isinstance(row, dict) else None
        text = row.get("task") if isinstance(row, dict) else None
        if not is_integer(index) or not isinstance(text, str) or index in tasks:
            raise FormatError(
                f"meta/tasks.jsonl entry {str(row)[:60]!r} needs a unique integer task_index "
                "and a task string",
                path=root,
            )
        tasks[index] = text
    return tasks


def read(root: Path, info: dict[str, Any]) -> RawDataset:
    """Read a v2.0/v2.1 directory into a :class:`~.lerobot.RawDataset`."""
    rows = _read_jsonl(root / "meta" / "episodes.jsonl", root)
    if not rows:
        raise DatasetError("meta/episodes.jsonl lists no episodes", path=root)
    rows = [checks.check_episode_row(r, root, "meta/episodes.jsonl") for r in rows]
    checks.check_unique_episodes((r["episode_index"] for r in rows), root, "meta/episodes.jsonl")
    tasks = read_tasks(root)
    checks.check_tasks(tasks, info, (r.get("tasks") or [] for r in rows), root)
    chunks_size = int(info.get("chunks_size") or 1000)
    data_path = info.get("data_path") or DATA_PATH
    video_path = info.get("video_path") or VIDEO_PATH
    features = info["features"]
    video_keys = [k for k, spec in features.items() if spec.get("dtype") == "video"]
    columns = [k for k in features if k not in video_keys]
    episodes, tables = [], []
    for row in rows:
        index, length = int(row["episode_index"]), int(row["length"])
        chunk = index // chunks_size
        path = root / data_path.format(episode_chunk=chunk, episode_index=index)
        table = _read_parquet(path, root)
        missing = [c for c in columns if c not in table.column_names]
        if missing:
            raise FormatError(f"data file lacks the columns {missing}", path=path)
        tables.append(table.select(columns))
        videos = {
            key: (
                root / video_path.format(episode_chunk=chunk, video_key=key, episode_index=index),
                0.0,
            )
            for key in video_keys
        }
        episodes.append(
            RawEpisode(
                episode_index=index,
                length=length,
                tasks=list(row.get("tasks") or []),
                videos=videos,
            )
        )
    table = concat_data(tables, root)
    return RawDataset(root=root, info=info, episodes=episodes, table=table)
