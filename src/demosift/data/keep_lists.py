"""Episode decisions as the user's own tools take them: a keep list and ready commands.

When a cleaning run drops whole episodes, a user may rather apply that decision with the tools
they already use than train on demosift's rewrite. :func:`episode_decisions` compares the
source dataset with the cleaned one by stable episode ids (an episode split at removed frames
counts as kept: its parts name it as ``parent_episode_id``); :func:`write_keep_list` writes,
beside the output,

``<output>.keep.json``
    the source, its format, the kept and dropped episodes (source indices and names);
``<output>.commands.txt``
    the commands that apply it: ``HF_LEROBOT_HOME=<parent> lerobot-edit-dataset --repo_id
    <name> --new_repo_id <name>_demosift --operation.type delete_episodes
    --operation.episode_indices "[...]"`` (a new dataset beside the source; with ``--root``,
    lerobot 0.4.4 would write it inside the source directory), ``lerobot-train ...
    --dataset.episodes "[...]"`` (train on the kept episodes, nothing rewritten), and for
    robomimic files a filter key (``create_hdf5_filter_key``, then
    ``train.hdf5_filter_key=demosift_keep``).

Only episode-level decisions travel this way; frame-level ones (frames removed, episodes split,
actions corrected) need demosift's output, and the commands file says how many there were.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from demosift.data.atomic import atomic_file

if TYPE_CHECKING:
    from demosift.data.demonstrations import Demonstrations

FILTER_KEY = "demosift_keep"


@dataclass
class EpisodeDecisions:
    """Which source episodes a cleaning run kept, by source position."""

    kept: np.ndarray
    dropped: np.ndarray
    changed: np.ndarray
    """Kept episodes whose frames or actions the run changed (split, trimmed, corrected)."""
    indices: list[int]
    """Each source episode's index in its own file (LeRobot ``episode_index``, robomimic N)."""
    names: list[str]

    def to_json(self) -> dict[str, Any]:
        return {
            "episodes": len(self.indices),
            "keep": [self.indices[i] for i in self.kept],
            "drop": [self.indices[i] for i in self.dropped],
            "keep_names": [self.names[i] for i in self.kept],
            "drop_names": [self.names[i] for i in self.dropped],
            "changed_but_kept": [self.indices[i] for i in self.changed],
        }


def _source_index(meta: dict[str, Any], position: int) -> tuple[int, str]:
    name = meta.get("name")
    if isinstance(meta.get("episode_index"), int):
        index = int(meta["episode_index"])
    elif isinstance(name, str) and name.rsplit("_", 1)[-1].isdigit():
        index = int(name.rsplit("_", 1)[-1])
    else:
        index = position
    return index, str(name) if name else str(index)


def _parent_link(meta: dict[str, Any]) -> tuple[int, tuple[int, ...]] | None:
    """A split part's ``(parent_episode_id, parent_frames)``; None for an unsplit episode."""
    parent = meta.get("parent_episode_id")
    if parent is None:
        return None
    return int(parent), tuple(int(v) for v in meta.get("parent_frames") or ())


def episode_decisions(source: Demonstrations, cleaned: Demonstrations) -> EpisodeDecisions:
    """Compare ``cleaned`` with the ``source`` it came from, episode by episode (by id)."""
    # an episode of the source survives when `cleaned` holds its id with the same parent link
    # (None, or the link an earlier split gave it); a part split now has a fresh id (which may
    # equal the id of an episode dropped earlier) and a new link: it counts through its parent
    links = {int(e): _parent_link(m) for e, m in zip(source.episode_ids, source.episode_meta)}
    survivors: set[int] = set()
    parents: set[int] = set()
    for e, m in zip(cleaned.episode_ids.tolist(), cleaned.episode_meta):
        if e in links and links[e] == _parent_link(m):
            survivors.add(e)
        elif m.get("parent_episode_id") is not None:
            parents.add(int(m["parent_episode_id"]))
    ids = source.episode_ids.tolist()
    kept_mask = np.array([i in survivors or i in parents for i in ids], dtype=bool)
    changed = np.zeros(source.n_episodes, dtype=bool)
    where = {int(e): j for j, e in enumerate(cleaned.episode_ids) if int(e) in survivors}
    lengths = cleaned.episode_lengths
    for pos, episode_id in enumerate(ids):
        if episode_id in parents:
            changed[pos] = True
        elif episode_id in where:
            j = where[episode_id]
            sl, out = source.episode_slices()[pos], cleaned.episode_slices()[j]
            changed[pos] = lengths[j] != sl.stop - sl.start or not np.array_equal(
                source.actions[sl], cleaned.actions[out]
            )
    labels = [_source_index(m, i) for i, m in enumerate(source.episode_meta)]
    return EpisodeDecisions(
        kept=np.flatnonzero(kept_mask),
        dropped=np.flatnonzero(~kept_mask),
        changed=np.flatnonzero(changed & kept_mask),
        indices=[i for i, _ in labels],
        names=[n for _, n in labels],
    )


