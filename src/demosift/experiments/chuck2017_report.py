"""Tables, figures and the written report of the Chuck et al. 2017 reproduction.

Every number printed here is computed from a :class:`~demosift.experiments.chuck2017.
Chuck2017Results` (``results.json`` + ``curves.npz``); nothing is typed in except the paper's own
numbers, which are labelled as the paper's.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from demosift.data.atomic import atomic_file
from demosift.errors import ConfigError
from demosift.experiments.chuck2017 import (
    PAPER_DIFFERENCE,
    PAPER_SUCCESS,
    PAPER_TRAINING_ERROR,
    Chuck2017Results,
    get_treatment,
    runs_table,
)
from demosift.experiments.document import Bullets, Document, Figure, Section, Table
from demosift.experiments.stats import estimate, paired_difference

#: Below this many units (operator x data seed) a difference gets no helped/hurt verdict.
MIN_UNITS_FOR_VERDICT = 5

FIGURES = {
    "fig1_differences.png": "Figure 1: success difference to baseline per treatment",
    "fig3_trajectories.png": "Figure 3: demonstrated paths with high-error frames",
    "fig4_cv_error.png": "Figure 4: sorted normalised cross-validation error",
    "fig5_jitter_change.png": "Figure 5: sorted normalised control change from jitter correction",
    "fig6_treatments.png": "Figure 6: alternative treatments of low-confidence frames",
    "fig7_experience.png": "Figure 7: error against the demonstration's index",
    "cutoff_sweep.png": "Jitter-correction cutoff sweep: success and training error",
    "budget_sweep.png": "Expert budget sweep of the recommended pipeline",
    "success_by_operator.png": "Success per operator and treatment",
}


def label(treatment: str) -> str:
    """The report's name of a treatment (its registered label)."""
    try:
        return get_treatment(treatment).label
    except ConfigError:  # a results file from a run with a treatment no longer registered
        return treatment


# ============================================================================ numbers
PAPER_TASK = "part_extraction"
"""The paper's task: the only one whose report sets the paper's numbers beside ours."""
TASK_TITLES = {
    PAPER_TASK: "Chuck et al. 2017 reproduced on the simulated part-extraction task",
    "fetch_push": "The Chuck et al. 2017 protocol on gymnasium-robotics' FetchPush (a second task)",
}


def summarize(results: Chuck2017Results) -> dict[str, Any]:
    """The report's tables as plain data (percent units where the paper uses them)."""
    table = runs_table(results)
    cfg = results.config
    n_units = len(next(iter(table.values()))) if table else 0
    treatments = list(table)
    success = {t: estimate(table[t]).to_dict() for t in treatments}
    diffs = {
        t: paired_difference(table[t], table["baseline"]).to_dict()
        for t in treatments
        if t != "baseline"
    }
    error_table = runs_table(results, "training_error")
    train_err = {t: estimate(error_table[t]).to_dict() for t in treatments}
    train_err_diff = {
        t: paired_difference(error_table[t], error_table["baseline"]).to_dict()
        for t in treatments
        if t != "baseline"
    }
    detection = _mean_over_operators(results, "lcc_detection")
    jitter_detection = _mean_over_operators(results, "jitter_detection")
    experience = {
        "corr_cv": _mean_value(results, "experience", "corr_cv"),
        "corr_jitter": _mean_value(results, "experience", "corr_jitter"),
    }
    sweep = []
    cutoffs = [cfg["cutoff_hz"], *cfg["cutoff_sweep"]]
    for c in sorted(set(cutoffs)):
        name = "jitter" if c == cfg["cutoff_hz"] else f"jitter@{c:g}"
        if name in table:
            sweep.append(
                {
                    "cutoff_hz": c,
                    "treatment": name,
                    "success": success[name],
                    "difference": diffs[name],
                    "training_error": train_err[name],
                }
            )
    per_seed = {}
    for s in sorted({r["train_seed"] for r in results.runs}):
        rates = [
            r["success_rate"]
            for r in results.runs
            if r["train_seed"] == s and r["treatment"] == "baseline"
        ]
        per_seed[str(s)] = float(np.mean(rates))
    per_data_seed = {}
    for d in sorted({r["data_seed"] for r in results.runs}):
        rates = [
            r["success_rate"]
            for r in results.runs
            if r["data_seed"] == d and r["treatment"] == "baseline"
        ]
        per_data_seed[str(d)] = float(np.mean(rates))
    small = n_units < 8 or cfg["n_test_states"] < 30 or cfg["n_episodes"] < 60
    demo_quality = {
        k: _mean_value(results, None, k)
        for k in ("demo_success", "share_jitter", "share_obstructive", "mean_length")
    }
    out = {
        "n_units": n_units,
        "units": "operator x data seed (success averaged over training seeds)",
        "small_sample": small,
        "success": success,
        "difference_to_baseline": diffs,
        "training_error": train_err,
        "training_error_difference": train_err_diff,
        "lcc_detection": detection,
        "jitter_detection": jitter_detection,
        "experience": experience,
        "cutoff_sweep": sweep,
        "baseline_success_per_training_seed": per_seed,
        "baseline_success_per_data_seed": per_data_seed,
        "expert_success": results.expert.get("success_rate"),
        "demonstrations": demo_quality,
        "task": cfg.get("task", PAPER_TASK),
        "paper": {
            "success": PAPER_SUCCESS,
            "difference": PAPER_DIFFERENCE,
            "training_error": PAPER_TRAINING_ERROR,
        }
        if cfg.get("task", PAPER_TASK) == PAPER_TASK
        else {"success": {}, "difference": {}, "training_error": {}},
        "wall_seconds": results.wall_seconds,
        "cutoff_hz": cfg["cutoff_hz"],
    }
    from demosift.experiments.chuck2017_auto import auto_summary

    out["auto"] = auto_summary(results, out)
    return out


