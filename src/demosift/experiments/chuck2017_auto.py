"""The recommended pipeline and its parts as treatments of the Chuck et al. experiment.

Beside the paper's treatments (:mod:`demosift.experiments.chuck2017`), each of these cleans one
operator's data with :class:`~demosift.clean.auto.AutoClean`, from scores of **every** frame
(no held-out test fold; one scoring of all operators per data seed, thresholds fitted on the
pooled scores as the paper pooled its threshold). Rounds after the first rescore the operator's
cleaned data with the same cross-validation. The simulator's oracle is the expert.

=================  ==============================================================================
``seg_remove``     segments, one round, removed (no expert): what segments alone do
``auto``           the recommended pipeline without an expert: segments, episode rule, up to 3
                   rounds, flagged segments removed
``auto_b05``       ... with the expert answering at most 5% of the frames, the rest removed
``auto_b10``       ... at most 10%
``auto_b20``       ... at most 20% (budget sweep)
``auto_b30``       ... at most 30% (budget sweep)
``auto_bauto``     ... with the automatic budget (the queue stops once the expert's answers
                   show it has run dry)
``auto_b10_relabel`` ... at most 10%, the asked segments relabelled with the expert's controls
                   (``expert_answers="correct"``: the rule before issue 10's second session)
``auto_noep``      ``auto`` without any episode rule (segments and rounds only): beside ``auto``
                   it isolates the median-error episode rule
``auto_coherent``  ``auto`` with the coherence episode rule added in round 1
                   (``coherent_episodes=True``, off in ``AutoClean`` by default)
=================  ==============================================================================

``auto_noep`` and ``auto_coherent`` are diagnostics: they run only when named (not in
``Chuck2017Config``'s default treatments).

The budget treatments use :class:`~demosift.clean.auto.AutoClean`'s default answer mode
(``"edges"``: the segments are removed, the expert finds where each mistake really ends).

Where a variant provably cleans exactly as ``auto`` did (``auto_noep`` when ``auto``'s episode
rule dropped nothing in any round; ``auto_coherent`` when its coherence rule dropped nothing),
it hands back ``auto``'s very dataset, so both share one policy per training seed: models at
different places of one batched ensemble differ in their weights' last bits, and rollouts turn
that into points of success that a paired difference of identical data must not carry.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from demosift.data.demonstrations import Demonstrations
from demosift.data.labels import MISTAKE_OBSTRUCTIVE
from demosift.errors import ConfigError
from demosift.experiments.chuck2017.treatments import TreatmentContext, register_treatment

AUTO_TREATMENTS = (
    "seg_remove",
    "auto",
    "auto_b05",
    "auto_b10",
    "auto_b20",
    "auto_b30",
    "auto_bauto",
    "auto_b10_relabel",
    "auto_noep",
    "auto_coherent",
)
#: Auto treatments that run only when named (diagnostics of the episode rules).
DIAGNOSTICS = ("auto_noep", "auto_coherent")
AUTO_LABELS = {
    "seg_remove": "Segments, remove (1 round)",
    "auto": "Auto (no expert)",
    "auto_b05": "Auto + expert 5%",
    "auto_b10": "Auto + expert 10%",
    "auto_b20": "Auto + expert 20%",
    "auto_b30": "Auto + expert 30%",
    "auto_bauto": "Auto + expert, auto budget",
    "auto_b10_relabel": "Auto + expert 10%, relabelled",
    "auto_noep": "Auto without episode rule",
    "auto_coherent": "Auto + coherence episode rule",
}
BUDGETS: dict[str, float | str | None] = {
    "seg_remove": None,
    "auto": None,
    "auto_b05": 0.05,
    "auto_b10": 0.10,
    "auto_b20": 0.20,
    "auto_b30": 0.30,
    "auto_bauto": "auto",
    "auto_b10_relabel": 0.10,
    "auto_noep": None,
    "auto_coherent": None,
}
#: How each treatment's :class:`AutoClean` differs from the recommended pipeline's.
VARIANT_OPTIONS: dict[str, dict[str, Any]] = {
    "seg_remove": {"max_rounds": 1, "drop_episodes": False},
    "auto_noep": {"drop_episodes": False},
    "auto_coherent": {"coherent_episodes": True},
}
#: Treatments whose expert answers differently from AutoClean's default.
EXPERT_ANSWERS = {"auto_b10_relabel": "correct"}
#: The budget sweep of the report, in order.
BUDGET_SWEEP = ("auto", "auto_b05", "auto_b10", "auto_b20", "auto_b30")


def pooled_thresholds(report: Any) -> dict[str, float]:
    """Segment thresholds fitted once on every operator's scores of a data seed."""
    from demosift.clean.segments import null_thresholds

    return null_thresholds(report.scores)


