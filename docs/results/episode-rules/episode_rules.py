"""Detection only: which episodes each episode rule drops, planted bad and good, no rollouts.

``python episode_rules.py TASK SEED P_WRONG_GOAL OUT.json`` simulates the dev data (TASK
``part`` = part extraction, 8 operators x 60 training starts; ``fetchpush`` = FetchPush, 8
operators x 60, or a ready dataset with ``--data FILE``), with ``p_wrong_goal`` of each
operator's episodes demonstrating toward the wrong goal (``with_wrong_goal``; 0 = normal data),
and applies, with no policy trained:

- the coherence rule ``AutoClean(coherent_episodes=True)`` adds:
  :func:`demosift.clean.episodes.incoherent_episodes` (``CoherenceFilter(statistic="phase",
  set_rule="gamma_null")`` on the ``state`` observation) within each operator (what the
  pipeline cleans per group) and, for comparison, pooled over operators;
- the same coherence rule within each initial state (``group_by="index"``: the operators'
  demonstrations of one start compared with each other; not an ``AutoClean`` option);
- the state-novelty rule (``novel_episodes=True``), pooled over operators as the pipeline
  applies it.

The median-error rule needs the cross-validated policy (fold training); its numbers on these
data are in docs/results/chuck2017-auto/NOTES.md (0 of 48 planted on seed 102, 0 of 480 on
seeds 100 and 101) and are not recomputed here (the CPU was held by another run).
Dev seeds only (100-102 part extraction, 0 / 100 FetchPush): never a report or test seed.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from demosift.clean.episodes import incoherent_episodes, novel_episodes, state_novelty


def simulate(task: str, seed: int, p: float):
    """The dev dataset of ``task`` at data seed ``seed`` with ``p`` misread goals."""
    if task == "part":
        from demosift.sim.operators import (
            OPERATOR_PROFILES,
            simulate_demonstrations,
            with_wrong_goal,
        )

        profiles = with_wrong_goal(OPERATOR_PROFILES, p) if p else OPERATOR_PROFILES
        return simulate_demonstrations(
            n_operators=8, n_episodes=60, obs_mode="state", seed=seed, profiles=profiles
        )
    from demosift.sim.fetch_push_operators import (
        PUSH_OPERATOR_PROFILES,
        simulate_push_demonstrations,
        with_wrong_goal,
    )

    profiles = with_wrong_goal(PUSH_OPERATOR_PROFILES[:8], p) if p else None
    return simulate_push_demonstrations(
        n_operators=8, n_episodes=60, seed=seed, profiles=profiles, n_jobs=1
    )


def counts(drop: np.ndarray, planted: np.ndarray) -> dict[str, int]:
    """Planted and good episodes dropped."""
    return {
        "planted_dropped": int((drop & planted).sum()),
        "good_dropped": int((drop & ~planted).sum()),
    }


def auroc(score: np.ndarray, planted: np.ndarray) -> float | None:
    """Area under the ROC curve of ``score`` for the planted episodes (None without both)."""
    if planted.all() or not planted.any():
        return None
    from sklearn.metrics import roc_auc_score

    return float(roc_auc_score(planted, score))


def main(argv: list[str]) -> None:
    """Run one dataset; print and write the counts as JSON."""
    task, seed, p, out = argv[0], int(argv[1]), float(argv[2]), argv[3]
    start = time.time()
    if len(argv) > 5 and argv[4] == "--data":
        from demosift.data.io import load

        demos = load(argv[5])
    else:
        from pathlib import Path

        cache = Path(f"/tmp/episode_rules_{task}_{seed}_{p:g}.h5")  # not part of the result
        if cache.exists():
            from demosift.data.io import load

            demos = load(cache)
        else:
            demos = simulate(task, seed, p)
            demos.save(cache)
    simulated = time.time() - start
    planted = np.array(
        [
            any(e.get("mode") == "wrong_goal" for e in m.get("events", []))
            for m in demos.episode_meta
        ]
    )
    operators = np.array([m["operator"] for m in demos.episode_meta])
    t0 = time.time()
    per_operator, report = incoherent_episodes(demos, group_by="operator")
    p_values = np.asarray(report.arrays["null_p_value"])
    t_coh = time.time() - t0
    pooled = incoherent_episodes(demos, group_by=None)[0]
    # every operator demonstrated the same starts: the episodes of one start compared
    per_start = incoherent_episodes(demos, group_by="index")[0]
    novel = novel_episodes(
        state_novelty(demos.observations["state"], demos.episode_ends, list(operators)),
        demos.episode_ends,
    )
    rules = {
        "coherence_per_operator": per_operator,
        "coherence_pooled": pooled,
        "coherence_per_start": per_start,
        "novelty": novel,
    }
    # what the good episodes a rule drops look like: their share of labelled mistake frames
    ends = np.r_[0, demos.episode_ends]
    if "mistake" in demos.annotations:
        labels = np.asarray(demos.annotations["mistake"])
        mistaken = np.array([float((labels[a:b] != 0).mean()) for a, b in zip(ends[:-1], ends[1:])])
    else:
        mistaken = np.full(demos.n_episodes, np.nan)
    result = {
        "task": task,
        "seed": seed,
        "p_wrong_goal": p,
        "episodes": int(demos.n_episodes),
        "frames": int(demos.n_frames),
        "planted": int(planted.sum()),
        "rules": {name: counts(d, planted) for name, d in rules.items()},
        "mistake_share_good": {
            "all": float(np.nanmean(mistaken[~planted])),
            **{
                f"dropped_{name}": float(np.nanmean(mistaken[d & ~planted]))
                if (d & ~planted).any()
                else None
                for name, d in rules.items()
            },
        },
        "auroc_null_p_per_operator": auroc(-np.log(np.clip(p_values, 1e-300, 1)), planted),
        "per_operator": {
            str(op): {
                "episodes": int((operators == op).sum()),
                "planted": int(planted[operators == op].sum()),
                **{
                    name: counts(d[operators == op], planted[operators == op])
                    for name, d in rules.items()
                },
            }
            for op in np.unique(operators)
        },
        "seconds_simulate": simulated,
        "seconds_coherence_per_operator": t_coh,
    }
    print(json.dumps(result, indent=1), flush=True)
    with open(out, "w") as f:
        json.dump(result, f, indent=1)


if __name__ == "__main__":
    main(sys.argv[1:])
