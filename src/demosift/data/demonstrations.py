"""The one in-memory model of a demonstration dataset: :class:`Demonstrations` and :class:`Episode`.

Frames are stored as **flat arrays**, all episodes end to end, plus ``episode_ends`` (the
exclusive end row of each episode). Vectorised work runs over the flat arrays; per-episode work
uses :meth:`Demonstrations.episode` or :meth:`Demonstrations.episode_slices`.

Array contract (N frames, E episodes, d action dimensions)
----------------------------------------------------------
``actions``            N x d float32, the demonstrated controls ``u_H``
``observations[key]``  N-row arrays (``state`` N x k float, ``image`` N x H x W x 3 uint8, ...);
                       a numpy array or a lazily read :class:`~demosift.data.frames.ConcatFrames`
``annotations[key]``   N-row arrays: ``original_actions`` (N x d), ``cv_error`` (N,),
                       ground-truth ``mistake`` codes (N, int8; see :mod:`demosift.data.labels`)
``episode_ends``       E int64, strictly increasing, last == N
``episode_meta``       E dicts: ``operator`` (str or None), ``index`` (int), ``success``
                       (bool or None), ``source`` (str), plus any JSON-able extras

Stable ids: ``frame_ids`` (N int64, unique) and ``episode_ids`` (E int64, unique) name every
frame and episode; a dataset built from arrays gets ``arange``. Every derived dataset keeps the
ids of the frames and episodes it keeps (:meth:`Demonstrations.select`,
:meth:`~Demonstrations.keep_frames`, :meth:`~Demonstrations.with_actions`, ``groupby``,
``concatenate``); an episode split in two at a gap (``keep_frames(..., split_gaps=True)``) gets
fresh episode ids and records ``parent_episode_id`` and ``parent_frames`` (its original frame
range ``[start, stop)``) in its meta. Every format writes and reads them. Reports of successive
steps join on ids (:meth:`Demonstrations.rows_of`, :meth:`Demonstrations.episodes_of`), never on
row positions.

Dataset metadata: ``control_hz``, ``action_low`` / ``action_high`` (d,), ``action_names`` (d),
``provenance`` (list of processing steps), ``filter_keys`` (name -> episode positions, robomimic
masks), ``attrs`` (other JSON-able metadata, e.g. ``env_id``, ``label_names``).

Objects are treated as immutable: every method returns a new :class:`Demonstrations` sharing
unchanged arrays with its parent; the arrays it owns are marked read-only.
"""

from __future__ import annotations

import copy
import datetime as _dt
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from demosift.data.frames import FrameArray, as_numpy, concat_frame_arrays, take_rows
from demosift.errors import DatasetError, did_you_mean

META_KEYS = ("operator", "index", "success", "source")


def _readonly(array: np.ndarray) -> np.ndarray:
    """A read-only array nobody else can change: writable input is copied, read-only shared.

    Actions and annotations are small, so owning them costs little and makes "inputs are never
    mutated" hold both ways (the caller's later writes cannot reach the dataset).
    """
    view = np.array(array, copy=True) if array.flags.writeable else array.view()
    view.flags.writeable = False
    return view


def _frame_array(value: Any) -> FrameArray:
    """Observations are shared, not copied (images can be gigabytes); marked read-only."""
    from demosift.data.frames import ConcatFrames

    if isinstance(value, ConcatFrames):
        return value
    view = np.asarray(value).view()
    view.flags.writeable = False
    return view


@dataclass
class Episode:
    """One demonstration: a view of a :class:`Demonstrations`' rows for one episode.

    Attributes
    ----------
    actions
        T x d float32 controls.
    observations
        name -> T-row array (read from disk when the dataset is lazy).
    annotations
        name -> T-row array.
    meta
        ``operator``, ``index``, ``success``, ``source`` and any extras.
    frame_ids, episode_id
        The stable ids of the episode's frames and of the episode (None when built by hand).
    """

    actions: np.ndarray
    observations: dict[str, Any] = field(default_factory=dict)
    annotations: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    frame_ids: np.ndarray | None = None
    episode_id: int | None = None

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def operator(self) -> str | None:
        return self.meta.get("operator")

    @property
    def index(self) -> int | None:
        return self.meta.get("index")

    @property
    def success(self) -> bool | None:
        return self.meta.get("success")


