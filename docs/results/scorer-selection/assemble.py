"""Print the README's tables from measure.py's JSON files (one per half of the operators).

Usage: ``python docs/results/scorer-selection/assemble.py TASK=a.json,b.json [TASK=...]``
"""

from __future__ import annotations

import json
import sys

import numpy as np


def main() -> None:
    for spec in sys.argv[1:]:
        task, files = spec.split("=")
        runs = [json.load(open(f)) for f in files.split(",")]
        print(f"\n### {task}\n")
        print("| operator | default AUROC | auto AUROC | difference | chosen | held-out loss "
              "64/500, 128/1000, 256/2000 |")  # fmt: skip
        print("|---|---|---|---|---|---|")
        diffs, seconds = [], {"default": 0.0, "auto": 0.0, "selection": 0.0}
        for run in runs:
            groups = run["auto"]["scorer_capacity"]["groups"]
            for op, d in run["default"]["operators"].items():
                a = run["auto"]["operators"][op]
                diffs.append(a["auroc"] - d["auroc"])
                losses = ", ".join(f"{x:.4f}" for x in groups[op]["heldout_loss"])
                print(f"| {op} | {d['auroc']:.3f} | {a['auroc']:.3f} | {diffs[-1]:+.3f} | "
                      f"{groups[op]['chosen_name']} | {losses} |")  # fmt: skip
            seconds["default"] += run["default"]["seconds"]
            seconds["auto"] += run["auto"]["seconds"]
            seconds["selection"] += run["auto"]["scorer_capacity"]["seconds"]
        d = np.array(diffs)
        mean_default = np.mean([a for r in runs for a in _aurocs(r, "default")])
        mean_auto = np.mean([a for r in runs for a in _aurocs(r, "auto")])
        print(f"| mean of operators | {mean_default:.3f} | {mean_auto:.3f} | {d.mean():+.3f} "
              f"± {d.std(ddof=1) / np.sqrt(len(d)):.3f} (SE over {len(d)}) | | |")  # fmt: skip
        pooled = [(r["default"]["auroc_pooled"], r["auto"]["auroc_pooled"]) for r in runs]
        print(f"\npooled within each half (default, auto): {pooled}")
        print(f"better {int((d > 0).sum())}, worse {int((d < 0).sum())} of {len(d)}")
        ratio = seconds["auto"] / seconds["default"]
        print(f"seconds: default {seconds['default']:.0f}, auto {seconds['auto']:.0f} "
              f"(selection {seconds['selection']:.0f}), ratio x{ratio:.1f}")  # fmt: skip


def _aurocs(run: dict, arm: str) -> list[float]:
    return [v["auroc"] for v in run[arm]["operators"].values()]


if __name__ == "__main__":
    main()
