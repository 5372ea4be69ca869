"""Video features of LeRobot v3 datasets: read lazily per episode, written back as mp4 (PyAV).

LeRobot v3 stores a ``video`` feature as mp4 files under
``videos/<feature>/chunk-XXX/file-YYY.mp4``; many episodes share one file, one after another,
and ``meta/episodes`` gives each episode's file and its ``from_timestamp`` / ``to_timestamp``
(seconds) in it. A frame of an episode is the one shown at ``from_timestamp + timestamp``.

Reading
-------
:class:`VideoEpisode` is one episode of one feature as a lazy T x H x W x 3 uint8 array: nothing
is decoded until rows are asked for, then the episode alone is decoded (a seek to its first
keyframe) and kept in a small cache shared by all episodes (:data:`CACHE_BYTES`), so reading a
dataset frame by frame, episode by episode, holds a few episodes in memory, never a whole video.

Writing
-------
:class:`VideoFeatureWriter` writes one feature's mp4 files. An episode whose frames are a run of
one source episode that starts on a keyframe and ends where a group of pictures ends (the whole
episode, as LeRobot encodes each episode from a keyframe) is **copied packet by packet**, not
re-encoded: the bytes on disk and the decoded pixels stay exactly the source's. Other episodes
(frames removed inside them, images that never were video) are encoded with the source's codec,
pixel format and keyframe interval (:class:`VideoSettings`, read from the source stream) and its
constant rate factor where the bitstream states it (:func:`encoder_crf`: x264 and x265 write
their options, ``crf=`` included, into the first packet; SVT-AV1 and libaom write none, so
LeRobot's default for the codec is used, AV1 crf 30). Each
output file holds episodes of one kind only (copied from one source file, or encoded), so a file
never mixes two encoders' parameter sets; a new file starts when the kind changes.
"""

from __future__ import annotations

import os
import re
from collections import OrderedDict
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from demosift.errors import DatasetError, FormatError, MissingDependencyError

CACHE_BYTES = 64 * 1024**2
"""Decoded episodes kept in memory (all features together), least recently used dropped."""

ENCODERS = {
    "av1": "libsvtav1",
    "libdav1d": "libsvtav1",
    "libaom-av1": "libsvtav1",
    "h264": "libx264",
    "hevc": "libx265",
    "mpeg4": "mpeg4",
    "vp9": "libvpx-vp9",
}
"""Decoder (or canonical codec) name -> the encoder that writes it."""

ENCODERS_CANONICAL = {"libdav1d": "av1", "libaom-av1": "av1", "libsvtav1": "av1"}
"""Decoder names -> the canonical codec name."""

DEFAULT_CRF = {"libsvtav1": 30, "libx264": 23, "libx265": 28}
"""Constant rate factors: LeRobot's for AV1 (its default codec), the encoders' own otherwise."""


def require_av() -> Any:
    """Import PyAV or say how to install it."""
    try:
        import av
    except ImportError:
        raise MissingDependencyError(
            "this dataset stores images as mp4 video; reading and writing them needs PyAV: "
            "pip install 'demosift[video]'"
        ) from None
    os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 prints its banner unless told otherwise
    return av


# ---------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class VideoSettings:
    """How a feature's video is encoded: codec, pixel format, keyframe interval, quality.

    ``codec`` is the canonical codec name (``av1``, ``h264``, ...) as LeRobot's ``info.json``
    records it; :attr:`encoder` is the PyAV encoder that writes it.
    """

    codec: str = "av1"
    pix_fmt: str = "yuv420p"
    gop: int | None = 2
    crf: float | None = None
    """The constant rate factor; None: the encoder's default in :data:`DEFAULT_CRF`."""

    @property
    def encoder(self) -> str:
        av = require_av()
        name = ENCODERS.get(self.codec, self.codec)
        if name not in av.codecs_available:
            raise FormatError(
                f"no encoder for video codec {self.codec!r} in this PyAV build ({name!r} "
                "missing); install a PyAV wheel with it, or pass video=False to write PNG images"
            )
        return name

    def options(self) -> dict[str, str]:
        encoder = self.encoder
        options: dict[str, str] = {}
        if self.gop is not None:
            options["g"] = str(self.gop)
        crf = self.crf if self.crf is not None else DEFAULT_CRF.get(encoder)
        if crf is not None:
            options["crf"] = f"{float(crf):g}"
        if encoder == "libsvtav1":
            options["preset"] = "12"  # LeRobot's
        return options


_ENCODER_OPTIONS = re.compile(rb"(?:x264 - core|x265 \(build)[^\x00]*?options: ([^\x00]*)")
_CRF_OPTION = re.compile(rb"(?:^| )crf=([0-9]+(?:\.[0-9]+)?)(?: |$)")


