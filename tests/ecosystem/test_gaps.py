"""Removed frames split episodes (or are masked), so sequence windows never span a gap."""

from __future__ import annotations

import numpy as np
import pytest

import demosift
from demosift.clean.treatments import remove_flagged
from demosift.data.gaps import SAMPLE_WEIGHT, remove_frames, window_rows
from demosift.data.synthetic import make_demos
from demosift.errors import ConfigError

DELTAS = np.arange(-4, 9)  # an ACT-like chunk: 4 frames of history, 8 ahead


@pytest.fixture
def demos():
    return make_demos(6, 30, n_operators=2, seed=2, control_hz=10)


@pytest.fixture
def remove(demos):
    """Runs removed inside episodes 1 and 4, and at the start of episode 2."""
    mask = np.zeros(demos.n_frames, dtype=bool)
    s = demos.episode_starts
    mask[s[1] + 10 : s[1] + 14] = True
    mask[s[1] + 20] = True
    mask[s[4] + 5 : s[4] + 12] = True
    mask[s[2] : s[2] + 3] = True
    return mask


def crossing_windows(original, derived, deltas=DELTAS) -> int:
    """Windows of ``derived`` whose frames are not consecutive frames of one original episode."""
    rows, pad = window_rows(derived, deltas)
    source = original.rows_of(derived.frame_ids)[rows]  # original flat row of every entry
    ep = original.episode_index[source]
    bad = 0
    for r, p, e in zip(source, pad, ep):
        r, e = r[~p], e[~p]
        if np.any(np.diff(r) != 1) or np.any(e != e[0]):
            bad += 1
    return bad


def test_split_records_parent_and_frame_range(demos, remove):
    out = remove_frames(demos, remove, gaps="split")
    assert out.n_frames == demos.n_frames - remove.sum()
    assert out.n_episodes == demos.n_episodes + 3  # episode 1 in three parts, episode 4 in two
    parts = [m for m in out.episode_meta if "parent_episode_id" in m]
    assert [m["parent_frames"] for m in parts] == [[0, 10], [14, 20], [21, 30], [0, 5], [12, 30]]
    assert [m["parent_episode_id"] for m in parts] == [1, 1, 1, 4, 4]
    assert len(set(out.episode_ids.tolist())) == out.n_episodes
    assert out.provenance[-1]["episodes_split"] == 2


def test_windows_never_cross_a_gap(demos, remove):
    split = remove_frames(demos, remove, gaps="split")
    assert crossing_windows(demos, split) == 0
    with pytest.warns(UserWarning, match="joined up"):
        joined = remove_frames(demos, remove, gaps="join")
    assert crossing_windows(demos, joined) > 0  # the check can fail: joining hides the gaps


@pytest.mark.parametrize("suffix", ["lerobot", "h5"])
def test_split_episodes_survive_the_file(tmp_path, demos, remove, suffix):
    split = remove_frames(demos, remove, gaps="split")
    path = tmp_path / ("out" if suffix == "lerobot" else "out.h5")
    back = demosift.load(split.save(path))
    assert back.episode_lengths.tolist() == split.episode_lengths.tolist()
    assert np.array_equal(back.frame_ids, split.frame_ids)
    parents = [(m.get("parent_episode_id"), m.get("parent_frames")) for m in back.episode_meta]
    assert parents == [
        (m.get("parent_episode_id"), m.get("parent_frames")) for m in split.episode_meta
    ]
    assert crossing_windows(demos, back) == 0


def test_mask_leaves_frames_in_place(tmp_path, demos, remove):
    masked = remove_frames(demos, remove, gaps="mask")
    assert masked.n_frames == demos.n_frames and masked.n_episodes == demos.n_episodes
    np.testing.assert_array_equal(masked.annotations[SAMPLE_WEIGHT], (~remove).astype(np.float32))
    assert crossing_windows(demos, masked) == 0
    assert masked.provenance[-1]["frames_masked"] == int(remove.sum())
    back = demosift.load(masked.save(tmp_path / "lr"))
    np.testing.assert_array_equal(back.annotations[SAMPLE_WEIGHT], (~remove).astype(np.float32))


def test_remove_treatment_splits_by_default(demos, remove):
    out, info = remove_flagged(demos, remove)
    assert info["episodes_split"] == 2 and info["gaps"] == "split"
    assert crossing_windows(demos, out) == 0
    out, info = remove_flagged(demos, remove, gaps="mask")
    assert info["frames_masked"] == int(remove.sum()) and out.n_frames == demos.n_frames


def test_unknown_mode_suggests():
    demos = make_demos(2, 5, seed=0)
    with pytest.raises(ConfigError, match="split"):
        remove_frames(demos, np.zeros(demos.n_frames, bool), gaps="spilt")
