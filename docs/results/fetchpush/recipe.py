"""Policy recipe candidates for FetchPush, trained on the scripted expert's own demonstrations.

Behaviour cloning on the expert's demonstrations of the 60 training starts, judged on the first
15 training starts and on 30 validation starts ``initial_states("test", seed=1)`` (never the 30
fixed test starts, seed 0). ``python recipe.py CANDIDATES N_TRAIN_STARTS SEEDS`` with CANDIDATES
a JSON list of ``[hidden_sizes, iterations, lr, batch_size]``; one line per candidate and seed
(``recipe.log``; ``recipe.json`` holds the same lines as data).
"""

import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from demosift.policies.config import TrainConfig
from demosift.policies.evaluation import evaluate
from demosift.policies.mlp import MLPPolicy
from demosift.policies.training import fit_policies
from demosift.sim.fetch_push import FetchPushEnv, initial_states
from demosift.sim.fetch_push_expert import FetchPushExpert

torch.set_num_threads(1)
cache = Path("/tmp/fetch/expert_demos.npz")
if not cache.exists():
    env = FetchPushEnv(max_steps=200)
    expert = FetchPushExpert()
    states, actions, ends = [], [], []
    for start in initial_states("train"):
        obs, _ = env.reset(options={"initial_state": start})
        for _ in range(200):
            a = expert.act(obs["state"])
            states.append(obs["state"])
            actions.append(a)
            obs, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                break
        ends.append(len(actions))
    np.savez(cache, S=np.array(states), A=np.array(actions), ends=np.array(ends))
d = np.load(cache)
print("expert frames", len(d["S"]), flush=True)
x, y = torch.from_numpy(d["S"].copy()), torch.from_numpy(d["A"].copy())
rows = np.arange(len(x))
candidates = json.loads(sys.argv[1])
n_train_eval = int(sys.argv[2]) if len(sys.argv) > 2 else 15
seeds = [int(s) for s in (sys.argv[3] if len(sys.argv) > 3 else "0,1").split(",")]
env = FetchPushEnv(obs_mode="state", max_steps=200)
train_states = initial_states("train")[:n_train_eval]
validation_states = initial_states("test", seed=1)
for hidden, iterations, lr, batch in candidates:
    for seed in seeds:
        policy = MLPPolicy(20, 3, hidden_sizes=tuple(hidden), seed=seed)
        t0 = time.perf_counter()
        config = TrainConfig(iterations=iterations, lr=lr, batch_size=batch)
        curve = fit_policies([policy], x, y, [rows], [100 + seed], config)[0]
        train_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        on_train = evaluate(policy, env, train_states, seed=0)
        on_validation = evaluate(policy, env, validation_states, seed=0)
        eval_s = time.perf_counter() - t0
        steps = int(on_train.lengths.sum() + on_validation.lengths.sum())
        print(
            f"{hidden} it={iterations} lr={lr} bs={batch} seed={seed}: "
            f"train {on_train.successes.mean():.2f} val {on_validation.successes.mean():.2f} "
            f"loss {float(curve[-50:].mean()):.4f} train_s {train_s:.0f} eval_s {eval_s:.0f} "
            f"steps {steps} ({1000 * eval_s / steps:.2f} ms/step)",
            flush=True,
        )
