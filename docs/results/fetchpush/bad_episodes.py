"""The episode rule on planted bad episodes of FetchPush (misread goal), a dev data seed.

``python bad_episodes.py SEED P N_OPERATORS N_EPISODES OUT.json``: the first N_OPERATORS
operators of PUSH_OPERATOR_PROFILES with ``p_wrong_goal = P`` demonstrate the first N_EPISODES
training starts (data seed SEED: use a dev seed, not the protocol's 0-2); every frame is scored
with the library's default low-confidence scoring (K = 11 folds over episodes within each
operator, the default MLP and training); the segments' null thresholds are fitted to the pooled
scores and the episode rule (clean/episodes.py, unchanged) drops episodes whose median score
exceeds the seed threshold. Precision and recall of the dropped episodes against the planted
ones; no rollout.
"""

import json
import sys
import time

import numpy as np

from demosift.clean.confidence import LowConfidenceCorrection
from demosift.clean.episodes import bad_episodes, episode_scores
from demosift.clean.segments import null_thresholds
from demosift.data.labels import MISTAKE_OBSTRUCTIVE
from demosift.sim.fetch_push_operators import (
    PUSH_OPERATOR_PROFILES,
    simulate_push_demonstrations,
    with_wrong_goal,
)

seed, p, n_ops, n_eps, out = (
    int(sys.argv[1]),
    float(sys.argv[2]),
    int(sys.argv[3]),
    int(sys.argv[4]),
    sys.argv[5],
)
start = time.time()
profiles = with_wrong_goal(PUSH_OPERATOR_PROFILES[:n_ops], p)
demos = simulate_push_demonstrations(
    n_operators=n_ops, n_episodes=n_eps, seed=seed, profiles=profiles, n_jobs=1
)
planted = np.array(
    [any(e["mode"] == "wrong_goal" for e in m["events"]) for m in demos.episode_meta]
)
print("simulated", round(time.time() - start), "s; planted", int(planted.sum()), flush=True)
report = LowConfidenceCorrection(
    n_folds=11,
    threshold="null",
    treatment="none",
    group_by="operator",
    make_policy="mlp",
    holdout_test_fold=False,
    seed=seed,
).score(demos)
thresholds = null_thresholds(report.scores)
episode = episode_scores(report.scores, demos.episode_ends)
dropped = bad_episodes(episode, thresholds["high"])
tp = int((dropped & planted).sum())
mistake = np.asarray(demos.annotations["mistake"])
ends = np.r_[0, demos.episode_ends]
result = {
    "seed": seed,
    "p_wrong_goal": p,
    "operators": n_ops,
    "episodes_per_operator": n_eps,
    "episodes": int(demos.n_episodes),
    "frames": int(demos.n_frames),
    "planted": int(planted.sum()),
    "dropped": int(dropped.sum()),
    "true_positives": tp,
    "precision": tp / max(int(dropped.sum()), 1),
    "recall": tp / max(int(planted.sum()), 1),
    "threshold_high": thresholds["high"],
    "episode_score_planted_median": float(np.nanmedian(episode[planted]))
    if planted.any()
    else None,
    "episode_score_others_max": float(np.nanmax(episode[~planted])),
    "planted_success": float(
        np.mean([m["success"] for m, b in zip(demos.episode_meta, planted) if b])
    )
    if planted.any()
    else None,
    "obstructive_share_planted": float(
        np.mean((mistake == MISTAKE_OBSTRUCTIVE)[np.repeat(planted, np.diff(ends))])
    )
    if planted.any()
    else None,
    "seconds": time.time() - start,
}
print(json.dumps(result, indent=1), flush=True)
with open(out, "w") as f:
    json.dump(result, f, indent=1)
