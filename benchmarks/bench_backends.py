"""The local backend against Ray on this machine: the same work, time ratio, identical outputs.

Run: ``python benchmarks/bench_backends.py [--episodes 60] [--operators 8] [--ks-episodes 1000]``
(about 3-6 minutes on 2 shared cores). The script re-runs itself inside a private network
namespace (``unshare -n``, loopback only), where it starts a one-machine Ray instance with 2 CPUs.

Work, each run locally (in-process, 1 torch / numba thread per task) and then on Ray (tasks of
1 CPU, 2 at a time), twice on Ray (the first run pays for starting the worker processes):

(a) low-confidence scoring, ``cross_val_predict(groups="operator", n_folds=11)`` of
    ``make_demos(operators x episodes, (50, 75), state_dim=8)`` read from an HDF5 file: one task
    per operator (11 fold MLPs in one batched ensemble, 500 steps x 64 frames);
(b) all-pairs 2-D KS of ``--ks-episodes`` planted point sets (``ks2d_pairwise`` locally with
    2 numba threads; row blocks of 250,000 pairs on Ray, 1 thread each).

Printed: seconds, Ray / local time (> 1: Ray slower), whether the outputs are bit-identical, and
the cost per task (mean task seconds), which ``docs/scaling.md`` uses to project cluster times.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def measure(args: argparse.Namespace) -> dict:
    import numpy as np
    import ray
    import torch

    from demosift.backends import RayBackend
    from demosift.data import load
    from demosift.data.synthetic import make_demos, planted_point_sets
    from demosift.policies import cross_val_predict
    from demosift.stats.ks2d import ks2d_pairwise
    from demosift.stats.ks_graph import ks2d_pairwise_on

    torch.set_num_threads(1)
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        n = args.operators * args.episodes
        path = make_demos(n, (50, 75), state_dim=8, n_operators=args.operators, seed=0).save(
            Path(tmp) / "demos.h5"
        )
        demos = load(path)
        kw = dict(n_folds=11, seed=0, groups="operator")
        t = time.perf_counter()
        local = cross_val_predict(demos, "mlp", **kw)
        out["cv_local_s"] = time.perf_counter() - t
        out["cv_tasks"] = local.extra["tasks"]
        out["cv_local_task_s"] = float(np.mean(local.extra["task_seconds"]))
        points, _ = planted_point_sets(args.ks_episodes, seed=1)
        t = time.perf_counter()
        ks_local = ks2d_pairwise(points, n_jobs=2)
        out["ks_local_s"] = time.perf_counter() - t

        t = time.perf_counter()
        for attempt in range(3):  # Ray gives its raylet 30 s to register: too short under load
            try:
                ray.init(
                    num_cpus=2, include_dashboard=False, log_to_driver=False,
                    configure_logging=False,
                )  # fmt: skip
                break
            except Exception:
                ray.shutdown()
                if attempt == 2:
                    raise
        out["ray_init_s"] = time.perf_counter() - t
        out["ray_init_attempts"] = attempt + 1
        backend = RayBackend()
        for run in ("cold", "warm"):
            t = time.perf_counter()
            remote = cross_val_predict(demos, "mlp", backend=backend, **kw)
            out[f"cv_ray_{run}_s"] = time.perf_counter() - t
            out["cv_ray_task_s"] = float(np.mean(remote.extra["task_seconds"]))
            out["cv_identical"] = bool(
                np.array_equal(
                    remote.heldout_predictions, local.heldout_predictions, equal_nan=True
                )
                and np.array_equal(remote.train_errors, local.train_errors)
            )
            t = time.perf_counter()
            ks_ray = ks2d_pairwise_on(points, backend=backend, n_jobs=1)
            out[f"ks_ray_{run}_s"] = time.perf_counter() - t
            out["ks_identical"] = bool(np.array_equal(ks_ray.statistic, ks_local.statistic))
        pairs = args.ks_episodes * (args.ks_episodes - 1) // 2
        out["ks_pairs"] = pairs
        out["ks_tasks"] = -(-pairs // 250_000)
        ray.shutdown()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--operators", type=int, default=8)
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument("--ks-episodes", type=int, default=1000)
    parser.add_argument("--inside", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.inside:
        print(json.dumps(measure(args)))
        return
    cmd = [sys.executable, __file__, "--inside", "--operators", str(args.operators)]
    cmd += ["--episodes", str(args.episodes), "--ks-episodes", str(args.ks_episodes)]
    shell = "ip link set lo up && exec " + " ".join(cmd)
    done = subprocess.run(
        ["unshare", "-n", "bash", "-c", shell], capture_output=True, text=True, env=os.environ
    )
    if done.returncode != 0:
        sys.exit(done.stderr[-3000:])
    r = json.loads(done.stdout.strip().splitlines()[-1])
    print(f"Ray start (2 CPUs, one machine): {r['ray_init_s']:.1f} s")
    print(
        f"(a) scoring, {r['cv_tasks']} tasks: local {r['cv_local_s']:.1f} s, Ray cold "
        f"{r['cv_ray_cold_s']:.1f} s (x{r['cv_ray_cold_s'] / r['cv_local_s']:.2f}), warm "
        f"{r['cv_ray_warm_s']:.1f} s (x{r['cv_ray_warm_s'] / r['cv_local_s']:.2f}); "
        f"identical: {r['cv_identical']}; per task: local {r['cv_local_task_s']:.2f} s, "
        f"Ray {r['cv_ray_task_s']:.2f} s"
    )
    print(
        f"(b) KS, {r['ks_pairs']:,} pairs in {r['ks_tasks']} tasks: local {r['ks_local_s']:.1f} s,"
        f" Ray cold {r['ks_ray_cold_s']:.1f} s (x{r['ks_ray_cold_s'] / r['ks_local_s']:.2f}),"
        f" warm {r['ks_ray_warm_s']:.1f} s (x{r['ks_ray_warm_s'] / r['ks_local_s']:.2f}); "
        f"identical: {r['ks_identical']}"
    )
    print(json.dumps(r))


if __name__ == "__main__":
    main()