def needs_every_frame_scores(names: Any) -> bool:
    """Whether any of the treatments ``names`` is an auto treatment."""
    return any(n in AUTO_TREATMENTS for n in names)


def auto_method(config: Any, name: str, data_seed: int, thresholds: dict[str, float]) -> Any:
    """The :class:`AutoClean` behind treatment ``name``."""
    from demosift.clean.auto import AutoClean
    from demosift.experiments.tasks import get_task

    budget = BUDGETS[name]
    train_kwargs = config.train_options(scoring=True)
    answers = {"expert_answers": EXPERT_ANSWERS[name]} if name in EXPERT_ANSWERS else {}
    options = {"max_rounds": 3, "drop_episodes": True, **VARIANT_OPTIONS.get(name, {})}
    return AutoClean(
        **answers,
        **options,
        budget=budget,
        expert=None if budget is None else get_task(config.task).make_expert(),
        fallback="remove",
        thresholds=thresholds,
        n_folds=config.n_folds,
        group_by="operator",
        make_policy=config.policy,
        train_kwargs=train_kwargs,
        holdout_test_fold=False,
        seed=data_seed,
    )


def _same_as_smaller_budget(ctx: TreatmentContext, name: str) -> str | None:
    """An auto treatment already run for this operator whose result ``name`` would repeat.

    A run with budget ``b`` that the budget never stopped (``info["budget_limited"]`` False)
    asks the same questions in the same order under any budget above ``b``: the result is the
    same, so it is reused rather than recomputed (the runs stay separate entries).
    """
    budget = BUDGETS[name]
    if not isinstance(budget, float):
        return None
    for other, b in BUDGETS.items():
        done = ctx.reports.get(f"auto:{other}")
        if (
            done is not None
            and isinstance(b, float)
            and b < budget
            and EXPERT_ANSWERS.get(other) == EXPERT_ANSWERS.get(name)
            and done.info.get("budget_limited") is False
        ):
            return other
    return None


def episodes_dropped_by(report: Any) -> dict[str, list[int]]:
    """Stable ids of the episodes each episode rule dropped, over every round of ``report``."""
    out: dict[str, list[int]] = {}
    for r in report.info["rounds"]:
        for rule, ids in r.get("episodes_dropped_by", {}).items():
            out.setdefault(rule, []).extend(int(i) for i in ids)
    return out


def _same_as_auto_before(ctx: TreatmentContext, name: str) -> bool:
    """Whether ``auto_noep`` would clean exactly as ``auto`` (already configured) did.

    Without an episode rule that dropped nothing, every round sees the same data, scores and
    exclusions, so the result is ``auto``'s by construction.
    """
    if name != "auto_noep" or "auto" not in ctx.config.all_treatments:
        return False
    ctx.treated("auto")
    return not any(episodes_dropped_by(ctx.reports["auto:auto"]).values())


def _same_as_auto_after(ctx: TreatmentContext, name: str, demos: Demonstrations) -> bool:
    """Whether ``auto_coherent``'s cleaned data equal ``auto``'s (configured), frame for frame.

    They do when the coherence rule dropped nothing in round 1 (its rounds are then ``auto``'s).
    """
    if name != "auto_coherent" or "auto" not in ctx.config.all_treatments:
        return False
    return data_digest(ctx.treated("auto")) == data_digest(demos)


def _run_auto(name: str) -> Callable[[TreatmentContext], Demonstrations]:
    def run(ctx: TreatmentContext) -> Demonstrations:
        if ctx.auto is None:
            raise ConfigError(f"treatment {name!r} needs the data seed's every-frame scores")
        same = _same_as_smaller_budget(ctx, name)
        if same is None and _same_as_auto_before(ctx, name):
            same = "auto"
        if same is not None:
            ctx.reports[f"auto:{name}"] = ctx.reports[f"auto:{same}"]
            ctx.same_as[name] = same
            return ctx.treated(same)
        report, thresholds = ctx.auto
        method = auto_method(ctx.config, name, ctx.data_seed, thresholds)
        result = method.clean(ctx.op, first_report=report)
        ctx.reports[f"auto:{name}"] = result.report
        if _same_as_auto_after(ctx, name, result.demos):
            ctx.same_as[name] = "auto"
            return ctx.treated("auto")
        return result.demos

    return run


