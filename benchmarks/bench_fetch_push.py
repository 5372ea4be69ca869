"""FetchPush task figures of merit: wrapper overhead, expert success, demonstration generation.

Run: ``python benchmarks/bench_fetch_push.py [--rounds 5] [--seconds 2] [--states 100]
[--operators 8 --episodes 60 --jobs 1]`` (needs the ``[fetch]`` extra; the defaults take about
10 minutes on 2 free cores, most of it the paper-size dataset; ``--episodes 0`` skips it).

1. **Steps per second on one core** (random actions, resets included) of gymnasium-robotics'
   ``FetchPush-v4`` made bare (``MujocoFetchPushEnv``, no wrappers), of ``gym.make("FetchPush-v4")``
   (its checker and time-limit wrappers) and of ``demosift/FetchPush-v0``, measured in interleaved
   rounds so that background load hits them alike; medians and the ratio ours / bare.
2. **Expert success** on the fixed train and test starts and on ``--states`` random starts
   (seeded), with the median and longest episode.
3. **A paper-size dataset** (8 operators x 60 demonstrations with ``--jobs`` workers): wall time,
   frames per second, seconds per demonstration, and per operator the demonstrations' success,
   mean length and share of frames per mistake label.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from sim_rates import steps_per_second


def _bare():
    from gymnasium_robotics.envs.fetch.push import MujocoFetchPushEnv

    return MujocoFetchPushEnv(), lambda rng: rng.uniform(-1, 1, 4).astype(np.float32)


def _made():
    import gymnasium as gym
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    return gym.make("FetchPush-v4"), lambda rng: rng.uniform(-1, 1, 4).astype(np.float32)


def _ours():
    from demosift.sim.fetch_push import FetchPushEnv

    return FetchPushEnv(), lambda rng: rng.uniform(-1, 1, 3).astype(np.float32)


def _expert_success(states) -> dict:
    from demosift.sim.fetch_push import FetchPushEnv
    from demosift.sim.fetch_push_expert import FetchPushExpert

    env, expert = FetchPushEnv(), FetchPushExpert()
    ok, lengths = [], []
    start = time.perf_counter()
    for s in states:
        obs, _ = env.reset(options={"initial_state": s})
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(expert.act(obs["state"]))
            done = terminated or truncated
        ok.append(bool(info["success"]))
        lengths.append(int(info["steps"]))
    env.close()
    return {
        "states": len(ok),
        "success": float(np.mean(ok)),
        "median_length": float(np.median(lengths)),
        "longest": int(max(lengths)),
        "seconds": time.perf_counter() - start,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--states", type=int, default=100)
    parser.add_argument("--operators", type=int, default=8)
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument("--jobs", type=int, default=1)
    args = parser.parse_args()

    from demosift.sim.fetch_push import initial_states, sample_push_state

    out: dict = {}
    makers = {"bare FetchPush-v4": _bare, "gym.make FetchPush-v4": _made, "ours": _ours}
    speeds: dict[str, list[float]] = {name: [] for name in makers}
    for r in range(args.rounds):
        for name, make in makers.items():
            speeds[name].append(steps_per_second(make, args.seconds, seed=r))
    medians = {k: statistics.median(v) for k, v in speeds.items()}
    out["steps_per_second"] = medians
    out["ratio_ours_to_bare"] = medians["ours"] / medians["bare FetchPush-v4"]
    print("steps/s (median of rounds):", json.dumps(medians, indent=1))
    print(f"ours / bare: {out['ratio_ours_to_bare']:.2f}")

    rng = np.random.default_rng(123)
    random_states = [sample_push_state(rng) for _ in range(args.states)]
    out["expert"] = {
        "train": _expert_success(initial_states("train")),
        "test": _expert_success(initial_states("test")),
        "random": _expert_success(random_states),
    }
    print("expert:", json.dumps(out["expert"], indent=1))

    if args.episodes > 0:
        from demosift.sim.fetch_push_operators import simulate_push_demonstrations

        start = time.perf_counter()
        demos = simulate_push_demonstrations(
            n_operators=args.operators, n_episodes=args.episodes, seed=0, n_jobs=args.jobs
        )
        seconds = time.perf_counter() - start
        mistake = np.asarray(demos.annotations["mistake"])
        success = demos.meta_column("success").astype(bool)
        per_operator = {}
        for name, episodes in demos.group_indices("operator").items():
            rows = np.concatenate(
                [np.arange(s.start, s.stop) for s in (demos.episode_slices()[i] for i in episodes)]
            )
            per_operator[name] = {
                "success": float(success[episodes].mean()),
                "mean_length": len(rows) / len(episodes),
                "jitter": float(np.mean(mistake[rows] == 1)),
                "obstructive": float(np.mean(mistake[rows] == 2)),
            }
        out["dataset"] = {
            "demos": int(demos.n_episodes),
            "frames": int(demos.n_frames),
            "jobs": args.jobs,
            "seconds": seconds,
            "frames_per_second": demos.n_frames / seconds,
            "seconds_per_demo": seconds / demos.n_episodes,
            "demo_success": float(success.mean()),
            "jitter": float(np.mean(mistake == 1)),
            "obstructive": float(np.mean(mistake == 2)),
            "per_operator": per_operator,
        }
        print("dataset:", json.dumps(out["dataset"], indent=1))


if __name__ == "__main__":
    main()