class Demonstrations:
    """An ordered set of demonstration episodes stored as flat frame arrays.

    Parameters
    ----------
    actions
        N x d controls (converted to float32).
    episode_ends
        E exclusive end rows, strictly increasing, the last equal to N.
    observations, annotations
        name -> N-row arrays.
    episode_meta
        E dicts of per-episode metadata (see the module docstring); defaults fill ``index``.
    control_hz
        Control rate in Hz (the Chuck et al. task: one step per 0.35 s, 1/0.35 Hz).
    action_low, action_high
        Declared per-dimension action bounds, or None.
    action_names
        Names of the action dimensions; default ``a0``, ``a1``, ...
    provenance
        Processing steps so far (dicts), oldest first.
    filter_keys
        Named episode subsets (robomimic ``mask/<name>``): name -> episode positions.
    attrs
        Other JSON-able dataset metadata.
    source
        Where the data was loaded from (used in error messages), or None.
    frame_ids, episode_ids
        Stable ids of the frames (N) and episodes (E), unique int64; default ``arange``.
    validate
        Run :func:`demosift.data.validation.validate` on construction (default True).
    """

    def __init__(
        self,
        actions: Any,
        episode_ends: Any,
        observations: Mapping[str, Any] | None = None,
        annotations: Mapping[str, Any] | None = None,
        episode_meta: Sequence[Mapping[str, Any]] | None = None,
        *,
        control_hz: float | None = None,
        action_low: Any = None,
        action_high: Any = None,
        action_names: Sequence[str] | None = None,
        provenance: Sequence[Mapping[str, Any]] | None = None,
        filter_keys: Mapping[str, Any] | None = None,
        attrs: Mapping[str, Any] | None = None,
        source: str | Path | None = None,
        frame_ids: Any = None,
        episode_ids: Any = None,
        validate: bool = True,
    ) -> None:
        self.source = None if source is None else str(source)
        src = self.source
        acts = np.asarray(actions)
        if acts.ndim != 2:
            raise DatasetError(
                f"actions must be a 2-D array (frames x action dims), got shape {acts.shape}",
                path=src,
                key="actions",
            )
        if acts.dtype.kind not in "iuf":  # complex would lose its imaginary part
            raise DatasetError(
                f"actions must be real numbers, got dtype {acts.dtype}", path=src, key="actions"
            )
        self.actions = _readonly(acts.astype(np.float32, copy=False))
        self.episode_ends = _readonly(_episode_ends(episode_ends, src))
        self.observations: dict[str, FrameArray] = {
            k: _frame_array(_per_frame(v, "observation", k, src))
            for k, v in _mapping(observations, "observations", src).items()
        }
        self.annotations: dict[str, np.ndarray] = {
            k: _readonly(_per_frame(np.asarray(v), "annotation", k, src))
            for k, v in _mapping(annotations, "annotations", src).items()
        }
        n_ep = len(self.episode_ends)
        if episode_meta is None:
            episode_meta = [{} for _ in range(n_ep)]
        if isinstance(episode_meta, (str, bytes, Mapping)) or len(episode_meta) != n_ep:
            count = len(episode_meta) if not isinstance(episode_meta, Mapping) else "a mapping"
            raise DatasetError(f"episode_meta has {count} entries for {n_ep} episodes", path=src)
        self.episode_meta: list[dict[str, Any]] = []
        for i, m in enumerate(episode_meta):
            if not isinstance(m, Mapping):
                raise DatasetError(
                    f"episode metadata is {type(m).__name__}, expected a mapping",
                    path=src,
                    episode=i,
                )
            meta = {"operator": None, "index": i, "success": None, "source": src or ""}
            meta.update(dict(m))
            self.episode_meta.append(meta)
        self.control_hz = _rate(control_hz, src)
        d = self.actions.shape[1]
        self.action_low = _bound(action_low, "action_low", src)
        self.action_high = _bound(action_high, "action_high", src)
        if isinstance(action_names, (str, bytes)) or (
            action_names is not None and not all(isinstance(n, str) for n in action_names)
        ):
            raise DatasetError(
                f"action_names must be a list of strings, got {action_names!r:.60}",
                path=src,
                key="action_names",
            )
        self.action_names = (
            [f"a{i}" for i in range(d)] if action_names is None else [str(n) for n in action_names]
        )
        provenance = list(provenance or [])
        if not all(isinstance(p, Mapping) for p in provenance):
            raise DatasetError(
                "provenance must be a list of mappings (one per step)", path=src, key="provenance"
            )
        self.provenance = [dict(p) for p in provenance]
        self.filter_keys = {
            str(k): _readonly(_positions(v, str(k), src))
            for k, v in _mapping(filter_keys, "filter_keys", src).items()
        }
        if attrs is not None and not isinstance(attrs, Mapping):
            raise DatasetError(
                f"attrs must be a mapping, got {type(attrs).__name__}", path=src, key="attrs"
            )
        self.attrs = copy.deepcopy(dict(attrs or {}))
        # derived datasets (validate=False) keep subsets of ids already checked unique
        self.frame_ids = _ids(frame_ids, len(self.actions), "frame_ids", self.source, validate)
        self.episode_ids = _ids(episode_ids, n_ep, "episode_ids", self.source, validate)
        self._episode_index: np.ndarray | None = None
        self._episode_starts: np.ndarray | None = None
        self._episode_lengths: np.ndarray | None = None
        self._id_lookup: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        if validate:
            from demosift.data.validation import validate as _validate

            _validate(self)

    # ----------------------------------------------------------------- sizes and indexing
    @property
    def n_episodes(self) -> int:
        return len(self.episode_ends)

    @property
    def n_frames(self) -> int:
        return len(self.actions)

    @property
    def action_dim(self) -> int:
        return self.actions.shape[1]

    def __len__(self) -> int:
        return self.n_episodes

    def __repr__(self) -> str:
        obs = ", ".join(f"{k}{tuple(v.shape[1:])}" for k, v in self.observations.items())
        return (
            f"Demonstrations({self.n_episodes} episodes, {self.n_frames} frames, "
            f"actions d={self.action_dim}, observations=[{obs}])"
        )

    @property
    def episode_starts(self) -> np.ndarray:
        """E int64 start rows of each episode (read-only, computed once)."""
        if self._episode_starts is None:
            starts = np.concatenate([[0], self.episode_ends[:-1]]).astype(np.int64)
            self._episode_starts = _readonly(starts)
        return self._episode_starts

    @property
    def episode_lengths(self) -> np.ndarray:
        """E int64 episode lengths in frames (read-only, computed once)."""
        if self._episode_lengths is None:
            lengths = np.diff(np.concatenate([[0], self.episode_ends])).astype(np.int64)
            self._episode_lengths = _readonly(lengths)
        return self._episode_lengths

    def episode_slices(self) -> list[slice]:
        """One ``slice`` of flat rows per episode, in order."""
        return [slice(int(s), int(e)) for s, e in zip(self.episode_starts, self.episode_ends)]

    @property
    def episode_index(self) -> np.ndarray:
        """N int64: the episode position of every flat frame."""
        if self._episode_index is None:
            idx = np.repeat(np.arange(self.n_episodes, dtype=np.int64), self.episode_lengths)
            self._episode_index = _readonly(idx)
        return self._episode_index

    @property
    def frame_in_episode(self) -> np.ndarray:
        """N int64: each flat frame's time step within its episode."""
        return np.arange(self.n_frames, dtype=np.int64) - self.episode_starts[self.episode_index]

    def locate(self, flat_index: Any) -> tuple[np.ndarray, np.ndarray]:
        """Map flat frame rows to ``(episode position, frame within episode)`` arrays."""
        flat = np.asarray(flat_index, dtype=np.int64)
        if flat.size and (flat.min() < 0 or flat.max() >= self.n_frames):
            raise IndexError(
                f"frame rows must lie in [0, {self.n_frames}), got {flat.min()}..{flat.max()}"
            )
        ep = np.searchsorted(self.episode_ends, flat, side="right")
        return ep, flat - self.episode_starts[ep]

    def flat_index(self, episode: Any, frame: Any) -> np.ndarray:
        """Map ``(episode position, frame within episode)`` to flat rows (inverse of locate)."""
        ep = np.asarray(episode, dtype=np.int64)
        fr = np.asarray(frame, dtype=np.int64)
        if ep.size and (ep.min() < 0 or ep.max() >= self.n_episodes):
            bad = int(ep[(ep < 0) | (ep >= self.n_episodes)].reshape(-1)[0])
            raise IndexError(f"episode {bad} out of range for {self.n_episodes} episodes")
        lengths = self.episode_lengths[ep]
        outside = (fr < 0) | (fr >= lengths)
        if np.any(outside):
            i = np.flatnonzero(np.broadcast_to(outside, np.broadcast(ep, fr).shape).reshape(-1))[0]
            e = int(np.broadcast_to(ep, outside.shape).reshape(-1)[i])
            f = int(np.broadcast_to(fr, outside.shape).reshape(-1)[i])
            raise IndexError(
                f"frame {f} outside episode {e}, which has {int(self.episode_lengths[e])} frames"
            )
        return self.episode_starts[ep] + fr

    def split_by_episode(self, values: Any) -> list[np.ndarray]:
        """Split an N-row per-frame array into one array per episode."""
        values = np.asarray(values)
        if len(values) != self.n_frames:
            raise ValueError(f"expected {self.n_frames} rows, got {len(values)}")
        return np.split(values, self.episode_ends[:-1])

    def episode_label(self, i: int) -> str:
        """A human-readable name of episode ``i`` for messages (its stored name when known)."""
        name = self.episode_meta[i].get("name")
        return f"{i} ({name})" if name else str(i)

    # ----------------------------------------------------------------- episodes
    def episode(self, i: int) -> Episode:
        """Return episode ``i`` (a position, negative allowed) as an :class:`Episode` view."""
        n = self.n_episodes
        if not -n <= i < n:
            raise IndexError(f"episode {i} out of range for {n} episodes")
        i %= n
        sl = slice(int(self.episode_ends[i - 1]) if i else 0, int(self.episode_ends[i]))
        return Episode(
            actions=self.actions[sl],
            observations={k: v[sl] for k, v in self.observations.items()},
            annotations={k: v[sl] for k, v in self.annotations.items()},
            meta=dict(self.episode_meta[i]),
            frame_ids=self.frame_ids[sl],
            episode_id=int(self.episode_ids[i]),
        )

    def __iter__(self) -> Iterator[Episode]:
        for i in range(self.n_episodes):
            yield self.episode(i)

    def meta_column(self, key: str) -> np.ndarray:
        """One per-episode metadata field as an E-array (object dtype when mixed)."""
        values = [m.get(key) for m in self.episode_meta]
        try:
            return np.asarray(values)
        except ValueError:
            return np.asarray(values, dtype=object)

    # ----------------------------------------------------------------- ids
    def _lookup(self, kind: str) -> tuple[np.ndarray, np.ndarray]:
        if kind not in self._id_lookup:
            ids = self.frame_ids if kind == "frame" else self.episode_ids
            order = np.argsort(ids, kind="stable")
            self._id_lookup[kind] = (ids[order], order)
        return self._id_lookup[kind]

    def _positions_of(self, ids: Any, kind: str) -> np.ndarray:
        wanted = np.asarray(ids)
        if wanted.size and not np.issubdtype(wanted.dtype, np.integer):
            raise DatasetError(
                f"{kind} ids must be integers, got dtype {wanted.dtype}", path=self.source
            )
        wanted = wanted.astype(np.int64, copy=False)
        sorted_ids, order = self._lookup(kind)
        pos = np.searchsorted(sorted_ids, wanted)
        pos_clipped = np.minimum(pos, max(len(sorted_ids) - 1, 0))
        found = (pos < len(sorted_ids)) & (sorted_ids[pos_clipped] == wanted)
        if not np.all(found):
            missing = wanted[~found].reshape(-1)
            raise DatasetError(
                f"{kind} id {int(missing[0])} is not in this dataset ({missing.size} of "
                f"{wanted.size} ids missing); was it removed by an earlier step?",
                path=self.source,
            )
        return order[pos_clipped]

    def rows_of(self, frame_ids: Any) -> np.ndarray:
        """Flat rows of the frames with these stable ids (same shape as ``frame_ids``).

        Raises :class:`~demosift.errors.DatasetError` naming the first id not in the dataset.
        """
        return self._positions_of(frame_ids, "frame")

    def episodes_of(self, episode_ids: Any) -> np.ndarray:
        """Episode positions of the episodes with these stable ids (see :meth:`rows_of`)."""
        return self._positions_of(episode_ids, "episode")

    # ----------------------------------------------------------------- derived datasets
    def _replace(self, **changes: Any) -> Demonstrations:
        kwargs: dict[str, Any] = dict(
            actions=self.actions,
            episode_ends=self.episode_ends,
            observations=self.observations,
            annotations=self.annotations,
            episode_meta=self.episode_meta,
            control_hz=self.control_hz,
            action_low=self.action_low,
            action_high=self.action_high,
            action_names=self.action_names,
            provenance=self.provenance,
            filter_keys=self.filter_keys,
            attrs=self.attrs,
            source=self.source,
            frame_ids=self.frame_ids,
            episode_ids=self.episode_ids,
            validate=False,
        )
        kwargs.update(changes)
        return Demonstrations(**kwargs)

    def _take_frames(
        self, rows: np.ndarray, episode_ends: np.ndarray, episodes: np.ndarray, **changes: Any
    ) -> Demonstrations:
        remap = np.full(self.n_episodes, -1, dtype=np.int64)
        remap[episodes] = np.arange(len(episodes))
        filter_keys = {name: remap[idx][remap[idx] >= 0] for name, idx in self.filter_keys.items()}
        return self._replace(
            actions=self.actions[rows],
            episode_ends=episode_ends,
            observations={k: take_rows(v, rows) for k, v in self.observations.items()},
            annotations={k: np.take(v, rows, axis=0) for k, v in self.annotations.items()},
            episode_meta=[self.episode_meta[i] for i in episodes],
            filter_keys=filter_keys,
            frame_ids=self.frame_ids[rows],
            episode_ids=self.episode_ids[episodes],
            **changes,
        )

    def clip_to_bounds(self, controls: Any, columns: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Controls clipped into the declared action bounds, and which rows changed.

        Parameters
        ----------
        controls
            M x d controls (float).
        columns
            Action dimensions to clip (default all); the others pass unchanged.

        Returns
        -------
        (numpy.ndarray, numpy.ndarray)
            The clipped M x d float64 controls and an M bool mask of the rows clipping changed
            (all False when the dataset declares no bounds).
        """
        values = np.array(controls, dtype=np.float64)
        if self.action_low is None and self.action_high is None:
            return values, np.zeros(len(values), dtype=bool)
        d = self.action_dim
        low = np.full(d, -np.inf) if self.action_low is None else self.action_low
        high = np.full(d, np.inf) if self.action_high is None else self.action_high
        cols = np.arange(d) if columns is None else np.asarray(columns, dtype=np.int64)
        bounded = values.copy()
        bounded[:, cols] = np.clip(
            values[:, cols], np.asarray(low, np.float64)[cols], np.asarray(high, np.float64)[cols]
        )
        return bounded, np.any(bounded != values, axis=1)

    def with_step(self, step: Mapping[str, Any]) -> Demonstrations:
        """A copy with one processing ``step`` (JSON-able) appended, time-stamped, to provenance."""
        return self._replace(provenance=[*self.provenance, _stamp(step)])

    def select(self, episodes: Any) -> Demonstrations:
        """Return the given episodes (positions, or a boolean mask over episodes), in that order.

        The episodes keep their ids; an episode given twice is copied with fresh frame and
        episode ids (its meta records ``copy_of_episode_id``), so ids stay unique.
        """
        idx = np.asarray(episodes)
        if idx.dtype == bool:
            if idx.shape != (self.n_episodes,):
                raise ValueError(
                    f"episode mask has shape {idx.shape}, expected ({self.n_episodes},)"
                )
            idx = np.flatnonzero(idx)
        idx = idx.astype(np.int64).reshape(-1)
        if idx.size and (idx.min() < -self.n_episodes or idx.max() >= self.n_episodes):
            raise IndexError(f"episode positions must lie in [0, {self.n_episodes})")
        idx = idx % max(self.n_episodes, 1)
        if idx.size == 0:
            raise DatasetError(
                "selection is empty: a dataset needs at least one episode", path=self.source
            )
        starts, lengths = self.episode_starts[idx], self.episode_lengths[idx]
        rows = concat_ranges(starts, starts + lengths)
        out = self._take_frames(rows, np.cumsum(lengths), idx)
        if len(np.unique(idx)) < len(idx):  # an episode taken twice: its copies get fresh ids
            out = out._fresh_ids_for_repeats(idx, self)
        return out

    def _fresh_ids_for_repeats(self, idx: np.ndarray, parent: Demonstrations) -> Demonstrations:
        seen = np.zeros(parent.n_episodes, dtype=bool)
        frame_ids, episode_ids = self.frame_ids.copy(), self.episode_ids.copy()
        next_frame, next_episode = (
            int(parent.frame_ids.max()) + 1,
            int(parent.episode_ids.max()) + 1,
        )
        meta = [dict(m) for m in self.episode_meta]
        for j, e in enumerate(idx):
            if seen[e]:
                sl = slice(int(self.episode_starts[j]), int(self.episode_ends[j]))
                frame_ids[sl] = next_frame + np.arange(sl.stop - sl.start)
                next_frame += sl.stop - sl.start
                episode_ids[j] = next_episode
                next_episode += 1
                meta[j]["copy_of_episode_id"] = int(parent.episode_ids[e])
            seen[e] = True
        return self._replace(frame_ids=frame_ids, episode_ids=episode_ids, episode_meta=meta)

    def keep_frames(
        self, keep: Any, *, reason: str = "frames removed", split_gaps: bool = False
    ) -> Demonstrations:
        """Return the dataset without the frames where ``keep`` is False.

        Episodes left with no frames are dropped. The step is recorded in ``provenance``
        with the number of frames and episodes removed. Kept frames and episodes keep their ids.

        With ``split_gaps`` an episode whose kept frames are not contiguous is split into one
        episode per run of kept frames; the first run of an episode that is split keeps nothing
        of its parent's id either: every part gets a fresh episode id (above every id in the
        dataset) and records ``parent_episode_id`` and ``parent_frames`` (``[start, stop)``
        frames within the parent) in its meta. Filter keys name every part of a listed episode.
        """
        keep = np.asarray(keep, dtype=bool).reshape(-1)
        if keep.shape != (self.n_frames,):
            raise ValueError(f"keep mask has {keep.size} rows, expected {self.n_frames}")
        if split_gaps:
            return self._keep_and_split(keep, reason)
        kept_per_ep = (
            np.add.reduceat(keep.astype(np.int64), self.episode_starts)
            if self.n_frames
            else np.zeros(0, np.int64)
        )
        episodes = np.flatnonzero(kept_per_ep > 0)
        if episodes.size == 0:
            raise DatasetError(
                "removing these frames would leave no frames at all", path=self.source
            )
        step = {
            "step": "keep_frames",
            "reason": reason,
            "frames_removed": int((~keep).sum()),
            "episodes_removed": int(self.n_episodes - episodes.size),
        }
        return self._take_frames(
            np.flatnonzero(keep),
            np.cumsum(kept_per_ep[episodes]),
            episodes,
            provenance=[*self.provenance, _stamp(step)],
        )

    def _keep_and_split(self, keep: np.ndarray, reason: str) -> Demonstrations:
        rows = np.flatnonzero(keep)
        if rows.size == 0:
            raise DatasetError(
                "removing these frames would leave no frames at all", path=self.source
            )
        ep = self.episode_index[rows]
        # a new part starts where the episode changes or a kept row does not follow the last
        starts = np.flatnonzero(np.r_[True, (np.diff(rows) != 1) | (np.diff(ep) != 0)])
        part_ep = ep[starts]
        ends = np.r_[starts[1:], rows.size]
        parts_per_ep = np.bincount(part_ep, minlength=self.n_episodes)
        split = parts_per_ep[part_ep] > 1
        next_id = int(self.episode_ids.max()) + 1
        episode_ids = self.episode_ids[part_ep].copy()
        episode_ids[split] = next_id + np.arange(int(split.sum()))
        meta = []
        in_ep = rows - self.episode_starts[ep]
        for j, e in enumerate(part_ep):
            m = dict(self.episode_meta[e])
            if split[j]:
                m["parent_episode_id"] = int(self.episode_ids[e])
                m["parent_frames"] = [int(in_ep[starts[j]]), int(in_ep[ends[j] - 1]) + 1]
            meta.append(m)
        filter_keys = {}
        for name, idx in self.filter_keys.items():
            listed = np.zeros(self.n_episodes, dtype=bool)
            listed[idx] = True
            filter_keys[name] = np.flatnonzero(listed[part_ep])
        step = {
            "step": "keep_frames",
            "reason": reason,
            "frames_removed": int((~keep).sum()),
            "episodes_removed": int(self.n_episodes - np.count_nonzero(parts_per_ep)),
            "episodes_split": int(np.count_nonzero(parts_per_ep > 1)),
        }
        return self._replace(
            actions=self.actions[rows],
            episode_ends=ends.astype(np.int64),
            observations={k: take_rows(v, rows) for k, v in self.observations.items()},
            annotations={k: np.take(v, rows, axis=0) for k, v in self.annotations.items()},
            episode_meta=meta,
            filter_keys=filter_keys,
            frame_ids=self.frame_ids[rows],
            episode_ids=episode_ids,
            provenance=[*self.provenance, _stamp(step)],
        )

    def with_actions(self, actions: Any, *, step: Mapping[str, Any]) -> Demonstrations:
        """Return a copy with new actions; the first originals are kept as ``original_actions``.

        Parameters
        ----------
        actions
            N x d replacement controls.
        step
            A provenance record (``{"step": name, ...parameters}``) saying what changed and why.
        """
        new = np.asarray(actions, dtype=np.float32)
        if new.shape != self.actions.shape:
            raise ValueError(f"actions of shape {new.shape}, expected {self.actions.shape}")
        annotations = dict(self.annotations)
        annotations.setdefault("original_actions", self.actions)
        changed = np.any(new != self.actions, axis=1)
        record = {**dict(step), "frames_changed": int(changed.sum())}
        return self._replace(
            actions=new, annotations=annotations, provenance=[*self.provenance, _stamp(record)]
        )

    def with_annotations(self, **arrays: Any) -> Demonstrations:
        """Return a copy with the given per-frame annotations added or replaced."""
        annotations = dict(self.annotations)
        for name, value in arrays.items():
            value = np.asarray(value)
            if len(value) != self.n_frames:
                raise ValueError(
                    f"annotation {name!r} has {len(value)} rows, expected {self.n_frames}"
                )
            annotations[name] = value
        return self._replace(annotations=annotations)

    def with_meta(self, **dataset_fields: Any) -> Demonstrations:
        """Return a copy with dataset-level fields replaced (``control_hz``, ``attrs``, ...).

        New ``frame_ids`` / ``episode_ids`` are checked (one per row, unique integers).
        """
        out = self._replace(**dataset_fields)
        for name, n in (("frame_ids", self.n_frames), ("episode_ids", self.n_episodes)):
            if name in dataset_fields:
                _ids(getattr(out, name), n, name, self.source, check_unique=True)
        return out

    def with_filter_key(self, name: str, episodes: Any) -> Demonstrations:
        """Return a copy with a named episode subset (a robomimic filter key) added."""
        idx = np.asarray(episodes)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        return self._replace(filter_keys={**self.filter_keys, name: idx.astype(np.int64)})

    def filter(self, name: str) -> Demonstrations:
        """Return the episodes of the named filter key."""
        if name not in self.filter_keys:
            raise DatasetError(
                f"no filter key {name!r}; this dataset has {sorted(self.filter_keys) or 'none'}."
                + did_you_mean(name, self.filter_keys),
                path=self.source,
            )
        return self.select(self.filter_keys[name])

    # ----------------------------------------------------------------- groups and folds
    def group_indices(self, key: str = "operator") -> dict[Any, np.ndarray]:
        """Episode positions per value of a metadata field, in first-seen order."""
        groups: dict[Any, list[int]] = {}
        for i, m in enumerate(self.episode_meta):
            groups.setdefault(m.get(key), []).append(i)
        return {k: np.asarray(v, dtype=np.int64) for k, v in groups.items()}

    def groupby(self, key: str = "operator") -> dict[Any, Demonstrations]:
        """Split into one dataset per value of a metadata field (e.g. per operator)."""
        return {k: self.select(v) for k, v in self.group_indices(key).items()}

    def fold_assignment(
        self, n_folds: int, *, seed: int | np.random.Generator | None = 0, shuffle: bool = True
    ) -> np.ndarray:
        """Assign every episode (never a frame) to one of ``n_folds`` near-equal folds.

        Returns an E int64 array of fold ids in ``[0, n_folds)``. With ``shuffle`` the episode
        order is permuted with the seed first; fold sizes differ by at most one episode.
        """
        if not 1 <= n_folds <= self.n_episodes:
            raise ValueError(f"n_folds must lie in [1, {self.n_episodes}] episodes, got {n_folds}")
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        return assign_folds(self.n_episodes, n_folds, rng if shuffle else None)

    def folds(
        self, n_folds: int, *, seed: int | np.random.Generator | None = 0, shuffle: bool = True
    ) -> list[np.ndarray]:
        """Episode positions of each fold (see :meth:`fold_assignment`)."""
        assignment = self.fold_assignment(n_folds, seed=seed, shuffle=shuffle)
        return [np.flatnonzero(assignment == f) for f in range(n_folds)]

    # ----------------------------------------------------------------- frames for training
    def frames(self, key: str) -> np.ndarray:
        """One observation key's frames across all episodes, in memory (for training)."""
        if key not in self.observations:
            raise DatasetError(
                f"no observation {key!r}; available: {sorted(self.observations)}."
                + did_you_mean(key, self.observations),
                path=self.source,
            )
        return as_numpy(self.observations[key])

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_episodes(cls, episodes: Sequence[Episode], **dataset_fields: Any) -> Demonstrations:
        """Build a dataset from :class:`Episode` objects (checks each episode's row counts)."""
        if len(episodes) == 0:
            raise DatasetError(
                "no episodes given: a dataset needs at least one", path=dataset_fields.get("source")
            )
        source = dataset_fields.get("source")
        obs_keys = list(episodes[0].observations)
        ann_keys = list(episodes[0].annotations)
        for i, ep in enumerate(episodes):
            acts = np.asarray(ep.actions)
            if acts.ndim != 2 or len(acts) == 0:
                raise DatasetError(
                    f"actions must be a non-empty T x d array, got shape {acts.shape}",
                    path=source,
                    episode=i,
                    key="actions",
                )
            for kind, keys, mapping in (
                ("observation", obs_keys, ep.observations),
                ("annotation", ann_keys, ep.annotations),
            ):
                if sorted(mapping) != sorted(keys):
                    raise DatasetError(
                        f"{kind} keys {sorted(mapping)} differ from episode 0's {sorted(keys)}",
                        path=source,
                        episode=i,
                    )
                for k in keys:
                    if len(mapping[k]) != len(acts):
                        raise DatasetError(
                            f"{kind} {k!r} has {len(mapping[k])} frames but actions have "
                            f"{len(acts)}; every key needs one row per frame",
                            path=source,
                            episode=i,
                            key=k,
                        )
        dims = {np.asarray(ep.actions).shape[1] for ep in episodes}
        if len(dims) > 1:
            first = np.asarray(episodes[0].actions).shape[1]
            bad = next(
                i for i, ep in enumerate(episodes) if np.asarray(ep.actions).shape[1] != first
            )
            raise DatasetError(
                f"action dimension {np.asarray(episodes[bad].actions).shape[1]} differs from "
                f"episode 0's {first}",
                path=source,
                episode=bad,
                key="actions",
            )
        lengths = np.array([len(ep.actions) for ep in episodes], dtype=np.int64)
        ids: dict[str, Any] = {}
        if all(ep.frame_ids is not None and ep.episode_id is not None for ep in episodes):
            frame_ids = np.concatenate([np.asarray(ep.frame_ids) for ep in episodes])
            episode_ids = np.array([ep.episode_id for ep in episodes], dtype=np.int64)
            if (
                len(frame_ids) == lengths.sum()
                and len(np.unique(frame_ids)) == len(frame_ids)
                and len(np.unique(episode_ids)) == len(episode_ids)
            ):
                ids = {"frame_ids": frame_ids, "episode_ids": episode_ids}
        return cls(
            actions=np.concatenate([np.asarray(ep.actions, dtype=np.float32) for ep in episodes]),
            episode_ends=np.cumsum(lengths),
            observations={
                k: concat_frame_arrays([ep.observations[k] for ep in episodes]) for k in obs_keys
            },
            annotations={
                k: np.concatenate([np.asarray(ep.annotations[k]) for ep in episodes])
                for k in ann_keys
            },
            episode_meta=[ep.meta for ep in episodes],
            **ids,
            **dataset_fields,
        )

    @classmethod
    def concatenate(cls, datasets: Sequence[Demonstrations]) -> Demonstrations:
        """Join datasets end to end; dataset metadata comes from the first.

        Frame and episode ids are kept when they stay unique across the datasets (e.g. parts
        of one dataset); otherwise each dataset's ids are shifted above the previous ones'.
        """
        if not datasets:
            raise DatasetError("nothing to concatenate")
        first = datasets[0]
        for j, d in enumerate(datasets[1:], start=1):
            if d.action_dim != first.action_dim:
                raise DatasetError(
                    f"dataset {j} has action dimension {d.action_dim}, "
                    f"the first has {first.action_dim}",
                    path=d.source,
                )
            if set(d.observations) != set(first.observations) or set(d.annotations) != set(
                first.annotations
            ):
                raise DatasetError(
                    f"dataset {j} has different observation or annotation keys", path=d.source
                )
        offsets = np.cumsum([0] + [d.n_episodes for d in datasets[:-1]])
        frame_offsets = np.cumsum([0] + [d.n_frames for d in datasets[:-1]])
        filter_keys: dict[str, list[np.ndarray]] = {}
        for off, d in zip(offsets, datasets):
            for name, idx in d.filter_keys.items():
                filter_keys.setdefault(name, []).append(idx + off)
        return first._replace(
            actions=np.concatenate([d.actions for d in datasets]),
            episode_ends=np.concatenate(
                [d.episode_ends + o for d, o in zip(datasets, frame_offsets)]
            ),
            observations={
                k: concat_frame_arrays([d.observations[k] for d in datasets])
                for k in first.observations
            },
            annotations={
                k: np.concatenate([d.annotations[k] for d in datasets]) for k in first.annotations
            },
            episode_meta=[m for d in datasets for m in d.episode_meta],
            filter_keys={k: np.concatenate(v) for k, v in filter_keys.items()},
            frame_ids=_joined_ids([d.frame_ids for d in datasets]),
            episode_ids=_joined_ids([d.episode_ids for d in datasets]),
        )

    # ----------------------------------------------------------------- files
    def save(self, path: str | Path, format: str | None = None, **options: Any) -> Path:
        """Write atomically to ``path``; the format comes from ``format`` or the extension."""
        from demosift.data.io import save

        return save(self, path, format=format, **options)

    def summary(self) -> dict[str, Any]:
        """Sizes, keys, per-dimension action statistics and per-operator counts (for ``info``)."""
        acts = self.actions.astype(np.float64)
        per_op: dict[str, dict[str, int]] = {}
        lengths = self.episode_lengths
        for op, idx in self.group_indices("operator").items():
            per_op[str(op)] = {"episodes": int(len(idx)), "frames": int(lengths[idx].sum())}
        return {
            "episodes": self.n_episodes,
            "frames": self.n_frames,
            "episode_length": {
                "min": int(lengths.min()),
                "mean": float(lengths.mean()),
                "max": int(lengths.max()),
            },
            "control_hz": self.control_hz,
            "observations": {
                k: {"shape": list(v.shape[1:]), "dtype": str(v.dtype)}
                for k, v in self.observations.items()
            },
            "annotations": {
                k: {"shape": list(v.shape[1:]), "dtype": str(v.dtype)}
                for k, v in self.annotations.items()
            },
            "actions": [
                {
                    "name": name,
                    "mean": float(acts[:, j].mean()),
                    "std": float(acts[:, j].std()),
                    "min": float(acts[:, j].min()),
                    "max": float(acts[:, j].max()),
                    "low": None if self.action_low is None else float(self.action_low[j]),
                    "high": None if self.action_high is None else float(self.action_high[j]),
                }
                for j, name in enumerate(self.action_names)
            ],
            "operators": per_op,
            "filter_keys": {k: int(len(v)) for k, v in self.filter_keys.items()},
        }

    def map_episodes(self, fn: Callable[[Episode], np.ndarray]) -> np.ndarray:
        """Apply ``fn`` to every episode and concatenate its per-frame outputs (N rows)."""
        return np.concatenate([np.asarray(fn(ep)) for ep in self])


