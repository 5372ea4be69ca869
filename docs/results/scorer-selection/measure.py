"""Every-frame AUROC of the low-confidence scores, default network vs ``scorer_capacity="auto"``.

Dev data only (part extraction data seed 100, FetchPush data seed 100; the report seeds 0-2 are
never read). The protocol's every-frame scoring (:func:`demosift.experiments.chuck2017.run.
score_dataset` with ``every_frame=True``): state MLP, K = 11 folds per operator, no test fold,
``seed`` = the data seed. One half of the operators per process (each run under 10 minutes on
the shared machine); the arms run one after another in the same process, so their wall times
are a side-by-side ratio.

Usage::

    OMP_NUM_THREADS=1 PYTHONPATH=src python docs/results/scorer-selection/measure.py
        DATA.h5 SEED OPERATORS(0,1,2,3) OUT.json [ARMS: default,auto,fixed2]

``fixedN``: every operator scored with ladder candidate N (for judging the rule's choice);
``recipe``: with FetchPush's policy recipe, 256 x 256 / 4,000 steps (is capacity the limit?).
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import torch

torch.set_num_threads(1)

from demosift.clean.action_error import action_scale, normalised_squared_error  # noqa: E402
from demosift.clean.confidence import LowConfidenceCorrection  # noqa: E402
from demosift.clean.scoring import Candidate, ladder  # noqa: E402
from demosift.data.io import load  # noqa: E402
from demosift.data.labels import MISTAKE_JITTER, MISTAKE_OBSTRUCTIVE  # noqa: E402
from demosift.experiments.stats import auroc  # noqa: E402


def main() -> None:
    path, seed, ops, out = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
    arms = (sys.argv[5] if len(sys.argv) > 5 else "default,auto").split(",")
    full = load(path, lazy=False)
    scale = action_scale(full.actions, method="std")  # the whole data seed's scale
    groups = full.group_indices("operator")
    names = [list(groups)[int(i)] for i in ops.split(",")]
    demos = full.select(np.concatenate([groups[n] for n in names]))
    mistake = np.asarray(demos.annotations["mistake"])
    obstructive = mistake == MISTAKE_OBSTRUCTIVE
    not_jitter = mistake != MISTAKE_JITTER  # obstructive against correct frames only
    result: dict = {"data": path, "seed": seed, "operators": names, "frames": demos.n_frames}
    for arm in arms:
        kwargs: dict = dict(n_folds=11, group_by="operator", make_policy="mlp", seed=seed)
        if arm == "auto":
            kwargs["scorer_capacity"] = "auto"
        elif arm.startswith("fixed") or arm == "recipe":
            # recipe: FetchPush's evaluated-policy recipe (256 x 256, 4,000 steps), a diagnostic
            cand = Candidate((256, 256), 4000) if arm == "recipe" else ladder()[int(arm[5:])]
            kwargs.update(make_policy=cand.factory(), train_kwargs=cand.train_kwargs(None))
        t = time.perf_counter()
        report = LowConfidenceCorrection(threshold="null", treatment="none", **kwargs).score(demos)
        seconds = time.perf_counter() - t
        scores = normalised_squared_error(
            np.asarray(report.arrays["heldout_predictions"], np.float64), demos.actions, scale
        )
        group = report.arrays["group"]
        cv = report.info["cross_validation"]
        per_op = {}
        for g, name in enumerate(cv["group_names"]):
            rows = group == g
            per_op[name] = {
                "auroc": auroc(scores[rows], obstructive[rows]),
                "auroc_without_jitter_frames": auroc(
                    scores[rows & not_jitter], obstructive[rows & not_jitter]
                ),
                "train_error": float(np.mean(cv["train_errors"][g])),
                "heldout_error": float(np.mean(cv["heldout_errors"][g])),
            }
        result[arm] = {
            "seconds": seconds,
            "auroc_pooled": auroc(scores, obstructive),
            "auroc_mean_over_operators": float(np.mean([v["auroc"] for v in per_op.values()])),
            "operators": per_op,
            "scorer_capacity": report.info["scorer_capacity"],
        }
        print(arm, f"{seconds:.0f}s", "pooled", round(result[arm]["auroc_pooled"], 3),
              {k: round(v["auroc"], 3) for k, v in per_op.items()}, flush=True)  # fmt: skip
        if arm == "auto" and report.info["scorer_capacity"].get("applied"):
            print({k: v["chosen_name"] for k, v in
                   report.info["scorer_capacity"]["groups"].items()}, flush=True)  # fmt: skip
    with open(out, "w") as f:
        json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
