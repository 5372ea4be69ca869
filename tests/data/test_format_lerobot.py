"""LeRobot v3 / v2.1: read the fixtures lerobot wrote, write them back, compare with LeRobot's own.

We cannot install lerobot here, so ``assert_lerobot_loadable`` re-implements the checks
LeRobot's loader (``LeRobotDataset.__init__``, lerobot 0.4) makes on a local v3.0 dataset:
info.json totals and paths, every episode listed in ``meta/episodes`` with contiguous
``episode_index``, ``dataset_from_index`` / ``dataset_to_index`` ranges that address the ``index``
column, ``check_timestamps_sync`` (consecutive timestamps 1/fps apart within 1e-4 s in each
episode), ``tasks.parquet`` readable as a pandas frame indexed by task, and stats.json arrays
of the shapes ``aggregate_stats`` asserts.
"""

from __future__ import annotations

import builtins
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from tests.shared_paths import LEROBOT_FIXTURES

import demosift
from demosift.data.formats import lerobot_stats
from demosift.data.formats.lerobot import EPISODE_ID_FEATURE, FRAME_ID_FEATURE
from demosift.data.frames import ConcatFrames
from demosift.errors import DatasetError, FormatError, MissingDependencyError

FIXTURES = LEROBOT_FIXTURES
pytestmark = pytest.mark.skipif(not FIXTURES.is_dir(), reason="LeRobot fixtures not present")
MANIFEST = json.loads((FIXTURES / "manifest.json").read_text()) if FIXTURES.is_dir() else {}
V3 = FIXTURES / "images_parquet"
V21 = FIXTURES / "v21_state_only"


def _parquet(root: Path, pattern: str) -> pa.Table:
    return pa.concat_tables(pq.read_table(p) for p in sorted(root.glob(pattern)))


def assert_lerobot_loadable(root: Path) -> None:
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    episodes = _parquet(root, "meta/episodes/chunk-*/file-*.parquet")
    n_ep = info["total_episodes"]
    assert episodes.column("episode_index").to_pylist() == list(range(n_ep))
    assert info["splits"] == {"train": f"0:{n_ep}"}
    data = pa.concat_tables(
        pq.read_table(root / info["data_path"].format(chunk_index=c, file_index=f))
        for c, f in sorted(
            set(
                zip(
                    episodes.column("data/chunk_index").to_pylist(),
                    episodes.column("data/file_index").to_pylist(),
                )
            )
        )
    )
    assert data.num_rows == info["total_frames"]
    index = data.column("index").to_numpy()
    assert np.array_equal(index, np.arange(len(index)))
    ep_col = data.column("episode_index").to_numpy()
    frame = data.column("frame_index").to_numpy()
    ts = data.column("timestamp").to_numpy()
    for row in episodes.to_pylist():
        lo, hi = row["dataset_from_index"], row["dataset_to_index"]
        assert hi - lo == row["length"]
        assert np.all(ep_col[lo:hi] == row["episode_index"])
        assert np.array_equal(frame[lo:hi], np.arange(row["length"]))
        assert np.all(np.abs(np.diff(ts[lo:hi]) - 1 / info["fps"]) <= 1e-4)  # check_timestamps_sync
        assert ts[lo] == 0
    for name, spec in info["features"].items():
        assert name in data.column_names or spec["dtype"] == "video"
    tasks = pq.read_table(root / "meta/tasks.parquet")
    pandas_meta = json.loads(tasks.schema.metadata[b"pandas"])
    assert pandas_meta["index_columns"] == ["__index_level_0__"]  # pd.read_parquet: task index
    assert len(tasks) == info["total_tasks"]
    assert set(data.column("task_index").to_pylist()) <= set(tasks.column("task_index").to_pylist())
    stats = json.loads((root / "meta/stats.json").read_text())
    for name, spec in info["features"].items():
        if spec["dtype"] == "string":
            continue
        for k in lerobot_stats.STAT_KEYS:
            value = np.asarray(stats[name][k])
            if k == "count":
                assert value.shape == (1,)
            elif spec["dtype"] in ("image", "video"):
                assert value.shape == (3, 1, 1)
            else:
                assert value.shape == tuple(spec["shape"])


