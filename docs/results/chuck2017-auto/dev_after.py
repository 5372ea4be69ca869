"""Dev probe (issue 10, session 3): can an expert improve on what the no-expert pipeline removed.

Run: ``python dev_after.py DATA_SEED OPERATORS N_TRAIN_SEEDS OUT.json VARIANTS``, e.g.
``python dev_after.py 100 0,1,2,3,4,5 3 after_100.json none,restore,relabel,robotv``.

Dev data only: data seeds 100 / 101 (8 operators x 60, state observations, simulated and scored
every frame by ``/tmp/repair``'s harness: ``dev_d{seed}.h5`` and ``dev_scores_d{seed}.h5``),
rolled out on the validation states ``initial_states("test", seed=1)[:30]``, never the
experiment's test states. Per operator: ``AutoClean`` without an expert (3 rounds, pooled
thresholds), then an expert spends 10% of the operator's frames on the runs that pipeline
removed (lowest-scored runs first, or highest first for ``*_hi``) and the variant decides what
comes back:

- ``none``: nothing (the no-expert pipeline itself);
- ``restore``: the frames the expert agrees with return with the operator's own control;
- ``relabel``: every asked frame returns with the expert's control;
- ``correct_hi``: agreed frames return as demonstrated, the others with the expert's control;
- ``robotv``: a frame returns with the cross-validated policy's control where the expert agrees
  with that control;
- ``style``: the asked frames return with the expert's control in the demonstrators' style, a
  delay and a gain (``g * (e[t-1-j] + w (e[t-j] - e[t-1-j]))``, clipped to the stick's disc)
  least-squares fitted to the demonstrated controls on a random 2% of the kept frames (those
  queries count too);
- ``oracle`` / ``oracle_style``: every frame relabelled, raw or in the fitted style.

Agreement is the pipeline's own test: the normalised squared difference of two controls below
the segments' growth threshold ``low``.
"""

import json
import sys
import time

import numpy as np
import torch

from demosift.clean.action_error import action_scale, normalised_squared_error
from demosift.clean.auto import TREATMENT_CODES, AutoClean
from demosift.clean.base import IssueReport
from demosift.clean.segments import null_thresholds
from demosift.data.io import load
from demosift.experiments.chuck2017.run import operator_report
from demosift.policies.config import TrainConfig
from demosift.policies.evaluation import evaluate
from demosift.policies.factory import build_policy
from demosift.policies.training import fit_policies
from demosift.sim.experts import PartExtractionExpert
from demosift.sim.part_extraction import PartExtractionEnv, initial_states

BUDGET = 0.10
STYLE_FIT_SHARE = 0.02


def success(demos, env, states, n_seeds):
    """Rollout success of MLP policies trained on ``demos`` with training seeds 0..n-1."""
    out = []
    for k in range(n_seeds):
        policy = build_policy("mlp", demos, seed=1000 + k)
        x = torch.from_numpy(np.array(demos.frames("state"), dtype=np.float32))
        y = torch.from_numpy(np.array(demos.actions, dtype=np.float32))
        rows = [np.arange(demos.n_frames)]
        fit_policies([policy], x, y, rows, [2000 + k], TrainConfig(), backend="sequential")
        out.append(float(np.mean(evaluate(policy, env, states, seed=0).successes)))
    return out


def removed_runs(removed, episode, scores):
    """(start, stop, mean score) of each run of removed rows inside one episode."""
    runs, i, n = [], 0, len(removed)
    while i < n:
        if not removed[i]:
            i += 1
            continue
        j = i
        while j < n and removed[j] and episode[j] == episode[i]:
            j += 1
        finite = np.isfinite(scores[i:j])
        runs.append((i, j, float(np.mean(scores[i:j][finite])) if finite.any() else np.inf))
        i = j
    return runs


def styled(expert_actions, episode_start, rows, j, w, g):
    """The expert's controls at ``rows`` delayed by ``j + 1 - w`` frames, times ``g``, gated."""
    older = expert_actions[np.maximum(rows - j - 1, episode_start[rows])]
    newer = expert_actions[np.maximum(rows - j, episode_start[rows])]
    u = g * (older + w * (newer - older))
    return u / np.maximum(np.hypot(u[:, 0], u[:, 1]), 1.0)[:, None]


def fit_style(expert_actions, demonstrated, episode_start, rows):
    """The delay (j, w) and gain g that best map the expert's controls to the demonstrated."""
    best = None
    for j in (0, 1):
        for w in (0.0, 0.25, 0.5, 0.75, 1.0):
            for g in np.arange(0.5, 2.01, 0.05):
                u = styled(expert_actions, episode_start, rows, j, w, g)
                err = float(np.mean(np.sum((u - demonstrated[rows]) ** 2, axis=1)))
                if best is None or err < best[0]:
                    best = (err, j, w, float(g))
    raw = float(np.mean(np.sum((expert_actions[rows] - demonstrated[rows]) ** 2, axis=1)))
    return best[1:], {"mse": round(best[0], 4), "mse_raw": round(raw, 4)}


