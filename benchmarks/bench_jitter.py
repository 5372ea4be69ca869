"""Jitter correction of a paper-size dataset: 480 episodes, about 30,000 frames, 2 action dims.

Times, side by side in one run (best of ``--repeats``):

- ``JitterCorrection().clean(demos)``: the whole method (filter, clip, report, new dataset);
- ``filter_episodes``: the batched zero-phase filter alone;
- a per-episode loop of ``scipy.signal.sosfiltfilt`` (with ``padlen=min(18, T - 1)``), the
  straightforward implementation the batched one is checked against (identical output).

Target (issue 4): under 0.1 s for 30,000 frames. Run: ``python benchmarks/bench_jitter.py``.

Targeted repair (issue 11), same dataset, same run:

- ``TargetedJitterCorrection(check=False).clean``: detection (band, score, threshold, segments)
  and repair (switches, piecewise filtering of the segments); target under 1 s;
- the held-out do-no-harm check alone (``heldout_check``: 5 folds x 2 nearest-neighbour fits),
  timed apart because it is a policy fit, not a filter.
On a shared machine absolute times are contended; the ratios are measured in the same run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.signal

from demosift.clean import JitterCorrection
from demosift.clean.jitter import butterworth_sos, filter_episodes
from demosift.clean.jitter_targeted import TargetedJitterCorrection, heldout_check
from demosift.data import Demonstrations


def paper_sized(n_episodes: int = 480, seed: int = 0) -> Demonstrations:
    rng = np.random.default_rng(seed)
    lengths = rng.integers(30, 95, n_episodes)  # mean ~62 frames: ~30,000 frames in all
    t = np.arange(lengths.sum())
    actions = np.clip(
        np.stack([np.sin(0.07 * t), np.cos(0.05 * t)], axis=1)
        + rng.normal(0, 0.3, (lengths.sum(), 2)),
        -1,
        1,
    )
    state = np.c_[np.sin(0.07 * t), np.cos(0.05 * t), t % 97 / 97.0]
    return Demonstrations(
        actions,
        np.cumsum(lengths),
        observations={"state": state.astype(np.float32)},
        control_hz=1 / 0.35,
        action_low=[-1, -1],
        action_high=[1, 1],
    )


def per_episode_loop(actions, ends, sos):
    out = np.empty_like(actions, dtype=np.float64)
    start = 0
    for end in ends:
        seg = actions[start:end].astype(np.float64)
        if len(seg) > 1:
            out[start:end] = scipy.signal.sosfiltfilt(
                sos, seg, axis=0, padlen=min(18, len(seg) - 1)
            )
        else:
            out[start:end] = seg
        start = end
    return out


def best_of(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=480)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    demos = paper_sized(args.episodes)
    sos = butterworth_sos(5, 0.2, demos.control_hz)
    jc = JitterCorrection()
    jc.clean(demos)  # warm up imports and caches
    batched = filter_episodes(demos.actions, demos.episode_ends, sos)
    loop = per_episode_loop(demos.actions, demos.episode_ends, sos)
    max_diff = float(np.abs(batched - loop).max())

    t_clean = best_of(lambda: jc.clean(demos), args.repeats)
    t_batched = best_of(
        lambda: filter_episodes(demos.actions, demos.episode_ends, sos), args.repeats
    )
    t_loop = best_of(lambda: per_episode_loop(demos.actions, demos.episode_ends, sos), args.repeats)

    print(f"dataset: {demos.n_episodes} episodes, {demos.n_frames} frames, d={demos.action_dim}")
    print(f"batched vs loop: max |difference| = {max_diff:.2e}")
    print(f"{'step':<36}{'best s':>10}{'median s':>10}{'vs loop':>10}")
    for name, (best, med) in (
        ("JitterCorrection().clean", t_clean),
        ("filter_episodes (batched)", t_batched),
        ("per-episode sosfiltfilt loop", t_loop),
    ):
        print(f"{name:<36}{best:>10.4f}{med:>10.4f}{t_loop[0] / best:>9.1f}x")
    target = 0.1
    verdict = "meets" if t_clean[0] < target else "MISSES"
    print(f"target: clean() under {target} s for ~30,000 frames: {verdict} ({t_clean[0]:.4f} s)")

    targeted = TargetedJitterCorrection(check=False)
    result = targeted.clean(demos)
    report = result.report
    t_targeted = best_of(lambda: targeted.clean(demos), args.repeats)
    repaired = np.asarray(result.demos.actions)
    scale = np.asarray(demos.actions).std(axis=0)
    t_check = best_of(
        lambda: heldout_check(demos, repaired, report.is_issue, scale), max(1, args.repeats // 3)
    )
    print(
        f"targeted: band {report.info['task_band_hz']:.3f} Hz, {len(report.segments)} segments, "
        f"{int(report.is_issue.sum())} frames repaired"
    )
    for name, (best, med) in (
        ("TargetedJitterCorrection (no check)", t_targeted),
        ("heldout_check (5 folds, kNN)", t_check),
    ):
        print(f"{name:<36}{best:>10.4f}{med:>10.4f}{best / t_clean[0]:>9.1f}x of JC")
    verdict = "meets" if t_targeted[0] < 1.0 else "MISSES"
    print(f"target: detection + repair under 1 s for ~30,000 frames: {verdict}")


if __name__ == "__main__":
    main()
