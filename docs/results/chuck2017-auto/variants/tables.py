"""Print the variants' numbers of a report folder as Markdown rows (for variants/README.md).

Run: ``python tables.py REPORT_DIR`` (a folder write_report wrote: its results.json).
"""

import json
import sys
from pathlib import Path

doc = json.loads((Path(sys.argv[1]) / "results.json").read_text())
summary = doc["summary"]
auto = summary["auto"]


def pts(d, key="mean"):
    return f"{100 * d[key]:+.1f}"


def ci(d):
    return f"[{pts(d, 'ci_low')}, {pts(d, 'ci_high')}]"


base = summary["success"]["baseline"]["mean"]
print("units", summary["n_units"], "baseline", f"{100 * base:.1f}")
oracle = summary["difference_to_baseline"].get("oracle")
if oracle:
    print("oracle", pts(oracle), f"± {100 * oracle['se']:.1f}", ci(oracle))
print("planted", auto.get("planted_episodes"), "of", auto.get("episodes"))
for row in auto["variants"].values():
    d, vs = row["difference"], row["versus_auto"]
    share = row["share_of_oracle_gain"]
    print(
        f"| {row['label']} | {pts(d)} ± {100 * d['se']:.1f} | {ci(d)} | "
        f"{'-' if share is None else f'{100 * share:.0f}%'} | "
        f"{'-' if vs is None else pts(vs) + ' ' + ci(vs)} | "
        f"{100 * row['flagged_share']:.1f} | {100 * row['removed_share']:.1f} | "
        f"{row['precision']:.2f} | {row['recall']:.2f} | {row['rounds']:.1f} | "
        f"{row['planted_dropped']} / {row['good_dropped']} | {row['same_as_auto_units']} |"
    )
