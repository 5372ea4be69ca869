"""LeRobot video datasets: bytes on disk and peak memory of loading, rewriting and scoring.

Run: ``python benchmarks/bench_lerobot_video.py`` (``--quick`` for 1,000 frames; ``--score`` adds
a low-confidence scoring run with the conv policy, minutes on 2 cores).

Builds a 10,000-frame LeRobot v3 dataset of 96 x 96 x 3 video (100 episodes of 100 frames at
10 fps, AV1 with LeRobot's encoder settings: ``libsvtav1``, ``yuv420p``, ``g=2``, ``crf=30``,
preset 12, every episode starting on a keyframe, as LeRobot writes them). The frames are a
rendered scene: a disc moving over a gradient, with mild sensor noise. Then, each in a fresh
process reporting its own peak resident memory (``VmHWM`` from ``/proc/self/status``; a child's
``ru_maxrss`` can carry its parent's peak across fork + exec):

* ``rewrite``   load lazily and write it back unchanged (every episode copied packet by packet);
* ``remove``    load, remove 3 frames inside every 10th episode and join the rest (those
                episodes re-encoded), write;
* ``split``     the same frames removed, episodes split at the gap (every part copied), write;
* ``png``       load and write with ``video=False`` (PNG in parquet, demosift's old behaviour);
* ``pass``      a lazy pass over every frame, episode by episode (what a scorer reads);
* ``eager``     ``load(lazy=False)``: every frame decoded into memory, for contrast;
* ``score``     (``--score``) ``LowConfidenceCorrection`` with the conv policy on the lazy data
                (3 folds per operator, 4 operators: 12 fold models, 50 steps each);
* ``score1``    (``--score``) the same with ``group_by=None``: one group, so the fold trainer
                holds all 10,000 frames (276 MB as uint8) at once, the worst case.

Printed: bytes of the mp4 files after / before, seconds, peak RSS in MB (a bare
``import demosift`` is printed as the floor). Absolute times depend on the machine's load.
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def make_dataset(root: Path, n_episodes: int, length: int, size: int = 96) -> None:
    """The benchmark dataset, written by demosift's writer with video=True."""
    from demosift.data.demonstrations import Demonstrations
    from demosift.data.frames import ConcatFrames

    rng = np.random.default_rng(0)
    y, x = np.mgrid[0:size, 0:size].astype(np.float32) / size
    parts, states = [], []
    for _ in range(n_episodes):
        t = np.linspace(0, 1, length, dtype=np.float32)[:, None, None]
        cx, cy = rng.uniform(0.2, 0.8, 2)
        vx, vy = rng.uniform(-0.3, 0.3, 2)
        px, py = cx + vx * t, cy + vy * t
        disc = ((x - px) ** 2 + (y - py) ** 2) < 0.015
        base = np.stack([0.3 + 0.4 * x, 0.3 + 0.4 * y, np.full_like(x, 0.5)], axis=-1)
        frames = np.repeat(base[None], length, axis=0)
        frames[disc] = (0.9, 0.2, 0.1)
        frames = frames * 255 + rng.normal(0, 2, frames.shape)
        parts.append(np.clip(frames, 0, 255).astype(np.uint8))
        states.append(np.concatenate([px[:, 0], py[:, 0]], axis=1))
    state = np.concatenate(states).astype(np.float32)
    actions = np.diff(state, axis=0, append=state[-1:]) * 10
    demos = Demonstrations(
        actions,
        np.arange(1, n_episodes + 1) * length,
        observations={"state": state, "image": ConcatFrames(parts)},
        episode_meta=[{"operator": f"op{i % 4}"} for i in range(n_episodes)],
        control_hz=10,
    )
    demos.save(root, video=True)


def _mp4_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*.mp4"))


def _all_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file())


