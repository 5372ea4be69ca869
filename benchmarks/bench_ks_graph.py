"""Coherence filtering at scale: the sparse kNN comparison graph against all pairs.

Run: ``python benchmarks/bench_ks_graph.py [--sizes 1000,10000,100000] [--exact-up-to 1000]``
(100,000 episodes: about 5-10 minutes and 2 GB on 2 shared cores).

Data: ``planted_point_sets(E, planted_fraction=0.05)`` (``demosift.data.synthetic``): 2-D point
sets of 40-80 frames of one coherent behaviour, with 5% planted incoherent episodes (half a
mirrored behaviour, half random levels). For each size E, in a fresh process that reports its
peak resident memory and CPU seconds (under contention the CPU time is the steadier
figure): :func:`~demosift.stats.ks_graph.knn_coherence_graph` (10 neighbours,
200,000 random pairs for the median, 1 numba thread): seconds per stage, pairs tested, sets;
and up to ``--exact-up-to`` episodes the all-pairs filter too (``ks2d_pairwise``, 1 thread):
its time, the ratio, and the adjusted Rand index of the two partitions into candidate sets
(1 = identical sets).

``--knn-search``: only the graph's nearest-neighbour search (``knn_pairs``, 10 neighbours) at
each size, on the driver and in ``--blocks`` row blocks on 2 worker processes
(``LocalBackend(n_jobs=2)``, what a Ray cluster runs as tasks), two interleaved rounds: wall
times, the driver's CPU, the ratio, and whether the pairs are identical.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time


def run(n: int, exact: bool, seed: int) -> dict:
    import numpy as np

    from demosift.clean.coherence import candidate_sets, coherence_graph
    from demosift.data.synthetic import planted_point_sets
    from demosift.stats.ks_graph import knn_coherence_graph

    t0 = time.perf_counter()
    points, kind = planted_point_sets(n, seed=seed)
    gen = time.perf_counter() - t0
    t0 = time.perf_counter()
    graph = knn_coherence_graph(points, n_neighbors=10, seed=seed, n_jobs=1)
    sparse_s = time.perf_counter() - t0
    kept = set(graph.sets[0])
    row = {
        "episodes": n,
        "frames": int(sum(len(p) for p in points)),
        "generate_s": gen,
        "sparse_s": sparse_s,
        "stages_s": graph.info["seconds"],
        "pairs_tested": graph.info["pairs_tested"],
        "all_pairs": graph.info["all_pairs"],
        "sets": len(graph.sets),
        "kept": len(kept),
        "planted_kept": int(sum(1 for i in np.flatnonzero(kind > 0) if i in kept)),
    }
    if exact:
        from sklearn.metrics import adjusted_rand_score

        from demosift.stats.ks2d import ks2d_pairwise

        t0 = time.perf_counter()
        full = ks2d_pairwise(points, n_jobs=1)
        adj, _ = coherence_graph(full.statistic, full.pvalue, "median")
        sets = candidate_sets(adj)
        row["all_pairs_s"] = time.perf_counter() - t0
        labels = np.empty(n, np.int64)
        for k, s in enumerate(sets):
            labels[s] = k
        row["ari"] = float(adjusted_rand_score(labels, graph.labels))
        row["same_kept_set"] = sorted(sets[0]) == sorted(graph.sets[0])
        row["all_pairs_sets"] = len(sets)
    usage = resource.getrusage(resource.RUSAGE_SELF)
    row["peak_rss_mb"] = usage.ru_maxrss / 1024
    row["cpu_s"] = usage.ru_utime + usage.ru_stime
    return row


def knn_search(n: int, seed: int, blocks: int) -> None:
    import numpy as np

    from demosift.backends import LocalBackend
    from demosift.data.synthetic import planted_point_sets
    from demosift.stats.ks_graph import episode_embedding, knn_pairs

    def cpu() -> float:
        usage = resource.getrusage(resource.RUSAGE_SELF)
        return usage.ru_utime + usage.ru_stime

    points, _ = planted_point_sets(n, seed=seed)
    emb = episode_embedding(points)
    workers = LocalBackend(n_jobs=2)
    knn_pairs(emb[:2000], 10, backend=workers, block_rows=1000)  # start the worker processes
    for rnd in range(2):
        wall, c = time.perf_counter(), cpu()
        here = knn_pairs(emb, 10, seed=seed)
        wall, c = time.perf_counter() - wall, cpu() - c
        wall2 = time.perf_counter()
        there = knn_pairs(emb, 10, seed=seed, backend=workers, block_rows=-(-n // blocks))
        wall2 = time.perf_counter() - wall2
        same = all(np.array_equal(a, b) for a, b in zip(here, there))
        print(
            f"E={n:,} round {rnd + 1}: driver {wall:.1f} s wall ({c:.1f} s CPU), "
            f"{blocks} blocks on 2 workers {wall2:.1f} s wall: x{wall / wall2:.2f}; "
            f"{len(here[0]):,} pairs, identical: {same}",
            flush=True,
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000,10000,100000")
    parser.add_argument("--exact-up-to", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--child", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--knn-search", action="store_true")
    parser.add_argument("--blocks", type=int, default=8)
    args = parser.parse_args()
    if args.knn_search:
        for n in (int(s) for s in args.sizes.split(",")):
            knn_search(n, args.seed, args.blocks)
        return
    if args.child:
        print(json.dumps(run(args.child, args.child <= args.exact_up_to, args.seed)))
        return
    rows = []
    for n in (int(s) for s in args.sizes.split(",")):
        cmd = [sys.executable, __file__, "--child", str(n), "--seed", str(args.seed)]
        cmd += ["--exact-up-to", str(args.exact_up_to)]
        out = subprocess.run(cmd, capture_output=True, text=True)
        if out.returncode != 0:
            sys.exit(out.stderr[-3000:])
        row = json.loads(out.stdout.strip().splitlines()[-1])
        rows.append(row)
        line = (
            f"E={n:>7,}: sparse {row['sparse_s']:7.1f} s, {row['pairs_tested']:>10,} of "
            f"{row['all_pairs']:>14,} pairs tested, {row['sets']} sets, kept {row['kept']:,} "
            f"({row['planted_kept']} planted), peak RSS {row['peak_rss_mb']:,.0f} MB, "
            f"process CPU {row['cpu_s']:.0f} s"
        )
        if "ari" in row:
            ratio = row["all_pairs_s"] / row["sparse_s"]
            line += (
                f"; all pairs {row['all_pairs_s']:.1f} s (x{ratio:.1f} the sparse time), "
                f"ARI {row['ari']:.4f}, same kept set: {row['same_kept_set']}"
            )
        print(line, flush=True)
    for a, b in zip(rows, rows[1:]):
        growth = (b["sparse_s"] / a["sparse_s"]) / (b["episodes"] / a["episodes"])
        print(f"time per episode, E={b['episodes']:,} / E={a['episodes']:,}: x{growth:.2f}")
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