def _mean_over_operators(results: Chuck2017Results, key: str) -> dict[str, float]:
    rows = [o[key] for o in results.operators if key in o]
    if not rows:
        return {}
    out = {}
    for k in rows[0]:
        vals = [r[k] for r in rows if isinstance(r.get(k), (int, float)) and r[k] is not None]
        vals = [v for v in vals if not (isinstance(v, float) and math.isnan(v))]
        if vals:
            out[k] = float(np.mean(vals))
    return out


def _mean_value(results: Chuck2017Results, key: str | None, field: str) -> float | None:
    vals = []
    for o in results.operators:
        src = o if key is None else o.get(key, {})
        v = src.get(field)
        if isinstance(v, (int, float)) and not (isinstance(v, float) and math.isnan(v)):
            vals.append(v)
    return float(np.mean(vals)) if vals else None


# ============================================================================ figures
def _fig(width: float = 6.5, height: float = 4.0):
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=110, layout="constrained")


def _save(fig, path: Path) -> Path:
    from demosift.plots import save_figure

    return save_figure(fig, path)


def make_figures(results: Chuck2017Results, summary: dict[str, Any], out: Path) -> list[str]:
    """Write every figure as PNG into ``out``; returns the file names written."""
    written = []
    diffs = summary["difference_to_baseline"]
    main = [t for t in diffs if not t.startswith("jitter@")]
    if main:
        fig = _fig(max(5.0, 0.9 * len(main) + 2), 4.0)
        ax = fig.add_subplot(1, 1, 1)
        means = [100 * diffs[t]["mean"] for t in main]
        errs = [100 * diffs[t]["se"] for t in main]
        colors = ["tab:green" if m > 0 else "tab:red" for m in means]
        ax.bar(range(len(main)), means, yerr=errs, capsize=4, color=colors, label="ours")
        paper_numbers = summary["paper"]["difference"]
        paper = [paper_numbers.get(t, (np.nan, np.nan)) for t in main]
        ax.errorbar(
            range(len(main)),
            [p[0] for p in paper],
            yerr=[p[1] for p in paper],
            fmt="D",
            color="black",
            capsize=3,
            label="paper",
        )
        ax.axhline(0, color="grey", lw=0.8)
        ax.set_xticks(range(len(main)), [label(t) for t in main], rotation=30, ha="right")
        ax.set_ylabel("success difference to baseline (points)")
        base = summary["success"]["baseline"]
        ax.set_title(
            f"Difference to baseline ({100 * base['mean']:.1f}% ± "
            f"{100 * base['se']:.1f}); bars: SE over {summary['n_units']} units"
        )
        ax.legend()
        written.append(_save(fig, out / "fig1_differences.png").name)

    paths = [k for k in results.curves if k.endswith("fig3_lcc_xy")]
    if paths:
        fig = _fig(9.5, 4.2)
        prefix = paths[0][: -len("fig3_lcc_xy")]
        for i, (tag, title) in enumerate(
            (("lcc", "high cross-validation error"), ("jc", "high jitter-correction change"))
        ):
            ax = fig.add_subplot(1, 2, i + 1)
            xy = results.curves.get(f"{prefix}fig3_{tag}_xy")
            score = results.curves.get(f"{prefix}fig3_{tag}_score")
            mistake = results.curves.get(f"{prefix}fig3_{tag}_mistake")
            if xy is None:
                continue
            ax.plot(xy[:, 0], xy[:, 1], color="black", lw=1)
            sc = ax.scatter(xy[:, 0], xy[:, 1], c=score, cmap="viridis", s=14, zorder=3)
            top = score >= np.quantile(score, 0.9)
            ax.scatter(
                xy[top, 0],
                xy[top, 1],
                s=120,
                facecolors="none",
                edgecolors="tab:blue",
                lw=1.5,
                zorder=4,
                label="top 10% score",
            )
            bad = mistake > 0
            ax.scatter(
                xy[bad, 0],
                xy[bad, 1],
                marker="x",
                color="tab:red",
                s=18,
                zorder=5,
                label="labelled mistake",
            )
            ax.set_aspect("equal")
            ax.set_title(f"{prefix.rstrip('_')}: {title}", fontsize=9)
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
            fig.colorbar(sc, ax=ax, shrink=0.8)
            ax.legend(fontsize=7, loc="best")
        written.append(_save(fig, out / "fig3_trajectories.png").name)

    for key, name, title, thr in (
        (
            "cv_error",
            "fig4_cv_error.png",
            "Sorted normalised cross-validation error",
            summary["lcc_detection"].get("threshold"),
        ),
        (
            "jitter_change",
            "fig5_jitter_change.png",
            "Sorted normalised control change (jitter correction)",
            None,
        ),
    ):
        curves = [v for k, v in results.curves.items() if k.endswith("_" + key)]
        if not curves:
            continue
        values = np.sort(np.concatenate(curves))
        fig = _fig()
        ax = fig.add_subplot(1, 1, 1)
        ax.plot(np.arange(len(values)), values, color="tab:blue")
        if thr is not None and np.isfinite(thr):
            ax.axhline(thr, color="tab:red", ls="--", label=f"threshold {thr:.3g}")
            above = values > thr
            if above.any():
                first = int(np.argmax(above))
                ax.axvspan(
                    first,
                    len(values),
                    color="tab:red",
                    alpha=0.12,
                    label=f"{above.mean():.1%} of {len(values)} frames flagged",
                )
            ax.legend()
        ax.set_xlabel("frames sorted by value")
        ax.set_ylabel("normalised value")
        ax.set_title(title)
        written.append(_save(fig, out / name).name)

    alt = [t for t in ("lcc_remove", "lcc_select", "lcc_robot", "lcc") if t in diffs]
    if alt:
        fig = _fig(5.5, 4.0)
        ax = fig.add_subplot(1, 1, 1)
        ax.bar(
            range(len(alt)),
            [100 * diffs[t]["mean"] for t in alt],
            yerr=[100 * diffs[t]["se"] for t in alt],
            capsize=4,
            color="tab:purple",
        )
        ax.axhline(0, color="grey", lw=0.8)
        ax.set_xticks(
            range(len(alt)),
            ["R-A", "R-S", "Robot", "Correction"][: len(alt)]
            if alt == ["lcc_remove", "lcc_select", "lcc_robot", "lcc"]
            else [label(t) for t in alt],
        )
        ax.set_ylabel("success difference to baseline (points)")
        ax.set_title("Treatments of low-confidence frames (fig. 6)")
        written.append(_save(fig, out / "fig6_treatments.png").name)

    exp = [o["experience"] for o in results.operators if "experience" in o]
    if exp:
        fig = _fig(9.0, 3.8)
        for i, (key, title) in enumerate(
            (("cv_error", "cross-validation error"), ("jitter_change", "jitter correction change"))
        ):
            ax = fig.add_subplot(1, 2, i + 1)
            x = np.concatenate([np.asarray(e["index"], float) for e in exp])
            y = np.concatenate([np.asarray(e[key], float) for e in exp])
            ok = np.isfinite(y)
            ax.scatter(x[ok], y[ok], s=8, alpha=0.6)
            if ok.sum() > 2:
                slope, icpt = np.polyfit(x[ok], y[ok], 1)
                xs = np.array([x.min(), x.max()])
                ax.plot(
                    xs,
                    slope * xs + icpt,
                    color="tab:red",
                    label=f"slope {slope:.2e}, r = {np.corrcoef(x[ok], y[ok])[0, 1]:.2f}",
                )
                ax.legend(fontsize=8)
            ax.set_xlabel("demonstration index (experience)")
            ax.set_ylabel(f"mean {title}")
        written.append(_save(fig, out / "fig7_experience.png").name)

    sweep = summary["cutoff_sweep"]
    if len(sweep) > 1:
        fig = _fig(6.5, 4.0)
        ax = fig.add_subplot(1, 1, 1)
        cs = [s["cutoff_hz"] for s in sweep]
        ax.errorbar(
            cs,
            [100 * s["success"]["mean"] for s in sweep],
            yerr=[100 * s["success"]["se"] for s in sweep],
            marker="o",
            capsize=3,
            label="JC success",
        )
        base = summary["success"]["baseline"]
        ax.axhspan(
            100 * (base["mean"] - base["se"]),
            100 * (base["mean"] + base["se"]),
            color="grey",
            alpha=0.25,
            label="baseline ± SE",
        )
        ax.set_xlabel("Butterworth cutoff (Hz, single-pass -3 dB)")
        ax.set_ylabel("success (%)")
        ax2 = ax.twinx()
        ax2.plot(
            cs,
            [s["training_error"]["mean"] for s in sweep],
            color="tab:orange",
            marker="s",
            ls="--",
            label="training error",
        )
        ax2.set_ylabel("training error (MSE)", color="tab:orange")
        ax.legend(loc="lower right", fontsize=8)
        ax.set_title("Jitter-correction cutoff sweep")
        written.append(_save(fig, out / "cutoff_sweep.png").name)

    table = runs_table(results)
    if table:
        fig = _fig(max(6.0, 0.7 * len(table) + 2), 4.0)
        ax = fig.add_subplot(1, 1, 1)
        names = list(table)
        data = np.array([table[t] for t in names])
        for j in range(data.shape[1]):
            ax.plot(range(len(names)), 100 * data[:, j], marker="o", alpha=0.6, lw=0.8)
        ax.set_xticks(range(len(names)), [label(t) for t in names], rotation=35, ha="right")
        ax.set_ylabel("success (%)")
        ax.set_title("Success per unit (operator x data seed)")
        written.append(_save(fig, out / "success_by_operator.png").name)
    from demosift.experiments.chuck2017_auto import budget_sweep_figure

    if budget_sweep_figure(summary.get("auto") or {}, out / "budget_sweep.png") is not None:
        written.append("budget_sweep.png")
    return written


