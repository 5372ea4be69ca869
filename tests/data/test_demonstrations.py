"""The data model: one call each for selecting, folds, grouping, flattening and locating frames."""

from __future__ import annotations

import numpy as np
import pytest

from demosift.data.demonstrations import Demonstrations, Episode
from demosift.data.synthetic import make_demos
from demosift.errors import DatasetError


def test_shapes_and_views(small_demos):
    d = small_demos
    assert d.n_episodes == 12 and d.action_dim == 2
    assert d.actions.dtype == np.float32 and not d.actions.flags.writeable
    assert d.episode_ends[-1] == d.n_frames
    ep = d.episode(3)
    assert isinstance(ep, Episode)
    assert len(ep) == d.episode_lengths[3]
    assert np.array_equal(ep.observations["image"], d.observations["image"][d.episode_slices()[3]])
    assert ep.operator == "op0" and d.episode(-1).meta == d.episode_meta[-1]
    with pytest.raises(IndexError):
        d.episode(12)


def test_locate_and_flat_index_are_inverse(small_demos):
    rows = np.arange(small_demos.n_frames)
    ep, fr = small_demos.locate(rows)
    assert np.array_equal(ep, small_demos.episode_index)
    assert np.array_equal(fr, small_demos.frame_in_episode)
    assert np.array_equal(small_demos.flat_index(ep, fr), rows)
    with pytest.raises(IndexError):
        small_demos.locate([small_demos.n_frames])


def test_split_by_episode(small_demos):
    parts = small_demos.split_by_episode(np.arange(small_demos.n_frames))
    assert [len(p) for p in parts] == small_demos.episode_lengths.tolist()


def test_select_reorders_and_remaps_filter_keys(small_demos):
    sub = small_demos.select([5, 1, 2])
    assert sub.n_episodes == 3
    assert np.array_equal(sub.episode(0).actions, small_demos.episode(5).actions)
    assert sub.filter_keys["odd"].tolist() == [1, 0]  # key order kept: episode 1 (now 1), 5 (now 0)
    mask = np.zeros(12, dtype=bool)
    mask[[0, 11]] = True
    assert small_demos.select(mask).n_episodes == 2
    with pytest.raises(DatasetError, match="empty"):
        small_demos.select([])


def test_keep_frames_records_provenance(small_demos):
    keep = np.ones(small_demos.n_frames, dtype=bool)
    keep[small_demos.episode_slices()[0]] = False
    keep[small_demos.episode_starts[1]] = False
    out = small_demos.keep_frames(keep, reason="test")
    assert out.n_episodes == 11 and out.n_frames == keep.sum()
    step = out.provenance[-1]
    assert step["frames_removed"] == (~keep).sum() and step["episodes_removed"] == 1
    assert np.array_equal(out.observations["image"], small_demos.observations["image"][keep])


def test_with_actions_keeps_originals(small_demos):
    new = small_demos.actions.copy()
    new[:3] = 0
    out = small_demos.with_actions(new, step={"step": "zero"})
    assert np.array_equal(out.annotations["original_actions"], small_demos.actions)
    assert out.provenance[-1]["frames_changed"] == int(
        np.any(small_demos.actions[:3] != 0, 1).sum()
    )
    again = out.with_actions(new * 2, step={"step": "double"})
    assert np.array_equal(again.annotations["original_actions"], small_demos.actions)


def test_groupby_operator_and_folds():
    d = make_demos(20, 10, n_operators=4, seed=0)
    groups = d.group_indices("operator")
    assert list(groups) == ["op0", "op1", "op2", "op3"]
    assert all(len(v) == 5 for v in groups.values())
    per_op = d.groupby()
    assert per_op["op2"].n_episodes == 5
    folds = d.fold_assignment(3, seed=1)
    assert np.array_equal(folds, d.fold_assignment(3, seed=1))  # deterministic
    assert sorted(np.bincount(folds).tolist()) == [6, 7, 7]
    assert sorted(np.concatenate(d.folds(3, seed=1)).tolist()) == list(range(20))


def test_from_episodes_and_concatenate(small_demos):
    eps = list(small_demos)
    rebuilt = Demonstrations.from_episodes(eps, control_hz=small_demos.control_hz)
    assert np.array_equal(rebuilt.actions, small_demos.actions)
    both = Demonstrations.concatenate([small_demos, small_demos.select([0, 1])])
    assert both.n_episodes == 14
    assert both.filter_keys["odd"].tolist() == [1, 3, 5, 7, 13]
    with pytest.raises(DatasetError, match="differ"):
        Demonstrations.from_episodes([eps[0], Episode(eps[1].actions)])


def test_frames_and_filter_errors_suggest(small_demos):
    assert small_demos.frames("image").shape[1:] == (16, 16, 3)
    with pytest.raises(DatasetError, match="Did you mean 'image'"):
        small_demos.frames("imag")
    with pytest.raises(DatasetError, match="Did you mean 'odd'"):
        small_demos.filter("od")


def test_summary(small_demos):
    s = small_demos.summary()
    assert s["episodes"] == 12 and s["frames"] == small_demos.n_frames
    assert set(s["operators"]) == {"op0", "op1", "op2"}
    assert s["observations"]["image"] == {"shape": [16, 16, 3], "dtype": "uint8"}
    assert s["actions"][0]["low"] == -1.0
