"""LeRobot video features: written as mp4, copied when unchanged, decoded one episode at a time."""

from __future__ import annotations

import json
from pathlib import Path

import av
import numpy as np
import pytest
from tests.shared_paths import LEROBOT_FIXTURES

import demosift
from demosift.data.formats import lerobot_video
from demosift.data.synthetic import make_demos


def _smooth_demos(n_episodes=4, length=(12, 20), size=32):
    """Images a video codec can hold well: smooth gradients that move with the state."""
    demos = make_demos(n_episodes, length, n_operators=2, seed=5, control_hz=10)
    state = np.asarray(demos.observations["state"])
    y, x = np.mgrid[0:size, 0:size] / size
    phase = state[:, :1, None] * 0.3
    red = 0.5 + 0.4 * np.sin(2 * np.pi * (x[None] + phase))
    green = 0.5 + 0.4 * np.cos(2 * np.pi * (y[None] - phase))
    images = np.stack([red, green, np.full_like(red, 0.5)], axis=-1)
    images = (images * 255).astype(np.uint8)
    return demos.with_meta(observations={"state": state, "image": images})


def _mp4s(root: Path) -> list[Path]:
    return sorted((root / "videos").rglob("*.mp4"))


def _bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in _mp4s(root))


def _stream(path: Path):
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        keys = [p.is_keyframe for p in sorted(c.demux(s), key=lambda p: p.pts or 0) if p.size]
        return s.codec.canonical_name, s.pix_fmt, keys


def _first_packet_crf(path: Path):
    with av.open(str(path)) as c:
        packet = next(p for p in c.demux(c.streams.video[0]) if p.size)
        return lerobot_video.encoder_crf(bytes(packet))


def test_crf_is_read_where_the_encoder_states_it(video_dataset):
    text = b"\x05x264 - core 165 - H.264/MPEG-4 AVC codec - options: cabac=1 ref=3 rc=%s%s\x00"
    assert lerobot_video.encoder_crf(text % (b"crf mbtree=1 ", b"crf=27.5 qcomp=0.60")) == 27.5
    assert lerobot_video.encoder_crf(text % (b"abr mbtree=1 ", b"bitrate=900")) is None
    assert lerobot_video.encoder_crf(b"no encoder text crf=20") is None
    _, root = video_dataset  # SVT-AV1 (LeRobot's encoder) writes no settings into the stream
    assert demosift.load(root).attrs["lerobot"]["video"]["observation.image"]["crf"] is None


@pytest.fixture
def video_dataset(tmp_path):
    demos = _smooth_demos()
    root = demos.save(tmp_path / "video", video=True)
    return demos, root


def test_images_written_as_video_features(video_dataset):
    demos, root = video_dataset
    info = json.loads((root / "meta/info.json").read_text())
    feature = info["features"]["observation.image"]
    assert feature["dtype"] == "video"
    assert feature["info"]["video.codec"] == "av1" and feature["info"]["video.pix_fmt"] == "yuv420p"
    assert info["video_path"] == lerobot_video.VIDEO_PATH
    back = demosift.load(root)
    images = np.asarray(back.observations["image"]).astype(int)
    original = np.asarray(demos.observations["image"]).astype(int)
    error = np.abs(images - original).mean()
    other = np.abs(images - np.roll(original, 7, axis=0)).mean()
    assert error < 0.3 * other  # lossy AV1 at LeRobot's quality, but each frame is its own
    # every episode starts on a keyframe (so it can be copied later)
    codec, pix_fmt, keys = _stream(_mp4s(root)[0])
    assert all(keys[s] for s in back.episode_starts)


def test_unchanged_episodes_are_copied_not_reencoded(video_dataset, tmp_path):
    _, root = video_dataset
    source = demosift.load(root)
    out = source.save(tmp_path / "again")
    again = demosift.load(out)
    # copied packets decode to exactly the source's pixels; a re-encode would not
    assert np.array_equal(
        np.asarray(again.observations["image"]), np.asarray(source.observations["image"])
    )
    assert 0.9 < _bytes(out) / _bytes(root) < 1.1