# ============================================================================ text
def _pct(e: dict[str, Any] | None) -> str:
    if not e:
        return "-"
    return f"{100 * e['mean']:.1f} ± {100 * e['se']:.1f}"


def _ci(e: dict[str, Any]) -> str:
    return f"[{100 * e['ci_low']:+.1f}, {100 * e['ci_high']:+.1f}]"


def _num(v: Any, fmt: str = ".3f") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return format(v, fmt)


def headline_rows(summary: dict[str, Any]) -> list[list[str]]:
    """Rows of the headline table: treatment, success, difference, 95% CI, paper."""
    rows = []
    for t, s in summary["success"].items():
        d = summary["difference_to_baseline"].get(t)
        paper_s = summary["paper"]["success"].get(t)
        paper_d = summary["paper"]["difference"].get(t)
        rows.append(
            [
                label(t),
                _pct(s),
                "-" if d is None else f"{100 * d['mean']:+.1f} ± {100 * d['se']:.1f}",
                "-" if d is None else _ci(d),
                "-" if paper_s is None else f"{paper_s:.1f}",
                "-" if paper_d is None else f"{paper_d[0]:+.1f} ± {paper_d[1]:.1f}",
            ]
        )
    return rows


HEADLINE_COLUMNS = [
    "treatment",
    "success % (±SE)",
    "diff. to baseline (pts ±SE)",
    "95% bootstrap CI",
    "paper success % †",
    "paper diff.",
]