def _decode_png(data: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)))


# ------------------------------------------------------------------ reading the fixtures
@pytest.mark.parametrize("name", ["v21_state_only", "images_parquet"])
def test_read_fixture(name):
    expect = MANIFEST["datasets"][name]
    demos = demosift.load(FIXTURES / name)
    assert demosift.data.detect_format(FIXTURES / name) == "lerobot"
    assert demos.episode_lengths.tolist() == expect["episode_lengths"]
    assert demos.control_hz == MANIFEST["fps"]
    assert demos.action_names == ["cmd_x", "cmd_y"]
    assert demos.attrs["state_names"][:2] == ["pos_x", "pos_y"]
    assert demos.observations["state"].shape == (expect["total_frames"], 6)
    assert demos.observations["state"].dtype == np.float32
    assert [m["tasks"] for m in demos.episode_meta] == [[MANIFEST["task"]]] * demos.n_episodes
    assert demos.episode_meta[3]["name"] == "episode_000003"
    assert demos.attrs["lerobot"]["keys"]["observations"]["state"] == "observation.state"
    table = _parquet(FIXTURES / name, "data/chunk-000/*.parquet")
    assert np.array_equal(demos.actions, np.stack(table.column("action").to_pylist()))


def test_read_fixture_jitter_episodes_stand_out():
    demos = demosift.load(V21)
    roughness = [np.abs(np.diff(ep.actions, 2, axis=0)).mean() for ep in demos]
    top = np.argsort(roughness)[-2:]
    assert sorted(top.tolist()) == MANIFEST["datasets"]["v21_state_only"]["jitter_episodes"]


@pytest.mark.parametrize("lazy", [True, False])
def test_images_in_parquet_decode_exactly(lazy):
    demos = demosift.load(V3, lazy=lazy)
    images = demos.observations["image"]
    assert isinstance(images, ConcatFrames) is lazy
    assert images.shape == (148, 64, 64, 3) and images.dtype == np.uint8
    column = pq.read_table(V3 / "data/chunk-000/file-000.parquet").column("observation.image")
    raw = column.to_pylist()
    for row in (0, 57, 147):
        assert np.array_equal(images[row], _decode_png(raw[row]["bytes"]))


# ------------------------------------------------------------------ writing them back
@pytest.mark.parametrize("name", ["v21_state_only", "images_parquet"])
def test_write_back_matches_lerobot_layout(tmp_path, name, assert_same):
    src = FIXTURES / name
    demos = demosift.load(src)
    out = demos.save(tmp_path / "out")
    assert_lerobot_loadable(out)
    info = json.loads((out / "meta/info.json").read_text())
    src_info = json.loads((src / "meta/info.json").read_text())
    reference_v3 = json.loads((V3 / "meta/info.json").read_text())
    assert set(info) == set(reference_v3)  # the keys LeRobot v3.0 writes
    for key in ("robot_type", "total_episodes", "total_frames", "total_tasks", "fps", "splits"):
        assert info[key] == src_info[key], key
    # demosift adds two declared int64 features, the stable frame ids and each frame's episode
    # id (lerobot's tools keep frame columns, not meta/episodes'); the rest is LeRobot's
    for feature in (FRAME_ID_FEATURE, EPISODE_ID_FEATURE):
        assert info["features"].pop(feature) == {"dtype": "int64", "shape": [1], "names": None}
    assert info["features"] == src_info["features"]
    if name == "images_parquet":
        assert info == src_info
    ref_schema = pq.read_schema(V3 / "meta/episodes/chunk-000/file-000.parquet")
    schema = pq.read_schema(out / "meta/episodes/chunk-000/file-000.parquet")
    written = {f.name: f.type for f in schema}
    for f in ref_schema:
        if name == "v21_state_only" and "observation.image" in f.name:
            continue
        assert written.get(f.name) == f.type, f.name
    data_schema = pq.read_schema(out / "data/chunk-000/file-000.parquet")
    ref_data = pq.read_schema(sorted((src / "data/chunk-000").glob("*.parquet"))[0])
    ids = (FRAME_ID_FEATURE, EPISODE_ID_FEATURE)
    ours = [(f.name, f.type) for f in data_schema if f.name not in ids]
    assert ours == [(f.name, f.type) for f in ref_data]
    assert all(data_schema.field(f).type == pa.int64() for f in ids)
    back = demosift.load(out)
    attrs = json.loads(json.dumps(demos.attrs))
    attrs["lerobot"]["codebase_version"] = "v3.0"  # what was written (v2.1 is read only)
    assert_same(demos.with_meta(attrs=attrs), back, ignore_meta=())


