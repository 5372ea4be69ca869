"""Simulator figures of merit: speed beside gym-pusht, expert success, dataset, operators.

Run: ``python benchmarks/bench_sim.py`` (about 3-5 minutes on 2 cores).

1. **Steps per second on one core** (one process, random actions, resets included) for
   ``demosift/PartExtraction-v0`` with state only, 64 x 64 and 96 x 96 images, side by side with
   gym-pusht (also pymunk) with its state and 96 x 96 pixel observations. The configurations are
   measured in interleaved rounds so background load hits them alike; medians are printed with
   the ratios ours / theirs at the same observation.
   gym-pusht pins ``pymunk<7`` and uses ``Space.add_collision_handler``, which pymunk 7 (the
   version demosift runs on) removed, so it cannot live in demosift's environment. Give this
   script a Python that has it with ``--pusht-python`` (e.g. a venv made by
   ``python -m venv /tmp/pusht-venv && /tmp/pusht-venv/bin/pip install gym-pusht``); it then
   runs gym-pusht in a child process of that interpreter, one configuration at a time, in the
   same rounds. If ``gym_pusht`` imports here it runs in-process instead.
2. **Rendering cost** of one overhead frame at 64 and 250 pixels.
3. **Expert success** on 200 random initial states (seeded).
4. **Paper-size dataset**: 8 operators x 60 episodes at 64 x 64 with ``n_jobs`` workers, the
   wall time and frames per second.
5. **Operators**: success rate, mean length, share of frames per mistake label, error-mode
   counts and the mean deviation of the demonstrated from the intended control, per operator.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np

from sim_rates import steps_per_second


def _ours(obs_mode: str, size: int):
    def make():
        from demosift.sim.part_extraction import PartExtractionEnv

        env = PartExtractionEnv(image_size=size, obs_mode=obs_mode)
        return env, lambda rng: rng.uniform(-1, 1, 2).astype(np.float32)

    return make


def _pusht(obs_type: str):
    def make():
        import gym_pusht  # noqa: F401
        import gymnasium as gym

        env = gym.make("gym_pusht/PushT-v0", obs_type=obs_type, render_mode="rgb_array")
        low, high = env.action_space.low, env.action_space.high
        return env, lambda rng: rng.uniform(low, high).astype(np.float32)

    return make


def _pusht_in_child(python: str, obs_type: str, seconds: float) -> float:
    out = subprocess.run(
        [python, __file__, "--worker", obs_type, "--seconds", str(seconds)],
        check=True,
        capture_output=True,
        text=True,
        timeout=seconds * 10 + 60,
    )
    return float(json.loads(out.stdout.strip().splitlines()[-1])["steps_per_second"])


def bench_steps(args) -> None:
    print("\n## 1. Steps per second, one process (random actions, resets included)\n")
    configs = {
        "ours state": lambda: steps_per_second(_ours("state", 64), args.seconds),
        "ours 64x64 image+state": lambda: steps_per_second(_ours("both", 64), args.seconds),
        "ours 96x96 image+state": lambda: steps_per_second(_ours("both", 96), args.seconds),
    }
    pusht_note = ""
    try:
        import gym_pusht  # noqa: F401

        configs["gym-pusht state"] = lambda: steps_per_second(_pusht("state"), args.seconds)
        configs["gym-pusht 96x96 pixels"] = lambda: steps_per_second(_pusht("pixels"), args.seconds)
        pusht_note = "gym-pusht in-process"
    except ImportError as exc:
        if args.pusht_python:
            py = args.pusht_python
            configs["gym-pusht state"] = lambda: _pusht_in_child(py, "state", args.seconds)
            configs["gym-pusht 96x96 pixels"] = lambda: _pusht_in_child(py, "pixels", args.seconds)
            pusht_note = f"gym-pusht in a child process of {py} (pymunk 6)"
        else:
            pusht_note = f"gym-pusht not measured: {exc}; pass --pusht-python"
    results: dict[str, list[float]] = {name: [] for name in configs}
    for _ in range(args.rounds):
        for name, fn in configs.items():
            results[name].append(fn())
    med = {name: statistics.median(v) for name, v in results.items()}
    print(f"{args.rounds} interleaved rounds of {args.seconds:g} s each; {pusht_note}\n")
    print("| configuration | steps/s (median) | rounds |")
    print("|---|---:|---|")
    for name, v in results.items():
        print(f"| {name} | {med[name]:.0f} | {', '.join(f'{x:.0f}' for x in v)} |")
    if "gym-pusht state" in med:
        print(
            f"\nratio ours/gym-pusht: state {med['ours state'] / med['gym-pusht state']:.2f}, "
            f"96x96 image {med['ours 96x96 image+state'] / med['gym-pusht 96x96 pixels']:.2f}"
        )


def bench_render() -> None:
    from demosift.sim.part_extraction import PartExtractionEnv

    print("\n## 2. Rendering one overhead frame\n")
    for size in (64, 96, 250):
        env = PartExtractionEnv(image_size=size, obs_mode="state")
        env.reset(seed=0)
        env.render()
        n, start = 200, time.perf_counter()
        for _ in range(n):
            env.render()
        print(f"- {size} x {size}: {(time.perf_counter() - start) / n * 1e6:.0f} us per frame")


def bench_expert(n: int) -> None:
    from demosift.sim.experts import PartExtractionExpert
    from demosift.sim.part_extraction import PartExtractionEnv, sample_initial_state

    print(f"\n## 3. Scripted expert on {n} random initial states\n")
    rng = np.random.default_rng(20170)
    env, expert = PartExtractionEnv(obs_mode="state"), PartExtractionExpert()
    successes, lengths = [], []
    for _ in range(n):
        obs, _ = env.reset(options={"initial_state": sample_initial_state(rng)})
        steps = 0
        while True:
            obs, _, terminated, truncated, info = env.step(expert.act(obs["state"]))
            steps += 1
            if terminated or truncated:
                break
        successes.append(info["success"])
        lengths.append(steps)
    print(
        f"success {np.mean(successes):.1%} ({sum(successes)}/{n}), "
        f"mean length {np.mean(lengths):.1f} steps (successes: "
        f"{np.mean([n for n, s in zip(lengths, successes) if s]):.1f})"
    )


def bench_dataset(jobs: int, image_size: int):
    from demosift.sim.operators import simulate_demonstrations

    print(f"\n## 4. Paper-size dataset: 8 operators x 60 episodes, {image_size}x{image_size}\n")
    start = time.perf_counter()
    demos = simulate_demonstrations(8, 60, image_size=image_size, seed=0, n_jobs=jobs)
    wall = time.perf_counter() - start
    print(
        f"n_jobs={jobs}: {wall:.1f} s for {demos.n_frames} frames "
        f"({demos.n_frames / wall:.0f} frames/s; target under 180 s)"
    )
    return demos


def report_operators(demos) -> None:
    from demosift.data.labels import MISTAKE_LABELS
    from demosift.sim.operators import ERROR_MODES

    print("\n## 5. Operators (the dataset above)\n")
    head = ["operator", "success", "mean len", *MISTAKE_LABELS, *ERROR_MODES, "|u_H-u*|", "bias"]
    print("| " + " | ".join(head) + " |")
    print("|---" * len(head) + "|")
    mistake = demos.annotations["mistake"]
    deviation = demos.actions - demos.annotations["intended_actions"]
    rows_all = []
    for op, idx in demos.group_indices("operator").items():
        rows = np.isin(demos.episode_index, idx)
        meta = [demos.episode_meta[i] for i in idx]
        modes = {m: sum(e["mode"] == m for x in meta for e in x["events"]) for m in ERROR_MODES}
        shares = [f"{np.mean(mistake[rows] == k):.1%}" for k in range(len(MISTAKE_LABELS))]
        size = np.hypot(*deviation[rows].T).mean()
        bias = deviation[rows].mean(axis=0)
        rows_all.append(rows)
        print(
            f"| {op} | {np.mean([m['success'] for m in meta]):.0%} | "
            f"{demos.episode_lengths[idx].mean():.1f} | "
            + " | ".join(shares)
            + " | "
            + " | ".join(str(modes[m]) for m in ERROR_MODES)
            + f" | {size:.3f} | ({bias[0]:+.3f}, {bias[1]:+.3f}) |"
        )
    report_phase_switches(demos)
    shares = [f"{np.mean(mistake == k):.1%}" for k in range(len(MISTAKE_LABELS))]
    print(
        f"\nall: {demos.n_frames} frames, success "
        f"{np.mean([m['success'] for m in demos.episode_meta]):.1%}, labels "
        + ", ".join(f"{n} {s}" for n, s in zip(MISTAKE_LABELS, shares))
    )


def report_phase_switches(demos) -> None:
    """Deviation from the intent at the expert's phase switches versus elsewhere (oversteer)."""
    from demosift.sim.experts import PartExtractionExpert

    expert = PartExtractionExpert()
    states = demos.frames("state")
    phases = np.array([expert.plan(s).phase for s in states])
    switch = np.zeros(demos.n_frames, dtype=bool)
    switch[1:] = phases[1:] != phases[:-1]
    switch[demos.episode_starts] = False
    near = switch.copy()  # the switch frame and the two after it
    near[1:] |= switch[:-1]
    near[2:] |= switch[:-2]
    deviation = np.hypot(*(demos.actions - demos.annotations["intended_actions"]).T)
    print("\nmean |u_H - u*| within 2 steps after an expert phase switch vs elsewhere:\n")
    for op, idx in demos.group_indices("operator").items():
        rows = np.isin(demos.episode_index, idx)
        print(
            f"- {op}: {deviation[rows & near].mean():.3f} vs {deviation[rows & ~near].mean():.3f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="per measurement")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--pusht-python", default=os.environ.get("DEMOSIFT_PUSHT_PYTHON"))
    parser.add_argument("--expert-states", type=int, default=200)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--skip-dataset", action="store_true")
    parser.add_argument("--worker", choices=["state", "pixels"], help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:  # child process: one gym-pusht measurement, JSON on stdout
        rate = steps_per_second(_pusht(args.worker), args.seconds)
        print(json.dumps({"steps_per_second": rate}))
        return
    print("# bench_sim")
    print(
        f"\nmachine: {os.cpu_count()} cores, load average at start "
        f"{os.getloadavg()[0]:.1f} (other work shares these cores: absolute numbers are "
        "contended, compare the side-by-side ratios)"
    )
    bench_steps(args)
    bench_render()
    bench_expert(args.expert_states)
    if not args.skip_dataset:
        demos = bench_dataset(args.jobs, args.image_size)
        report_operators(demos)
    print(f"\nload average at end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    sys.exit(main())
