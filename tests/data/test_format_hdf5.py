"""robomimic-style HDF5: round trips, lazy images, ordering, filter keys, robomimic files."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

import demosift
from demosift.data.formats import hdf5
from demosift.data.frames import ConcatFrames
from demosift.errors import DatasetError, FormatError


def _rich(demos):
    """Add annotations of several dtypes, NaN included, and a provenance step."""
    n = demos.n_frames
    cv = np.linspace(0, 1, n)
    cv[::7] = np.nan
    demos = demos.with_annotations(
        cv_error=cv, flag=np.arange(n) % 3 == 0, note=np.array([f"f{i}" for i in range(n)])
    )
    demos = demos.with_actions(demos.actions * 0.5, step={"step": "halve", "why": "test"})
    return demos.with_meta(attrs={**demos.attrs, "env_id": "x/Y-v0", "nested": {"a": [1, 2]}})


@pytest.mark.parametrize("lazy", [True, False])
def test_round_trip_bit_for_bit(tmp_path, small_demos, assert_same, lazy):
    demos = _rich(small_demos)
    path = demos.save(tmp_path / "d.h5")
    back = demosift.load(path, lazy=lazy)
    assert isinstance(back.observations["image"], ConcatFrames) is lazy
    assert isinstance(back.observations["state"], np.ndarray)
    assert_same(demos, back)
    assert [m["name"] for m in back.episode_meta] == [f"demo_{i}" for i in range(12)]
    # a second round trip is exact including the stored names
    again = demosift.load(back.save(tmp_path / "e.hdf5"))
    assert_same(back, again, ignore_meta=())


def test_layout_is_robomimic(tmp_path, small_demos):
    path = small_demos.save(tmp_path / "d.h5")
    with h5py.File(path, "r") as f:
        data = f["data"]
        assert data.attrs["format_version"] == hdf5.FORMAT_VERSION
        assert data.attrs["total"] == small_demos.n_frames
        meta = json.loads(data.attrs["demosift_meta"])
        assert meta["control_hz"] == pytest.approx(1 / 0.35)
        demo = data["demo_3"]
        assert demo.attrs["num_samples"] == small_demos.episode_lengths[3]
        assert demo["actions"].shape == (small_demos.episode_lengths[3], 2)
        assert demo["obs/state"].dtype == np.float32
        assert demo["annotations/mistake"].dtype == np.int8
        image = demo["obs/image"]
        assert image.compression == "lzf"
        assert image.chunks[1:] == (16, 16, 3)
        assert 1 <= image.chunks[0] <= image.shape[0]
        assert demo["actions"].compression is None
        assert sorted(f["mask/odd"][()]) == [b"demo_1", b"demo_3", b"demo_5", b"demo_7"]
        assert json.loads(demo.attrs["meta"])["operator"] == "op0"


def test_image_chunks_hold_a_few_frames(tmp_path):
    from demosift.data.synthetic import make_demos

    demos = make_demos(2, 40, image_size=250, seed=0)
    path = demos.save(tmp_path / "big.h5", compression="gzip")
    with h5py.File(path, "r") as f:
        ds = f["data/demo_0/obs/image"]
        assert ds.compression == "gzip" and ds.compression_opts == 4
        assert ds.chunks == (2, 250, 250, 3)  # 187.5 kB per frame, 512 KiB chunks


def test_numeric_episode_order(tmp_path):
    path = tmp_path / "ordered.h5"
    with h5py.File(path, "w") as f:
        for i in [10, 2, 0, 1, 11, 3]:
            f[f"data/demo_{i}/actions"] = np.full((i + 1, 1), i, dtype=np.float32)
    demos = demosift.load(path)
    names = [m["name"] for m in demos.episode_meta]
    assert names == ["demo_0", "demo_1", "demo_2", "demo_3", "demo_10", "demo_11"]
    assert demos.episode(4).actions[0, 0] == 10


def test_subset_keeps_names_reorder_renumbers(tmp_path, small_demos):
    path = small_demos.save(tmp_path / "d.h5")
    demos = demosift.load(path)
    sub = demosift.load(demos.select([0, 3, 7]).save(tmp_path / "sub.h5"))
    assert [m["name"] for m in sub.episode_meta] == ["demo_0", "demo_3", "demo_7"]
    assert sub.filter_keys["odd"].tolist() == [1, 2]
    shuffled = demosift.load(demos.select([7, 3]).save(tmp_path / "shuf.h5"))
    assert [m["name"] for m in shuffled.episode_meta] == ["demo_0", "demo_1"]
    assert np.array_equal(shuffled.episode(0).actions, demos.episode(7).actions)


def test_lazy_keep_frames_streams_and_matches_eager(tmp_path, small_demos):
    path = small_demos.save(tmp_path / "d.h5")
    lazy = demosift.load(path)
    keep = np.ones(lazy.n_frames, dtype=bool)
    keep[::3] = False
    out = demosift.load(lazy.keep_frames(keep).save(tmp_path / "kept.h5"), lazy=False)
    expect = small_demos.keep_frames(keep)
    assert np.array_equal(out.observations["image"], expect.observations["image"])
    assert np.array_equal(out.actions, expect.actions)
    assert out.provenance[-1]["step"] == "keep_frames"


def test_save_onto_the_lazy_source_is_safe(tmp_path, small_demos):
    path = small_demos.save(tmp_path / "d.h5")
    lazy = demosift.load(path)
    first_image = lazy.observations["image"][0].copy()
    smaller = lazy.select([0, 1, 2])
    smaller.save(path)  # replaces the file the lazy dataset reads from
    assert np.array_equal(lazy.observations["image"][0], first_image)  # old view still reads
    assert np.array_equal(lazy.observations["image"][:], small_demos.observations["image"])
    reread = demosift.load(path)
    assert reread.n_episodes == 3
    assert np.array_equal(reread.observations["image"][:], smaller.observations["image"][:])


def test_close_releases_the_file(tmp_path, small_demos):
    path = small_demos.save(tmp_path / "d.h5")
    lazy = demosift.load(path)
    derived = lazy.select([1])
    demosift.data.io.close(lazy)
    with pytest.raises(FormatError, match="closed"):
        derived.observations["image"][0]


def test_unsupported_format_version(tmp_path, small_demos):
    path = small_demos.save(tmp_path / "d.h5")
    with h5py.File(path, "r+") as f:
        f["data"].attrs["format_version"] = 99
    with pytest.raises(FormatError, match=r"format_version 99 is not supported.*upgrade") as exc:
        demosift.load(path)
    assert str(path) in str(exc.value)


def test_reads_a_robomimic_file(tmp_path):
    path = tmp_path / "robomimic.hdf5"
    rng = np.random.default_rng(0)
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["env_args"] = json.dumps({"env_name": "Lift", "type": 1})
        data.attrs["total"] = 25
        for i, t in enumerate([10, 15]):
            g = data.create_group(f"demo_{i}")
            g.attrs["num_samples"] = t
            g.attrs["model_file"] = "<mujoco/>"
            g["actions"] = rng.normal(size=(t, 7))
            g["obs/robot0_eef_pos"] = rng.normal(size=(t, 3))
            g["obs/agentview_image"] = rng.integers(0, 255, (t, 8, 8, 3), dtype=np.uint8)
            g["next_obs/robot0_eef_pos"] = rng.normal(size=(t, 3))
            g["rewards"] = np.zeros(t)
            g["dones"] = np.zeros(t, dtype=np.int64)
        f["mask/train"] = np.array([b"demo_0"])
        f["mask/valid"] = np.array([b"demo_1"])
    demos = demosift.load(path)
    assert demos.n_episodes == 2 and demos.action_dim == 7
    assert demos.actions.dtype == np.float32
    assert demos.attrs["env_args"]["env_name"] == "Lift"
    assert set(demos.annotations) == {"rewards", "dones", "next_obs/robot0_eef_pos"}
    assert demos.episode_meta[1]["model_file"] == "<mujoco/>"
    assert demos.filter_keys == {"train": [0], "valid": [1]}
    assert demosift.load(path, filter_key="valid").n_frames == 15
    with pytest.raises(DatasetError, match="Did you mean 'train'"):
        demosift.load(path, filter_key="trian")


def test_write_filter_key_without_rewriting_frames(tmp_path, small_demos):
    path = small_demos.save(tmp_path / "d.h5")
    before = path.read_bytes()
    out = hdf5.write_filter_key(path, "clean", [0, 2, 4], output=tmp_path / "masked.h5")
    assert path.read_bytes() == before  # the input is untouched
    assert hdf5.read_filter_keys(out)["clean"] == ["demo_0", "demo_2", "demo_4"]
    demos = demosift.load(out)
    assert demos.filter("clean").n_episodes == 3
    with h5py.File(out, "r") as f, h5py.File(path, "r") as g:
        a, b = f["data/demo_2/obs/image"], g["data/demo_2/obs/image"]
        assert a.id.get_chunk_info(0).size == b.id.get_chunk_info(0).size
    with pytest.raises(DatasetError, match="exists"):
        hdf5.write_filter_key(out, "clean", [1])
    hdf5.write_filter_key(out, "clean", ["demo_1"], overwrite=True)  # in place, via a temp copy
    assert hdf5.read_filter_keys(out)["clean"] == ["demo_1"]
    mask = np.zeros(12, dtype=bool)
    mask[[5, 6]] = True
    hdf5.write_filter_key(out, "pair", mask)
    assert demosift.load(out).filter_keys["pair"].tolist() == [5, 6]
    assert not list(tmp_path.glob(".*tmp-*"))
    with pytest.raises(DatasetError, match="no such episodes"):
        hdf5.write_filter_key(out, "bad", ["demo_99"])


def test_mask_naming_unknown_demo_is_an_error(tmp_path, small_demos):
    path = small_demos.save(tmp_path / "d.h5")
    with h5py.File(path, "r+") as f:
        f["mask/ghost"] = np.array([b"demo_0", b"demo_77"])
    with pytest.raises(FormatError, match="demo_77"):
        demosift.load(path)


def test_bad_keys_are_refused(tmp_path, small_demos):
    bad = small_demos.with_annotations(**{"/abs": np.zeros(small_demos.n_frames)})
    with pytest.raises(DatasetError, match="cannot be stored"):
        bad.save(tmp_path / "bad.h5")
    assert not (tmp_path / "bad.h5").exists()


def test_sparse_and_dense_lazy_reads_match(tmp_path, small_demos):
    path = small_demos.save(tmp_path / "d.h5")
    images = demosift.load(path).observations["image"]
    full = small_demos.observations["image"]
    rng = np.random.default_rng(1)
    for n in (1, 3, 40, len(full)):
        rows = np.sort(rng.choice(len(full), n, replace=False))
        assert np.array_equal(images[rows], full[rows])
    assert np.array_equal(images[[9, 2, 2, 0]], full[[9, 2, 2, 0]])


def test_lazy_reads_keep_few_datasets_open(tmp_path, small_demos):
    """Every open HDF5 dataset holds its own chunk cache; the pool bounds how many stay open."""
    path = small_demos.save(tmp_path / "d.h5")
    images = demosift.load(path).observations["image"]
    for batch in images.iter_batches(7):  # touches every episode
        assert len(batch)
    pools = {id(p.pool): p.pool for p in images._parts}
    assert len(pools) == 1
    pool = next(iter(pools.values()))
    assert 1 <= len(pool._open) <= pool.size