def test_stats_match_the_fixtures_statistics(tmp_path):
    out = demosift.load(V3).save(tmp_path / "out")
    ours = json.loads((out / "meta/stats.json").read_text())
    theirs = json.loads((V3 / "meta/stats.json").read_text())
    assert set(ours) == set(theirs) | {FRAME_ID_FEATURE, EPISODE_ID_FEATURE}
    for feature, stats in theirs.items():
        assert set(ours[feature]) == set(stats) == set(lerobot_stats.STAT_KEYS)
        for k, value in stats.items():
            a, b = np.asarray(ours[feature][k], float), np.asarray(value, float)
            assert a.shape == b.shape, (feature, k)
            if feature == "observation.image" and k == "std":
                continue  # LeRobot 0.4.4 squares uint8 pixels with wrap-around; see lerobot_stats
            np.testing.assert_allclose(a, b, rtol=1e-3, atol=1e-5, err_msg=f"{feature}/{k}")
    # our image std is the true per-channel std of the pixels (every frame is sampled: all
    # episodes are shorter than 100 frames)
    demos = demosift.load(V3, lazy=False)
    pixels = demos.observations["image"].reshape(-1, 3) / 255.0
    np.testing.assert_allclose(
        np.ravel(ours["observation.image"]["std"]), pixels.std(axis=0), rtol=1e-9
    )


def test_per_episode_stats_match_lerobot_v21(tmp_path):
    out = demosift.load(V21).save(tmp_path / "out")
    episodes = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    lines = (V21 / "meta/episodes_stats.jsonl").read_text().splitlines()
    for ours, line in zip(episodes, lines):
        theirs = json.loads(line)["stats"]
        for feature in ("observation.state", "action", "timestamp", "index"):
            for k in ("min", "max", "mean", "std", "count"):
                np.testing.assert_allclose(
                    ours[f"stats/{feature}/{k}"], theirs[feature][k], rtol=1e-4, atol=1e-6
                )


# ------------------------------------------------------------------ changed datasets
def test_changed_dataset_is_renumbered_and_restatted(tmp_path):
    demos = demosift.load(V3)
    keep = np.ones(demos.n_frames, dtype=bool)
    keep[demos.episode_starts[2] : demos.episode_ends[2]] = False  # drop episode 2 entirely
    keep[demos.episode_starts[4] + 3 : demos.episode_starts[4] + 9] = False  # frames mid-episode
    changed = demos.keep_frames(keep, reason="test").select([0, 1, 3, 4])
    out = changed.save(tmp_path / "out")
    assert_lerobot_loadable(out)
    info = json.loads((out / "meta/info.json").read_text())
    assert info["total_episodes"] == 4 and info["total_frames"] == changed.n_frames
    episodes = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["length"] for e in episodes] == changed.episode_lengths.tolist()
    assert [e["dataset_to_index"] for e in episodes] == changed.episode_ends.tolist()
    data = pq.read_table(out / "data/chunk-000/file-000.parquet")
    assert np.array_equal(np.stack(data.column("action").to_pylist()), changed.actions)
    stats = json.loads((out / "meta/stats.json").read_text())
    actions = changed.actions.astype(np.float64)
    assert stats["action"]["count"] == [changed.n_frames]
    np.testing.assert_allclose(stats["action"]["mean"], actions.mean(0), rtol=1e-12)
    np.testing.assert_allclose(stats["action"]["std"], actions.std(0), rtol=1e-9)
    np.testing.assert_allclose(stats["action"]["min"], actions.min(0))
    np.testing.assert_allclose(stats["action"]["max"], actions.max(0))
    np.testing.assert_allclose(stats["index"]["max"], [changed.n_frames - 1])
    back = demosift.load(out)
    assert back.provenance[-1]["step"] == "keep_frames"
    assert [m["source"] for m in back.episode_meta] == [str(V3)] * 4


