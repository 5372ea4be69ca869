"""Scoring at scale: 100,000 episodes x 60 frames (6 M frames), end to end from a file.

Run: ``python benchmarks/bench_score_scale.py [--episodes 100000] [--data /tmp/big.h5]``
(about 10-25 minutes on 2 shared cores and 1-2 GB of temporary disk; ``--episodes 10000`` for a
look in a minute or two). Add ``--backend ray`` to score on Ray as well (a local instance, inside
a private network namespace: the script re-runs itself under ``unshare -n``) and compare.

Stages, each timed; the scoring stage runs in a fresh process that reports its own peak resident
memory (``VmHWM``: its own address space's peak; ``ru_maxrss`` would carry the parent's
across fork + exec):

1. **write**: ``make_demos(E, 60, state_dim=8, outlier_fraction=0.05)`` (state-only, labelled
   obstructive segments), saved as ``--format`` (robomimic-layout HDF5 by default, LeRobot v3
   or NPZ; skipped when ``--data`` exists);
2. **load**: ``demosift.data.load(path)`` (lazy: frames stay in the file until read);
3. **score**: ``LowConfidenceCorrection(group_by=None).score(demos)``: K = 11 fold MLPs (one
   task, one batched ensemble, 500 steps x 64 frames each), then every frame's held-out
   prediction and every model's training and test error, predicted in chunks of
   ``eval_batch_size`` frames;
4. **save**: the scores file (``report.save``), as ``demosift score -o`` writes it.

Printed: seconds per stage, frames per second of the scoring stage, peak RSS, and the AUROC of
the score against the planted obstructive frames (a sanity check that the scores mean
something).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path


def _own_peak_kb() -> int:
    """This process's peak resident memory (VmHWM, reset by exec, unlike ru_maxrss)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def write(path: Path, n_episodes: int, format: str) -> float:
    from demosift.data.synthetic import make_demos

    start = time.perf_counter()
    demos = make_demos(n_episodes, 60, state_dim=8, outlier_fraction=0.05, seed=0)
    demos.save(path, format=format)
    return time.perf_counter() - start


def score(path: str, out: str, backend: str) -> dict:
    import numpy as np
    import torch

    from demosift.clean.confidence import LowConfidenceCorrection
    from demosift.data import load
    from demosift.data.labels import MISTAKE_OBSTRUCTIVE

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    demos = load(path)
    t1 = time.perf_counter()
    report = LowConfidenceCorrection(group_by=None, backend=backend).score(demos)
    t2 = time.perf_counter()
    report.save(out)
    t3 = time.perf_counter()
    from sklearn.metrics import roc_auc_score

    ok = ~np.isnan(report.scores)
    labels = np.asarray(demos.annotations["mistake"])[ok] == MISTAKE_OBSTRUCTIVE
    return {
        "backend": backend,
        "episodes": demos.n_episodes,
        "frames": demos.n_frames,
        "scored_frames": int(ok.sum()),
        "load_s": t1 - t0,
        "score_s": t2 - t1,
        "save_s": t3 - t2,
        "frames_per_s": demos.n_frames / (t2 - t1),
        "peak_rss_mb": _own_peak_kb() / 1024,
        "cpu_s": resource.getrusage(resource.RUSAGE_SELF).ru_utime
        + resource.getrusage(resource.RUSAGE_SELF).ru_stime,
        "auroc": float(roc_auc_score(labels, report.scores[ok])),
        "scores_sha": __import__("hashlib")
        .sha1(np.nan_to_num(report.scores).tobytes())
        .hexdigest(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100_000)
    parser.add_argument("--data", default="/tmp/demosift_bench_scale.h5")
    parser.add_argument(
        "--format", default="hdf5", choices=["hdf5", "lerobot", "npz"],
        help="file written: hdf5 (a group per episode), lerobot (parquet) or npz (one archive)",
    )  # fmt: skip
    parser.add_argument("--backend", choices=["local", "ray"], default="local")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(score(args.data, args.child, args.backend)))
        return
    data = Path(args.data)
    if not data.exists():
        print(f"writing {args.episodes:,} episodes x 60 frames to {data} ...", flush=True)
        seconds = write(data, args.episodes, args.format)
        size = (
            sum(f.stat().st_size for f in data.rglob("*")) if data.is_dir() else data.stat().st_size
        )
        print(f"  write {seconds:.1f} s, {size / 1e6:.0f} MB ({args.format})")
    results = []
    for backend in ["local"] + (["ray"] if args.backend == "ray" else []):
        cmd = [sys.executable, __file__, "--data", str(data), "--backend", backend]
        cmd += ["--child", f"{str(data).rstrip('/')}.{backend}.scores.h5"]
        if backend == "ray":
            cmd = ["unshare", "-n", "bash", "-c", "ip link set lo up && exec " + " ".join(cmd)]
        out = subprocess.run(cmd, capture_output=True, text=True, env=os.environ)
        if out.returncode != 0:
            sys.exit(out.stderr[-3000:])
        row = json.loads(out.stdout.strip().splitlines()[-1])
        results.append(row)
        print(
            f"  {backend}: load {row['load_s']:.1f} s, score {row['score_s']:.1f} s "
            f"({row['frames_per_s']:,.0f} frames/s), save {row['save_s']:.1f} s, "
            f"peak RSS {row['peak_rss_mb']:,.0f} MB, process CPU {row['cpu_s']:.0f} s, "
            f"AUROC {row['auroc']:.3f}, "
            f"{row['scored_frames']:,} of {row['frames']:,} frames scored",
            flush=True,
        )
    if len(results) == 2:
        same = results[0]["scores_sha"] == results[1]["scores_sha"]
        ratio = results[1]["score_s"] / results[0]["score_s"]
        print(f"  ray / local scoring time x{ratio:.2f}; scores identical: {same}")
    print(json.dumps(results))


if __name__ == "__main__":
    main()