def _at_cutoff(sweep: list[dict[str, Any]], cutoff: float) -> dict[str, Any] | None:
    return next((s["success"] for s in sweep if s["cutoff_hz"] == cutoff), None)


COUNT_KEYS = {"flagged", "positives", "true_positives", "scored_frames"}


def discussion(summary: dict[str, Any]) -> list[str]:
    """Where our numbers differ from the paper's, and the likely reasons, as far as the
    numbers of this run can say; hypotheses are labelled as such.
    """
    out = []
    diffs = summary["difference_to_baseline"]
    err = summary["training_error"]
    jc, base = diffs.get("jitter"), summary["success"]["baseline"]
    out.append(
        f"Baseline: {100 * base['mean']:.1f}% here against the paper's 62.5%. Our operators, "
        "physics and 64 x 64 renderer are simulated, so only the direction and rough size of "
        "each treatment's effect are comparable, not absolute success."
    )
    if jc is not None and "jitter" in err:
        fell = err["jitter"]["mean"] < err["baseline"]["mean"]
        out.append(
            f"Jitter correction {'lowers' if fell else 'does not lower'} the training error "
            f"({err['baseline']['mean']:.4f} -> {err['jitter']['mean']:.4f}; the paper: 20.3% "
            f"-> 9.9%), but changes success by {100 * jc['mean']:+.1f} points (paper +7.5). "
            "A smoother target is easier to fit; whether it is a better target depends on "
            "whether the removed high frequencies were noise or the task's sharp switch from "
            "extending to sweeping (hypothesis: our expert's switch is sharp, so the 0.2 Hz "
            "low-pass also delays the intended sweep; see the cutoff sweep)."
        )
    lcc, oracle = diffs.get("lcc"), diffs.get("oracle")
    det = summary["lcc_detection"]
    if lcc is not None and det:
        out.append(
            f"Low-confidence correction changes success by {100 * lcc['mean']:+.1f} points "
            f"(paper +7.8). At the paper's budget ({100 * det.get('flagged_share', 0):.1f}% of "
            f"frames) it finds {100 * det.get('recall', 0):.0f}% of the obstructive frames "
            f"with precision {det.get('precision', 0):.2f}: most obstructive frames stay in "
            "the data, and a correction of the few found barely moves the policy."
        )
    if oracle is not None:
        out.append(
            f"Relabelling every frame with the expert gains {100 * oracle['mean']:+.1f} points: "
            "that is the room any cleaning of controls has here; the paper had no such bound."
        )
    out.append(
        "Other differences from the paper: its normalisation of the cross-validation error is "
        "unstated (our 0.65 would flag "
        f"{100 * (det.get('share_above_0.65') or 0):.0f}% of frames, so the paper's 5% share is "
        "used as the threshold); its expert was a person, ours is the scripted oracle; its "
        "training error is in percent of an unstated scale."
    )
    return out


