"""Benchmark: the 2-D two-sample KS test, library vs the O(n^2) reference, and all pairs.

Run: ``python benchmarks/bench_ks2d.py`` (``--quick`` for a short version, ``--max-episodes`` to
cap the all-pairs sizes). Prints, measured side by side in one run:

1. numba JIT compile time (a cold compile in a subprocess with an empty cache, and a warm start
   that loads ``cache=True``'s compiled code), excluded from every other figure;
2. one pair at n = 100, 1,000, 10,000 points per sample: the library vs the plain O(n^2)
   reference of the tests (NR's loops in Python) and vs an O(n^2) numpy-broadcast reference; the
   pure-Python reference at large n is estimated by timing a subset of origins (said so);
3. all pairs for 480 episodes x 60 frames (the part-extraction dataset's size) with 1 and 2
   threads, and the growth to 5,000 episodes.

Absolute times depend on the machine and on what else runs on it; the ratios measured in the
same run are the figures to quote.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "stats"))

from reference_ks2d import reference_d1_d2  # noqa: E402

from demosift.stats.ks2d import ks2d_pairwise, ks2d_statistic  # noqa: E402


def best_of(fn, repeat: int = 5, min_time: float = 0.2) -> float:
    """Best per-call time over ``repeat`` batches of enough calls to last ``min_time``."""
    fn()
    n = 1
    while True:
        t = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t
        if dt >= min_time or n > 1e6:
            break
        n *= 4
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        times.append((time.perf_counter() - t) / n)
    return min(times)


def vectorised_reference(a: np.ndarray, b: np.ndarray, chunk: int = 1000) -> float:
    """O(n^2) numpy broadcast of NR's definition, chunked over origins."""

    def maxima(origins):
        best = 0.0
        for s0 in range(0, len(origins), chunk):
            o = origins[s0 : s0 + chunk]
            quads = []
            for s in (a, b):
                right = s[None, :, 0] > o[:, None, 0]
                above = s[None, :, 1] > o[:, None, 1]
                q = np.stack(
                    [
                        (right & above).sum(1),
                        (~right & above).sum(1),
                        (~right & ~above).sum(1),
                        (right & ~above).sum(1),
                    ],
                    1,
                ) / len(s)
                quads.append(q)
            best = max(best, float(np.abs(quads[0] - quads[1]).max()))
        return best

    return 0.5 * (maxima(a) + maxima(b))


COMPILE_SNIPPET = """
import time, numpy as np
t = time.perf_counter()
from demosift.stats.ks2d import ks2d_statistic, ks2d_pairwise
t_import = time.perf_counter() - t
rng = np.random.default_rng(0)
t = time.perf_counter(); ks2d_statistic(rng.normal(size=(5, 2)), rng.normal(size=(6, 2)))
t_one = time.perf_counter() - t
t = time.perf_counter(); ks2d_pairwise([rng.normal(size=(5, 2)) for _ in range(3)])
t_pairs = time.perf_counter() - t
print(t_import, t_one, t_pairs)
"""


def compile_times() -> dict[str, tuple[float, float, float]]:
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        for label, env in (
            ("cold (empty cache: compile)", {"NUMBA_CACHE_DIR": cache}),
            ("warm (cache=True: load)", {"NUMBA_CACHE_DIR": cache}),
        ):
            res = subprocess.run(
                [sys.executable, "-c", COMPILE_SNIPPET],
                env={**os.environ, **env},
                capture_output=True,
                text=True,
                check=True,
            )
            out[label] = tuple(float(v) for v in res.stdout.split())
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller sizes, fewer repeats")
    parser.add_argument("--max-episodes", type=int, default=5000)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    print(f"machine: {os.cpu_count()} cores; load average {os.getloadavg()[0]:.1f} (1 min)")
    print("\n1. numba JIT (first calls in a fresh process; excluded below)")
    for label, (t_imp, t_one, t_pairs) in compile_times().items():
        print(
            f"   {label:30s} import {t_imp:6.2f} s, first pair {t_one:6.2f} s, "
            f"first all-pairs {t_pairs:6.2f} s"
        )

    print("\n2. one pair, n points per sample (best-of timings; same inputs for all)")
    print(
        f"   {'n':>6s} {'library':>11s} {'numpy O(n^2)':>13s} {'ratio':>8s} "
        f"{'python O(n^2)':>14s} {'ratio':>9s}  note"
    )
    sizes = (100, 1000) if args.quick else (100, 1000, 10000)
    for n in sizes:
        a = rng.normal(size=(n, 2))
        b = rng.normal(0.1, 1, size=(n, 2))
        d_lib = ks2d_statistic(a, b)
        t_lib = best_of(lambda a=a, b=b: ks2d_statistic(a, b))
        t_vec = best_of(lambda a=a, b=b: vectorised_reference(a, b), repeat=2, min_time=0.0)
        assert abs(vectorised_reference(a, b) - d_lib) <= 1e-12
        if n <= 100:
            note = "python reference timed on all origins"
            t = time.perf_counter()
            d1, d2 = reference_d1_d2(a, b)
            t_py = time.perf_counter() - t
            assert abs(0.5 * (d1 + d2) - d_lib) <= 1e-12
        else:
            k = 20 if n >= 10000 else 100
            t = time.perf_counter()
            reference_d1_d2(a, b, origins_a=k)
            t_py = (time.perf_counter() - t) * (2 * n / k)
            note = f"python reference ESTIMATED from {k} of {2 * n} origins"
        print(
            f"   {n:6d} {t_lib * 1e3:9.3f}ms {t_vec * 1e3:11.2f}ms {t_vec / t_lib:7.0f}x "
            f"{t_py:12.2f} s {t_py / t_lib:8.0f}x  {note}"
        )

    print("\n3. all pairs of E episodes x 60 frames (D and p-values)")
    sizes_e = [480, 1000, 2000, 5000]
    if args.quick:
        sizes_e = [480, 1000]
    sizes_e = [e for e in sizes_e if e <= args.max_episodes]
    base = None
    for e in sizes_e:
        samples = [rng.normal(size=(60, 2)) for _ in range(e)]
        threads = (1, 2) if e <= 1000 else (2,)
        times = {}
        for nj in threads:
            ks2d_pairwise(samples[:3], n_jobs=nj)
            t = time.perf_counter()
            ks2d_pairwise(samples, n_jobs=nj)
            times[nj] = time.perf_counter() - t
        pairs = e * (e - 1) // 2
        t2 = times[2]
        base = base or (e, t2)
        growth = t2 / base[1]
        expected = pairs / (base[0] * (base[0] - 1) / 2)
        speedup = f", 2 vs 1 thread {times[1] / t2:.2f}x" if 1 in times else ""
        print(
            f"   E={e:5d}: {pairs:>10,d} pairs, 2 threads {t2:7.2f} s "
            f"({t2 / pairs * 1e6:5.2f} us/pair){speedup}; vs E={base[0]}: "
            f"{growth:6.1f}x time for {expected:6.1f}x pairs"
        )
    print("\nAbsolute times are under contention when other jobs share the cores; quote ratios.")


if __name__ == "__main__":
    main()