def test_frames_removed_reencode_only_that_episode(video_dataset, tmp_path):
    _, root = video_dataset
    source = demosift.load(root)
    src = np.asarray(source.observations["image"])
    keep = np.ones(source.n_frames, dtype=bool)
    first = source.episode_slices()[1]
    keep[first.start + 3 : first.start + 6] = False
    out = source.keep_frames(keep).save(tmp_path / "removed")
    back = demosift.load(out)
    images = np.asarray(back.observations["image"])
    kept = np.flatnonzero(keep)
    for i, sl in enumerate(back.episode_slices()):
        same = np.array_equal(images[sl], src[kept[sl]])
        assert same == (i != 1), i  # only the changed episode is re-encoded
        assert np.abs(images[sl].astype(int) - src[kept[sl]].astype(int)).mean() < 3
    assert len(_mp4s(out)) == 3  # copied, encoded, copied: a file never mixes the two
    assert _bytes(out) / _bytes(root) < 1.5


def test_reencoding_keeps_the_sources_codec_pixel_format_and_keyframes(tmp_path):
    demos = _smooth_demos(3, 20)
    root = tmp_path / "h264"
    root = demos.save(root, video=True)
    # re-encode the source as H.264 4:4:4, a keyframe every 5 frames
    path = _mp4s(root)[0]
    frames = np.asarray(demosift.load(root).observations["image"])
    with av.open(str(path), "w") as c:
        s = c.add_stream("libx264", rate=10, options={"g": "5", "crf": "18"})
        s.width = s.height = 32
        s.pix_fmt = "yuv444p"
        for i, image in enumerate(frames):
            f = av.VideoFrame.from_ndarray(image, format="rgb24")
            f.pts = i
            for p in s.encode(f):
                c.mux(p)
        for p in s.encode():
            c.mux(p)
    source = demosift.load(root)
    assert source.attrs["lerobot"]["video"]["observation.image"] == {
        "codec": "h264",
        "pix_fmt": "yuv444p",
        "gop": 5,
        "crf": 18.0,  # x264 states its options in the first packet
    }
    keep = np.ones(source.n_frames, dtype=bool)
    keep[2] = False  # episode 0 changes; episodes 1 and 2 start at frames 20, 40: keyframes
    out = source.keep_frames(keep).save(tmp_path / "out")
    files = _mp4s(out)
    codec, pix_fmt, keys = _stream(files[0])  # the re-encoded episode 0
    assert (codec, pix_fmt) == ("h264", "yuv444p")
    assert np.flatnonzero(keys).tolist() == [0, 5, 10, 15]
    assert _first_packet_crf(files[0]) == 18.0  # the source's quality, not x264's default 23
    assert len(files) == 2  # episodes 1 and 2 copied into one file
    assert _stream(files[1])[:2] == ("h264", "yuv444p")
    back = np.asarray(demosift.load(out).observations["image"])
    assert np.array_equal(back[19:], np.asarray(source.observations["image"])[20:])


def test_video_is_decoded_one_episode_at_a_time(video_dataset, monkeypatch):
    _, root = video_dataset
    calls = []
    real = lerobot_video.decode_range

    def counting(path, times, tolerance_s, *, label):
        calls.append(len(times))
        return real(path, times, tolerance_s, label=label)

    monkeypatch.setattr(lerobot_video, "decode_range", counting)
    lerobot_video._CACHE._items.clear()
    demos = demosift.load(root)
    assert calls == []  # loading decodes nothing
    sl = demos.episode_slices()[2]
    demos.observations["image"][sl.start + 1]
    assert calls == [sl.stop - sl.start]  # one episode, not the file
    demos.observations["image"][sl.start + 2 : sl.stop]
    assert len(calls) == 1  # served from the cache
    # a whole episode read is decoded afresh and not kept: a pass over the dataset holds one
    # episode at a time, not the cache's worth
    other = demos.episode_slices()[1]
    lerobot_video._CACHE._items.clear()
    lerobot_video._CACHE._bytes = 0
    whole = demos.observations["image"][other]
    assert calls[-1] == len(whole) and lerobot_video._CACHE._bytes == 0
    demos.observations["image"][other.start]  # a partial read: cached again
    assert lerobot_video._CACHE._bytes == whole.nbytes