def findings(summary: dict[str, Any]) -> list[str]:
    """Plain statements of what the numbers show, derived from the numbers."""
    out = []
    diffs = summary["difference_to_baseline"]
    for t, d in diffs.items():
        lo, hi = d["ci_low"], d["ci_high"]
        if d["n"] < MIN_UNITS_FOR_VERDICT:
            out.append(
                f"{label(t)}: {100 * d['mean']:+.1f} points over only {d['n']} unit(s): "
                "too few to call."
            )
            continue
        verdict = "helped" if lo > 0 else "hurt" if hi < 0 else "made no difference we can resolve"
        out.append(
            f"{label(t)} {verdict}: {100 * d['mean']:+.1f} points "
            f"(95% CI {100 * lo:+.1f} to {100 * hi:+.1f})."
        )
    sweep = summary["cutoff_sweep"]
    if len(sweep) > 1:
        best = max(sweep, key=lambda s: s["success"]["mean"])
        out.append(
            f"Across the cutoff sweep, success peaked at {best['cutoff_hz']:g} Hz "
            f"({_pct(best['success'])}%); the configured {summary['cutoff_hz']:g} Hz "
            + ("(paper: 0.2 Hz) " if summary.get("task", PAPER_TASK) == PAPER_TASK else "")
            + "gave "
            f"{_pct(_at_cutoff(sweep, summary['cutoff_hz']))}%."
        )
    det = summary["lcc_detection"]
    if det:
        out.append(
            f"LCC flagged {100 * det.get('flagged_share', float('nan')):.1f}% of scored "
            f"frames; against the simulator's obstructive labels: precision "
            f"{_num(det.get('precision'), '.2f')}, recall {_num(det.get('recall'), '.2f')},"
            f" AUROC {_num(det.get('auroc'), '.2f')}."
        )
    if summary["small_sample"]:
        out.append(
            "This is a small-sample run (fewer operators, demonstrations or test states "
            "than the paper): treat differences as indicative only."
        )
    return out


