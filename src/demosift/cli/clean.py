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

from demosift.cli.progress import progress_bar
from demosift.errors import ConfigError

GROUP_HELP = "Episode metadata key to score per group ('operator'); 'none' scores all at once."


def register(app: typer.Typer) -> None:
    """Add ``score`` and ``clean`` to the main app."""
    app.command("score")(score)
    app.command("clean")(clean)


# ------------------------------------------------------------------------------ shared helpers
def threshold_rule(threshold: float | None, quantile: float | None, knee: bool) -> Any:
    """The one threshold rule the options name.

    Default: :class:`~demosift.stats.thresholds.NullThreshold` (p = 0.01), derived from the
    scores' own distribution, so it flags a sane share on any dataset (the paper's absolute
    0.65 flags 24% of the simulated part-extraction frames).
    """
    from demosift.stats.thresholds import (
        AbsoluteThreshold,
        KneeThreshold,
        NullThreshold,
        QuantileThreshold,
    )

    given = [n for n, v in (("--threshold", threshold), ("--quantile", quantile)) if v is not None]
    if knee:
        given.append("--knee")
    if len(given) > 1:
        raise ConfigError(f"choose one threshold rule, got {' and '.join(given)}")
    if quantile is not None:
        return QuantileThreshold(quantile)
    if knee:
        return KneeThreshold()
    if threshold is None:
        return NullThreshold()
    return AbsoluteThreshold(threshold)


def policy_factory(name: str) -> str:
    """``auto`` (conv when the dataset has images, else mlp), ``mlp`` or ``conv``."""
    from demosift.errors import did_you_mean

    kinds = ("auto", "mlp", "conv")
    if name not in kinds:
        raise ConfigError(
            f"--policy must be auto, mlp or conv, got {name!r}." + did_you_mean(name, kinds)
        )
    return name


def train_options(iterations: int | None, batch_size: int | None, lr: float | None) -> dict:
    return {
        k: v
        for k, v in (("iterations", iterations), ("batch_size", batch_size), ("lr", lr))
        if v is not None
    }


def _check_output(data: Path, output: Path, overwrite: bool) -> None:
    if output.resolve() == data.resolve():
        raise ConfigError(
            f"the output {output} is the input dataset; demosift never modifies its input, "
            "choose another -o path"
        )
    if output.exists() and not overwrite:
        raise FileExistsError(f"{output} exists; pass --overwrite or choose another -o path")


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
    for group, count in s.get("flagged_per_group", {}).items():
        if group != "None":
            table.add_row(f"  flagged, {report.info.get('group_by')} {group}", str(count))
    if "treatment" in s:
        t = s["treatment"]
        table.add_row("treatment", ", ".join(f"{k}={v}" for k, v in t.items()))
    console.print(table)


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


def _expert(corrections: Path | None, oracle: bool) -> Any:
    if corrections is not None and oracle:
        raise ConfigError("choose --corrections FILE or --oracle, not both")
    if corrections is not None:
        from demosift.clean.treatments import CorrectionsExpert

        return CorrectionsExpert(corrections)
    if oracle:
        try:
            from demosift.sim.experts import PartExtractionExpert
        except ImportError as exc:
            raise ConfigError(f"the simulator's expert is not available ({exc})") from None
        return PartExtractionExpert()
    return None