def data_digest(demos: Demonstrations) -> str:
    """A hash of a dataset's frame ids, episode ends and controls (equal data, equal digest)."""
    import hashlib

    h = hashlib.sha256()
    for arr in (demos.frame_ids, demos.episode_ends, demos.actions):
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()[:16]


for _name in AUTO_TREATMENTS:
    register_treatment(_name, AUTO_LABELS[_name], by_default=_name not in DIAGNOSTICS)(
        _run_auto(_name)
    )


def planted_episodes(demos: Demonstrations) -> np.ndarray:
    """(E,) bool: the episodes the simulator planted as demonstrations of a misread goal."""
    events = [m.get("events", []) for m in demos.episode_meta]
    return np.array([any(e.get("mode") == "wrong_goal" for e in ev) for ev in events], dtype=bool)


def auto_metrics(ctx: TreatmentContext) -> dict[str, Any]:
    """What each auto treatment of one operator flagged, asked and changed."""
    from demosift.clean.auto import TREATMENT_CODES
    from demosift.experiments.stats import auroc, precision_recall

    report, thresholds = ctx.auto  # type: ignore[misc]
    op = ctx.op
    mistake = np.asarray(op.annotations["mistake"])
    obstructive = mistake == MISTAKE_OBSTRUCTIVE
    info: dict[str, Any] = {
        "thresholds": thresholds,
        "auroc_all_frames": auroc(np.asarray(report.scores), obstructive),
    }
    planted = set(op.episode_ids[planted_episodes(op)].tolist())
    info["planted_episodes"] = len(planted)
    info["n_episodes"] = int(op.n_episodes)
    for name in AUTO_TREATMENTS:
        summary = ctx.reports.get(f"auto:{name}")
        if summary is None:
            continue
        by_rule = episodes_dropped_by(summary)
        dropped = {i for ids in by_rule.values() for i in ids}
        code = summary.arrays["treatment"]
        asked = np.isin(  # every frame the expert answered, whatever became of it
            code,
            [TREATMENT_CODES[k] for k in ("expert", "expert_kept", "expert_removed")],
        )
        kept = ctx.treated(name).n_frames
        info[name] = {
            "summary": summary.summary,
            "rounds": summary.info["rounds"],
            "stop_reason": summary.info["stop_reason"],
            "flagged_vs_obstructive": precision_recall(summary.is_issue, obstructive),
            "flagged_vs_any_mistake": precision_recall(summary.is_issue, mistake > 0),
            "asked_vs_obstructive": precision_recall(asked, obstructive),
            "query_share": float(summary.summary["queries"] / op.n_frames),
            "touched_share": float((code > 0).mean()),
            "removed_share": float(1 - kept / op.n_frames),
            "same_as": ctx.same_as.get(name),
            "data_digest": data_digest(ctx.treated(name)),
            # planted (misread-goal) and good episodes each episode rule dropped
            "episodes": {
                "planted_dropped": len(dropped & planted),
                "good_dropped": len(dropped - planted),
                "by_rule": {
                    rule: {
                        "planted_dropped": len(set(ids) & planted),
                        "good_dropped": len(set(ids) - planted),
                    }
                    for rule, ids in by_rule.items()
                },
            },
        }
    return info


