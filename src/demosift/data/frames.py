"""Flat, lazily read frame arrays.

A dataset's observations are stored per episode on disk (robomimic: ``data/demo_N/obs/<key>``).
:class:`ConcatFrames` presents such per-episode arrays as one N-row array, end to end, and reads
only the rows asked for, so a dataset whose images do not fit in memory can still be indexed,
sliced, iterated in batches and written out. ``numpy.ndarray`` and :class:`ConcatFrames` are the
two kinds of frame array the data model holds; :func:`take_rows` and :func:`as_numpy` work on both.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np


class ConcatFrames:
    """N-row view over a sequence of per-episode arrays, read on demand.

    Parameters
    ----------
    parts
        Per-episode arrays with identical trailing shape and dtype: ``numpy.ndarray``,
        ``h5py.Dataset`` or anything with ``shape``, ``dtype`` and numpy-style indexing by a
        slice or an increasing integer array.
    rows
        Optional int64 array of global row indices into the concatenation of ``parts``; the view
        then shows only those rows, in that order. ``None`` shows every row.
    """

    def __init__(self, parts: Sequence[Any], rows: np.ndarray | None = None) -> None:
        if len(parts) == 0:
            raise ValueError("ConcatFrames needs at least one part")
        self._parts = list(parts)
        lengths = np.array([len(p) for p in self._parts], dtype=np.int64)
        self._offsets = np.concatenate([[0], np.cumsum(lengths)])
        self._rows = None if rows is None else np.asarray(rows, dtype=np.int64)
        first = self._parts[0]
        self.dtype = np.dtype(first.dtype)
        self._trailing = tuple(first.shape[1:])

    @property
    def parts(self) -> list[Any]:
        """The per-episode arrays this view reads from (rows selection not applied)."""
        return list(self._parts)

    @property
    def is_selection(self) -> bool:
        """True when the view shows a subset or reordering of its parts' rows."""
        return self._rows is not None

    @property
    def shape(self) -> tuple[int, ...]:
        n = int(self._offsets[-1]) if self._rows is None else len(self._rows)
        return (n, *self._trailing)

    @property
    def ndim(self) -> int:
        return 1 + len(self._trailing)

    @property
    def nbytes(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64)) * self.dtype.itemsize

    def __len__(self) -> int:
        return self.shape[0]

    def __repr__(self) -> str:
        return f"ConcatFrames(shape={self.shape}, dtype={self.dtype}, parts={len(self._parts)})"

    def _global_rows(self, key: Any) -> np.ndarray:
        n = len(self)
        if isinstance(key, slice):
            local = np.arange(n, dtype=np.int64)[key]
        else:
            local = np.asarray(key)
            if local.dtype == bool:
                if local.shape != (n,):
                    raise IndexError(f"boolean index of shape {local.shape} for {n} rows")
                local = np.flatnonzero(local)
            local = local.astype(np.int64, copy=False)
            if local.size and (local.max() >= n or local.min() < -n):
                raise IndexError(f"row index out of range for {n} rows")
            local = np.where(local < 0, local + n, local)
        return local if self._rows is None else self._rows[local]

    def _read(self, rows: np.ndarray) -> np.ndarray:
        out = np.empty((len(rows), *self._trailing), dtype=self.dtype)
        if len(rows) == 0:
            return out
        part_of = np.searchsorted(self._offsets, rows, side="right") - 1
        order = np.argsort(part_of, kind="stable")
        bounds = np.flatnonzero(np.diff(part_of[order])) + 1
        for group in np.split(order, bounds):
            p = int(part_of[group[0]])
            local = rows[group] - self._offsets[p]
            uniq, inverse = np.unique(local, return_inverse=True)
            if uniq[-1] - uniq[0] + 1 == len(uniq):  # contiguous: one slice read
                block = np.asarray(self._parts[p][int(uniq[0]) : int(uniq[-1]) + 1])
            else:  # h5py needs increasing, unique indices
                block = np.asarray(self._parts[p][uniq])
            out[group] = block[inverse.reshape(-1)]
        return out

    def __getitem__(self, key: Any) -> np.ndarray:
        if isinstance(key, tuple):
            first, rest = key[0], key[1:]
            return (
                self[first][(slice(None), *rest)] if not np.isscalar(first) else self[first][rest]
            )
        if isinstance(key, (int, np.integer)):
            return self._read(self._global_rows(np.array([key])))[0]
        return self._read(self._global_rows(key))

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        arr = self[:]
        return arr if dtype is None else arr.astype(dtype)

    def part_rows(self, key: Any) -> tuple[np.ndarray, np.ndarray]:
        """Where rows ``key`` of this view live: (part index, row within that part) arrays.

        Lets a writer see that an episode's frames are still one run of one stored part (and
        copy the part's encoded bytes instead of re-encoding them).
        """
        rows = self._global_rows(key)
        part = np.searchsorted(self._offsets, rows, side="right") - 1
        return part, rows - self._offsets[part]

    def take(self, rows: np.ndarray) -> ConcatFrames:
        """Return a lazy view of the given rows (positions in this view)."""
        return ConcatFrames(self._parts, self._global_rows(np.asarray(rows, dtype=np.int64)))

    def iter_batches(self, batch_size: int = 1024) -> Iterator[np.ndarray]:
        """Yield consecutive row blocks of at most ``batch_size`` rows, each read from disk."""
        for start in range(0, len(self), batch_size):
            yield self[start : start + batch_size]


FrameArray = np.ndarray | ConcatFrames
"""The two kinds of N-row frame array the data model holds."""


def take_rows(array: FrameArray, rows: np.ndarray) -> FrameArray:
    """Select rows, lazily for a :class:`ConcatFrames`, eagerly for an ndarray."""
    if isinstance(array, ConcatFrames):
        return array.take(rows)
    return np.take(array, rows, axis=0)


def as_numpy(array: FrameArray) -> np.ndarray:
    """Materialise a frame array in memory (reads every row of a lazy array)."""
    return array[:] if isinstance(array, ConcatFrames) else np.asarray(array)


def iter_batches(array: FrameArray, batch_size: int = 1024) -> Iterator[np.ndarray]:
    """Yield row blocks of any frame array, reading lazily where it is lazy."""
    for start in range(0, len(array), batch_size):
        yield np.asarray(array[start : start + batch_size])


def concat_frame_arrays(arrays: Sequence[FrameArray]) -> FrameArray:
    """Concatenate frame arrays end to end, staying lazy if any input is lazy."""
    if all(isinstance(a, np.ndarray) for a in arrays):
        return np.concatenate(arrays, axis=0)
    parts: list[Any] = []
    for a in arrays:
        if isinstance(a, ConcatFrames) and a._rows is None:
            parts.extend(a._parts)
        else:
            parts.append(a)
    return ConcatFrames(parts)