def encoder_crf(packet: bytes) -> float | None:
    """The constant rate factor an x264 or x265 stream was encoded with, from its first packet.

    Both encoders write their settings as text (``... options: cabac=1 ... rc=crf ...
    crf=23.0 ...``) in an SEI user-data message of the first access unit. None when the
    packet holds no such text (SVT-AV1, libaom and most hardware encoders write none) or the
    stream was not rate-controlled by a constant rate factor (``rc=abr``, ``cbr``: no
    ``crf=``).
    """
    found = _ENCODER_OPTIONS.search(packet)
    if found is None:
        return None
    crf = _CRF_OPTION.search(found.group(1))
    return None if crf is None else float(crf.group(1))


def _stream_times(stream: Any) -> tuple[Fraction, int]:
    tb = stream.time_base
    return Fraction(tb.numerator, tb.denominator), int(stream.start_time or 0)


@dataclass
class _Packet:
    pts: int
    keyframe: bool


@dataclass
class VideoFile:
    """What demosift needs to know of one source mp4: stream parameters and packet timing."""

    path: Path
    settings: VideoSettings
    width: int
    height: int
    time_base: Fraction
    packets: list[_Packet] = field(repr=False)
    """Every packet of the first video stream, in presentation order."""
    stamp: tuple[int, int] = (0, 0)
    """The file's size and modification time when probed (keys the decoded-frame cache)."""
    reorders: bool = True
    """Whether packets are stored out of presentation order (B-frames: some dts != pts)."""
    extradata: bytes = b""
    """The stream's codec parameters (SPS/PPS, AV1 sequence header): copies share them."""

    def compatible(self, other: VideoFile) -> bool:
        """Whether packets of both files can follow each other in one stream."""
        return self.path == other.path or (
            self.settings.codec,
            self.width,
            self.height,
            self.time_base,
            self.extradata,
        ) == (other.settings.codec, other.width, other.height, other.time_base, other.extradata)

    @classmethod
    def probe(cls, path: Path, codec_hint: str | None = None) -> VideoFile:
        av = require_av()
        if not path.is_file():
            raise FormatError("video file is missing", path=path)
        try:
            with av.open(str(path)) as container:
                stream = container.streams.video[0]
                ctx = stream.codec_context
                tb, _ = _stream_times(stream)
                demuxed = [p for p in container.demux(stream) if p.pts is not None and p.size]
                packets = [_Packet(int(p.pts), bool(p.is_keyframe)) for p in demuxed]
                reorders = any(p.dts is None or p.dts != p.pts for p in demuxed)
                crf = encoder_crf(bytes(demuxed[0])) if demuxed else None
                extradata = bytes(ctx.extradata or b"")
                codec = stream.codec.canonical_name or codec_hint or ctx.name
                width, height, pix_fmt = ctx.width, ctx.height, ctx.pix_fmt or "yuv420p"
        except (av.error.FFmpegError, IndexError) as exc:
            raise FormatError(f"cannot read video ({exc})", path=path) from None
        packets.sort(key=lambda p: p.pts)
        keys = np.flatnonzero([p.keyframe for p in packets])
        gaps = np.diff(keys)
        gop = int(np.median(gaps)) if gaps.size else max(len(packets), 1)
        codec = ENCODERS_CANONICAL.get(codec, codec)
        settings = VideoSettings(codec=codec, pix_fmt=pix_fmt, gop=gop, crf=crf)
        stat = path.stat()
        stamp = (stat.st_size, stat.st_mtime_ns)
        return cls(path, settings, width, height, tb, packets, stamp, reorders, extradata)

    def frame_pts(self, seconds: np.ndarray) -> np.ndarray:
        """Presentation timestamps (stream units) nearest to times in seconds."""
        return np.round(np.asarray(seconds, dtype=np.float64) / float(self.time_base)).astype(
            np.int64
        )