# ------------------------------------------------------------------------------ score
def score(
    data: Path = typer.Argument(..., help="Dataset: .h5/.hdf5, .npz, or a LeRobot directory."),
    output: Path = typer.Option(..., "-o", "--output", help="Scores file to write (.h5)."),
    folds: int = typer.Option(11, "--folds", help="K training folds (+1 held-out test fold)."),
    group_by: str = typer.Option("operator", "--group-by", help=GROUP_HELP),
    threshold: float | None = typer.Option(
        None,
        "--threshold",
        help="Absolute normalised-error threshold (paper 0.65). Default: the score a correct "
        "frame exceeds 1% of the time, from the scores' own distribution.",
    ),
    quantile: float | None = typer.Option(
        None, "--quantile", help="Flag scores above this quantile (0.95 = top 5%)."
    ),
    knee: bool = typer.Option(False, "--knee", help="Threshold at the knee of the sorted curve."),
    normalisation: str = typer.Option("std", "--normalisation", help="std or box."),
    policy: str = typer.Option("auto", "--policy", help="auto, mlp (state) or conv (image)."),
    iterations: int | None = typer.Option(None, "--iterations", help="Training steps per model."),
    batch_size: int | None = typer.Option(None, "--batch-size", help="Frames per step."),
    lr: float | None = typer.Option(None, "--lr", help="Adam learning rate."),
    holdout_test_fold: bool = typer.Option(
        False,
        "--holdout-test-fold",
        help="Keep a (K+1)-th fold of episodes unscored (the experiments' evaluation device). "
        "Default: score every frame.",
    ),
    no_test_fold: bool = typer.Option(
        False, "--no-test-fold", hidden=True, help="Deprecated: scoring every frame is the default."
    ),
    seed: int = typer.Option(0, "--seed", help="Seeds folds and training."),
    plots: Path | None = typer.Option(None, "--plots", help="Write fig4_cv_error.png here."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing output."),
) -> None:
    """Cross-validate a policy and write every frame's low-confidence score (no repair)."""
    from demosift.clean import LowConfidenceCorrection
    from demosift.cli import console
    from demosift.data.io import load

    _check_output(data, output, overwrite)
    rule = threshold_rule(threshold, quantile, knee)
    demos = load(data)
    with progress_bar("training fold policies") as progress:
        lcc = LowConfidenceCorrection(
            n_folds=folds,
            threshold=rule,
            treatment="none",
            group_by=None if group_by.lower() == "none" else group_by,
            make_policy=policy_factory(policy),
            train_kwargs=train_options(iterations, batch_size, lr),
            normalisation=normalisation,
            holdout_test_fold=holdout_test_fold and not no_test_fold,
            seed=seed,
            progress=progress,
        )
        report = lcc.score(demos)
    report.save(output)
    _print_lcc_summary(report)
    if plots is not None:
        from demosift.plots import plot_report

        plot_report(report, plots / "fig4_cv_error.png")
    console.print(f"wrote {output}")


# ------------------------------------------------------------------------------ clean
def clean(
    data: Path = typer.Argument(..., help="Dataset: .h5/.hdf5, .npz, or a LeRobot directory."),
    output: Path = typer.Option(..., "-o", "--output", help="Cleaned dataset to write."),
    jitter: bool = typer.Option(False, "--jitter", help="Apply jitter correction (low-pass)."),
    lcc: bool = typer.Option(False, "--lcc", help="Apply low-confidence correction."),
    treatment: str = typer.Option(
        "expert", "--treatment", help="LCC treatment: expert, robot, remove or select."
    ),
    corrections: Path | None = typer.Option(
        None, "--corrections", help="Corrections file (.json/.sqlite) for expert or select."
    ),
    oracle: bool = typer.Option(
        False, "--oracle", help="Use the simulator's expert (simulated datasets only)."
    ),
    scores: Path | None = typer.Option(
        None, "--scores", help="Reuse a scores file from `demosift score` (no retraining)."
    ),
    threshold: float | None = typer.Option(
        None, "--threshold", help="Absolute (paper 0.65). Default: from the scores' distribution."
    ),
    quantile: float | None = typer.Option(None, "--quantile", help="0.95 flags the top 5%."),
    knee: bool = typer.Option(False, "--knee", help="Knee of the sorted error curve."),
    folds: int = typer.Option(11, "--folds", help="K training folds (+1 held-out test fold)."),
    group_by: str = typer.Option("operator", "--group-by", help=GROUP_HELP),
    normalisation: str = typer.Option("std", "--normalisation", help="std or box."),
    policy: str = typer.Option("auto", "--policy", help="auto, mlp (state) or conv (image)."),
    iterations: int | None = typer.Option(None, "--iterations", help="Training steps per model."),
    batch_size: int | None = typer.Option(None, "--batch-size", help="Frames per step."),
    lr: float | None = typer.Option(None, "--lr", help="Adam learning rate."),
    seed: int = typer.Option(0, "--seed", help="Seeds folds and training."),
    cutoff_hz: float = typer.Option(0.2, "--cutoff-hz", help="Low-pass cutoff in Hz."),
    order: int = typer.Option(5, "--order", help="Butterworth filter order."),
    cutoff_meaning: str = typer.Option(
        "single_pass",
        "--cutoff-meaning",
        help="single_pass: one pass is -3 dB at the cutoff (paper); zero_phase: the "
        "forward-backward result is.",
    ),
    causal: bool = typer.Option(False, "--causal", help="Causal filtering (delays controls)."),
    exclude: list[str] = typer.Option(
        [], "--exclude", help="Action dimension not to filter (repeatable)."
    ),
    jitter_first: bool = typer.Option(
        False, "--jitter-first", help="Run jitter correction before LCC (paper: LCC first)."
    ),
    save_scores: Path | None = typer.Option(
        None, "--save-scores", help="Also write the LCC scores file here."
    ),
    plots: Path | None = typer.Option(None, "--plots", help="Write figure 4/5 PNGs here."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing output."),
    cbf: bool = typer.Option(
        False,
        "--cbf",
        help="Coherence-based filtering (Remy et al.) first: keep the largest "
        "set of mutually coherent episodes.",
    ),
    cbf_mark: bool = typer.Option(
        False, "--cbf-mark", help="With --cbf: keep every episode, write filter keys instead."
    ),
    # ---- the recommended pipeline (issue 10): segments, expert queue, rounds
    auto: bool = typer.Option(
        False,
        "--auto",
        help="The recommended pipeline: score every frame, find mistake segments, drop "
        "episodes wrong throughout, ask the expert (with --budget) and remove the rest, in "
        "rounds until the flags stop changing.",
    ),
    budget: str | None = typer.Option(
        None,
        "--budget",
        help="With --auto: share of frames the expert may be asked about (0.1 = 10%), or "
        "'auto'; needs --corrections or --oracle.",
    ),
    fallback: str = typer.Option(
        "remove",
        "--fallback",
        help="With --auto: flagged segments nobody reviewed: remove, robot or keep.",
    ),
    rounds: int = typer.Option(3, "--rounds", help="With --auto: at most this many rounds."),
    holdout_test_fold: bool = typer.Option(
        False,
        "--holdout-test-fold",
        help="Keep a (K+1)-th fold of episodes unscored and untreated (the experiments' device).",
    ),
) -> None:
    """Clean a dataset: the recommended --auto pipeline, or coherence filtering, low-confidence
    and/or jitter correction.
    """
    from demosift.clean import IssueReport, JitterCorrection, LowConfidenceCorrection
    from demosift.clean.treatments import CorrectionsExpert
    from demosift.cli import console
    from demosift.data.io import load

    if auto:
        if lcc or cbf or scores is not None:
            raise ConfigError("--auto runs its own scoring; drop --lcc, --cbf and --scores")
        _check_output(data, output, overwrite)
        _run_auto(
            data, output, budget=budget, fallback=fallback, rounds=rounds,
            expert=_expert(corrections, oracle), oracle=oracle, folds=folds, group_by=group_by,
            policy=policy, train_kwargs=train_options(iterations, batch_size, lr),
            normalisation=normalisation, holdout_test_fold=holdout_test_fold, seed=seed,
            jitter=jitter, cutoff_hz=cutoff_hz, order=order, save_scores=save_scores,
        )  # fmt: skip
        return
    if budget is not None:
        raise ConfigError(
            "--budget belongs to --auto: demosift clean DATA -o OUT --auto --budget 0.1"
        )
    if not (jitter or lcc or cbf):
        raise ConfigError("nothing to do: pass --auto (recommended), --jitter, --lcc, --cbf")
    if cbf_mark and not cbf:
        raise ConfigError("--cbf-mark needs --cbf")
    _check_output(data, output, overwrite)
    rule = threshold_rule(threshold, quantile, knee)
    expert = reviewer = None
    if lcc:
        if treatment == "select":
            if corrections is None:
                raise ConfigError("--treatment select needs --corrections FILE (the reviewer's)")
            reviewer = CorrectionsExpert(corrections)
        elif treatment == "expert":
            expert = _expert(corrections, oracle)
            if expert is None:
                raise ConfigError(
                    "--treatment expert needs --corrections FILE (from `demosift review`) or "
                    "--oracle (simulated data); or choose --treatment robot, remove or select"
                )
    demos = load(data)
    if oracle and demos.attrs.get("env_id") != "demosift/PartExtraction-v0":
        raise ConfigError(
            "--oracle is the part-extraction simulator's expert; this dataset's env_id is "
            f"{demos.attrs.get('env_id')!r}, not 'demosift/PartExtraction-v0'. Use --corrections"
        )
    methods: list[tuple[str, Any]] = []
    if lcc:
        methods.append(
            (
                "lcc",
                LowConfidenceCorrection(
                    n_folds=folds,
                    threshold=rule,
                    treatment=treatment,
                    expert=expert,
                    reviewer=reviewer,
                    group_by=None if group_by.lower() == "none" else group_by,
                    make_policy=policy_factory(policy),
                    train_kwargs=train_options(iterations, batch_size, lr),
                    normalisation=normalisation,
                    holdout_test_fold=holdout_test_fold,
                    seed=seed,
                ),
            )
        )
    if jitter:
        jc = JitterCorrection(
            order=order,
            cutoff_hz=cutoff_hz,
            zero_phase=not causal,
            exclude=tuple(exclude),
            cutoff_meaning=cutoff_meaning,  # type: ignore[arg-type]
            normalisation=normalisation,
        )
        methods.insert(0 if jitter_first else len(methods), ("jitter", jc))
    if cbf:
        from demosift.clean.coherence import CoherenceFilter

        methods.insert(0, ("cbf", CoherenceFilter(mode="mark" if cbf_mark else "drop", seed=seed)))
    reports = []
    current = demos
    for kind, method in methods:
        if kind == "lcc":
            if scores is not None:
                report = IssueReport.load(scores)
                _check_scores(report, current, scores)
                if threshold is None and quantile is None and not knee:
                    # No rule given: keep the scores file's own flags (the frames reviewed).
                    from demosift.stats.thresholds import AbsoluteThreshold

                    method.threshold = AbsoluteThreshold(float(report.info["threshold"]))
                result = method.treat(current, report)
            else:
                with progress_bar("training fold policies") as progress:
                    method.progress = progress
                    result = method.clean(current)
            if save_scores is not None:
                result.report.save(save_scores)
            _warn_unapplied(expert or reviewer, current, result.report)
        else:
            result = method.clean(current)
        current = result.demos
        reports.extend(result.reports)
    current.save(output)
    for report in reports:
        if report.method == "low_confidence":
            _print_lcc_summary(report)
        elif report.level == "episode":
            console.print(
                f"coherence filtering: {report.n_issues} of {len(report.scores)} episodes "
                f"{'marked' if cbf_mark else 'dropped'} as incoherent "
                f"(kept {'; '.join(g['why'] for g in report.info.get('groups', []))})",
                highlight=False,
            )
        else:
            _print_jitter_summary(report)
        if plots is not None:
            from demosift.plots import plot_report

            name = "fig4_cv_error.png" if report.method == "low_confidence" else "fig5_jitter.png"
            plot_report(report, plots / name)
    console.print(f"wrote {output} ({current.n_episodes} episodes, {current.n_frames} frames)")


def _warn_unapplied(expert: Any, demos: Any, report: Any) -> None:
    """Say so when reviewed corrections fall on frames this run did not flag."""
    from demosift.clean.treatments import CorrectionsExpert
    from demosift.cli import err_console

    if not isinstance(expert, CorrectionsExpert):
        return
    missed = expert.unflagged(demos, report.is_issue)
    if missed:
        err_console.print(
            f"[yellow]warning:[/] {missed} correction(s) name frames this run did not flag, so "
            "they were not applied. Pass the reviewed scores file with --scores (and no "
            "threshold option) to treat exactly the frames that were reviewed.",
            highlight=False,
        )


def _check_scores(report: Any, demos: Any, path: Path) -> None:
    from demosift.clean.corrections import dataset_fingerprint
    from demosift.errors import DatasetError

    if report.method != "low_confidence" or report.level != "frame":
        raise DatasetError(
            f"--scores needs a low-confidence scores file; this is a {report.method!r} report",
            path=path,
        )
    expected = report.info.get("dataset_fingerprint")
    if expected and expected != dataset_fingerprint(demos):
        raise DatasetError(
            "the scores were computed on a different dataset (fingerprint "
            f"{expected}, this dataset {dataset_fingerprint(demos)}); score this dataset",
            path=path,
        )


# ------------------------------------------------------------------------------ --auto
def _parse_budget(budget: str | None) -> float | str | None:
    if budget is None or budget == "auto":
        return budget
    try:
        value = float(budget)
    except ValueError:
        raise ConfigError(
            f"--budget must be a share such as 0.1, or 'auto'; got {budget!r}"
        ) from None
    if not 0 < value <= 1:
        raise ConfigError(f"--budget is a share of frames in (0, 1], got {budget}")
    return value


def _run_auto(
    data: Path,
    output: Path,
    *,
    budget: str | None,
    fallback: str,
    rounds: int,
    expert: Any,
    oracle: bool,
    folds: int,
    group_by: str,
    policy: str,
    train_kwargs: dict,
    normalisation: str,
    holdout_test_fold: bool,
    seed: int,
    jitter: bool,
    cutoff_hz: float,
    order: int,
    save_scores: Path | None,
) -> None:
    """``demosift clean --auto``: :class:`~demosift.clean.auto.AutoClean` (+ optional jitter)."""
    from demosift.clean.auto import AutoClean
    from demosift.cli import console
    from demosift.data.io import load

    share = _parse_budget(budget)
    if share is not None and expert is None:
        raise ConfigError(
            "--budget needs an expert: --corrections FILE (from `demosift review`) or --oracle "
            "(simulated data); without one, drop --budget"
        )
    if expert is not None and share is None:
        raise ConfigError("an expert was given but no --budget; pass --budget 0.1 (or 'auto')")
    demos = load(data)
    if oracle and demos.attrs.get("env_id") != "demosift/PartExtraction-v0":
        raise ConfigError(
            "--oracle is the part-extraction simulator's expert; this dataset's env_id is "
            f"{demos.attrs.get('env_id')!r}. Use --corrections"
        )
    with progress_bar("training fold policies") as progress:
        method = AutoClean(
            budget=share,
            expert=expert,
            fallback=fallback,
            max_rounds=rounds,
            n_folds=folds,
            group_by=None if group_by.lower() == "none" else group_by,
            make_policy=policy_factory(policy),
            train_kwargs=train_kwargs,
            normalisation=normalisation,
            holdout_test_fold=holdout_test_fold,
            seed=seed,
            progress=progress,
        )
        result = method.clean(demos)
    current = result.demos
    if jitter:
        from demosift.clean import JitterCorrection

        current = JitterCorrection(order=order, cutoff_hz=cutoff_hz).clean(current).demos
    current.save(output)
    if save_scores is not None:
        result.report.save(save_scores)
    _print_auto_summary(result.report)
    console.print(f"wrote {output} ({current.n_episodes} episodes, {current.n_frames} frames)")


def _print_auto_summary(report: Any) -> None:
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
        "frames flagged",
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
    table.add_row("rounds", f"{s['rounds']} ({info.get('stop_reason')})")
    for r in info.get("rounds", []):
        table.add_row(
            f"  round {r['round']}",
            f"{r['frames_scored']} scored, {r['frames_flagged']} flagged "
            f"({r['frames_newly_flagged']} new), {r.get('expert_queries', 0)} asked, "
            f"{r.get('frames_removed', 0)} removed",
        )
    console.print(table)