def commands(decisions: EpisodeDecisions, source_path: Path, source_format: str) -> str:
    """The ready commands that apply ``decisions`` to the source with the user's own tools."""
    d = decisions.to_json()
    root = Path(source_path).resolve()
    lines = [
        f"# demosift: {len(d['drop'])} of {d['episodes']} episodes dropped from {root}",
        f"# keep ({len(d['keep'])}): {d['keep']}",
        f"# drop ({len(d['drop'])}): {d['drop']}",
    ]
    if d["changed_but_kept"]:
        lines.append(
            f"# {len(d['changed_but_kept'])} kept episodes were also changed frame by frame "
            "(frames removed, split, trimmed or actions corrected); these commands apply only "
            "the episode drops: use demosift's output for the rest"
        )
    if source_format == "lerobot":
        home, name = root.parent, root.name
        lines += [
            "",
            f"# LeRobot: a new dataset {home / (name + '_demosift')} without the dropped "
            "episodes (yours is not changed)",
            f"HF_LEROBOT_HOME={home} lerobot-edit-dataset --repo_id {name} "
            f"--new_repo_id {name}_demosift --operation.type delete_episodes "
            f'--operation.episode_indices "{d["drop"]}"',
            "",
            "# LeRobot: or train on the kept episodes only, nothing rewritten",
            f"HF_LEROBOT_HOME={home} lerobot-train --dataset.repo_id {name} "
            f'--dataset.episodes "{d["keep"]}" ...',
        ]  # fmt: skip
    elif source_format == "hdf5":
        names = d["keep_names"]
        lines += [
            "",
            f"# robomimic: a filter key '{FILTER_KEY}' listing the kept demos (writes mask/"
            f"{FILTER_KEY} into {root.name}; copy the file first to keep it untouched)",
            "python -c \"from robomimic.utils.file_utils import create_hdf5_filter_key; "
            f"create_hdf5_filter_key('{root}', {names}, '{FILTER_KEY}')\"",
            f"# then train with: config.train.hdf5_filter_key = '{FILTER_KEY}'",
        ]  # fmt: skip
    return "\n".join(lines) + "\n"


def write_keep_list(
    source: Demonstrations,
    cleaned: Demonstrations,
    output: str | Path,
    *,
    source_path: str | Path,
    source_format: str,
    why: dict[str, Any] | None = None,
) -> tuple[Path, Path]:
    """Write ``<output>.keep.json`` and ``<output>.commands.txt`` beside ``output`` (atomically).

    Returns the two paths.
    """
    output = Path(output)
    decisions = episode_decisions(source, cleaned)
    record = {
        "source": str(Path(source_path).resolve()),
        "format": source_format,
        **decisions.to_json(),
        "why": why or {},
    }
    keep_path = output.with_name(output.name + ".keep.json")
    commands_path = output.with_name(output.name + ".commands.txt")
    with atomic_file(keep_path) as tmp:
        tmp.write_text(json.dumps(record, indent=1))
    with atomic_file(commands_path) as tmp:
        tmp.write_text(commands(decisions, Path(source_path), source_format))
    return keep_path, commands_path
