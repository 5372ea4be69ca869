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

from demosift.data.formats.lerobot import RawDataset, RawEpisode
from demosift.data.formats.lerobot_v3 import _read_parquet, concat_data
from demosift.errors import DatasetError, FormatError

DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
VIDEO_PATH = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"


def _read_jsonl(path: Path, root: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        raise FormatError(
            f"{path.relative_to(root)} is missing; not a complete LeRobot v2 dataset", path=root
        )
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError as exc:
            raise FormatError(f"line {number} is not valid JSON ({exc})", path=path) from None
    return rows


def read(root: Path, info: dict[str, Any]) -> RawDataset:
    """Read a v2.0/v2.1 directory into a :class:`~.lerobot.RawDataset`."""
    rows = _read_jsonl(root / "meta" / "episodes.jsonl", root)
    if not rows:
        raise DatasetError("meta/episodes.jsonl lists no episodes", path=root)
    chunks_size = int(info.get("chunks_size") or 1000)
    data_path = info.get("data_path") or DATA_PATH
    video_path = info.get("video_path") or VIDEO_PATH
    features = info["features"]
    video_keys = [k for k, spec in features.items() if spec.get("dtype") == "video"]
    columns = [k for k in features if k not in video_keys]
    episodes, tables = [], []
    for row in rows:
        try:
            index, length = int(row["episode_index"]), int(row["length"])
        except (KeyError, TypeError, ValueError) as exc:
            raise FormatError(f"meta/episodes.jsonl entry lacks {exc}", path=root) from None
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
        tasks = row.get("tasks") or []
        episodes.append(
            RawEpisode(
                episode_index=index,
                length=length,
                tasks=[str(t) for t in tasks],
                videos=videos,
            )
        )
    table = concat_data(tables, root)
    return RawDataset(root=root, info=info, episodes=episodes, table=table)