def concat_ranges(starts: Any, stops: Any) -> np.ndarray:
    """``concatenate([arange(a, b) for a, b in zip(starts, stops)])``, vectorised (int64).

    The flat rows of a list of row ranges, e.g. of some episodes:
    ``concat_ranges(demos.episode_starts[e], demos.episode_ends[e])``; empty ranges add nothing.
    """
    a = np.asarray(starts, dtype=np.int64).reshape(-1)
    b = np.asarray(stops, dtype=np.int64).reshape(-1)
    lengths = np.maximum(b - a, 0)
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    before = np.cumsum(lengths) - lengths
    return np.arange(total, dtype=np.int64) + np.repeat(a - before, lengths)


def assign_folds(n_episodes: int, n_folds: int, rng: np.random.Generator | None) -> np.ndarray:
    """Fold ids for ``n_episodes`` episodes: a permutation (identity without ``rng``) cut into
    ``n_folds`` near-equal folds; sizes differ by at most one, the first folds take the extra.
    """
    order = np.arange(n_episodes) if rng is None else rng.permutation(n_episodes)
    folds = np.empty(n_episodes, dtype=np.int64)
    for f, chunk in enumerate(np.array_split(order, n_folds)):
        folds[chunk] = f
    return folds


def _mapping(value: Any, name: str, source: str | None) -> Mapping[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise DatasetError(
            f"{name} must be a mapping of names to arrays, got {type(value).__name__}",
            path=source,
            key=name,
        )
    return value


def _per_frame(value: Any, kind: str, key: str, source: str | None) -> Any:
    """An observation or annotation: numbers, bools or strings, at least one dimension."""
    if getattr(value, "dtype", None) is None:  # never materialise a lazy array for this
        value = np.asarray(value)
    dtype = np.dtype(value.dtype)
    if dtype.kind not in "biufUS" or dtype.names is not None:
        raise DatasetError(
            f"{kind} {key!r} has dtype {dtype}; demosift stores real numbers, bools and strings",
            path=source,
            key=key,
        )
    if len(value.shape) == 0:
        raise DatasetError(
            f"{kind} {key!r} is a scalar; it needs one row per frame", path=source, key=key
        )
    return value


def _episode_ends(value: Any, source: str | None) -> np.ndarray:
    ends = np.asarray(value)
    if ends.ndim > 1 and ends.size != max(ends.shape, default=0):
        raise DatasetError(
            f"episode_ends must be 1-D, got shape {ends.shape}", path=source, key="episode_ends"
        )
    ends = ends.reshape(-1)
    if ends.dtype.kind == "f" and np.all(np.isfinite(ends)) and np.all(ends == np.round(ends)):
        ends = ends.astype(np.int64)  # integral floats are exact
    if ends.size and ends.dtype.kind not in "iu":
        raise DatasetError(
            f"episode_ends must be integers (frame rows), got dtype {ends.dtype}"
            + (" with fractional values" if ends.dtype.kind == "f" else ""),
            path=source,
            key="episode_ends",
        )
    return ends.astype(np.int64)


def _rate(value: Any, source: str | None) -> float | None:
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise DatasetError(
            f"control_hz must be a number of frames per second, got {value!r:.40}",
            path=source,
            key="control_hz",
        )
    hz = float(value)
    if not np.isfinite(hz) or hz <= 0:
        raise DatasetError(
            f"control_hz is {hz}; it must be finite and > 0", path=source, key="control_hz"
        )
    return hz


def _bound(value: Any, name: str, source: str | None) -> np.ndarray | None:
    if value is None:
        return None
    bound = np.asarray(value)
    if bound.dtype.kind not in "iuf":
        raise DatasetError(f"{name} must be numbers, got {value!r:.60}", path=source, key=name)
    bound = bound.astype(np.float32).reshape(-1)
    if np.isnan(bound).any():
        raise DatasetError(f"{name} contains NaN", path=source, key=name)
    return _readonly(bound)


def _positions(value: Any, name: str, source: str | None) -> np.ndarray:
    idx = np.asarray(value)
    if idx.size and idx.dtype.kind not in "iu":
        raise DatasetError(
            f"filter key {name!r} must list episode positions (integers), got dtype {idx.dtype}",
            path=source,
            key=name,
        )
    return idx.astype(np.int64).reshape(-1)


def _ids(values: Any, n: int, name: str, source: str | None, check_unique: bool) -> np.ndarray:
    """Stable ids: ``arange(n)`` when absent, else n unique integers (read-only int64)."""
    if values is None:
        return _readonly(np.arange(n, dtype=np.int64))
    ids = np.asarray(values)
    if ids.shape != (n,):
        raise DatasetError(f"{name} has shape {ids.shape}, expected ({n},)", path=source, key=name)
    if n and not np.issubdtype(ids.dtype, np.integer):
        raise DatasetError(f"{name} must be integers, got dtype {ids.dtype}", path=source, key=name)
    ids = ids.astype(np.int64, copy=False)
    if check_unique and n > 1:
        ordered = np.sort(ids)
        dup = np.flatnonzero(ordered[1:] == ordered[:-1])
        if dup.size:
            raise DatasetError(
                f"{name} are not unique (id {int(ordered[dup[0]])} appears twice)",
                path=source,
                key=name,
            )
    return _readonly(ids)


def _joined_ids(parts: Sequence[np.ndarray]) -> np.ndarray:
    joined = np.concatenate(parts)
    if len(np.unique(joined)) == len(joined):
        return joined
    shifted, offset = [], 0
    for ids in parts:
        shifted.append(ids - (int(ids.min()) if len(ids) else 0) + offset)
        offset = int(shifted[-1].max()) + 1 if len(ids) else offset
    return np.concatenate(shifted)


def _stamp(step: Mapping[str, Any]) -> dict[str, Any]:
    return {**dict(step), "time": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
