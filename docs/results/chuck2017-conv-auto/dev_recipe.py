"""Which conv training recipe generalises? Development data only (issue 10 item 8).

Data seed 100 (outside the report's 0-2), operators ``--operators`` of the part-extraction
profiles x 60 episodes at 64 x 64; rollouts on the validation states
``initial_states("test", seed=1)`` (never the report's 30 test states, ``seed=0``).

Per setting (training options passed to every model: the fold models and the rollout policy):
- fold models: ``cross_val_predict(groups="operator", n_folds=11)`` (a 12th test fold held
  out), mean training / held-out / test-fold error, AUROC of the held-out error against the
  obstructive labels;
- rollout policies: baseline (the operator's data) and oracle (every frame relabelled by the
  scripted expert) trained on all 60 episodes, their training error, and success on the 30
  validation states.

Run: ``nice -n 8 python dev_recipe.py OUT.json [--settings a,b] [--operators 1,5]``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from demosift.data.labels import MISTAKE_OBSTRUCTIVE
from demosift.policies import cross_val_predict
from demosift.policies.config import TrainConfig
from demosift.policies.evaluation import evaluate
from demosift.policies.factory import build_policy
from demosift.policies.runtime import derive_seeds
from demosift.policies.training import fit_policies, predict_rows, squared_error
from demosift.sim.experts import PartExtractionExpert
from demosift.sim.operators import OPERATOR_PROFILES, simulate_demonstrations
from demosift.sim.part_extraction import PartExtractionEnv, initial_states

DATA_SEED = 100
SETTINGS = {
    "baseline": {"random_shift": 0},
    "shift4": {"random_shift": 4},
    "wd1e-2": {"random_shift": 0, "weight_decay": 1e-2},
    "steps250": {"random_shift": 0, "iterations": 250},
    "shift4+wd1e-2": {"random_shift": 4, "weight_decay": 1e-2},
    "shift2": {"random_shift": 2},
    "shift8": {"random_shift": 8},
}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("out")
    parser.add_argument("--settings", default="baseline,shift4,wd1e-2,steps250")
    parser.add_argument("--operators", default="1,3,5,7")
    parser.add_argument("--train-seeds", default="0")
    parser.add_argument("--data", default="/tmp/conv/dev_d100.h5")
    parser.add_argument("--no-folds", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    ops = [int(i) for i in args.operators.split(",")]
    path = Path(args.data)
    t0 = time.perf_counter()
    if path.exists():
        from demosift.data import load

        demos = load(path, lazy=False)
    else:
        profiles = [OPERATOR_PROFILES[i] for i in ops]
        demos = simulate_demonstrations(
            len(ops), 60, image_size=64, seed=DATA_SEED, profiles=profiles, n_jobs=1
        )
        demos.save(path)
    print(f"data {demos.n_episodes} eps {demos.n_frames} frames {time.perf_counter() - t0:.0f} s")
    states = initial_states("test", seed=1)[:30]
    expert = PartExtractionExpert()
    out = Path(args.out)
    rows = json.loads(out.read_text()) if out.exists() else []
    done = {(r["setting"], r["kind"], r.get("operator"), r.get("train_seed")) for r in rows}
    from sklearn.metrics import roc_auc_score

    def save(row):
        rows.append(row)
        out.write_text(json.dumps(rows, indent=1))
        print(json.dumps(row), flush=True)

    groups = demos.group_indices("operator")
    for name in args.settings.split(","):
        opts = SETTINGS[name]
        if not args.no_folds and (name, "folds", None, None) not in done:
            t = time.perf_counter()
            cv = cross_val_predict(
                demos, "conv", n_folds=11, seed=DATA_SEED, groups="operator", train_kwargs=opts
            )
            ok = ~np.isnan(cv.cv_error)
            labels = np.asarray(demos.annotations["mistake"])[ok] == MISTAKE_OBSTRUCTIVE
            save(
                dict(
                    setting=name,
                    kind="folds",
                    train=float(np.nanmean(cv.train_errors)),
                    heldout=float(np.nanmean(cv.heldout_errors)),
                    test=float(np.nanmean(cv.test_errors)),
                    auroc=float(roc_auc_score(labels, cv.cv_error[ok])),
                    seconds=time.perf_counter() - t,
                )
            )
        cfg = TrainConfig.from_kwargs(opts)
        for op_name, idx in groups.items():
            op = demos.select(idx)
            oracle = expert.correct(op, np.arange(op.n_frames))
            x = torch.from_numpy(np.array(op.frames("image")))  # a writable copy
            for s in [int(v) for v in args.train_seeds.split(",")]:
                if (name, "rollout", op_name, s) in done:
                    continue
                t = time.perf_counter()
                init_seed, batch_seed = derive_seeds(s, DATA_SEED)
                ys = [torch.from_numpy(np.array(op.actions, np.float32)),
                      torch.from_numpy(np.array(oracle, np.float32))]  # fmt: skip
                row = dict(setting=name, kind="rollout", operator=op_name, train_seed=s)
                for label, y in zip(("baseline", "oracle"), ys):
                    policy = build_policy("conv", op, seed=init_seed)
                    all_rows = np.arange(op.n_frames)
                    seq = "sequential"
                    fit_policies([policy], x, y, [all_rows], [batch_seed], cfg, backend=seq)
                    pred = predict_rows(policy, x, all_rows, cfg.eval_batch_size)
                    env = PartExtractionEnv(image_size=64, obs_mode="image", max_steps=100)
                    try:
                        ev = evaluate(policy, env, states, seed=0)
                    finally:
                        env.close()
                    row[f"{label}_train_error"] = float(squared_error(pred, y).mean())
                    row[f"{label}_success"] = float(np.mean(ev.successes))
                row["seconds"] = time.perf_counter() - t
                save(row)


if __name__ == "__main__":
    main()