def report_document(
    results: Chuck2017Results,
    summary: dict[str, Any],
    figures: list[str],
    budget_sweep: tuple[dict[str, Any], str] | None = None,
) -> Document:
    """The report's text, tables and figures (written as README.md and index.html).

    ``budget_sweep``: another run's auto summary and a note saying which run, shown beside the
    cutoff sweep (a report whose own run has no auto treatments).
    """
    from demosift.experiments.chuck2017_auto import auto_sections, budget_sweep_section

    external = None if budget_sweep is None else budget_sweep_section(*budget_sweep)

    cfg = results.config
    policy = f"`{cfg['policy']}`" + (
        f" on {cfg['image_size']}x{cfg['image_size']} images"
        if cfg["policy"] == "conv"
        else " on the state vector"
    )
    task = cfg.get("task", PAPER_TASK)
    paper_task = task == PAPER_TASK
    intro: list[Any] = []
    if summary["small_sample"]:
        intro.append("**Small-sample run** — numbers are indicative only.")
    intro.append(
        f"Configuration: {cfg['n_operators']} operators x {cfg['n_episodes']} demonstrations, "
        f"{cfg['n_test_states']} test states x {cfg['max_steps']} steps, policy {policy}, "
        f"data seeds {cfg['data_seeds']}, training seeds {cfg['train_seeds']}, "
        f"K = {cfg['n_folds']}, threshold {cfg['threshold']}, cutoff {cfg['cutoff_hz']} Hz. "
        f"Wall time {results.wall_seconds / 60:.1f} min ({results.cached_jobs} jobs from cache)."
    )
    demos = summary["demonstrations"]
    sections = [
        Section(
            "Headline (figure 1)",
            [
                "Success averaged over units (operator x data seed; each unit averaged over "
                f"training seeds), n = {summary['n_units']}. Differences are paired (same "
                "operator, same test states).",
                Table(HEADLINE_COLUMNS, headline_rows(summary)),
                "† The paper states the baseline (62.5%), the combined result (73.7%) and the "
                "differences; JC's and LCC's absolute rates are the baseline plus the "
                "difference."
                if paper_task
                else "† The paper's numbers belong to its own task (part extraction) and are "
                "not shown for this one.",
                f"The scripted expert itself succeeds on "
                f"{100 * (summary['expert_success'] or 0):.1f}% of the test states. The "
                f"operators' own demonstrations succeed "
                f"{100 * (demos['demo_success'] or 0):.1f}% of the time; "
                f"{100 * (demos['share_obstructive'] or 0):.1f}% of frames are labelled "
                f"obstructive and {100 * (demos['share_jitter'] or 0):.1f}% jitter.",
            ],
        ),
        Section("What the numbers say", [Bullets(findings(summary))]),
        *(
            [
                Section(
                    "Where our numbers differ from the paper's, and why",
                    [Bullets(discussion(summary))],
                )
            ]
            if paper_task
            else []
        ),
        *auto_sections(summary.get("auto", {})),
        Section(
            "Training error at fixed iterations (table I)",
            [
                Table(
                    ["treatment", "training MSE (±SE)", "paper (%)"],
                    [
                        [
                            label(t),
                            f"{e['mean']:.4f} ± {e['se']:.4f}",
                            "-"
                            if t not in summary["paper"]["training_error"]
                            else f"{summary['paper']['training_error'][t][0]:.2f} ± "
                            f"{summary['paper']['training_error'][t][1]:.2f}",
                        ]
                        for t, e in summary["training_error"].items()
                    ],
                ),
                "The paper reports training error in percent of an unstated scale; ours is the "
                "mean squared L2 error in normalised action units, so compare the ordering, not "
                "the values.",
            ],
        ),
        Section(
            "Detection against the simulator's labels",
            [
                Table(
                    ["metric", "LCC vs obstructive (mean over units)"],
                    [
                        [k, _num(v, ".1f" if k in COUNT_KEYS else ".3f")]
                        for k, v in summary["lcc_detection"].items()
                    ],
                ),
                f"Jitter correction's per-frame change vs the jitter label: AUROC "
                f"{_num(summary['jitter_detection'].get('auroc_vs_jitter'))}.",
            ],
        ),
        Section(
            "Experience (figure 7)",
            [
                f"Correlation of a demonstration's index with its mean CV error: "
                f"{_num(summary['experience']['corr_cv'], '.3f')}; with its jitter change: "
                f"{_num(summary['experience']['corr_jitter'], '.3f')} (paper: near zero for "
                "both)."
            ],
        ),
        Section(
            "Cutoff sweep",
            [
                Table(
                    ["cutoff (Hz)", "success %", "diff. to baseline", "training MSE"],
                    [
                        [
                            f"{s['cutoff_hz']:g}",
                            _pct(s["success"]),
                            f"{100 * s['difference']['mean']:+.1f} ± "
                            f"{100 * s['difference']['se']:.1f}",
                            f"{s['training_error']['mean']:.4f}",
                        ]
                        for s in summary["cutoff_sweep"]
                    ],
                )
            ],
        ),
        *([external] if external is not None else []),
        Section(
            "Seeds",
            [
                "Baseline success per training seed: "
                + ", ".join(
                    f"seed {k}: {100 * v:.1f}%"
                    for k, v in summary["baseline_success_per_training_seed"].items()
                ),
                "Baseline success per data seed: "
                + ", ".join(
                    f"seed {k}: {100 * v:.1f}%"
                    for k, v in summary["baseline_success_per_data_seed"].items()
                ),
            ],
        ),
        Section("Figures", [Figure(f, FIGURES.get(f, f)) for f in figures]),
        Section(
            "Files",
            [
                Bullets(
                    [
                        "`results.json`: every run (per operator, treatment and seed, with "
                        "per-test-state outcomes), per-operator detection numbers, the "
                        "configuration and this summary.",
                        "`curves.npz`: the sorted error curves and example paths behind "
                        "figures 3-5.",
                    ]
                )
            ],
        ),
    ]
    title = TASK_TITLES.get(task, f"The Chuck et al. 2017 protocol on the simulated {task} task")
    return Document(title, sections, intro)