def test_lazy_video_scores_equal_the_eager_path(video_dataset):
    """Scoring decodes a group's frames from the lazy source: the same numbers as in memory."""
    from demosift.clean import LowConfidenceCorrection

    _, root = video_dataset
    method = LowConfidenceCorrection(
        n_folds=2, make_policy="conv", train_kwargs={"iterations": 15}, seed=3
    )
    lazy = method.score(demosift.load(root))
    eager = method.score(demosift.load(root, lazy=False))
    assert np.isfinite(lazy.scores).all()
    assert np.array_equal(lazy.scores, eager.scores)
    assert np.array_equal(lazy.arrays["heldout_predictions"], eager.arrays["heldout_predictions"])


def test_lazy_false_decodes_everything(video_dataset):
    _, root = video_dataset
    lazy = demosift.load(root)
    eager = demosift.load(root, lazy=False)
    assert isinstance(eager.observations["image"], np.ndarray)
    assert np.array_equal(eager.observations["image"], np.asarray(lazy.observations["image"]))


def test_split_episodes_are_copied_with_a_lead_from_the_keyframe(video_dataset, tmp_path):
    from demosift.data.gaps import remove_frames

    _, root = video_dataset
    source = demosift.load(root)
    src = np.asarray(source.observations["image"])
    remove = np.zeros(source.n_frames, dtype=bool)
    sl = source.episode_slices()[1]
    remove[sl.start + 5 : sl.start + 8] = True  # the second part starts at frame 8: a keyframe
    start = source.episode_slices()[2].start
    remove[start + 3 : start + 5] = True  # a part starting at frame 5: one frame after a keyframe
    split = remove_frames(source, remove, gaps="split")
    out = split.save(tmp_path / "split")
    back = demosift.load(out)
    assert np.array_equal(np.asarray(back.observations["image"]), src[~remove])  # all copied
    assert len(_mp4s(out)) == 1
    import pyarrow.parquet as pq

    episodes = pq.read_table(next((out / "meta/episodes").rglob("*.parquet"))).to_pylist()
    starts = [e["videos/observation.image/from_timestamp"] for e in episodes]
    lengths = [e["length"] for e in episodes]
    leads = np.round((np.diff(starts) - np.array(lengths[:-1]) / 10) * 10).astype(int)
    assert leads.tolist().count(1) == 1 and set(leads.tolist()) <= {0, 1}  # one lead frame


def test_v21_per_episode_videos_are_copied_into_one_v3_file(tmp_path):
    """LeRobot v2.1 keeps one mp4 per episode; their packets can share one v3 file."""
    import shutil

    src = LEROBOT_FIXTURES / "v21_state_only"
    root = shutil.copytree(src, tmp_path / "v21")
    for p in root.rglob("*"):
        p.chmod(0o755 if p.is_dir() else 0o644)
    info = json.loads((root / "meta/info.json").read_text())
    info["video_path"] = (
        "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
    )
    info["features"]["observation.image"] = {
        "dtype": "video",
        "shape": [32, 32, 3],
        "names": ["height", "width", "channels"],
    }
    (root / "meta/info.json").write_text(json.dumps(info))
    lengths = [json.loads(line)["length"] for line in (root / "meta/episodes.jsonl").open()]
    rng = np.random.default_rng(0)
    for e, n in enumerate(lengths):  # each episode encoded on its own, as LeRobot does
        path = root / f"videos/chunk-000/observation.image/episode_{e:06d}.mp4"
        path.parent.mkdir(parents=True, exist_ok=True)
        base = rng.integers(0, 255, 3)
        with av.open(str(path), "w") as c:
            s = c.add_stream("libsvtav1", rate=10, options={"g": "2", "crf": "30", "preset": "12"})
            s.width = s.height = 32
            s.pix_fmt = "yuv420p"
            for i in range(n):
                image = np.full((32, 32, 3), base, dtype=np.uint8)
                image[:, : (i % 32)] = 255 - base
                f = av.VideoFrame.from_ndarray(image, format="rgb24")
                f.pts = i
                for p in s.encode(f):
                    c.mux(p)
            for p in s.encode():
                c.mux(p)
    source = demosift.load(root)
    out = source.save(tmp_path / "v3")
    assert len(_mp4s(out)) == 1  # compatible parameter sets: one file
    back = demosift.load(out)
    assert np.array_equal(
        np.asarray(back.observations["image"]), np.asarray(source.observations["image"])
    )
    assert _bytes(out) / _bytes(root) < 1.1
