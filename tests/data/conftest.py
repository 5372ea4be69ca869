"""Helpers for the data tests: bit-for-bit comparison of two datasets."""

from __future__ import annotations

import numpy as np
import pytest

from demosift.data.demonstrations import Demonstrations
from demosift.data.frames import as_numpy


def same_array(a, b) -> bool:
    a, b = as_numpy(a), as_numpy(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def assert_same_demos(
    a: Demonstrations,
    b: Demonstrations,
    *,
    ignore_meta: tuple[str, ...] = ("name",),
    ignore_attrs: tuple[str, ...] = (),
) -> None:
    """Every array bit for bit, and all metadata, equal (``ignore_*`` keys aside)."""
    assert same_array(a.actions, b.actions)
    assert same_array(a.episode_ends, b.episode_ends)
    assert same_array(a.frame_ids, b.frame_ids)
    assert same_array(a.episode_ids, b.episode_ids)
    assert sorted(a.observations) == sorted(b.observations)  # key order is not data
    for k in a.observations:
        assert same_array(a.observations[k], b.observations[k]), k
    assert sorted(a.annotations) == sorted(b.annotations)
    for k in a.annotations:
        assert same_array(a.annotations[k], b.annotations[k]), k

    def strip(m):
        return {k: v for k, v in m.items() if k not in ignore_meta}

    assert [strip(m) for m in a.episode_meta] == [strip(m) for m in b.episode_meta]
    assert a.control_hz == b.control_hz
    for bound in ("action_low", "action_high"):
        x, y = getattr(a, bound), getattr(b, bound)
        assert (x is None and y is None) or same_array(x, y)
    assert a.action_names == b.action_names
    assert a.provenance == b.provenance
    assert {k: v for k, v in a.attrs.items() if k not in ignore_attrs} == {
        k: v for k, v in b.attrs.items() if k not in ignore_attrs
    }
    assert a.filter_keys.keys() == b.filter_keys.keys()
    for k in a.filter_keys:
        assert np.array_equal(a.filter_keys[k], b.filter_keys[k]), k


@pytest.fixture
def assert_same():
    return assert_same_demos