def child(task: str, source: Path, work: Path) -> dict:
    """One measurement in this (fresh) process."""
    import demosift

    floor = _peak_mb()
    start = time.perf_counter()
    out: dict = {"task": task, "import_mb": floor}
    if task == "import":
        pass
    elif task.startswith("make"):
        n_episodes, length = (int(v) for v in task.split(":")[1:])
        make_dataset(source, n_episodes, length)
    elif task == "rewrite":
        demos = demosift.load(source)
        demos.save(work / "rewrite")
        out["after_over_before"] = _mp4_bytes(work / "rewrite") / _mp4_bytes(source)
        out["dir_after_over_before"] = _all_bytes(work / "rewrite") / _all_bytes(source)
    elif task == "remove":
        demos = demosift.load(source)
        keep = np.ones(demos.n_frames, dtype=bool)
        for sl in demos.episode_slices()[::10]:
            keep[sl.start + 40 : sl.start + 43] = False
        demos.keep_frames(keep).save(work / "remove")
        out["after_over_before"] = _mp4_bytes(work / "remove") / _mp4_bytes(source)
        out["dir_after_over_before"] = _all_bytes(work / "remove") / _all_bytes(source)
    elif task == "split":
        from demosift.data.gaps import remove_frames

        demos = demosift.load(source)
        remove = np.zeros(demos.n_frames, dtype=bool)
        for sl in demos.episode_slices()[::10]:
            remove[sl.start + 40 : sl.start + 43] = True
        remove_frames(demos, remove, gaps="split").save(work / "split")
        out["after_over_before"] = _mp4_bytes(work / "split") / _mp4_bytes(source)
        out["dir_after_over_before"] = _all_bytes(work / "split") / _all_bytes(source)
    elif task == "png":
        demosift.load(source).save(work / "png", video=False)
        out["dir_after_over_before"] = _all_bytes(work / "png") / _all_bytes(source)
    elif task == "pass":
        demos = demosift.load(source)
        images = demos.observations["image"]
        total = 0.0
        for sl in demos.episode_slices():
            total += float(np.asarray(images[sl], dtype=np.float32).mean())
        out["checksum"] = total
    elif task == "eager":
        demosift.load(source, lazy=False)
    elif task in ("score", "score1"):
        from demosift.clean import LowConfidenceCorrection

        demos = demosift.load(source)
        report = LowConfidenceCorrection(
            n_folds=3,
            make_policy="conv",
            train_kwargs={"iterations": 50},
            seed=0,
            group_by="operator" if task == "score" else None,
        ).score(demos)
        out["scores_sum"] = float(np.nansum(report.scores))
    out["seconds"] = time.perf_counter() - start
    out["peak_mb"] = _peak_mb()
    return out


def _peak_mb() -> float:
    """This process's peak resident memory (``VmHWM``), in MB."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # pragma: no cover


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--score", action="store_true")
    parser.add_argument("--child", nargs=3, metavar=("TASK", "SOURCE", "WORK"))
    args = parser.parse_args()
    if args.child:
        task, source, work = args.child
        print(json.dumps(child(task, Path(source), Path(work))))
        return
    n_episodes, length = (10, 100) if args.quick else (100, 100)
    tmp = Path(tempfile.mkdtemp(prefix="bench-lerobot-video-"))
    try:
        source = tmp / "source"
        start = time.perf_counter()
        env = {"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin", "SVT_LOG": "1"}
        # every step in a fresh process, which reports its own VmHWM
        subprocess.run(
            [sys.executable, __file__, "--child", f"make:{n_episodes}:{length}", str(source), "-"],
            env=env,
            check=True,
            capture_output=True,
        )
        frames = n_episodes * length
        raw = frames * 96 * 96 * 3
        print(
            f"dataset: {frames} frames of 96x96x3 ({raw / 1e6:.0f} MB raw), {n_episodes} episodes;"
            f" mp4 {_mp4_bytes(source) / 1e6:.2f} MB, directory {_all_bytes(source) / 1e6:.2f} MB"
            f" (written in {time.perf_counter() - start:.1f} s)"
        )
        tasks = ["import", "rewrite", "remove", "split", "png", "pass", "eager"]
        if args.score:
            tasks += ["score", "score1"]
        print(
            f"{'task':8} {'mp4 after/before':>17} {'dir after/before':>17} {'s':>7} {'peak MB':>8}"
        )
        for task in tasks:
            result = subprocess.run(
                [sys.executable, __file__, "--child", task, str(source), str(tmp)],
                capture_output=True,
                text=True,
                env=env,
            )
            if result.returncode:
                print(f"{task:8} failed:\n{result.stderr[-3000:]}")
                continue
            r = json.loads(result.stdout.strip().splitlines()[-1])
            ratio = r.get("after_over_before")
            dir_ratio = r.get("dir_after_over_before")
            print(
                f"{task:8} {'' if ratio is None else f'{ratio:.3f}':>17} "
                f"{'' if dir_ratio is None else f'{dir_ratio:.3f}':>17} "
                f"{r['seconds']:7.1f} {r['peak_mb']:8.0f}"
            )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
