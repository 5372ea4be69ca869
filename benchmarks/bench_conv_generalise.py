"""Does the conv policy generalise better with augmentation or weight decay? (issue 10 item 8)

Run: ``python benchmarks/bench_conv_generalise.py [--operators 1] [--iterations 500]``
(about 5-15 minutes on 2 shared cores; ``--data sim.h5`` reuses a simulated dataset,
``--save-data sim.h5`` writes one).

Data: ``--operators`` simulated operators x 60 episodes of ``demosift/PartExtraction-v0`` at
64 x 64 pixels (``simulate_demonstrations``, seed 0), each with the simulator's labelled human
mistakes. Per setting, ``cross_val_predict(groups="operator", n_folds=11)`` (the paper's
12 folds of 5, the last held out as a test fold), the same seeds and folds for every setting,
``--iterations`` steps of 64 frames: the fold models' mean training error (their own frames),
held-out error (the fold they did not see: what low-confidence scoring uses) and test-fold
error, and the held-out / training ratio (1 = no overfitting); plus the AUROC of the raw
held-out error against the ``obstructive`` labels (does the score still find the mistakes?).

Settings: ``baseline`` (no augmentation, ``random_shift=0``), ``shift4`` (DrQ random shift of
4 pixels, ``random_shift=4``: the conv default since issue 10), ``wd1e-3`` (Adam weight decay
1e-3), ``shift4+wd1e-3``.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from demosift.data.labels import MISTAKE_OBSTRUCTIVE
from demosift.policies import cross_val_predict

SETTINGS = {
    "baseline": {"random_shift": 0},
    "shift4": {"random_shift": 4},
    "wd1e-3": {"random_shift": 0, "weight_decay": 1e-3},
    "shift4+wd1e-3": {"random_shift": 4, "weight_decay": 1e-3},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--operators", type=int, default=1)
    parser.add_argument("--iterations", type=int, default=500)
    parser.add_argument("--data")
    parser.add_argument("--save-data")
    parser.add_argument("--settings", default=",".join(SETTINGS))
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.data:
        from demosift.data import load

        demos = load(args.data, lazy=False)
    else:
        from demosift.sim.operators import simulate_demonstrations

        start = time.perf_counter()
        demos = simulate_demonstrations(args.operators, 60, image_size=64, seed=0, n_jobs=1)
        print(f"simulated {demos.n_episodes} episodes in {time.perf_counter() - start:.0f} s")
        if args.save_data:
            demos.save(args.save_data)
    from sklearn.metrics import roc_auc_score

    mistake = demos.annotations.get("mistake")
    print(f"{demos.n_episodes} episodes, {demos.n_frames} frames; {args.iterations} steps")
    rows = []
    for name in args.settings.split(","):
        start = time.perf_counter()
        cv = cross_val_predict(
            demos, "conv", n_folds=11, seed=0, groups="operator",
            train_kwargs={"iterations": args.iterations, **SETTINGS[name]},
        )  # fmt: skip
        seconds = time.perf_counter() - start
        train, held, test = (
            float(np.nanmean(a)) for a in (cv.train_errors, cv.heldout_errors, cv.test_errors)
        )
        auroc = None
        if mistake is not None:
            ok = ~np.isnan(cv.cv_error)
            labels = np.asarray(mistake)[ok] == MISTAKE_OBSTRUCTIVE
            if 0 < labels.sum() < len(labels):
                auroc = float(roc_auc_score(labels, cv.cv_error[ok]))
        rows.append(dict(setting=name, train=train, heldout=held, test=test, ratio=held / train,
                         auroc=auroc, seconds=seconds))  # fmt: skip
        shown = "n/a" if auroc is None else f"{auroc:.3f}"
        print(
            f"  {name:14s} train {train:.4f}  held-out {held:.4f}  test {test:.4f}  "
            f"held-out/train {held / train:5.2f}  AUROC {shown}  {seconds:.0f} s",
            flush=True,
        )
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