# ============================================================================ report
def auto_summary(results: Any, summary: dict[str, Any]) -> dict[str, Any]:
    """The auto treatments' section of the report: gains, share of the oracle's gain, queries,
    detection quality, rounds, and the budget sweep (empty when no auto treatment ran).
    """
    diffs = summary.get("difference_to_baseline", {})
    names = [n for n in AUTO_TREATMENTS if n in diffs]
    if not names:
        return {}
    oracle = diffs.get("oracle", {}).get("mean")
    per_op = [o["auto"] for o in results.operators if "auto" in o]

    def mean_of(name: str, *path: str) -> float | None:
        values = []
        for o in per_op:
            v: Any = o.get(name)
            for p in path:
                v = None if v is None else v.get(p)
            if v is not None and np.isfinite(v):
                values.append(float(v))
        return float(np.mean(values)) if values else None

    from demosift.experiments.chuck2017.metrics import runs_table
    from demosift.experiments.stats import paired_difference

    table = runs_table(results)

    def total_of(name: str, key: str) -> int:
        return int(sum(o[name]["episodes"][key] for o in per_op if "episodes" in o.get(name, {})))

    rows = {}
    for name in names:
        d = diffs[name]
        versus_auto = None
        if name != "auto" and "auto" in table:  # a query worth a deletion? a part's worth?
            versus_auto = paired_difference(table[name], table["auto"]).to_dict()
        rows[name] = {
            "versus_auto": versus_auto,
            "label": AUTO_LABELS[name],
            "budget": BUDGETS[name],
            "difference": d,
            # a share of the oracle's gain only where relabelling gains (FetchPush: it loses)
            "share_of_oracle_gain": (d["mean"] / oracle) if oracle and oracle > 0 else None,
            "query_share": mean_of(name, "query_share"),
            "flagged_share": mean_of(name, "summary", "flagged_share"),
            "removed_share": mean_of(name, "removed_share"),
            "precision": mean_of(name, "flagged_vs_obstructive", "precision"),
            "recall": mean_of(name, "flagged_vs_obstructive", "recall"),
            "precision_any_mistake": mean_of(name, "flagged_vs_any_mistake", "precision"),
            "asked_precision": mean_of(name, "asked_vs_obstructive", "precision"),
            "rounds": mean_of(name, "summary", "rounds"),
            "segments": mean_of(name, "summary", "segments"),
            "episodes_dropped": float(
                np.mean(
                    [sum(r.get("episodes_dropped", 0) for r in o[name]["rounds"]) for o in per_op]
                )
            ),
            # totals over every unit: planted (misread-goal) and good episodes dropped whole
            "planted_dropped": total_of(name, "planted_dropped"),
            "good_dropped": total_of(name, "good_dropped"),
            "same_as_auto_units": int(sum(o[name].get("same_as") == "auto" for o in per_op)),
        }
    aurocs = [o["auroc_all_frames"] for o in per_op if o.get("auroc_all_frames") is not None]
    sweep = [
        {**rows[n], "treatment": n, "budget": BUDGETS[n] or 0.0} for n in BUDGET_SWEEP if n in rows
    ]
    return {
        "variants": rows,
        "planted_episodes": int(sum(o.get("planted_episodes", 0) for o in per_op)),
        "episodes": int(sum(o.get("n_episodes", 0) for o in per_op)),
        "auroc_all_frames": float(np.mean(aurocs)) if aurocs else None,
        "oracle_gain": oracle,
        "budget_sweep": sweep,
        "thresholds": per_op[0].get("thresholds") if per_op else None,
    }


