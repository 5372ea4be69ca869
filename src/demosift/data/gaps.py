"""Removing frames without hiding the gap from sequence models.

A chunking policy (ACT, diffusion policy) trains on windows of consecutive frames: LeRobot's
``delta_timestamps`` ask for the frames at ``t + delta`` of the same episode, padding at the
episode's ends. If frames are cut out of the middle of an episode and the rest is joined, such
windows silently span the cut as if the frames were consecutive. So demosift removes frames in one
of two ways that keep every window true (``gaps=``):

``"split"`` (default)
    an episode is split at every run of removed frames inside it; each part is an episode of its
    own, with a fresh episode id and ``parent_episode_id`` / ``parent_frames`` (``[start, stop)``
    within the parent) in its metadata (:meth:`Demonstrations.keep_frames` with
    ``split_gaps=True``). Removed frames at an episode's start or end just shorten it. Windows
    then stop at the cut, as they stop at any episode's end. Every format writes the parts as
    episodes (robomimic ``demo_N`` groups, LeRobot episodes).
``"mask"``
    no frame is removed; the annotation ``sample_weight`` (float32, 1 = keep, 0 = would have been
    removed) says which frames to leave out of the loss, so windows still see true neighbours.
    An existing ``sample_weight`` is multiplied.

``"join"`` is the old behaviour (frames removed, the rest of the episode joined up); it is kept
for comparison only and warns.

:func:`window_rows` computes LeRobot's ``delta_timestamps`` windows over flat rows, so a test (or
a user) can check which original frames a window shows.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from demosift.errors import ConfigError, did_you_mean

if TYPE_CHECKING:
    from demosift.data.demonstrations import Demonstrations

GAP_MODES = ("split", "mask", "join")
SAMPLE_WEIGHT = "sample_weight"


def remove_frames(
    demos: Demonstrations, remove: Any, *, gaps: str = "split", reason: str = "frames removed"
) -> Demonstrations:
    """Remove (or, with ``gaps="mask"``, mark) the frames where ``remove`` is True.

    Parameters
    ----------
    demos
        The dataset; never modified.
    remove
        N booleans, True for frames to take out.
    gaps
        ``"split"`` episodes at the gaps, ``"mask"`` them with ``sample_weight`` (see the module
        docstring), or ``"join"`` (the old behaviour; warns).
    reason
        Recorded in ``provenance``.
    """
    if gaps not in GAP_MODES:
        raise ConfigError(
            f"gaps must be one of {GAP_MODES}, got {gaps!r}." + did_you_mean(str(gaps), GAP_MODES)
        )
    remove = np.asarray(remove, dtype=bool).reshape(-1)
    if remove.shape != (demos.n_frames,):
        raise ValueError(f"remove mask has {remove.size} rows, expected {demos.n_frames}")
    from demosift.data.demonstrations import _stamp

    if gaps == "split":
        return demos.keep_frames(~remove, reason=reason, split_gaps=True)
    if gaps == "join":
        inside = interior_gaps(demos, ~remove)
        if inside:
            warnings.warn(
                f"{inside} runs of removed frames lie inside episodes and are joined up: "
                "sequence windows (delta_timestamps) will span them as if the frames were "
                "consecutive; use gaps='split' or gaps='mask'",
                UserWarning,
                stacklevel=2,
            )
        return demos.keep_frames(~remove, reason=reason)
    weight = (~remove).astype(np.float32)
    if SAMPLE_WEIGHT in demos.annotations:
        weight = weight * np.asarray(demos.annotations[SAMPLE_WEIGHT], dtype=np.float32)
    step = {
        "step": "mask_frames",
        "reason": reason,
        "frames_masked": int(remove.sum()),
        "annotation": SAMPLE_WEIGHT,
    }
    return demos.with_annotations(**{SAMPLE_WEIGHT: weight}).with_meta(
        provenance=[*demos.provenance, _stamp(step)]
    )


def interior_gaps(demos: Demonstrations, keep: Any) -> int:
    """How many runs of dropped frames lie strictly inside an episode (kept frames both sides)."""
    keep = np.asarray(keep, dtype=bool)
    count = 0
    for sl in demos.episode_slices():
        kept = np.flatnonzero(keep[sl])
        if kept.size > 1:
            count += int(np.count_nonzero(np.diff(kept) > 1))
    return count


def window_rows(demos: Demonstrations, deltas: Any) -> tuple[np.ndarray, np.ndarray]:
    """LeRobot's ``delta_timestamps`` windows as flat rows: ``(rows, is_pad)``, both N x W.

    ``deltas`` are offsets in frames (``delta_timestamps`` times fps). A query outside its
    episode is clamped to the episode's first or last frame and marked in ``is_pad``, as
    LeRobot's ``LeRobotDataset`` does.
    """
    deltas = np.asarray(deltas, dtype=np.int64).reshape(1, -1)
    starts = demos.episode_starts[demos.episode_index][:, None]
    stops = demos.episode_ends[demos.episode_index][:, None]
    wanted = np.arange(demos.n_frames, dtype=np.int64)[:, None] + deltas
    rows = np.clip(wanted, starts, stops - 1)
    return rows, rows != wanted