def write_report(
    results: Chuck2017Results,
    out: str | Path,
    *,
    sections: Callable[[dict[str, Any]], list[Section]] | None = None,
    budget_sweep_from: str | Path | None = None,
) -> dict[str, Any]:
    """Write results.json, curves.npz, figures, README.md and index.html into ``out``.

    ``sections(summary)``: extra report sections (a task's own), placed after the headline's
    findings. ``budget_sweep_from``: the folder of another report of the same protocol whose run
    had the auto treatments (``docs/results/chuck2017-auto``): its expert budget sweep is shown
    beside this report's cutoff sweep, against that run's own baseline.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(results)
    budget_sweep = None
    if budget_sweep_from is not None:
        from demosift.experiments.chuck2017_auto import budget_sweep_figure

        other = json.loads((Path(budget_sweep_from) / "results.json").read_text())
        auto = other["summary"].get("auto") or {}
        base = other["summary"]["success"]["baseline"]["mean"]
        cfg = other["config"]
        budget_sweep = (
            auto,
            f"From the run in `{Path(budget_sweep_from).name}` (same protocol and data seeds "
            f"{cfg['data_seeds']}, training seeds {cfg['train_seeds']}); differences are to "
            f"that run's own baseline ({100 * base:.1f}%).",
        )
    if budget_sweep is not None:
        budget_sweep_figure(budget_sweep[0], out / "budget_sweep.png")
    results.save(out)
    doc = json.loads((out / "results.json").read_text())
    doc["summary"] = summary
    with atomic_file(out / "results.json") as tmp:
        tmp.write_text(json.dumps(doc, indent=1, default=float))
    figures = make_figures(results, summary, out)
    if budget_sweep is not None and (out / "budget_sweep.png").exists():
        figures.append("budget_sweep.png")
    document = report_document(results, summary, figures, budget_sweep)
    if sections is not None:
        document.sections[2:2] = sections(summary)
    document.write(out)
    return summary