def test_synthetic_round_trip_keeps_everything(tmp_path, small_demos, assert_same):
    n = small_demos.n_frames
    cv = np.linspace(0, 1, n)
    cv[::5] = np.nan
    demos = small_demos.with_annotations(
        cv_error=cv,
        flag=np.arange(n) % 2 == 0,
        original_actions=small_demos.actions * 2,
        note=np.array([f"n{i}" for i in range(n)]),
    ).with_actions(small_demos.actions * 0.5, step={"step": "halve"})
    out = demos.save(tmp_path / "syn")
    assert_lerobot_loadable(out)
    back = demosift.load(out)
    assert_same(
        demos, back, ignore_meta=("name", "episode_index", "tasks"), ignore_attrs=("lerobot",)
    )
    again = demosift.load(back.save(tmp_path / "again"))
    assert_same(back, again, ignore_meta=())
    stats = json.loads((out / "meta/stats.json").read_text())
    assert stats["cv_error"]["count"] == [n]
    finite = cv[np.isfinite(cv)]
    np.testing.assert_allclose(stats["cv_error"]["mean"], [finite.mean()])
    assert "note" not in stats
    tasks = pq.read_table(out / "meta/tasks.parquet").column("__index_level_0__").to_pylist()
    assert tasks == ["demonstration"]


def test_fps_and_control_hz(tmp_path, state_demos):
    out = state_demos.save(tmp_path / "a")
    info = json.loads((out / "meta/info.json").read_text())
    assert info["fps"] == pytest.approx(1 / 0.35)
    assert demosift.load(out).control_hz == state_demos.control_hz
    with pytest.raises(DatasetError, match="fps"):
        state_demos.with_meta(control_hz=None).save(tmp_path / "b")


def test_several_data_files(tmp_path, small_demos, assert_same):
    out = small_demos.save(tmp_path / "multi", data_file_mb=0.001, chunks_size=2)
    files = sorted(p.relative_to(out).as_posix() for p in out.glob("data/*/*.parquet"))
    assert len(files) == 12 and files[:3] == [
        "data/chunk-000/file-000.parquet",
        "data/chunk-000/file-001.parquet",
        "data/chunk-001/file-000.parquet",
    ]
    assert_lerobot_loadable(out)
    assert_same(
        small_demos,
        demosift.load(out),
        ignore_meta=("name", "episode_index", "tasks"),
        ignore_attrs=("lerobot",),
    )


# ------------------------------------------------------------------ never over the source
def test_never_writes_over_the_source(tmp_path, small_demos):
    src = shutil.copytree(V3, tmp_path / "src")
    demos = demosift.load(src)
    before = sorted((p.relative_to(src), p.read_bytes()) for p in src.rglob("*") if p.is_file())
    for target in (src, src / "inside", tmp_path):
        with pytest.raises(DatasetError, match="refusing to write over the dataset being read"):
            demos.save(target, format="lerobot", overwrite=True)
    after = sorted((p.relative_to(src), p.read_bytes()) for p in src.rglob("*") if p.is_file())
    assert before == after
    other = small_demos.save(tmp_path / "other")
    with pytest.raises(FileExistsError):
        small_demos.save(other)
    demos.save(other, overwrite=True)
    assert demosift.load(other).n_episodes == demos.n_episodes


