"""ConcatFrames: a lazy N-row array over per-episode parts, read only where asked."""

from __future__ import annotations

import numpy as np
import pytest

from demosift.data.frames import (
    ConcatFrames,
    as_numpy,
    concat_frame_arrays,
    iter_batches,
    take_rows,
)


class CountingPart:
    """A per-episode array that records which rows were read."""

    def __init__(self, values):
        self.values = values
        self.shape, self.dtype = values.shape, values.dtype
        self.reads = 0

    def __len__(self):
        return len(self.values)

    def __getitem__(self, index):
        self.reads += 1
        return self.values[index]


@pytest.fixture
def parts():
    rng = np.random.default_rng(0)
    return [CountingPart(rng.integers(0, 255, (n, 4, 4, 3), dtype=np.uint8)) for n in (5, 1, 7)]


def test_indexing_matches_numpy(parts):
    frames = ConcatFrames(parts)
    full = np.concatenate([p.values for p in parts])
    assert frames.shape == full.shape and len(frames) == 13
    for key in (slice(None), slice(3, 9), slice(None, None, -2), [12, 0, 5, 5], 6, -1):
        assert np.array_equal(frames[key], full[key])
    mask = np.arange(13) % 3 == 0
    assert np.array_equal(frames[mask], full[mask])
    assert np.array_equal(frames[2:4, 1], full[2:4, 1])
    assert np.array_equal(np.asarray(frames), full)
    with pytest.raises(IndexError):
        frames[[13]]


def test_reads_only_the_parts_touched(parts):
    frames = ConcatFrames(parts)
    frames[0:3]
    assert [p.reads for p in parts] == [1, 0, 0]


def test_take_stays_lazy_and_batches(parts):
    full = np.concatenate([p.values for p in parts])
    view = take_rows(ConcatFrames(parts), np.array([12, 1, 6]))
    assert isinstance(view, ConcatFrames)
    assert np.array_equal(as_numpy(view), full[[12, 1, 6]])
    batches = list(ConcatFrames(parts).iter_batches(4))
    assert [len(b) for b in batches] == [4, 4, 4, 1]
    assert np.array_equal(np.concatenate(list(iter_batches(full, 5))), full)


def test_concat_stays_lazy_if_any_input_is(parts):
    lazy = ConcatFrames(parts[:2])
    joined = concat_frame_arrays([lazy, parts[2].values])
    assert isinstance(joined, ConcatFrames) and len(joined) == 13
    assert isinstance(concat_frame_arrays([np.zeros((2, 1)), np.ones((1, 1))]), np.ndarray)
