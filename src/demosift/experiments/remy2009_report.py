"""The Remy et al. reproduction's report: tables beside the paper's, figures, Markdown and HTML.

:func:`write_remy2009_report` writes, atomically, a folder with ``README.md``, ``index.html``
(self-contained: figures embedded), ``results.json`` (every number, recomputable), ``config.json``
and ``figures/*.png``:

- ``fig05_good_demo.png`` / ``fig06_bad_demo.png``: end-effector paths of a good and a bad
  demonstration (the paper's figures 5 and 6);
- ``fig12_candidate_sets_b1.png`` / ``fig13_candidate_sets_b2.png``: the CBF graphs (edges = pairs
  the test did not reject) and candidate sets of each behaviour (figures 12 and 13);
- ``fig14_rollout_C.png`` / ``fig15_rollout_E.png``: a rollout of the networks trained on sets C
  and E from the same target (figures 14 and 15);
- ``success_rates.png``: Table III as bars with 95% intervals, ours beside the paper's.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from demosift.experiments.document import Document, Section
from demosift.experiments.document import Figure as DocFigure
from demosift.experiments.document import Table as DocTable
from demosift.experiments.remy2009 import (
    PAPER_EQUIVALENT,
    PAPER_TABLE1,
    PAPER_TABLE2,
    PAPER_TABLE3,
    Remy2009Results,
)

Table = tuple[list[str], list[list[str]]]


def _pm(mean: float, std: float, digits: int = 1, n: int = 1) -> str:
    return f"{mean:.{digits}f}" if n < 2 else f"{mean:.{digits}f} ± {std:.{digits}f}"


# ------------------------------------------------------------------------------ tables
def table1(results: Remy2009Results) -> Table:
    t = results.table1()
    n = len(results.runs)
    header = [
        "Behaviour",
        "Type I (α) ours",
        "paper",
        "Type II (β) ours",
        "paper",
        "seeds with the exact split",
    ]
    if results.config.alpha_ablation is not None:
        header += [f"ablation p < {results.config.alpha_ablation}: Type I / Type II"]
    majority = "majority" in t[1]
    if majority:
        header += [
            "majority rule: Type I",
            "majority rule: Type II",
            "seeds with Type I 0 and Type II <= 1: paper's rule / majority rule",
        ]
    rows = []
    for b in (1, 2):
        r = t[b]
        p = PAPER_TABLE1[b]
        row = [
            str(b),
            f"{_pm(r['type_i_mean'], r['type_i_std'], 2, n)} / {r['n_good']}"
            f" (per seed {', '.join(str(int(v)) for v in r['type_i'])})",
            f"{p['type_i'][0]}/{p['type_i'][1]}",
            f"{_pm(r['type_ii_mean'], r['type_ii_std'], 2, n)} / {r['n_bad']}"
            f" (per seed {', '.join(str(int(v)) for v in r['type_ii'])})",
            f"{p['type_ii'][0]}/{p['type_ii'][1]}",
            f"{r['exact']} of {n}",
        ]
        if "alpha" in r:
            row.append(f"{r['alpha']['type_i_mean']:.2f} / {r['alpha']['type_ii_mean']:.2f}")
        if majority:
            m = r["majority"]
            row += [
                f"{_pm(m['type_i_mean'], m['type_i_std'], 2, n)} / {r['n_good']}"
                f" (per seed {', '.join(str(int(v)) for v in m['type_i'])})",
                f"{_pm(m['type_ii_mean'], m['type_ii_std'], 2, n)} / {r['n_bad']}"
                f" (per seed {', '.join(str(int(v)) for v in m['type_ii'])})",
                f"{r['target_met']} / {m['target_met']} of {n}",
            ]
        rows.append(row)
    return header, rows


PHASE_TEXT = (
    'The same demonstrations with the phase distance (`statistic="phase"`: every '
    "demonstration's camera features and actions resampled to 50 instants of its own duration, "
    "the root mean square difference at a common phase) in place of the 2-D KS statistic, under "
    "the paper's rule (pairs at or below the median distance, sets = connected components), the "
    "majority rule, the robust outlier rule (mean distance above the median by more than 3 "
    "scaled MADs) and, in runs that have it, the Gamma-null rule (mean distance improbable, "
    "p < 0.05 / 12, under a Gamma fitted to the lower half of the mean distances). The rule "
    "trained on (`CBF1-P`, `E-P`) is marked; it was chosen on the pilot "
    "seeds 0-9 before these seeds were run."
)


def table1_phase(results: Remy2009Results) -> Table | None:
    """Table I with the phase distance, one row per behaviour and set rule (None: not run)."""
    t = results.table1()
    if "phase" not in t[1]:
        return None
    n = len(results.runs)
    trained = results.config.phase_rule
    header = [
        "Behaviour",
        "set rule",
        "Type I (α)",
        "Type II (β)",
        "seeds with the exact split",
        "seeds with Type I 0 and Type II <= 1",
    ]
    names = {"components": "paper's (median, components)", "majority": "majority",
             "outlier": "outlier (median + 3 MAD)",
             "gamma_null": "gamma null (p < 0.05 / E)"}  # fmt: skip
    rows = []
    for b in (1, 2):
        for rule, m in t[b]["phase"].items():
            rows.append(
                [
                    str(b),
                    names.get(rule, rule) + (" (trained)" if rule == trained else ""),
                    f"{_pm(m['type_i_mean'], m['type_i_std'], 2, n)} / {t[b]['n_good']}"
                    f" (per seed {', '.join(str(int(v)) for v in m['type_i'])})",
                    f"{_pm(m['type_ii_mean'], m['type_ii_std'], 2, n)} / {t[b]['n_bad']}"
                    f" (per seed {', '.join(str(int(v)) for v in m['type_ii'])})",
                    f"{m['exact']} of {n}",
                    f"{m['target_met']} of {n}",
                ]
            )
    return header, rows


def table2(results: Remy2009Results) -> Table:
    t = results.table2()
    n = len(results.runs)
    header = ["Set", "paper set", "Tolerance"]
    header += [f"learn rate {a} % ours (paper)" for a in "XYZ"]
    header += [f"MSE {a} ours (paper)" for a in "XYZ"]
    rows = []
    for name in results.set_names():
        paper = PAPER_TABLE2.get(PAPER_EQUIVALENT[name], {})
        for tol, v in t[name].items():
            p = paper.get(tol)
            row = [name, PAPER_EQUIVALENT[name], f"{tol:g}"]
            for a in range(3):
                ours = _pm(v["learn_rate_mean"][a], v["learn_rate_std"][a], 1, n)
                row.append(f"{ours} ({p[a]:.1f})" if p else ours)
            for a in range(3):
                ours = _pm(v["mse_mean"][a], v["mse_std"][a], 4, n)
                row.append(f"{ours} ({p[3 + a]:.3f})" if p else ours)
            rows.append(row)
    return header, rows


def table3(results: Remy2009Results) -> Table:
    t = results.table3()
    n = len(results.runs)
    header = [
        "Set",
        "trained on",
        "ours, paper-size test (rate; successes per seed)",
        "paper",
        f"ours, {results.config.rollouts} targets x {n} seeds (pooled rate, 95% CI)",
        "spread over seeds (std)",
    ]
    rows = []
    for name in results.set_names():
        r = t[name]
        ps, lg = r["paper_size"], r["large"]
        traj = results.runs[0]["sets"][name]["trajectories"]
        paper = PAPER_TABLE3[PAPER_EQUIVALENT[name]]
        per_seed = ", ".join(f"{s}/{ps['n']}" for s in ps["successes"])
        rows.append(
            [
                name,
                f"{results.runs[0]['sets'][name]['role']} ({len(traj)} demos in seed "
                f"{results.runs[0]['seed']})",
                f"{100 * ps['rate_mean']:.0f}% ({per_seed})",
                f"{paper[0]}/{paper[1]} = {100 * paper[0] / paper[1]:.0f}%",
                f"{100 * lg['rate_pooled']:.1f}% [{100 * lg['ci95'][0]:.1f}, "
                f"{100 * lg['ci95'][1]:.1f}]",
                f"{100 * lg['rate_std']:.1f} pts",
            ]
        )
    return header, rows


def table_outcomes(results: Remy2009Results) -> Table:
    kinds = ("grasped", "missed", "out_of_view", "timeout")
    header = ["Set", *(f"{k} (%)" for k in kinds), "median steps of successes"]
    rows = []
    for name in results.set_names():
        seen = [k for r in results.runs for k in r["sets"][name]["outcome_kinds"]]
        steps = [
            s
            for r in results.runs
            for s, ok in zip(r["sets"][name]["steps"], r["sets"][name]["outcomes"])
            if ok
        ]
        rows.append(
            [name]
            + [f"{100 * seen.count(k) / max(len(seen), 1):.1f}" for k in kinds]
            + [f"{np.median(steps):.0f}" if steps else "-"]
        )
    return header, rows


def table_paired(results: Remy2009Results) -> Table:
    header = ["Difference (same targets)", "success difference, pooled", "SE", "rollouts"]
    rows = [
        [k, f"{100 * v['mean']:+.1f} pts", f"{100 * v['se']:.1f}", str(v["n"])]
        for k, v in results.paired_differences().items()
    ]
    return header, rows


RANKING_TEXT = (
    "CBF's episode score (mean D to the other episodes of the behaviour) ranked against the "
    "expert's labels, from the same D matrices. A high AUROC with a poor Table I means the 2-D "
    "KS statistic separates the demonstrations but the graph rule (an edge for every pair at "
    "or below the median D, sets = connected components) lets a bad demonstration join "
    "through a single close good one."
)


def table_ranking(results: Remy2009Results) -> Table:
    t = results.score_ranking()
    header = [
        "Behaviour",
        "AUROC of the mean-D score, bad vs good (mean ± std; per seed)",
        "seeds whose 3 top scores are the bad demos",
        "median D good-good / good-bad / threshold (per seed)",
    ]
    phase = "phase_auroc_mean" in t[1]
    if phase:
        header += [
            "phase distance: AUROC (per seed)",
            "phase distance: seeds whose 3 top scores are the bad demos",
        ]
    rows = []
    for b in (1, 2):
        r = t[b]
        n = len(r["per_seed"])
        extra = []
        if phase:
            extra = [
                f"{_pm(r['phase_auroc_mean'], r['phase_auroc_std'], 2, n)} ("
                + ", ".join(f"{row['phase_auroc']:.2f}" for row in r["per_seed"])
                + ")",
                f"{sum(row['phase_bad_are_top'] for row in r['per_seed'])} of {n}",
            ]
        rows.append(
            [
                str(b),
                f"{_pm(r['auroc_mean'], r['auroc_std'], 2, n)} ("
                + ", ".join(f"{row['auroc']:.2f}" for row in r["per_seed"])
                + ")",
                f"{sum(row['bad_are_top'] for row in r['per_seed'])} of {n}",
                "; ".join(
                    f"{row['median_d_good_good']:.3f} / {row['median_d_good_bad']:.3f} / "
                    f"{row['threshold']:.3f}"
                    for row in r["per_seed"]
                    if row["threshold"] is not None
                ),
            ]
            + extra
        )
    return header, rows


def table_cbf_runs(results: Remy2009Results) -> Table:
    header = ["Seed", "Behaviour", "median D", "candidate sets (trajectory numbers)", "kept"]
    rows = []
    for r in results.runs:
        for b in (1, 2):
            c = r["cbf"][b]
            sets = "; ".join("{" + ", ".join(map(str, s)) + "}" for s in c["candidate_sets"])
            thr = c["threshold_value"]
            rows.append(
                [
                    str(r["seed"]),
                    str(b),
                    "-" if thr is None else f"{thr:.3f}",
                    sets,
                    ", ".join(map(str, c["kept"])),
                ]
            )
    return header, rows


# ------------------------------------------------------------------------------ figures
def _plot_path(ax, path: np.ndarray, label: str, color: str) -> None:
    ax.plot(path[:, 0], path[:, 1], path[:, 2], color=color, label=label)
    ax.scatter(*path[0], color=color, marker="o", s=20)
    ax.scatter(*path[-1], color=color, marker="x", s=40)


def figure_demo(results: Remy2009Results, trajectory: int, path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    demo = results.runs[0]["examples"]["demos"][trajectory]
    ee = np.asarray(demo["ee"])
    fig = plt.figure(figsize=(9, 4))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    _plot_path(
        ax, ee, f"trajectory {trajectory}", "tab:blue" if demo["label"] == "good" else "tab:red"
    )
    ax.scatter(*demo["target"], -26.0, color="k", marker="*", s=60, label="object")
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    ax.set_zlabel("z (cm)")
    ax.legend(loc="upper left", fontsize=7)
    ax2 = fig.add_subplot(1, 2, 2)
    t = np.arange(len(ee)) / 10.0
    for k, name in enumerate("xyz"):
        ax2.plot(t, ee[:, k], label=name)
    ax2.set_xlabel("time (s)")
    ax2.set_ylabel("position (cm)")
    ax2.legend(fontsize=7)
    fig.suptitle(f"{title}: {len(ee)} steps ({len(ee) / 10:.1f} s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_graph(results: Remy2009Results, behaviour: int, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = results.runs[0]["cbf"][behaviour]
    traj = c["trajectories"]
    labels = dict(zip(traj, c["labels"]))
    adj = np.asarray(c["adjacency"], bool)
    pos: dict[int, tuple[float, float]] = {}
    x0 = 0.0
    for s in c["candidate_sets"]:
        r = 0.0 if len(s) == 1 else 0.4 + 0.08 * len(s)
        for k, t in enumerate(s):
            a = 2 * np.pi * k / len(s)
            pos[t] = (x0 + r * np.cos(a), r * np.sin(a))
        x0 += 2 * r + 1.0
    fig, ax = plt.subplots(figsize=(max(5, 0.9 * x0 + 1), 4))
    for i, ti in enumerate(traj):
        for j, tj in enumerate(traj):
            if j > i and adj[i, j]:
                ax.plot(*zip(pos[ti], pos[tj]), color="0.6", lw=0.8, zorder=1)
    for t, (x, y) in pos.items():
        good = labels[t] == "good"
        ax.scatter(
            x,
            y,
            s=420,
            color="tab:blue" if good else "tab:red",
            zorder=2,
            edgecolor="k",
            linewidth=2 if t in c["kept"] else 0.5,
        )
        ax.text(x, y, str(t), ha="center", va="center", color="w", fontsize=9, zorder=3)
    ax.set_aspect("equal")
    ax.axis("off")
    kept = ", ".join(map(str, c["kept"]))
    ax.set_title(
        f"Behaviour {behaviour}, seed {results.runs[0]['seed']}: CBF candidate sets\n"
        f"blue = good, red = bad; thick outline = kept ({kept})",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_rollout(results: Remy2009Results, set_name: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = results.runs[0]
    entry = run["sets"][set_name]
    b = entry["behaviour"]
    p = np.asarray(entry["example_paths"][0])
    target = run["examples"]["targets"][b][0]
    outcome = entry["outcome_kinds"][0]
    fig = plt.figure(figsize=(5, 4))
    ax = fig.add_subplot(projection="3d")
    _plot_path(ax, p, f"network trained on {set_name}", "tab:green")
    ax.scatter(*target, -26.0, color="k", marker="*", s=60, label="object")
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    ax.set_zlabel("z (cm)")
    ax.legend(fontsize=7)
    ax.set_title(f"Set {set_name}: {outcome}, execution time {(len(p) - 1) / 10:.1f} s", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_success(results: Remy2009Results, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = results.table3()
    names = results.set_names()
    ours = [100 * t[n]["large"]["rate_pooled"] for n in names]
    lo = [100 * (t[n]["large"]["rate_pooled"] - t[n]["large"]["ci95"][0]) for n in names]
    hi = [100 * (t[n]["large"]["ci95"][1] - t[n]["large"]["rate_pooled"]) for n in names]
    paper = [
        100 * PAPER_TABLE3[PAPER_EQUIVALENT[n]][0] / PAPER_TABLE3[PAPER_EQUIVALENT[n]][1]
        for n in names
    ]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.bar(x - 0.2, ours, 0.4, yerr=[lo, hi], capsize=3, label="ours (pooled, 95% CI)")
    ax.bar(x + 0.2, paper, 0.4, label="paper (9 or 12 robot tests)", color="0.6")
    ax.set_xticks(x, names)
    ax.set_ylabel("grasp success (%)")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ------------------------------------------------------------------------------ documents
_SELECT_TEXT = {
    "train": "training MSE (the paper's criterion)",
    "heldout": "held-out MSE (folds of demonstrations left out)",
    "rollout": "closed-loop grasps from the training demonstrations' own situations (ours)",
}
_COMBINE_TEXT = {
    "best": "one network per axis kept, by",
    "mean": "each axis driven by the mean of every restart's network (ours), each chosen by",
}


def _sections(results: Remy2009Results, figures: dict[str, Path]) -> list[tuple[str, list[Any]]]:
    cfg = results.config
    n = len(results.runs)
    intro = (
        f"Simulated reproduction of Remy, Park & Howard (coherence-based filtering, CBF) on "
        f"`demosift/ReachGrasp-v0`: {n} seed(s) of data generation ({list(cfg.seeds)}), "
        f"{cfg.n_good} good + {cfg.n_bad} bad expert demonstrations per behaviour, CBF with "
        f"{json.dumps(cfg.cbf)}, three per-axis networks ({cfg.n_hidden} hidden sigmoid units, "
        f"learning rate {cfg.learning_rate}, {cfg.epochs} epochs, batch {cfg.batch_size}, "
        f"grasp rule {cfg.grasp_rule!r}; {cfg.n_restarts} seeded network(s) per axis and "
        f"tolerance, {_COMBINE_TEXT[cfg.combine]} {_SELECT_TEXT[cfg.select_by]}), "
        f"rollouts from random targets in the 15 x 10 cm area (the paper's {cfg.rollouts_paper} "
        f"and {cfg.rollouts} per set and seed). Ours are means ± standard deviations over seeds; "
        "the paper's numbers are in parentheses or in their own column. The paper's sets were "
        "measured on one physical robot with one data set; ours on a simulator, so only the "
        "direction and rough size of the effects can be compared."
    )
    timing = ", ".join(f"{k} {v:.1f} s" for k, v in results.timings.items())
    return [
        ("Setup", [intro, f"Time spent: {timing}."]),
        ("Table I: CBF errors by behaviour", [table1(results)]),
        *(
            [("Table I with the phase distance", [PHASE_TEXT, phase_table])]
            if (phase_table := table1_phase(results)) is not None
            else []
        ),
        ("CBF candidate sets per seed", [table_cbf_runs(results)]),
        (
            "Does the statistic see the bad demonstrations?",
            [
                RANKING_TEXT,
                table_ranking(results),
            ],
        ),
        (
            "Table II: learning rates and errors",
            [
                "Learn rate = % of training samples within the tolerance; MSE in cm² per step², "
                "the actions' units (the paper does not state its output scaling, so only the "
                "ordering of sets is comparable).",
                table2(results),
            ],
        ),
        (
            "Table III: success rates",
            [
                table3(results),
                "How the rollouts ended (all seeds and targets pooled):",
                table_outcomes(results),
                "Paired differences on the same targets and seeds:",
                table_paired(results),
            ],
        ),
        ("Figures", [("figure", k, p) for k, p in figures.items()]),
    ]


FIGURE_CAPTIONS = {
    "fig05": "Figure 5 analogue: a good demonstration (behaviour 1).",
    "fig06": "Figure 6 analogue: a bad demonstration with extra x, y, z motion (behaviour 1).",
    "fig12": "Figure 12 analogue: CBF candidate sets, behaviour 1 (edges: not rejected).",
    "fig13": "Figure 13 analogue: CBF candidate sets, behaviour 2.",
    "fig14": "Figure 14 analogue: the network trained on C, one rollout.",
    "fig15": "Figure 15 analogue: the network trained on E, same target.",
    "success": "Table III as bars: our pooled success with 95% Wilson intervals; the paper's.",
}


def report_document(results: Remy2009Results, figures: dict[str, Path], root: Path) -> Document:
    """The report's sections as a :class:`~demosift.experiments.document.Document`."""
    sections = []
    for title, items in _sections(results, figures):
        blocks: list[Any] = []
        for item in items:
            if isinstance(item, str):
                blocks.append(item)
            elif isinstance(item, tuple) and item and item[0] == "figure":
                _, key, p = item
                caption = FIGURE_CAPTIONS.get(key, key)
                blocks.append(DocFigure(Path(p).relative_to(root).as_posix(), caption))
            else:
                header, rows = item
                blocks.append(DocTable(list(header), [list(r) for r in rows]))
        sections.append(Section(title, blocks))
    return Document("Reproduction: Remy et al., coherence-based filtering (simulated)", sections)