# ------------------------------------------------------------------ videos
def _make_video_dataset(root: Path, *, codec: str = "libx264") -> Path:
    """The v3 fixture with observation.image moved into an mp4 (as LeRobot stores videos)."""
    import av

    root = shutil.copytree(V3, root)
    for p in root.rglob("*"):
        p.chmod(0o755 if p.is_dir() else 0o644)
    data_path = root / "data/chunk-000/file-000.parquet"
    table = pq.read_table(data_path)
    frames = [_decode_png(d["bytes"]) for d in table.column("observation.image").to_pylist()]
    video = root / "videos/observation.image/chunk-000/file-000.mp4"
    video.parent.mkdir(parents=True)
    with av.open(str(video), "w") as container:
        stream = container.add_stream(codec, rate=10, options={"crf": "0"})
        stream.width, stream.height, stream.pix_fmt = 64, 64, "yuv444p"
        for image in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    pq.write_table(table.drop_columns(["observation.image"]), data_path)
    info = json.loads((root / "meta/info.json").read_text())
    info["video_path"] = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    info["features"]["observation.image"]["dtype"] = "video"
    info["features"]["observation.image"]["info"] = {"video.fps": 10, "video.codec": "h264"}
    (root / "meta/info.json").write_text(json.dumps(info))
    ep_path = root / "meta/episodes/chunk-000/file-000.parquet"
    episodes = pq.read_table(ep_path)
    start = np.asarray(episodes.column("dataset_from_index")) / 10.0
    stop = np.asarray(episodes.column("dataset_to_index")) / 10.0
    n = len(episodes)
    for col, values in (
        ("videos/observation.image/chunk_index", pa.array([0] * n)),
        ("videos/observation.image/file_index", pa.array([0] * n)),
        ("videos/observation.image/from_timestamp", pa.array(start)),
        ("videos/observation.image/to_timestamp", pa.array(stop)),
    ):
        episodes = episodes.append_column(col, values)
    pq.write_table(episodes, ep_path)
    return root, np.stack(frames)


def test_reads_mp4_video_features(tmp_path):
    root, frames = _make_video_dataset(tmp_path / "video")
    demos = demosift.load(root)
    images = np.asarray(demos.observations["image"])
    assert images.shape == frames.shape
    error = np.abs(images.astype(int) - frames.astype(int))
    assert error.mean() < 2.0  # lossless H.264 in YUV 4:4:4; only the colour conversion rounds
    out = demos.save(tmp_path / "as_video")  # video features stay video
    feature = json.loads((out / "meta/info.json").read_text())["features"]["observation.image"]
    assert feature["dtype"] == "video" and feature["info"]["video.codec"] == "h264"
    out = demos.save(tmp_path / "as_images", video=False)  # or PNG images on request
    assert (
        json.loads((out / "meta/info.json").read_text())["features"]["observation.image"]["dtype"]
        == "image"
    )
    assert np.array_equal(np.asarray(demosift.load(out).observations["image"]), images)