class _Decoded:
    """Shared least-recently-used cache of decoded episodes (bounded by bytes)."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self._items: OrderedDict[Any, np.ndarray] = OrderedDict()
        self._bytes = 0

    def get(self, key: Any) -> np.ndarray | None:
        value = self._items.get(key)
        if value is not None:
            self._items.move_to_end(key)
        return value

    def put(self, key: Any, value: np.ndarray) -> None:
        self._items[key] = value
        self._bytes += value.nbytes
        while self._bytes > self.max_bytes and len(self._items) > 1:
            _, old = self._items.popitem(last=False)
            self._bytes -= old.nbytes


_CACHE = _Decoded(CACHE_BYTES)


def decode_range(
    path: Path, times: np.ndarray, tolerance_s: float, *, label: dict[str, Any]
) -> np.ndarray:
    """The frames of ``path`` shown at ``times`` (seconds, increasing), decoded with one seek.

    Each time must have a frame within ``tolerance_s``; ``label`` (``path``, ``episode``,
    ``key``) names the episode in errors.
    """
    av = require_av()
    times = np.asarray(times, dtype=np.float64)
    first, last = float(times[0]), float(times[-1])
    found_t: list[float] = []
    found: list[np.ndarray] = []
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            stream.thread_type = "AUTO"
            tb = float(stream.time_base)
            container.seek(max(0, int((first - tolerance_s) / tb)), stream=stream, backward=True)
            for frame in container.decode(stream):
                if frame.pts is None:
                    continue
                t = frame.pts * tb
                if t < first - tolerance_s:
                    continue
                if t > last + tolerance_s:
                    break
                found_t.append(t)
                found.append(frame.to_ndarray(format="rgb24"))
    except av.error.FFmpegError as exc:
        raise FormatError(f"cannot decode video ({exc})", path=path) from None
    if not found:
        raise DatasetError(
            f"video {path.name} has no frames between t = {first:.4f} s and {last:.4f} s; "
            "the video and the episode metadata disagree",
            **label,
        )
    ft = np.asarray(found_t)
    right = np.clip(np.searchsorted(ft, times), 1, max(len(ft) - 1, 1))
    left = right - 1
    if len(ft) == 1:
        nearest = np.zeros(len(times), dtype=np.int64)
    else:
        nearest = np.where(np.abs(ft[left] - times) <= np.abs(ft[right] - times), left, right)
    off = np.abs(ft[nearest] - times)
    bad = np.flatnonzero(off > tolerance_s)
    if bad.size:
        i = int(bad[0])
        raise DatasetError(
            f"video {path.name} has no frame within {tolerance_s:g} s of t = {times[i]:.4f} s "
            f"(nearest {ft[nearest[i]]:.4f} s); the video and the parquet timestamps disagree",
            frame=i,
            **label,
        )
    return np.stack(found)[nearest]


class VideoEpisode:
    """One episode of a video feature as a lazy T x H x W x 3 uint8 array (see module doc).

    Parameters
    ----------
    video
        The probed source file.
    from_timestamp
        Where the episode starts in the file (seconds).
    timestamps
        T frame times within the episode (seconds, the parquet ``timestamp`` column).
    tolerance_s
        How far a decoded frame may lie from its timestamp.
    path, episode, key
        The dataset, episode name and feature, for error messages.
    """

    def __init__(
        self,
        video: VideoFile,
        from_timestamp: float,
        timestamps: np.ndarray,
        *,
        tolerance_s: float,
        path: Path | None = None,
        episode: str | None = None,
        key: str | None = None,
    ) -> None:
        self.video = video
        self.path = video.path
        self.from_timestamp = float(from_timestamp)
        self.timestamps = np.asarray(timestamps, dtype=np.float64)
        self.tolerance_s = tolerance_s
        self._label = {"path": path, "episode": episode, "key": key}
        self.shape = (len(self.timestamps), video.height, video.width, 3)
        self.dtype = np.dtype(np.uint8)

    def __len__(self) -> int:
        return self.shape[0]

    @property
    def times(self) -> np.ndarray:
        """Each frame's time in the file (seconds)."""
        return self.from_timestamp + self.timestamps

    def _frames(self, *, keep: bool = True) -> np.ndarray:
        """The decoded episode, from the cache, or decoded (and cached when ``keep``)."""
        key = (self.path, self.video.stamp, self.from_timestamp, len(self))
        frames = _CACHE.get(key)
        if frames is None:
            frames = decode_range(self.path, self.times, self.tolerance_s, label=self._label)
            frames.flags.writeable = False
            if keep:
                _CACHE.put(key, frames)
        return frames

    def __getitem__(self, index: Any) -> np.ndarray:
        # A read of the whole episode is not cached: whoever asked holds every frame already,
        # and a pass over a dataset (gathering a group's frames for training, writing it out)
        # then holds one episode at a time instead of CACHE_BYTES more. Partial reads (frame by
        # frame, batches across episode ends) are cached.
        whole = isinstance(index, slice) and range(*index.indices(len(self))) == range(len(self))
        return self._frames(keep=not whole)[index]

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        frames = np.array(self._frames(keep=False))
        return frames if dtype is None else frames.astype(dtype)

    def copyable_run(self, start: int, stop: int, fps: float) -> tuple[int, int, int] | None:
        """How to copy frames ``start..stop-1`` as they are: ``(first pts, end pts, lead)``.

        Packets ``[first, end)`` are copied: from the keyframe at or before the run's first
        frame (``lead`` frames before it ride along, outside any episode; LeRobot finds an
        episode's frames by timestamp) to the run's end. None when that is not possible: the
        frames are not ``1 / fps`` apart (the output's rate), not one packet each, or, in a
        stream with B-frames, the packet after the run is not a keyframe (a kept frame could
        depend on a dropped one).
        """
        times = self.times[start:stop]
        if len(times) > 1 and np.max(np.abs(np.diff(times) - 1.0 / fps)) > self.tolerance_s:
            return None
        pts = self.video.frame_pts(times)
        packets = self.video.packets
        all_pts = np.fromiter((p.pts for p in packets), dtype=np.int64)
        lo = int(np.searchsorted(all_pts, pts[0]))
        hi = int(np.searchsorted(all_pts, pts[-1], side="right"))
        if lo >= len(all_pts) or hi - lo != len(pts) or not np.array_equal(all_pts[lo:hi], pts):
            return None
        keys = np.flatnonzero([p.keyframe for p in packets[: lo + 1]])
        if not keys.size:
            return None
        first = int(keys[-1])
        step = np.diff(all_pts[first : lo + 1])
        if step.size and np.any(np.abs(step * float(self.video.time_base) - 1 / fps) > 1e-6):
            return None  # the lead frames are not at the output's rate either
        if self.video.reorders and hi < len(all_pts) and not packets[hi].keyframe:
            return None
        end = int(all_pts[hi]) if hi < len(all_pts) else int(pts[-1]) + 1
        return int(all_pts[first]), end, lo - first