def _f(v: Any, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def budget_sweep_figure(section: dict[str, Any], path: Any) -> Any:
    """Plot the budget sweep (difference to baseline with 95% CIs against the expert budget),
    with the oracle's gain and the relabelling rule at 10% for reference; None when empty.
    """
    from matplotlib.figure import Figure

    from demosift.plots import save_figure

    sweep = section.get("budget_sweep") or []
    if not sweep:
        return None
    fig = Figure(figsize=(6.0, 4.0), dpi=110, layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    x = [100 * float(r["budget"]) for r in sweep]
    d = [r["difference"] for r in sweep]
    y = [100 * v["mean"] for v in d]
    err = [
        [100 * (v["mean"] - v["ci_low"]) for v in d],
        [100 * (v["ci_high"] - v["mean"]) for v in d],
    ]
    ax.errorbar(x, y, yerr=err, fmt="o-", capsize=4, label="expert finds the extent (default)")
    relabel = section["variants"].get("auto_b10_relabel")
    if relabel is not None:
        v = relabel["difference"]
        ax.errorbar(
            [10.6],
            [100 * v["mean"]],
            yerr=[[100 * (v["mean"] - v["ci_low"])], [100 * (v["ci_high"] - v["mean"])]],
            fmt="s",
            color="tab:red",
            capsize=4,
            label="expert relabels (10%)",
        )
    if section.get("oracle_gain") is not None:
        ax.axhline(100 * section["oracle_gain"], color="black", ls="--", lw=1, label="oracle")
    ax.set_xlabel("expert budget (% of frames; 0 = no expert)")
    ax.set_ylabel("success difference to baseline (points, 95% CI)")
    ax.set_title("Expert budget sweep (recommended pipeline)")
    ax.legend(loc="lower right", fontsize=8)
    return save_figure(fig, path)


def budget_sweep_section(section: dict[str, Any], note: str = "") -> Any:
    """The budget sweep's table as one report section (None when there is no sweep)."""
    from demosift.experiments.document import Section, Table

    if not section or not section.get("budget_sweep"):
        return None

    def pct(v: Any, fmt: str = ".1f") -> str:
        return "-" if v is None else format(100 * v, fmt)

    rows = []
    for row in section["budget_sweep"]:
        d = row["difference"]
        vs = row.get("versus_auto")
        rows.append(
            [
                f"{100 * row['budget']:.0f}%",
                pct(row["query_share"]),
                f"{100 * d['mean']:+.1f} ± {100 * d['se']:.1f}",
                f"[{100 * d['ci_low']:+.1f}, {100 * d['ci_high']:+.1f}]",
                pct(row["share_of_oracle_gain"], ".0f") + "%",
                "-"
                if vs is None
                else f"{100 * vs['mean']:+.1f} [{100 * vs['ci_low']:+.1f}, "
                f"{100 * vs['ci_high']:+.1f}]",
            ]
        )
    return Section(
        "Expert budget sweep",
        [
            "The recommended pipeline (`demosift clean --auto`) with the expert allowed this "
            "share of the frames (0%: no expert). " + note,
            Table(
                [
                    "expert budget",
                    "queries used (% frames)",
                    "diff. to baseline (pts ±SE)",
                    "95% CI",
                    "share of oracle gain",
                    "vs. no expert (pts, 95% CI)",
                ],
                rows,
            ),
        ],
    )


def auto_sections(section: dict[str, Any]) -> list[Any]:
    """The report sections of the auto treatments (none when they did not run)."""
    from demosift.experiments.document import Section, Table

    if not section:
        return []

    def pct(v: Any, fmt: str = ".1f") -> str:
        return "-" if v is None else format(100 * v, fmt)

    rows = []
    for row in section["variants"].values():
        d = row["difference"]
        rows.append(
            [
                row["label"],
                f"{100 * d['mean']:+.1f} ± {100 * d['se']:.1f}",
                f"[{100 * d['ci_low']:+.1f}, {100 * d['ci_high']:+.1f}]",
                pct(row["share_of_oracle_gain"], ".0f") + "%",
                pct(row["query_share"]),
                pct(row["flagged_share"]),
                pct(row["removed_share"]),
                _f(row["precision"], ".2f"),
                _f(row["recall"], ".2f"),
                _f(row["rounds"], ".1f"),
                "-"
                if row.get("versus_auto") is None
                else f"{100 * row['versus_auto']['mean']:+.1f} "
                f"[{100 * row['versus_auto']['ci_low']:+.1f}, "
                f"{100 * row['versus_auto']['ci_high']:+.1f}]",
            ]
        )
    blocks: list[Any] = [
        "Scored on every frame (no held-out fold); segment thresholds from a Gamma null fitted "
        "to the lower half of each data seed's pooled scores (seed p = 0.01, growth p = 0.2), "
        "growth <= 8 frames; the expert is the simulator's oracle (asked per frame), and what "
        "it does not review is removed. Precision and recall: the flagged frames against the "
        "obstructive labels. Queries: frames the expert was asked about.",
        Table(
            [
                "variant",
                "diff. to baseline (pts ±SE)",
                "95% bootstrap CI",
                "share of oracle gain",
                "queries (% frames)",
                "flagged %",
                "removed %",
                "precision",
                "recall",
                "rounds",
                "vs. Auto (no expert) (pts, 95% CI)",
            ],
            rows,
        ),
        f"AUROC of the every-frame scores against the obstructive labels: "
        f"{_f(section['auroc_all_frames'], '.3f')}. Oracle relabelling gains "
        f"{pct(section['oracle_gain'], '+.1f')} points. Episodes dropped whole by the episode "
        "rule (mean per unit): "
        + ", ".join(
            f"{r['label']}: {r['episodes_dropped']:.2f}" for r in section["variants"].values()
        )
        + ".",
    ]
    if section.get("planted_episodes"):
        blocks.append(
            f"Planted demonstrations of a misread goal: {section['planted_episodes']} of "
            f"{section['episodes']} episodes. Dropped whole (planted / good, over every unit): "
            + ", ".join(
                f"{r['label']}: {r['planted_dropped']} / {r['good_dropped']}"
                for r in section["variants"].values()
            )
            + "."
        )
    shared = [r for r in section["variants"].values() if r.get("same_as_auto_units")]
    if shared:
        blocks.append(
            "Units whose cleaned data equal Auto's frame for frame (the policy is shared, so "
            "the paired difference there is exactly 0): "
            + ", ".join(f"{r['label']}: {r['same_as_auto_units']}" for r in shared)
            + "."
        )
    out = [Section("The recommended pipeline and its parts (issue 10)", blocks)]
    sweep = budget_sweep_section(section)
    if sweep is not None:
        out.append(sweep)
    return out