def test_video_without_pyav_names_the_extra(tmp_path, monkeypatch):
    root, _ = _make_video_dataset(tmp_path / "video")
    real_import = builtins.__import__

    def no_av(name, *args, **kwargs):
        if name == "av" or name.startswith("av."):
            raise ImportError("No module named 'av'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_av)
    with pytest.raises(MissingDependencyError, match=r"demosift\[video\]"):
        demosift.load(root)


def test_missing_video_file(tmp_path):
    root, _ = _make_video_dataset(tmp_path / "video")
    (root / "videos/observation.image/chunk-000/file-000.mp4").unlink()
    with pytest.raises(FormatError, match="video file is missing"):
        demosift.load(root)


# ------------------------------------------------------------------ bad directories
def _copy(tmp_path, src=V3):
    root = shutil.copytree(src, tmp_path / "copy")
    for p in root.rglob("*"):
        p.chmod(0o755 if p.is_dir() else 0o644)
    return root


def test_truncated_data_file(tmp_path):
    root = _copy(tmp_path)
    path = root / "data/chunk-000/file-000.parquet"
    path.write_bytes(path.read_bytes()[:5000])
    with pytest.raises(FormatError, match="cannot read parquet") as exc:
        demosift.load(root)
    assert str(path) in str(exc.value)


def test_missing_episode_metadata(tmp_path):
    root = _copy(tmp_path)
    shutil.rmtree(root / "meta/episodes")
    with pytest.raises(FormatError, match="meta/episodes"):
        demosift.load(root)


def test_unsupported_codebase_version(tmp_path):
    root = _copy(tmp_path)
    info = json.loads((root / "meta/info.json").read_text())
    info["codebase_version"] = "v1.6"
    (root / "meta/info.json").write_text(json.dumps(info))
    with pytest.raises(FormatError, match="'v1.6' is not supported"):
        demosift.load(root)


def test_missing_action_feature_suggests(tmp_path):
    with pytest.raises(DatasetError, match="Did you mean 'action'"):
        demosift.load(V3, action_key="actions")


def test_nan_action_names_episode_and_frame(tmp_path):
    root = _copy(tmp_path, V21)
    path = root / "data/chunk-000/episode_000004.parquet"
    table = pq.read_table(path)
    actions = np.stack(table.column("action").to_pylist())
    actions[2, 1] = np.nan
    column = pa.FixedSizeListArray.from_arrays(pa.array(actions.reshape(-1).astype(np.float32)), 2)
    table = table.set_column(table.column_names.index("action"), "action", column)
    pq.write_table(table, path)
    with pytest.raises(DatasetError) as exc:
        demosift.load(root)
    assert (exc.value.episode, exc.value.frame, exc.value.key) == ("episode_000004", 2, "actions")


def test_data_files_with_different_types(tmp_path):
    root = _copy(tmp_path, V21)
    path = root / "data/chunk-000/episode_000004.parquet"
    table = pq.read_table(path)
    actions = np.stack(table.column("action").to_pylist()).astype(np.float64)
    column = pa.FixedSizeListArray.from_arrays(pa.array(actions.reshape(-1)), 2)
    pq.write_table(table.set_column(table.column_names.index("action"), "action", column), path)
    with pytest.raises(FormatError, match="data files disagree"):
        demosift.load(root)


def test_episode_length_mismatch_names_episode(tmp_path):
    root = _copy(tmp_path, V21)
    lines = (root / "meta/episodes.jsonl").read_text().splitlines()
    row = json.loads(lines[5])
    row["length"] += 3
    lines[5] = json.dumps(row)
    (root / "meta/episodes.jsonl").write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetError, match=r"episode episode_000005: the episode metadata says 50"):
        demosift.load(root)


def test_directory_without_info_json(tmp_path):
    (tmp_path / "meta").mkdir()
    with pytest.raises(FormatError, match="not a dataset demosift can read"):
        demosift.load(tmp_path)


def test_filter_keys_are_episode_lists(tmp_path, small_demos):
    out = small_demos.save(tmp_path / "fk")
    stored = json.loads((out / "meta/demosift.json").read_text())
    assert stored["filter_keys"] == {"odd": [1, 3, 5, 7]}
    subset = demosift.load(out, filter_key="odd")
    assert [m["episode_index"] for m in subset.episode_meta] == [1, 3, 5, 7]


def test_rows_out_of_order_are_sorted_by_episode_and_frame(tmp_path, assert_same):
    root = _copy(tmp_path)
    path = root / "data/chunk-000/file-000.parquet"
    table = pq.read_table(path)
    pq.write_table(table.take(pa.array(np.arange(table.num_rows)[::-1])), path)
    shuffled, original = demosift.load(root), demosift.load(V3)
    assert np.array_equal(shuffled.actions, original.actions)
    assert np.array_equal(shuffled.observations["image"][:], original.observations["image"][:])