# ---------------------------------------------------------------------------- writing
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"


class _OutputFile:
    """One mp4 being written: encoded frames, or packets copied from one source file."""

    def __init__(self, path: Path, fps: float, *, source: VideoFile | None) -> None:
        self.av = require_av()
        self.path = path
        self.fps = fps
        self.source = source
        self.frames = 0
        path.parent.mkdir(parents=True, exist_ok=True)
        self.container = self.av.open(str(path), "w", options={"movflags": "faststart"})
        self.stream: Any = None
        self._input: Any = None
        self._input_path: Path | None = None

    def _open_encoder(self, settings: VideoSettings, width: int, height: int) -> None:
        rate = Fraction(self.fps).limit_denominator(1001)
        stream = self.container.add_stream(settings.encoder, rate=rate, options=settings.options())
        stream.width, stream.height, stream.pix_fmt = width, height, settings.pix_fmt
        stream.codec_context.time_base = 1 / rate
        self.stream = stream
        self.rate = rate

    def encode(self, frames: np.ndarray, settings: VideoSettings) -> None:
        av = self.av
        if self.stream is None:
            self._open_encoder(settings, frames.shape[2], frames.shape[1])
        for i, image in enumerate(frames):
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24")
            frame.pts = self.frames + i
            frame.time_base = 1 / self.rate
            if i == 0:  # every episode starts on a keyframe, so it can be copied later
                frame.pict_type = av.video.frame.PictureType.I
            for packet in self.stream.encode(frame):
                self.container.mux(packet)
        self.frames += len(frames)

    def copy(self, episode: VideoEpisode, pts_range: tuple[int, int], n_frames: int) -> None:
        """Copy the packets of ``pts_range`` (``n_frames`` frames) after what is written."""
        video = episode.video
        if self._input is None or self._input_path != video.path:
            if self._input is not None:
                self._input.close()
            self._input = self.av.open(str(video.path))
            self._input_path = video.path
        src = self._input.streams.video[0]
        if self.stream is None:
            self.stream = self.container.add_stream_from_template(src, opaque=True)
            self.stream.time_base = src.time_base
        first, end = pts_range
        tb = video.time_base
        shift = (
            round(Fraction(self.frames) / Fraction(self.fps).limit_denominator(1001) / tb) - first
        )
        self._input.seek(first, stream=src, backward=True)
        copied = 0
        for packet in self._input.demux(src):
            if packet.dts is None or packet.pts is None:
                continue
            if packet.dts >= end:  # dts <= pts: every later packet shows a later frame
                break
            if not first <= packet.pts < end:
                continue
            packet.pts += shift
            packet.dts += shift
            packet.stream = self.stream
            self.container.mux(packet)
            copied += 1
        if copied != n_frames:
            raise FormatError(
                f"copied {copied} video packets for an episode of {n_frames} frames",
                path=video.path,
            )
        self.frames += n_frames

    def size(self) -> int:
        return os.path.getsize(self.path) if self.path.exists() else 0

    def close(self) -> None:
        if self.source is None and self.stream is not None:
            for packet in self.stream.encode():
                self.container.mux(packet)
        self.container.close()
        if self._input is not None:
            self._input.close()


