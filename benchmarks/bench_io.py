"""Dataset I/O: lazy HDF5 images at scale, and HDF5 vs LeRobot vs NPZ round trips.

Run: ``python benchmarks/bench_io.py`` (add ``--quick`` for a 3,000-frame smoke run).

(a) Writes a 30,000-frame HDF5 dataset of 96 x 96 x 3 images (generated on demand, streamed to
    disk episode by episode, never all in memory) with lzf (the default) and with gzip level 4,
    for two kinds of image: "rendered" (flat colours, as the simulator draws) and "camera"
    (per-pixel sensor noise, the worst case for compression). In a fresh process per
    measurement it opens each file lazily and iterates over every frame in batches of 1,024
    computing a per-frame score (the faster of two passes is printed); on the camera lzf
    file it also runs the same pass with ``lazy=False`` for contrast (the raw images are 830 MB,
    so the 1 GB bound alone would not prove laziness), and drops a third of the frames and
    writes the rest to a new file from the lazy source. Each child reports its own peak
    resident memory (``resource.getrusage(RUSAGE_SELF).ru_maxrss``).
(b) Round trip (save, then load) of 1,000 episodes x 60 frames (state (8,) + action (2,) +
    a ``mistake`` annotation) in HDF5, LeRobot v3 and NPZ: seconds (median of 3) and bytes on
    disk, side by side, checking that what comes back equals what went in.

Absolute times depend on the machine and its load; compare the ratios printed, measured in one
run.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

GENERATE = textwrap.dedent(
    """
    import json, resource, sys, time
    import numpy as np
    from demosift.data.demonstrations import Demonstrations
    from demosift.data.frames import ConcatFrames

    path, n_frames, size, ep_len, compression, kind = sys.argv[1:7]
    n_frames, size, ep_len = int(n_frames), int(size), int(ep_len)
    compression = None if compression == "none" else compression
    rng = np.random.default_rng(0)
    if kind == "camera":  # a gradient under per-pixel sensor noise: gzip finds little to gain
        noise = rng.integers(0, 6, (64, size, size, 3), dtype=np.uint8)
        yy, xx = np.mgrid[0:size, 0:size]
        background = np.stack([xx * 255 // size, yy * 255 // size, (xx + yy) * 127 // size], -1)
        background = background.astype(np.uint8)
    else:  # "rendered": flat colours, as the planar simulator draws its scenes
        noise = np.zeros((64, size, size, 3), dtype=np.uint8)
        background = np.full((size, size, 3), (235, 235, 225), dtype=np.uint8)
        background[size // 2 :, :] = (90, 90, 110)

    class Camera:
        '''One episode of generated camera frames: a moving square on a noisy gradient.'''

        def __init__(self, episode, length):
            self.episode, self.shape, self.dtype = episode, (length, size, size, 3), np.uint8

        def __len__(self):
            return self.shape[0]

        def __getitem__(self, index):
            rows = np.arange(self.shape[0])[index]
            out = np.empty((len(rows), size, size, 3), np.uint8)
            for i, t in enumerate(rows):
                frame = background + noise[(self.episode * 7 + t) % 64]
                c = int((t * 3 + self.episode * 11) % (size - 16))
                frame[c : c + 16, c : c + 16] = (220, 40, 40)
                out[i] = frame
            return out

    n_ep = n_frames // ep_len
    state = rng.normal(size=(n_frames, 8)).astype(np.float32)
    demos = Demonstrations(
        actions=np.tanh(state[:, :2]),
        episode_ends=np.arange(1, n_ep + 1) * ep_len,
        observations={"state": state,
                      "image": ConcatFrames([Camera(e, ep_len) for e in range(n_ep)])},
        control_hz=10.0,
    )
    t0 = time.perf_counter()
    demos.save(path, compression=compression)
    seconds = time.perf_counter() - t0
    print(json.dumps({"seconds": seconds,
                      "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
    """
)

ITERATE = textwrap.dedent(
    """
    import json, resource, sys, time
    import numpy as np
    import demosift

    path, lazy, batch = sys.argv[1], sys.argv[2] == "lazy", int(sys.argv[3])
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    demos = demosift.load(path, lazy=lazy)
    opened = time.perf_counter() - t0
    images = demos.observations["image"]
    scores = np.empty(len(images))
    t1 = time.perf_counter()
    for start in range(0, len(images), batch):
        block = np.asarray(images[start : start + batch])
        scores[start : start + len(block)] = block.max(axis=(1, 2, 3))  # a cheap stand-in score
    seconds = time.perf_counter() - t1
    print(json.dumps({
        "open_seconds": opened, "iterate_seconds": seconds, "frames": len(images),
        "fps": len(images) / seconds, "score_sum": float(scores.sum()),
        "import_rss_mb": rss0,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }))
    """
)

REWRITE = textwrap.dedent(
    """
    import json, resource, sys, time
    import numpy as np
    import demosift

    src, dst = sys.argv[1], sys.argv[2]
    demos = demosift.load(src)
    keep = np.arange(demos.n_frames) % 3 != 0
    t0 = time.perf_counter()
    out = demos.keep_frames(keep, reason="benchmark").save(dst)
    seconds = time.perf_counter() - t0
    back = demosift.load(out)
    print(json.dumps({
        "seconds": seconds, "frames_written": back.n_frames,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }))
    """
)


def _child(code: str, *args: str) -> dict:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True, env=env
    )
    if proc.returncode != 0:
        raise SystemExit(f"benchmark child failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def bench_lazy_images(work: Path, n_frames: int, size: int) -> dict:
    raw_mb = n_frames * size * size * 3 / 1e6
    print(f"\n(a) {n_frames:,} frames of {size}x{size}x3 uint8 images ({raw_mb:,.0f} MB raw)")
    results: dict = {}
    for kind in ("rendered", "camera"):
        for compression in ("gzip", "lzf"):
            path = work / f"{kind}_{compression}.h5"
            w = _child(GENERATE, path, n_frames, size, 100, compression, kind)
            # two passes, each in a fresh process; the faster one (the machine is shared)
            it = min(
                (_child(ITERATE, path, "lazy", 1024) for _ in range(2)), key=lambda r: -r["fps"]
            )
            results[f"{kind}/{compression}"] = {"write": w, "iterate": it, "bytes": _size(path)}
            print(
                f"  {kind:8s} {compression:4s}  write {w['seconds']:5.1f} s "
                f"(peak RSS {w['peak_rss_mb']:4.0f} MB)  file {_size(path) / 1e6:5.0f} MB "
                f"({_size(path) / 1e6 / raw_mb:.2f} of raw)  lazy pass {it['fps']:7,.0f} "
                f"frames/s, peak RSS {it['peak_rss_mb']:4.0f} MB (open {it['open_seconds']:.2f} s)"
            )
            if compression == "lzf":
                gz, lz = results[f"{kind}/gzip"], results[f"{kind}/lzf"]
                print(
                    f"  {kind:8s} lzf / gzip: write time "
                    f"{lz['write']['seconds'] / gz['write']['seconds']:.2f}, size "
                    f"{lz['bytes'] / gz['bytes']:.2f}, read throughput "
                    f"{lz['iterate']['fps'] / gz['iterate']['fps']:.2f}"
                )
            if kind == "camera" and compression == "gzip":
                path.unlink()  # keep disk use down; the camera lzf file is reused below
    print(f"  (a fresh process imports demosift in {it['import_rss_mb']:.0f} MB)")
    default = results["camera/lzf"]
    eager = _child(ITERATE, work / "camera_lzf.h5", "eager", 1024)
    results["eager"] = eager
    print(
        f"  camera lzf, lazy=False (all frames in memory): peak RSS {eager['peak_rss_mb']:.0f} MB, "
        f"lazy/eager peak RSS {default['iterate']['peak_rss_mb'] / eager['peak_rss_mb']:.2f}"
    )
    rw = _child(REWRITE, work / "camera_lzf.h5", work / "rewritten.h5")
    results["rewrite"] = rw
    print(
        f"  drop 1/3 of the frames and write from the lazy source: {rw['seconds']:.1f} s, "
        f"{rw['frames_written']:,} frames, peak RSS {rw['peak_rss_mb']:.0f} MB"
    )
    worst = max(
        [r["iterate"]["peak_rss_mb"] for r in results.values() if "iterate" in r]
        + [rw["peak_rss_mb"]]
    )
    print(f"  lazy peak RSS {worst:.0f} MB {'<' if worst < 1024 else '>='} 1 GB bound")
    return results


def _same(a, b) -> bool:
    return (
        np.array_equal(a.actions, b.actions)
        and np.array_equal(a.observations["state"], b.observations["state"])
        and np.array_equal(a.annotations["mistake"], b.annotations["mistake"])
        and np.array_equal(a.episode_ends, b.episode_ends)
    )


def bench_round_trip(work: Path, n_episodes: int, length: int, repeats: int = 3) -> dict:
    import demosift
    from demosift.data.synthetic import make_demos

    demos = make_demos(n_episodes, length, state_dim=8, n_operators=8, seed=0)
    print(f"\n(b) round trip of {n_episodes:,} episodes x {length} frames (state 8 + action 2)")
    targets = {"hdf5": work / "rt.h5", "lerobot": work / "rt_lerobot", "npz": work / "rt.npz"}
    results = {}
    for fmt, path in targets.items():
        saves, loads = [], []
        for _ in range(repeats):
            if path.is_dir():
                shutil.rmtree(path)
            t0 = time.perf_counter()
            demos.save(path, format=fmt)
            saves.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            back = demosift.load(path)
            loads.append(time.perf_counter() - t0)
        assert _same(demos, back), f"{fmt} round trip changed the data"
        results[fmt] = {
            "save_s": statistics.median(saves),
            "load_s": statistics.median(loads),
            "bytes": _size(path),
        }
    base = results["hdf5"]
    print(
        f"  {'format':8s} {'save s':>8s} {'load s':>8s} {'MB':>8s}"
        "  (ratio to HDF5: save, load, size)"
    )
    for fmt, r in results.items():
        print(
            f"  {fmt:8s} {r['save_s']:8.2f} {r['load_s']:8.2f} {r['bytes'] / 1e6:8.2f}"
            f"  ({r['save_s'] / base['save_s']:.2f}, {r['load_s'] / base['load_s']:.2f}, "
            f"{r['bytes'] / base['bytes']:.2f})"
        )
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3,000 frames, 100 episodes")
    parser.add_argument("--frames", type=int, default=30_000)
    parser.add_argument("--size", type=int, default=96)
    parser.add_argument("--json", type=Path, help="also write the numbers to this JSON file")
    args = parser.parse_args()
    frames = 3_000 if args.quick else args.frames
    episodes = 100 if args.quick else 1_000
    import h5py

    print(
        f"demosift I/O benchmark (h5py {h5py.__version__}, HDF5 {h5py.version.hdf5_version}, "
        f"{os.cpu_count()} CPUs; times under whatever load the machine has)"
    )
    work = Path(tempfile.mkdtemp(prefix="bench_io_"))
    try:
        results = {
            "lazy_images": bench_lazy_images(work, frames, args.size),
            "round_trip": bench_round_trip(work, episodes, 60),
        }
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
