"""Checks that a :class:`~demosift.data.demonstrations.Demonstrations` is consistent.

Each failure raises :class:`~demosift.errors.DatasetError` naming the file, the episode and the
frame, and saying what to do. Actions outside the declared bounds only warn, with counts.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from demosift.data.frames import ConcatFrames, iter_batches
from demosift.errors import DatasetError

if TYPE_CHECKING:
    from demosift.data.demonstrations import Demonstrations


class DatasetWarning(UserWarning):
    """Something in a dataset is suspicious but usable (e.g. actions outside the bounds)."""


def _first_bad_row(values: np.ndarray) -> int | None:
    bad = ~np.isfinite(values.reshape(len(values), -1)).all(axis=1)
    return int(np.argmax(bad)) if bad.any() else None


def check_episode_arrays(
    actions: np.ndarray,
    observations: Mapping[str, Any],
    annotations: Mapping[str, Any] | None = None,
    *,
    path: object | None = None,
    episode: int | str | None = None,
) -> None:
    """Check one episode's arrays as stored, before a reader concatenates episodes.

    Readers call this per episode so that an error names the episode as the file names it
    (``demo_7``, ``episode_000007``) rather than a position in the flat arrays.

    Parameters
    ----------
    actions
        T x d actions of the episode.
    observations, annotations
        name -> T-row arrays (numpy arrays, or lazily read arrays with ``shape`` and ``dtype``;
        those are checked for length only, never read).
    path, episode
        Named in the error message.

    Raises
    ------
    DatasetError
        Actions not a non-empty T x d numeric array; an empty episode; an observation or
        annotation with a different number of rows than the actions; NaN or inf in the actions
        or in an in-memory floating-point observation (naming the first bad frame).
    """
    acts = np.asarray(actions)
    if acts.ndim != 2:
        raise DatasetError(
            f"actions must be a T x d array, got shape {acts.shape}",
            path=path,
            episode=episode,
            key="actions",
        )
    if acts.dtype.kind not in "iuf":
        raise DatasetError(
            f"actions must be real numbers, got dtype {acts.dtype}",
            path=path,
            episode=episode,
            key="actions",
        )
    if len(acts) == 0:
        raise DatasetError(
            "episode is empty (0 frames); drop it or re-record it", path=path, episode=episode
        )
    if acts.shape[1] == 0:
        raise DatasetError("actions have 0 dimensions", path=path, episode=episode, key="actions")
    row = _first_bad_row(acts) if np.issubdtype(acts.dtype, np.floating) else None
    if row is not None:
        raise DatasetError(
            "actions contain NaN or inf; fix or drop this frame (demosift never guesses a value)",
            path=path,
            episode=episode,
            frame=row,
            key="actions",
        )
    for kind, mapping in (("observation", observations), ("annotation", annotations or {})):
        for key, arr in mapping.items():
            if len(arr) != len(acts):
                raise DatasetError(
                    f"{kind} {key!r} has {len(arr)} frames but actions have {len(acts)}; "
                    "every key needs one row per frame (is the recording cut short?)",
                    path=path,
                    episode=episode,
                    key=key,
                )
    for key, arr in observations.items():
        if isinstance(arr, np.ndarray) and np.issubdtype(arr.dtype, np.floating):
            row = _first_bad_row(arr)
            if row is not None:
                raise DatasetError(
                    f"observation {key!r} contains NaN or inf; fix or drop this frame",
                    path=path,
                    episode=episode,
                    frame=row,
                    key=key,
                )


def validate(demos: Demonstrations) -> None:
    """Raise :class:`DatasetError` on the first inconsistency; warn on out-of-bounds actions."""
    src = demos.source
    ends = demos.episode_ends
    n = demos.n_frames
    if len(ends) == 0:
        raise DatasetError("the dataset has no episodes; record or select at least one", path=src)
    lengths = np.diff(np.concatenate([[0], ends]))
    if np.any(lengths <= 0):
        i = int(np.argmax(lengths <= 0))
        raise DatasetError(
            "episode is empty (0 frames); drop it or re-record it",
            path=src,
            episode=demos.episode_label(i),
        )
    if ends[-1] != n:
        raise DatasetError(
            f"episode ends stop at frame {ends[-1]} but there are {n} action rows", path=src
        )
    if demos.action_dim == 0:
        raise DatasetError("actions have 0 dimensions", path=src, key="actions")
    bad = _first_bad_row(demos.actions)
    if bad is not None:
        _raise_nonfinite(demos, bad, "actions")
    for kind, mapping in (("observation", demos.observations), ("annotation", demos.annotations)):
        for key, arr in mapping.items():
            if len(arr) != n:
                _raise_ragged(demos, kind, key, len(arr))
    for key, arr in demos.observations.items():
        if not np.issubdtype(arr.dtype, np.floating):
            continue
        if isinstance(arr, ConcatFrames):
            offset = 0
            for block in iter_batches(arr, 4096):
                row = _first_bad_row(block)
                if row is not None:
                    _raise_nonfinite(demos, offset + row, key)
                offset += len(block)
        else:
            row = _first_bad_row(np.asarray(arr))
            if row is not None:
                _raise_nonfinite(demos, row, key)
    d = demos.action_dim
    for name, bound in (("action_low", demos.action_low), ("action_high", demos.action_high)):
        if bound is not None and bound.shape != (d,):
            raise DatasetError(
                f"{name} has {bound.size} values for {d} action dimensions", path=src, key=name
            )
    if len(demos.action_names) != d:
        raise DatasetError(
            f"{len(demos.action_names)} action names for {d} action dimensions",
            path=src,
            key="action_names",
        )
    if (
        demos.action_low is not None
        and demos.action_high is not None
        and demos.action_low.shape == demos.action_high.shape
        and np.any(demos.action_low > demos.action_high)
    ):
        j = int(np.argmax(demos.action_low > demos.action_high))
        raise DatasetError(
            f"action_low > action_high for {demos.action_names[j]!r} "
            f"({demos.action_low[j]} > {demos.action_high[j]}); swap or fix the bounds",
            path=src,
            key="action_low",
        )
    _check_episode_meta(demos)
    for name, idx in demos.filter_keys.items():
        if idx.size and (idx.min() < 0 or idx.max() >= demos.n_episodes):
            raise DatasetError(
                f"filter key {name!r} names episodes outside [0, {demos.n_episodes})",
                path=src,
                key=name,
            )
    _warn_out_of_bounds(demos)


_META_TYPES: dict[str, tuple[tuple[type, ...], str]] = {
    "operator": ((str, type(None)), "a string or null"),
    "index": ((int,), "an integer"),
    "success": ((bool, type(None)), "true, false or null"),
    "source": ((str,), "a string"),
    "name": ((str,), "a string"),
}


def _check_episode_meta(demos: Demonstrations) -> None:
    """The documented per-episode fields have their documented types."""
    for i, meta in enumerate(demos.episode_meta):
        for key, (types, what) in _META_TYPES.items():
            if key not in meta:
                continue
            value = meta[key]
            ok = isinstance(value, types) and not (key == "index" and isinstance(value, bool))
            if key == "index" and isinstance(value, np.integer):
                ok = True
            if key == "success" and isinstance(value, np.bool_):
                ok = True
            if not ok:
                raise DatasetError(
                    f"episode metadata {key!r} is {value!r:.40}; it must be {what}",
                    path=demos.source,
                    episode=demos.episode_label(i) if key != "name" else i,
                    key=key,
                )


def _raise_nonfinite(demos: Demonstrations, row: int, key: str) -> None:
    ep, fr = demos.locate(row)
    raise DatasetError(
        f"{key} contain NaN or inf; fix or drop this frame (demosift never guesses a value)",
        path=demos.source,
        episode=demos.episode_label(int(ep)),
        frame=int(fr),
        key=key,
    )


def _raise_ragged(demos: Demonstrations, kind: str, key: str, rows: int) -> None:
    raise DatasetError(
        f"{kind} {key!r} has {rows} rows but actions have {demos.n_frames}; "
        "every key needs one row per frame",
        path=demos.source,
        key=key,
    )


def _warn_out_of_bounds(demos: Demonstrations) -> None:
    low, high = demos.action_low, demos.action_high
    if low is None and high is None:
        return
    acts = demos.actions
    below = acts < low if low is not None else np.zeros_like(acts, dtype=bool)
    above = acts > high if high is not None else np.zeros_like(acts, dtype=bool)
    outside = below | above
    if outside.any():
        rows = np.flatnonzero(outside.any(axis=1))
        ep, fr = demos.locate(rows[0])
        per_dim = ", ".join(
            f"{name}: {int(c)}" for name, c in zip(demos.action_names, outside.sum(axis=0)) if c
        )
        where = f"file {demos.source}: " if demos.source else ""
        warnings.warn(
            f"{where}{len(rows)} frames have actions outside the declared bounds ({per_dim}); "
            f"first at episode {demos.episode_label(int(ep))}, frame {int(fr)}. "
            "Cleaning methods clip their outputs to the bounds.",
            DatasetWarning,
            stacklevel=3,
        )
