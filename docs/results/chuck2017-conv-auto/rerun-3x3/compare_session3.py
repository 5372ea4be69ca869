"""Training seed 0 of this run against session 3's one-seed conv run on the same data.

Run: ``python compare_session3.py results.json``; per treatment, how many of the 24 units have
rollouts identical to session 3's (``../results.json``).
"""

import json
import sys
from pathlib import Path

import numpy as np


def key(run: dict) -> tuple:
    """A run's identity: unit, treatment and training seed."""
    return (run["data_seed"], run["operator"], run["treatment"], run["train_seed"])


def main() -> None:
    new = json.loads(Path(sys.argv[1]).read_text())
    old = json.loads((Path(__file__).parent.parent / "results.json").read_text())
    before = {key(r): r for r in old["runs"]}
    for treatment in sorted({r["treatment"] for r in new["runs"]}):
        same, moved = 0, []
        for r in new["runs"]:
            if r["treatment"] != treatment or r["train_seed"] != 0 or key(r) not in before:
                continue
            if r["successes"] == before[key(r)]["successes"]:
                same += 1
            else:
                moved.append(np.mean(r["successes"]) - np.mean(before[key(r)]["successes"]))
        mean = np.mean(moved) if moved else 0.0
        print(f"{treatment}: {same} units identical, {len(moved)} differ (mean {mean:+.3f})")


if __name__ == "__main__":
    main()