def load_remy2009_results(path: str | Path) -> Remy2009Results:
    """Read ``results.json`` back (a report folder or the file itself)."""
    path = Path(path)
    if path.is_dir():
        path = path / "results.json"
    return Remy2009Results.from_dict(json.loads(path.read_text()))


def write_remy2009_report(
    results: Remy2009Results, out_dir: str | Path, *, overwrite: bool = False
) -> Path:
    """Write the report folder atomically; returns its path (see the module docstring)."""
    from demosift.data.atomic import atomic_directory

    out_dir = Path(out_dir)
    with atomic_directory(out_dir, overwrite=overwrite) as tmp:
        fig_dir = tmp / "figures"
        fig_dir.mkdir()
        figures = {
            "fig05": figure_demo(
                results, 1, fig_dir / "fig05_good_demo.png", "Good demonstration 1"
            ),
        }
        bad_b1 = [
            t
            for t, d in results.runs[0]["examples"]["demos"].items()
            if d["label"] == "bad" and d["behaviour"] == 1
        ]
        if bad_b1:
            figures["fig06"] = figure_demo(
                results, bad_b1[0], fig_dir / "fig06_bad_demo.png", f"Bad demonstration {bad_b1[0]}"
            )
        figures["fig12"] = figure_graph(results, 1, fig_dir / "fig12_candidate_sets_b1.png")
        figures["fig13"] = figure_graph(results, 2, fig_dir / "fig13_candidate_sets_b2.png")
        figures["fig14"] = figure_rollout(results, "C", fig_dir / "fig14_rollout_C.png")
        figures["fig15"] = figure_rollout(results, "E", fig_dir / "fig15_rollout_E.png")
        figures["success"] = figure_success(results, fig_dir / "success_rates.png")
        (tmp / "results.json").write_text(json.dumps(results.to_dict()))
        (tmp / "config.json").write_text(json.dumps(results.config.to_dict(), indent=2))
        report_document(results, figures, tmp).write(tmp)
    return out_dir