def main():
    seed = int(sys.argv[1])
    operators = [int(x) for x in sys.argv[2].split(",")]
    n_seeds, out_path, variants = int(sys.argv[3]), sys.argv[4], sys.argv[5].split(",")
    data = load(f"/tmp/repair/dev_d{seed}.h5", lazy=False)
    scores_all = IssueReport.load(f"/tmp/repair/dev_scores_d{seed}.h5")
    if scores_all.ids is None or len(scores_all.ids) == 0:  # an older scores file: same rows
        scores_all.ids = np.asarray(data.frame_ids, dtype=np.int64)
    thresholds = null_thresholds(scores_all.scores)
    low = thresholds["low"]
    expert = PartExtractionExpert()
    groups = data.group_indices("operator")
    names = list(groups)
    states = initial_states("test", seed=1)[:30]
    env = PartExtractionEnv(image_size=16, obs_mode="state", render_mode=None, max_steps=100)
    results = []
    for op_index in operators:
        op = data.select(groups[names[op_index]])
        t = time.time()
        auto = AutoClean(thresholds=thresholds, make_policy="mlp", seed=seed)
        summary = auto.clean(op, first_report=operator_report(scores_all, op)).reports[-1]
        code = summary.arrays["treatment"]
        removed = np.isin(code, [TREATMENT_CODES["removed"], TREATMENT_CODES["episode_dropped"]])
        scores = np.asarray(summary.scores)
        robot = np.asarray(summary.arrays["heldout_predictions"], dtype=np.float64)
        n, episode = op.n_frames, np.asarray(op.episode_index)
        episode_start = np.asarray(op.episode_starts)[episode]
        scale = action_scale(op.actions, method="std", low=op.action_low, high=op.action_high)
        demonstrated = np.asarray(op.actions, dtype=np.float64)
        # every frame's answer computed once; a variant only reads the rows it asked
        answers = np.asarray(expert.correct(op, np.arange(n)), dtype=np.float64)
        disagree_demo = normalised_squared_error(answers, demonstrated, scale) > low
        disagree_robot = normalised_squared_error(answers, robot, scale) > low
        obstructive = np.asarray(op.annotations["mistake"]) == 2
        runs = removed_runs(removed, episode, scores)
        base = {"op": op_index, "n": int(n), "removed": float(removed.mean())}
        base["auto_secs"] = round(time.time() - t, 1)
        for v in variants:
            t = time.time()
            order = sorted(runs, key=lambda x: -x[2] if v.endswith("_hi") else x[2])
            asked = np.zeros(n, dtype=bool)
            if v != "none":
                queries = 0
                for start, stop, _ in order:
                    if queries + (stop - start) <= int(BUDGET * n):
                        asked[start:stop] = True
                        queries += stop - start
            actions, remove, extra = demonstrated.copy(), removed.copy(), {}
            if v.startswith("restore"):
                remove[asked & ~disagree_demo] = False
            elif v.startswith("relabel"):
                remove[asked] = False
                actions[asked] = answers[asked]
            elif v.startswith("correct"):
                remove[asked] = False
                actions[asked & disagree_demo] = answers[asked & disagree_demo]
            elif v.startswith("robotv"):
                ok = asked & ~disagree_robot & np.isfinite(robot).all(axis=1)
                remove[ok] = False
                actions[ok] = robot[ok]
            elif v.startswith("style") or v.startswith("oracle"):
                rng = np.random.default_rng(seed * 100 + op_index)
                sample_size = max(20, int(STYLE_FIT_SHARE * n))
                fit_rows = rng.choice(np.flatnonzero(~removed), size=sample_size, replace=False)
                (j, w, g), fit = fit_style(answers, demonstrated, episode_start, fit_rows)
                extra["style_fit"] = {"j": j, "w": w, "g": round(g, 2), **fit}
                if v.startswith("oracle"):
                    asked[:] = True
                    remove[:] = False
                    every = np.arange(n)
                    styled_all = styled(answers, episode_start, every, j, w, g)
                    actions[:] = answers if v == "oracle" else styled_all
                else:
                    remove[asked] = False
                    rows = np.flatnonzero(asked)
                    actions[asked] = styled(answers, episode_start, rows, j, w, g)
                    asked[fit_rows] = True
            elif v != "none":
                raise SystemExit(f"unknown variant {v}")
            actions = np.clip(actions, op.action_low, op.action_high).astype(np.float32)
            cleaned = op if v == "none" else op.with_actions(actions, step={"step": "dev"})
            cleaned = cleaned.keep_frames(~remove, reason="dev", split_gaps=True)
            back = removed & ~remove
            row = dict(base, variant=v, asked=float(asked.mean()), restored=float(back.mean()))
            row["removed_final"] = float(remove.mean())
            row["restored_obstructive"] = float(obstructive[back].mean()) if back.any() else None
            row.update(extra)
            row["success"] = success(cleaned, env, states, n_seeds)
            row["secs"] = round(time.time() - t, 1)
            results.append(row)
            print(json.dumps(row), flush=True)
            with open(out_path, "w") as f:
                json.dump(results, f)


if __name__ == "__main__":
    main()
