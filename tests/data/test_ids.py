"""Stable frame and episode ids: kept by every derived dataset, written and read by every format."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pyarrow.parquet as pq
import pytest
from tests.shared_paths import LEROBOT_FIXTURES

import demosift
from demosift.data.demonstrations import Demonstrations
from demosift.data.formats.lerobot import EPISODE_ID_COLUMN, FRAME_ID_FEATURE
from demosift.errors import DatasetError

V21 = LEROBOT_FIXTURES / "v21_state_only"


def _derived(demos: Demonstrations) -> Demonstrations:
    """Ids that are not arange: episodes dropped and reordered, frames removed."""
    sub = demos.select([5, 1, 3, 7, 0, 2])
    keep = np.ones(sub.n_frames, dtype=bool)
    keep[::4] = False
    return sub.keep_frames(keep, reason="test")


def test_built_from_arrays_gets_arange(small_demos):
    assert small_demos.frame_ids.dtype == np.int64 and small_demos.episode_ids.dtype == np.int64
    assert np.array_equal(small_demos.frame_ids, np.arange(small_demos.n_frames))
    assert np.array_equal(small_demos.episode_ids, np.arange(small_demos.n_episodes))
    assert not small_demos.frame_ids.flags.writeable


def test_derived_datasets_keep_the_ids_of_what_they_keep(small_demos):
    d = small_demos
    sub = d.select([4, 2])
    assert sub.episode_ids.tolist() == [4, 2]
    rows = np.r_[
        np.arange(d.episode_starts[4], d.episode_ends[4]),
        np.arange(d.episode_starts[2], d.episode_ends[2]),
    ]
    assert np.array_equal(sub.frame_ids, rows)
    keep = np.ones(d.n_frames, dtype=bool)
    keep[d.episode_starts[0] : d.episode_ends[0]] = False  # episode 0 vanishes
    keep[d.episode_starts[1] + 1] = False
    kept = d.keep_frames(keep)
    assert kept.episode_ids.tolist() == list(range(1, 12))
    assert np.array_equal(kept.frame_ids, np.flatnonzero(keep))
    changed = kept.with_actions(kept.actions * 2, step={"step": "double"})
    assert np.array_equal(changed.frame_ids, kept.frame_ids)
    assert np.array_equal(
        changed.with_annotations(x=np.zeros(kept.n_frames)).episode_ids, kept.episode_ids
    )
    for op, part in d.groupby("operator").items():
        members = d.group_indices("operator")[op]
        assert np.array_equal(part.episode_ids, members)
    # the ids of a derived dataset find the same frames in its parent
    assert np.array_equal(d.actions[d.rows_of(kept.frame_ids)], kept.actions)


def test_split_at_a_gap_gets_fresh_episode_ids_and_records_its_parent(small_demos):
    d = small_demos
    keep = np.ones(d.n_frames, dtype=bool)
    start = int(d.episode_starts[3])
    keep[start + 2] = False  # episode 3 splits into frames [0, 2) and [3, T)
    keep[d.episode_starts[5] : d.episode_ends[5]] = False  # episode 5 is dropped
    split = d.keep_frames(keep, split_gaps=True)
    assert split.n_episodes == 12
    assert split.episode_ids[:3].tolist() == [0, 1, 2]
    assert split.episode_ids[3:5].tolist() == [12, 13]  # fresh, above every id
    assert split.episode_ids[5:].tolist() == [4, 6, 7, 8, 9, 10, 11]
    length = int(d.episode_lengths[3])
    assert split.episode_meta[3]["parent_episode_id"] == 3
    assert split.episode_meta[3]["parent_frames"] == [0, 2]
    assert split.episode_meta[4]["parent_frames"] == [3, length]
    assert "parent_episode_id" not in split.episode_meta[2]
    assert np.array_equal(split.frame_ids, np.flatnonzero(keep))
    assert split.provenance[-1]["episodes_split"] == 1
    assert split.provenance[-1]["episodes_removed"] == 1
    # filter key "odd" (1, 3, 5, 7) names both parts of 3 and loses 5
    assert split.episode_ids[split.filter_keys["odd"]].tolist() == [1, 12, 13, 7]
    # without split_gaps the episode stays whole
    assert d.keep_frames(keep).n_episodes == 11


def test_concatenate_keeps_disjoint_ids_and_shifts_colliding_ones(small_demos):
    a, b = small_demos.select([0, 1]), small_demos.select([5])
    joined = Demonstrations.concatenate([a, b])
    assert joined.episode_ids.tolist() == [0, 1, 5]
    assert np.array_equal(joined.frame_ids, np.r_[a.frame_ids, b.frame_ids])
    twice = Demonstrations.concatenate([a, a])
    assert len(np.unique(twice.frame_ids)) == twice.n_frames
    assert len(np.unique(twice.episode_ids)) == 4


def test_an_episode_selected_twice_is_a_copy_with_fresh_ids(small_demos):
    twice = small_demos.select([2, 2])
    assert twice.episode_ids.tolist() == [2, 12]
    assert twice.episode_meta[1]["copy_of_episode_id"] == 2
    assert len(np.unique(twice.frame_ids)) == twice.n_frames


def test_rows_of_and_episodes_of(small_demos):
    sub = _derived(small_demos)
    ids = sub.frame_ids[[7, 0, 3]]
    assert sub.rows_of(ids).tolist() == [7, 0, 3]
    assert sub.rows_of(ids.reshape(3, 1)).shape == (3, 1)
    assert sub.episodes_of([0, 5]).tolist() == [4, 0]
    removed = int(small_demos.episode_starts[5])  # row 0 of the selection, removed
    assert removed not in sub.frame_ids
    with pytest.raises(DatasetError, match=rf"frame id {removed} is not in this dataset"):
        sub.rows_of([sub.frame_ids[1], removed])
    with pytest.raises(DatasetError, match="episode id 11"):
        sub.episodes_of([11])
    with pytest.raises(DatasetError, match="integers"):
        sub.rows_of([1.5])


def test_ids_must_be_unique_and_one_per_row(small_demos):
    n = small_demos.n_frames
    with pytest.raises(DatasetError, match="not unique"):
        small_demos._replace(frame_ids=np.zeros(n, dtype=np.int64), validate=True)
    with pytest.raises(DatasetError, match="not unique"):
        small_demos.with_meta(episode_ids=np.zeros(small_demos.n_episodes, dtype=np.int64))
    relabelled = small_demos.with_meta(episode_ids=np.arange(small_demos.n_episodes) * 10)
    assert relabelled.episodes_of([30]).tolist() == [3]
    with pytest.raises(DatasetError, match="shape"):
        Demonstrations(np.zeros((3, 1)), [3], frame_ids=[0, 1])
    with pytest.raises(DatasetError, match="integers"):
        Demonstrations(np.zeros((3, 1)), [3], episode_ids=[0.5])


@pytest.mark.parametrize("suffix", [".h5", ".npz", ""])
def test_every_format_writes_and_reads_the_ids(tmp_path, small_demos, assert_same, suffix):
    demos = _derived(small_demos)
    path = demos.save(tmp_path / f"out{suffix}")
    back = demosift.load(path)
    assert np.array_equal(back.frame_ids, demos.frame_ids)
    assert np.array_equal(back.episode_ids, demos.episode_ids)
    if suffix == "":  # LeRobot's own indices stay contiguous: its loader needs them
        data = pq.read_table(path / "data/chunk-000/file-000.parquet")
        assert data.column("index").to_pylist() == list(range(demos.n_frames))
        assert sorted(set(data.column("episode_index").to_pylist())) == list(
            range(demos.n_episodes)
        )
        frame_index = data.column("frame_index").to_numpy()
        assert np.array_equal(frame_index, demos.frame_in_episode)
        assert data.column(FRAME_ID_FEATURE).to_pylist() == demos.frame_ids.tolist()
        episodes = pq.read_table(path / "meta/episodes/chunk-000/file-000.parquet")
        assert episodes.column(EPISODE_ID_COLUMN).to_pylist() == demos.episode_ids.tolist()
    # and a second trip through another format keeps them too
    again = demosift.load(back.save(tmp_path / "again.h5"))
    assert np.array_equal(again.frame_ids, demos.frame_ids)
    assert np.array_equal(again.episode_ids, demos.episode_ids)


def test_files_without_ids_get_arange(tmp_path, small_demos):
    path = _derived(small_demos).save(tmp_path / "d.h5")
    with h5py.File(path, "r+") as f:  # as an older demosift wrote it: no ids, no checksums
        for name in f["data"]:
            del f["data"][name]["frame_ids"]
            del f["data"][name].attrs["episode_id"]
            del f["data"][name].attrs["demosift_crc32"]
    back = demosift.load(path)
    assert np.array_equal(back.frame_ids, np.arange(back.n_frames))
    assert np.array_equal(back.episode_ids, np.arange(back.n_episodes))
    npz = tmp_path / "old.npz"
    with np.load(_derived(small_demos).save(tmp_path / "d.npz")) as z:  # as an older demosift
        arrays = {k: z[k] for k in z.files if k not in ("frame_ids", "episode_ids")}
    meta = json.loads(str(arrays["meta"]))
    del meta["arrays"]
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(npz, **arrays)
    old = demosift.load(npz)
    assert np.array_equal(old.frame_ids, np.arange(old.n_frames))


def test_hdf5_with_ids_on_some_episodes_only_is_refused(tmp_path, small_demos):
    path = small_demos.save(tmp_path / "d.h5")
    with h5py.File(path, "r+") as f:
        del f["data/demo_4/frame_ids"]
    with pytest.raises(DatasetError, match="episode demo_4.*some episodes store frame_ids"):
        demosift.load(path)


@pytest.mark.skipif(not V21.is_dir(), reason="LeRobot fixtures not present")
def test_lerobot_v21_gets_arange():
    demos = demosift.load(V21)
    assert np.array_equal(demos.frame_ids, np.arange(demos.n_frames))
    assert np.array_equal(demos.episode_ids, np.arange(demos.n_episodes))


def test_episode_is_constant_time(small_demos, monkeypatch):
    # episode(i) must not build per-episode lists (it was O(E) per call, O(E^2) over a loop)
    monkeypatch.setattr(Demonstrations, "episode_slices", lambda self: pytest.fail("O(E)"))
    ep = small_demos.episode(3)
    assert ep.episode_id == 3 and len(ep.frame_ids) == small_demos.episode_lengths[3]
    assert small_demos.episode_starts is small_demos.episode_starts  # computed once


def test_filter_keys_are_owned_and_read_only(small_demos):
    mine = np.array([1, 2], dtype=np.int64)
    d = small_demos.with_filter_key("mine", mine)
    mine[0] = 9
    assert d.filter_keys["mine"].tolist() == [1, 2]
    derived = d.select(np.arange(d.n_episodes))
    for demos in (d, derived, d.with_meta(control_hz=3.0)):
        with pytest.raises(ValueError, match="read-only"):
            demos.filter_keys["mine"][0] = 5
    assert d.filter_keys["mine"].tolist() == [1, 2]


def test_from_episodes_keeps_ids(small_demos):
    sub = _derived(small_demos)
    rebuilt = Demonstrations.from_episodes(list(sub), control_hz=sub.control_hz)
    assert np.array_equal(rebuilt.frame_ids, sub.frame_ids)
    assert np.array_equal(rebuilt.episode_ids, sub.episode_ids)
