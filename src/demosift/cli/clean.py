"""``demosift score`` and ``demosift clean``: low-confidence scores and cleaned datasets.

``demosift score DATA -o scores.h5`` cross-validates and writes the scores file (an
:class:`~demosift.clean.IssueReport`, the layout the review app reads); nothing is repaired.

``demosift clean DATA -o OUT --lcc --jitter`` runs low-confidence correction then jitter
correction (the paper's order) and writes the cleaned dataset, originals kept beside it.
``--scores scores.h5`` reuses a scores file instead of retraining (only the threshold and the
treatment are applied again).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from demosift.backends.config import ExecutionConfig
from demosift.clean.auto import AutoConfig
from demosift.clean.config import (
    CoherenceConfig,
    JitterConfig,
    ScoringConfig,
    TargetedJitterConfig,
    TreatmentConfig,
)
from demosift.clean.idle import IdleConfig
from demosift.cli.ecosystem import control_hz_option, with_control_hz
from demosift.cli.options import (
    check_output,
    data_argument,
    overwrite_option,
    plots_option,
    with_configs,
)
from demosift.cli.progress import progress_bar
from demosift.errors import ConfigError

#: The file name of each method's figure under ``--plots``.
FIGURE_NAMES = {
    "low_confidence": "fig4_cv_error.png",
    "jitter": "fig5_jitter.png",
    "coherence": "cbf_coherence.png",
}


def register(app: typer.Typer) -> None:
    """Add ``score`` and ``clean`` to the main app."""
    app.command("score")(score)
    app.command("clean")(clean)


def _print_lcc_summary(report: Any) -> None:
    from rich.table import Table

    from demosift.cli import console

    s = report.summary
    table = Table(title="low-confidence scores", show_header=False)
    table.add_row("frames scored", f"{s['frames_scored']} of {s['frames']}")
    table.add_row(
        "threshold", f"{s['threshold']:.4g} ({report.info.get('threshold_rule')}, normalised)"
    )
    table.add_row("frames flagged", f"{s['frames_flagged']} ({100 * s['flagged_share']:.2f}%)")
    table.add_row("mean normalised error", f"{s['mean_score']:.4g}")
    if "segments" in s:
        table.add_row(
            "mistake segments", f"{s['segments']} ({s['frames_in_segments']} frames; README)"
        )
    for group, count in s.get("flagged_per_group", {}).items():
        if group != "None":
            table.add_row(f"  flagged, {report.info.get('group_by')} {group}", str(count))
    capacity = _scoring_network(report)
    if capacity:
        table.add_row("scoring network", capacity)
    if "treatment" in s:
        table.add_row("treatment", plain_text(s["treatment"]))
    console.print(table)


def _scoring_network(report: Any) -> str:
    """Which network scored each group under ``--scorer-capacity auto`` ("" otherwise)."""
    capacity = report.info.get("scorer_capacity", {})
    if capacity.get("mode") != "auto":
        return ""
    chosen = capacity.get("groups", {}).items()
    return ", ".join(f"{g} {c['chosen_name']}" for g, c in chosen) or capacity.get("reason", "")


def plain_text(value: Any) -> str:
    """A summary value as words for the terminal: ``a=1, decisions: correct 767`` (no reprs)."""
    from demosift.data.metadata import to_jsonable

    value = to_jsonable(value)
    if isinstance(value, dict):
        parts = []
        for k, v in value.items():
            if isinstance(v, dict):
                parts.append(f"{k}: " + ", ".join(f"{kk} {plain_text(vv)}" for kk, vv in v.items()))
            else:
                parts.append(f"{k}={plain_text(v)}")
        return ", ".join(parts)
    if isinstance(value, list):
        return ", ".join(plain_text(v) for v in value)
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _print_jitter_summary(report: Any) -> None:
    from rich.table import Table

    from demosift.cli import console

    s, info = report.summary, report.info
    table = Table(title="jitter correction", show_header=False)
    table.add_row(
        "filter",
        f"Butterworth order {info['order']}, cutoff {info['cutoff_hz']:g} Hz "
        f"({info['cutoff_meaning']}), {'zero-phase' if info['zero_phase'] else 'causal'}, "
        f"fs {info['control_hz']:.4g} Hz; response -3 dB at {info['response_3db_hz']:.4g} Hz",
    )
    table.add_row("frames changed", f"{s['frames_changed']} of {s['frames']}")
    table.add_row("frames clipped to bounds", str(s["frames_clipped"]))
    table.add_row("mean normalised change", f"{s['mean_change']:.4g}")
    table.add_row("share of frames changed > 0.5", f"{100 * s['share_change_above_0.5']:.2f}%")
    if info["excluded_dimensions"]:
        table.add_row("not filtered", ", ".join(info["excluded_dimensions"]))
    console.print(table)


def _print_targeted_summary(report: Any) -> None:
    from rich.table import Table

    from demosift.cli import console

    s, info = report.summary, report.info
    check = info.get("check", {})
    table = Table(title="targeted jitter repair", show_header=False)
    table.add_row(
        "task band",
        f"up to {info['task_band_hz']:.3g} Hz (fs {info['control_hz']:.4g} Hz); repair cutoff "
        f"{info.get('repair_cutoff_hz', info['task_band_hz']):.3g} Hz",
    )
    detector = info.get("detector", "band")
    if detector != "band":
        table.add_row(
            "detector",
            f"{detector}: {info.get('score', '')} (flags: {info.get('flag_rule', 'null')} rule)",
        )
    remnant = info.get("null", {}).get("remnant")
    if remnant is not None and remnant.get("evidence") == "none":
        table.add_row(
            "jitter component", "no evidence: the controls (nearly) never change; nothing flagged"
        )
    elif remnant is not None and not remnant["remnant"]:
        table.add_row(
            "jitter component",
            f"none: the controls are smooth between their switches (roughness "
            f"{remnant['steady_roughness']:.2f} < {remnant['steady_cut']:.2f} on steady frames, "
            f"{remnant['upper_roughness']:.2f} < {remnant['upper_cut']:.2f} on those a split would "
            "flag); nothing flagged (--jitter-flag-rule split flags the mixture's upper group "
            "anyway)",
        )
    table.add_row("jitter found", f"{s['segments']} segments, {s['frames_in_segments']} frames")
    if "error_with" in check:
        table.add_row(
            "held-out check",
            f"error on untouched frames {check['error_without']:.4g} without the repair, "
            f"{check['error_with']:.4g} with it ({check['verdict']}, one-sided p "
            f"{check['p_worse']:.3g} that it is worse; refused below {check['alpha']:.3g})",
        )
    if check.get("refused"):
        table.add_row(
            "repair", "REFUSED: it made held-out frames worse beyond noise; nothing changed"
        )
    else:
        forced = " (forced past the check)" if check.get("forced") else ""
        table.add_row("frames changed", f"{s.get('frames_changed', 0)} of {s['frames']}{forced}")
    console.print(table)
    if check.get("refused"):
        from demosift.cli import warn

        warn("the targeted jitter repair was refused; pass --jitter-force to write it anyway")


def _print_cbf_summary(report: Any, marked: bool = False) -> None:
    from demosift.cli import console

    console.print(
        f"coherence filtering: {report.n_issues} of {len(report.scores)} episodes "
        f"{'marked' if marked else 'dropped'} as incoherent "
        f"(kept {'; '.join(g['why'] for g in report.info.get('groups', []))})",
        highlight=False,
    )


def _count(n: int, noun: str) -> str:
    """``1 episode``, ``2 episodes``: a count with its noun in the right number."""
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _print_idle_summary(report: Any) -> None:
    from demosift.cli import console

    s, info = report.summary, report.info
    console.print(
        f"idle trimming ({info['side']}, tolerance {info['tolerance_rule']}): "
        f"{_count(s['frames_trimmed_at_start'], 'frame')} from the start of "
        f"{_count(s['episodes_trimmed_at_start'], 'episode')}, "
        f"{s['frames_trimmed_at_end']} from the end of {s['episodes_trimmed_at_end']}"
        + (
            f"; {_count(s['episodes_left_one_frame'], 'episode')} idle throughout (one frame kept)"
            if s["episodes_left_one_frame"]
            else ""
        ),
        highlight=False,
    )


SUMMARIES = {
    "idle_trim": _print_idle_summary,
    "low_confidence": _print_lcc_summary,
    "jitter": _print_jitter_summary,
    "jitter_targeted": _print_targeted_summary,
    "coherence": _print_cbf_summary,
}


def _print_and_plot(reports: list[Any], plots: Path | None, *, marked: bool = False) -> None:
    for report in reports:
        if report.method == "coherence":
            _print_cbf_summary(report, marked)
        else:
            SUMMARIES[report.method](report)
    _plot(reports, plots)


def _plot(reports: list[Any], plots: Path | None) -> None:
    """Each method's figure under ``plots`` (the first report of a method: ``--auto``'s round 1)."""
    if plots is None:
        return
    from demosift.plots import plot_report

    drawn: set[str] = set()
    for report in reports:
        if report.method in FIGURE_NAMES and report.method not in drawn:
            plot_report(report, plots / FIGURE_NAMES[report.method])
            drawn.add(report.method)


# ------------------------------------------------------------------------------ score
#: When ``score``'s options act (:func:`demosift.cli.options.check_needed`): ``--method
#: coherence`` trains nothing and runs in this process, so of the scoring and execution options
#: only ``--group-by`` (the groups it compares within) acts there; ``--cbf-key`` (the
#: observations it compares) acts only there.
SCORE_NEEDS = {
    "scoring": ("--method=lcc",),
    "execution": ("--method=lcc",),
    "--group-by": (),
    "--cbf-key": ("--method=coherence",),
}


@with_configs(SCORE_NEEDS, scoring=ScoringConfig, execution=ExecutionConfig)
def score(
    data: Path = data_argument(),
    output: Path = typer.Option(..., "-o", "--output", help="Scores file to write (.h5)."),
    plots: Path | None = plots_option("fig4_cv_error.png"),
    overwrite: bool = overwrite_option(),
    method: str = typer.Option(
        "lcc",
        "--method",
        help="lcc: every frame's low-confidence score (default); coherence: each episode's "
        "coherence with the rest of its --group-by group (the rule of clean --auto "
        "--coherent-episodes; nothing trained), for `demosift review SCORES --episode-scores "
        "FILE`.",
    ),
    cbf_key: list[str] | None = typer.Option(
        None,
        "--cbf-key",
        help="With --method coherence: the observation(s) compared beside the actions "
        "(repeatable; default state; as clean --cbf --cbf-key).",
    ),
    *,
    scoring: ScoringConfig,
    execution: ExecutionConfig,
) -> None:
    """Write a scores file, repairing nothing: every frame's low-confidence score from a
    cross-validated policy (``--method lcc``), or every episode's coherence score and null
    p-value (``--method coherence``, nothing trained).
    """
    from demosift.cli import console
    from demosift.data.io import load
    from demosift.errors import did_you_mean

    if method not in ("lcc", "coherence"):
        raise ConfigError(
            f"--method must be lcc or coherence, got {method!r}."
            + did_you_mean(method, ["lcc", "coherence"])
        )
    if method == "coherence" and plots is not None:
        raise ConfigError("--plots draws the low-confidence figure; drop it for --method coherence")
    check_output(data, output, overwrite)
    demos = load(data)  # no --control-hz: scoring never reads the control rate
    if method == "coherence":  # episode-level, no fold policies
        from demosift.clean.episodes import incoherent_episodes

        keys = cbf_key or ["state"]
        _, report = incoherent_episodes(
            demos, group_by=scoring.group_by, sensing=keys[0] if len(keys) == 1 else keys
        )
        report.save(output)
        _print_cbf_summary(report, marked=True)
        console.print(f"wrote {output}")
        return
    scoring.check_data(demos)
    run = execution.method_arguments()  # its backend closes at the end (a Ray it started)
    with run["backend"], progress_bar("training fold policies") as progress:
        report = scoring.method(progress=progress, **run).score(demos)
    report.save(output)
    _print_and_plot([report], plots)
    console.print(f"wrote {output}")


# ------------------------------------------------------------------------------ clean
#: When ``clean``'s options act (:func:`demosift.cli.options.check_needed`): a configuration's
#: options need its method, a flag's entry replaces its configuration's. Typing an option whose
#: method does not run is an error naming what it needs, never silently ignored.
CLEAN_NEEDS = {
    "scoring": ("--lcc|--auto", "!--scores"),  # --scores: no training, the file's scores
    "treatment": ("--lcc|--auto",),
    "jitter": ("--jitter",),
    "targeted": ("--jitter-targeted",),
    "coherence": ("--cbf",),
    "idle": ("--trim-idle",),
    "autoclean": ("--auto",),
    "execution": ("--lcc|--auto|--cbf", "!--scores|--cbf"),
    "--threshold": ("--lcc",),  # --auto fits its own thresholds; --scores are thresholded again
    "--treatment": ("--lcc",),  # --auto's treatment is --fallback
    # who corrects: the expert treatment's expert, select's reviewer, or --auto's --budget's
    "--corrections": ("--lcc|--auto", "--treatment=expert|--treatment=select|--auto"),
    "--oracle": ("--lcc|--auto", "--treatment=expert|--auto"),
    "--device": ("--lcc|--auto", "!--scores"),
    "--exclude": ("--jitter|--jitter-targeted",),
    "--jitter-first": ("--jitter|--jitter-targeted", "--lcc"),
    "--scores": ("--lcc",),
    "--save-scores": ("--lcc|--auto",),
    "--plots": ("--lcc|--jitter|--cbf|--auto",),
    "--control-hz": ("--jitter|--jitter-targeted",),  # the only methods that read the rate
}


@with_configs(
    CLEAN_NEEDS,
    scoring=ScoringConfig,
    treatment=TreatmentConfig,
    jitter=JitterConfig,
    targeted=TargetedJitterConfig,
    coherence=CoherenceConfig,
    idle=IdleConfig,
    autoclean=AutoConfig,
    execution=ExecutionConfig,
)
def clean(
    data: Path = data_argument(),
    output: Path = typer.Option(
        ...,
        "-o",
        "--output",
        help="Cleaned dataset to write (and OUT.keep.json, OUT.commands.txt beside it when "
        "episodes are dropped).",
    ),
    auto: bool = typer.Option(
        False,
        "--auto",
        help="The recommended pipeline (README: what to run first): score every frame, find "
        "mistake segments, drop episodes wrong throughout, ask the expert about whole "
        "segments (--budget with --corrections/--oracle), remove the rest (--fallback), in "
        "rounds until the flags stop changing (--rounds).",
    ),
    cbf: bool = typer.Option(
        False,
        "--cbf",
        help="Coherence-based filtering (Remy et al.) first: keep the largest "
        "set of mutually coherent episodes.",
    ),
    lcc: bool = typer.Option(False, "--lcc", help="Apply low-confidence correction."),
    jitter_correct: bool = typer.Option(
        False, "--jitter", help="Apply jitter correction (low-pass)."
    ),
    jitter_first: bool = typer.Option(
        False, "--jitter-first", help="Run jitter correction before LCC (paper: LCC first)."
    ),
    jitter_targeted: bool = typer.Option(
        False,
        "--jitter-targeted",
        help="Repair only detected jitter (energy above the data's own band), keep deliberate "
        "switches sharp, refuse a repair a held-out check finds harmful.",
    ),
    scores: Path | None = typer.Option(
        None, "--scores", help="Reuse a scores file from `demosift score` (no retraining)."
    ),
    save_scores: Path | None = typer.Option(
        None, "--save-scores", help="Also write the LCC scores file here."
    ),
    plots: Path | None = plots_option(
        "each method's figure (fig4/fig5/cbf PNGs: --lcc or --auto's round 1, --jitter, --cbf)"
    ),
    overwrite: bool = overwrite_option(),
    trim_idle: bool = typer.Option(
        False,
        "--trim-idle",
        help="First trim the idle start and end of every episode (zero or tiny actions, "
        "gripper unchanged); never a whole episode.",
    ),
    control_hz: float | None = control_hz_option(),
    *,
    scoring: ScoringConfig,
    treatment: TreatmentConfig,
    jitter: JitterConfig,
    targeted: TargetedJitterConfig,
    coherence: CoherenceConfig,
    idle: IdleConfig,
    autoclean: AutoConfig,
    execution: ExecutionConfig,
) -> None:
    """Clean a dataset: the recommended --auto pipeline, or idle trimming, coherence
    filtering, LCC and/or jitter correction.

    LeRobot video features stay video; frames removed inside an episode split it (--gaps).

    Dropped episodes: OUT.keep.json and OUT.commands.txt (lerobot-edit-dataset, lerobot-train
    --dataset.episodes, robomimic filter key) are written beside OUT.
    """
    from demosift.clean import IssueReport, Pipeline
    from demosift.clean.pipeline import TreatScores
    from demosift.cli import console
    from demosift.cli.ecosystem import write_keep_list
    from demosift.data.io import load

    if auto:
        if lcc or cbf or scores is not None:
            raise ConfigError("--auto runs its own scoring; drop --lcc, --cbf and --scores")
        check_output(data, output, overwrite)
        demos = with_control_hz(load(data), control_hz)
        scoring.check_data(demos)
        expert = None
        if treatment.corrections is not None or treatment.oracle:
            expert = treatment._expert(demos)
        run = execution.method_arguments()  # one backend for every step, closed at the end
        method = autoclean.method(scoring, expert, gaps=treatment.gaps, **run)
        steps: list[Any] = [method]
        if trim_idle:
            steps.insert(0, idle.method())
        if jitter_correct:
            steps.append(jitter.method())
        with run["backend"], progress_bar("training fold policies") as progress:
            method.progress = progress
            result = Pipeline(steps).clean(demos)
        result.demos.save(output, overwrite=overwrite)
        if save_scores is not None:
            next(r for r in result.reports if r.method == "auto").save(save_scores)
        scored = next((r for r in result.reports if r.method == "low_confidence"), None)
        for report in result.reports:
            if report.method == "auto":
                _print_auto_summary(report, scored)
            elif report.method != "low_confidence" and report.method in SUMMARIES:
                # each round's scores report is auto's input, not its decision: its own
                # threshold flags other frames, so its table would print a second, different
                # "frames flagged"; the auto table says what every round flagged, asked, removed
                SUMMARIES[report.method](report)
        _plot(result.reports, plots)
        console.print(
            f"wrote {output} ({result.demos.n_episodes} episodes, {result.demos.n_frames} frames)"
        )
        for path in write_keep_list(demos, result.demos, output, data):
            console.print(f"wrote {path}")
        return
    if not (jitter_correct or jitter_targeted or lcc or cbf or trim_idle):
        raise ConfigError(
            "nothing to do: pass --auto (recommended), --jitter, --jitter-targeted, --lcc, "
            "--cbf, --trim-idle or a combination"
        )
    if jitter_correct and jitter_targeted:
        raise ConfigError("choose one of --jitter (the paper's filter) and --jitter-targeted")
    check_output(data, output, overwrite)
    if lcc:
        treatment.check()
    demos = with_control_hz(load(data), control_hz)
    if cbf:
        coherence.check_keys(demos)
    if lcc and scores is None:
        scoring.check_data(demos)
    saved = None if scores is None or not lcc else IssueReport.load(scores)
    run = execution.method_arguments()  # one backend for every step, closed at the end
    bar = progress_bar("training fold policies", enabled=lcc and saved is None)
    with run["backend"], bar as progress:
        steps: list[Any] = []
        if lcc:
            changes: dict[str, Any] = dict(
                treatment.method_arguments(demos), progress=progress, **run
            )
            if saved is not None and scoring.threshold is None:
                # No rule given: keep the scores file's own flags (the frames reviewed).
                changes["threshold"] = float(saved.info["threshold"])
            method = scoring.method(**changes)
            steps.append(
                method if saved is None else TreatScores(method, saved, scores, scored=demos)
            )
        if jitter_correct:
            steps.insert(0 if jitter_first else len(steps), jitter.method())
        if jitter_targeted:
            # --exclude (the gripper, a binary command) holds for the targeted repair too
            method = targeted.method(exclude=jitter.exclude)
            steps.insert(0 if jitter_first else len(steps), method)
        if cbf:
            steps.insert(0, coherence.method(backend=run["backend"]))
        if trim_idle:
            steps.insert(0, idle.method())

        def after_step(i: int, step: Any, seen: Any, result: Any) -> None:
            if result.report.method != "low_confidence":
                return
            if save_scores is not None:
                _scores_of_input(result.report, seen, demos).save(save_scores)
            _warn_unapplied(changes["expert"] or changes["reviewer"], seen, result.report)

        result = Pipeline(steps).clean(demos, after_step=after_step)
    result.demos.save(output, overwrite=overwrite)  # every format: LeRobot refuses by default
    _print_and_plot(result.reports, plots, marked=coherence.mark)
    console.print(
        f"wrote {output} ({result.demos.n_episodes} episodes, {result.demos.n_frames} frames)"
    )
    for path in write_keep_list(demos, result.demos, output, data):
        console.print(f"wrote {path}")


def _warn_unapplied(expert: Any, demos: Any, report: Any) -> None:
    """Say so when reviewed corrections fall on frames this run did not flag."""
    from demosift.clean.treatments import CorrectionsExpert
    from demosift.cli import warn

    if not isinstance(expert, CorrectionsExpert):
        return
    missed = expert.unflagged(demos, report.is_issue)
    if missed:
        warn(
            f"{missed} correction(s) name frames this run did not flag, so they were not "
            "applied. Pass the reviewed scores file with --scores (and no --threshold) to treat "
            "exactly the frames that were reviewed."
        )


def _scores_of_input(report: Any, seen: Any, demos: Any) -> Any:
    """The LCC scores as the input file's: rows for every input frame, its path and fingerprint.

    When an earlier step (``--cbf``) removed episodes, the frames it removed get no score, so
    ``review`` and ``clean --scores`` can open the scores with the input dataset.
    """
    if seen is demos or report.ids is None:
        return report
    from demosift.clean.corrections import dataset_fingerprint

    full = report.reindex(demos.frame_ids, demos)
    full.info["dataset_fingerprint"] = dataset_fingerprint(demos)
    full.info["dataset_path"] = None if demos.source is None else str(Path(demos.source).resolve())
    full.info["unscored_by_earlier_steps"] = int(demos.n_frames - seen.n_frames)
    return full


def _print_auto_summary(report: Any, scored: Any = None) -> None:
    """What ``clean --auto`` scored, flagged, asked and did, round by round (``scored``: round
    1's scores report, which says which network scored under ``--scorer-capacity auto``).
    """
    from rich.table import Table

    from demosift.cli import console

    s, info = report.summary, report.info
    th = info.get("segment_thresholds", {})
    table = Table(title="auto clean", show_header=False)
    table.add_row("frames scored", f"{s['frames_scored']} of {s['frames']}")
    table.add_row(
        "thresholds",
        f"seed {th.get('high', float('nan')):.4g}, grow {th.get('low', float('nan')):.4g} "
        "(normalised error; null fitted on the lower half of the scores)",
    )
    table.add_row(
        "frames flagged, all rounds",
        f"{s['frames_flagged']} ({100 * s['flagged_share']:.2f}%) in {s['segments']} segments",
    )
    table.add_row("expert queries", f"{s['queries']} ({100 * s['query_share']:.2f}% of frames)")
    for key, name in (
        ("frames_expert", "corrected by the expert"),
        ("frames_expert_kept", "reviewed, kept as demonstrated"),
        ("frames_removed", "removed (fallback)"),
        ("frames_robot", "robot control (fallback)"),
        ("frames_kept", "kept unreviewed (fallback)"),
        ("frames_episode_dropped", "in episodes dropped whole"),
        ("frames_expert_removed", "removed by the reviewer"),
    ):
        if s.get(key):
            table.add_row(f"  {name}", str(s[key]))
    rule_names = {"median_error": "median error", "novel": "novel states"}
    for rule, ids in (info.get("rounds") or [{}])[0].get("episodes_dropped_by", {}).items():
        table.add_row(f"  episodes dropped ({rule_names.get(rule, rule)})", str(len(ids)))
    network = "" if scored is None else _scoring_network(scored)
    if network:
        table.add_row("scoring network", f"{network} (chosen in round 1, kept by later rounds)")
    table.add_row("rounds", f"{s['rounds']} ({info.get('stop_reason')})")
    for r in info.get("rounds", []):
        table.add_row(
            f"  round {r['round']}",
            f"{r['frames_scored']} scored, {r['frames_flagged']} flagged "
            f"({r['frames_newly_flagged']} new), {r.get('expert_queries', 0)} asked, "
            f"{r.get('frames_removed', 0)} removed",
        )
    console.print(table)