class VideoFeatureWriter:
    """Writes one video feature's mp4 files for a dataset being saved (see module doc).

    Parameters
    ----------
    root
        The dataset directory being written.
    key
        The LeRobot feature name (``observation.images.top``).
    fps
        The dataset's frame rate.
    settings
        How to encode episodes that cannot be copied.
    file_bytes, chunks_size
        Start a new file once one reaches ``file_bytes``; files per ``chunk-XXX``.
    """

    def __init__(
        self,
        root: Path,
        key: str,
        fps: float,
        settings: VideoSettings,
        *,
        file_bytes: int = 200 * 1024**2,
        chunks_size: int = 1000,
    ) -> None:
        self.root, self.key, self.fps, self.settings = root, key, float(fps), settings
        self.file_bytes, self.chunks_size = file_bytes, chunks_size
        self._file: _OutputFile | None = None
        self._index = -1
        self.copied = 0
        self.encoded = 0
        self.first_file: Path | None = None

    def _start(self, source: VideoFile | None) -> _OutputFile:
        if self._file is not None:
            self._file.close()
        self._index += 1
        chunk, file = divmod(self._index, self.chunks_size)
        path = self.root / VIDEO_PATH.format(video_key=self.key, chunk_index=chunk, file_index=file)
        self._file = _OutputFile(path, self.fps, source=source)
        self.first_file = self.first_file or path
        return self._file

    def write_episode(
        self, frames: Any, source: tuple[VideoEpisode, int, int] | None
    ) -> dict[str, Any]:
        """Add one episode; returns its ``videos/<key>/...`` episode-metadata columns.

        ``frames`` is the episode's T-row frame array (read only when it must be encoded);
        ``source`` the source episode and the run ``[start, stop)`` of its frames that the
        episode shows, when it shows one run of one source episode.
        """
        n = len(frames)
        run = source[0].copyable_run(source[1], source[2], self.fps) if source else None
        current = self._file
        if run is not None:
            video = source[0].video
            same = current is not None and current.source is not None
            if not (same and current.source.compatible(video)) or current.size() >= self.file_bytes:
                current = self._start(video)
            start = current.frames + run[2]
            current.copy(source[0], run[:2], run[2] + n)
            self.copied += 1
        else:
            if current is None or current.source is not None or current.size() >= self.file_bytes:
                current = self._start(None)
            start = current.frames
            current.encode(np.asarray(frames[:]), self.settings)
            self.encoded += 1
        chunk, file = divmod(self._index, self.chunks_size)
        return {
            f"videos/{self.key}/chunk_index": chunk,
            f"videos/{self.key}/file_index": file,
            f"videos/{self.key}/from_timestamp": start / self.fps,
            f"videos/{self.key}/to_timestamp": (start + n) / self.fps,
        }

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def info(self) -> dict[str, Any]:
        """The feature's ``info`` block for ``meta/info.json`` (from the first file written)."""
        av = require_av()
        assert self.first_file is not None
        with av.open(str(self.first_file)) as container:
            stream = container.streams.video[0]
            return {
                "video.height": stream.height,
                "video.width": stream.width,
                "video.codec": stream.codec.canonical_name,
                "video.pix_fmt": stream.pix_fmt,
                "video.is_depth_map": False,
                "video.fps": int(self.fps) if float(self.fps).is_integer() else self.fps,
                "video.channels": 3,
                "has_audio": False,
            }


def source_run(frames: Any, rows: slice) -> tuple[VideoEpisode, int, int] | None:
    """The source episode and run ``[start, stop)`` of its frames that ``frames[rows]`` shows.

    None unless the rows are consecutive frames of one :class:`VideoEpisode` (only then can the
    writer copy them instead of re-encoding).
    """
    from demosift.data.frames import ConcatFrames

    if isinstance(frames, VideoEpisode):
        local = np.arange(len(frames))[rows]
        part, parts = np.zeros(len(local), dtype=np.int64), [frames]
    elif isinstance(frames, ConcatFrames):
        part, local = frames.part_rows(rows)
        parts = frames.parts
    else:
        return None
    if len(local) == 0 or np.any(part != part[0]):
        return None
    episode = parts[int(part[0])]
    if not isinstance(episode, VideoEpisode) or np.any(np.diff(local) != 1):
        return None
    return episode, int(local[0]), int(local[-1]) + 1
