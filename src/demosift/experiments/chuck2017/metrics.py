"""What the experiment measures about one operator's data and about a finished run.

Per operator: demonstration quality, how well jitter correction's control change and the
low-confidence scores find the simulator's labelled mistakes, coherence filtering's choice,
figure 7's per-demonstration errors and figure 3's example paths. Per run: a metric per
(unit, treatment) table with units paired across treatments.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from demosift.data.demonstrations import Demonstrations
from demosift.data.labels import MISTAKE_JITTER, MISTAKE_OBSTRUCTIVE
from demosift.experiments.stats import auroc, precision_recall

if TYPE_CHECKING:
    from demosift.clean.base import IssueReport
    from demosift.experiments.chuck2017.results import Chuck2017Results


def demo_quality(op: Demonstrations) -> dict[str, Any]:
    """How the operator demonstrated: success, lengths, share of frames per mistake label."""
    mistake = np.asarray(op.annotations["mistake"])
    success = op.meta_column("success").astype(bool)
    return {
        "demo_success": float(success.mean()),
        "frames": int(op.n_frames),
        "mean_length": float(op.episode_lengths.mean()),
        "share_jitter": float((mistake == MISTAKE_JITTER).mean()),
        "share_obstructive": float((mistake == MISTAKE_OBSTRUCTIVE).mean()),
    }


def jitter_detection(op: Demonstrations, change: np.ndarray) -> dict[str, Any]:
    """How well jitter correction's per-frame control change ranks the jitter-labelled frames."""
    mistake = np.asarray(op.annotations["mistake"])
    return {
        "auroc_vs_jitter": auroc(change, mistake == MISTAKE_JITTER),
        "mean_change": float(change.mean()),
    }


def lcc_detection(op: Demonstrations, report: IssueReport) -> dict[str, Any]:
    """Precision, recall and AUROC of the low-confidence flags against obstructive frames."""
    mistake = np.asarray(op.annotations["mistake"])
    scores = np.asarray(report.scores)
    scored = np.isfinite(scores)
    obstructive = mistake == MISTAKE_OBSTRUCTIVE
    return {
        **precision_recall(report.is_issue[scored], obstructive[scored]),
        "auroc": auroc(scores, obstructive),
        "threshold": report.info.get("threshold"),
        "scored_frames": int(scored.sum()),
        "flagged_share": float(report.is_issue[scored].mean()) if scored.any() else 0.0,
        "share_above_0.65": float((scores[scored] > 0.65).mean()) if scored.any() else 0.0,
    }


def cbf_detection(op: Demonstrations, report: IssueReport) -> dict[str, Any]:
    """What coherence filtering kept and dropped, against each episode's obstructive share."""
    mistake = np.asarray(op.annotations["mistake"])
    dropped = np.asarray(report.is_issue, dtype=bool)
    per_episode_obstructive = np.array(
        [(m == MISTAKE_OBSTRUCTIVE).mean() for m in op.split_by_episode(mistake)]
    )
    return {
        "kept_episodes": int((~dropped).sum()),
        "episodes": int(op.n_episodes),
        "summary": report.summary,
        "obstructive_share_kept": float(per_episode_obstructive[~dropped].mean()),
        "obstructive_share_dropped": (
            float(per_episode_obstructive[dropped].mean()) if dropped.any() else None
        ),
        "auroc_vs_obstructive_share": auroc(
            np.asarray(report.scores),
            per_episode_obstructive > np.median(per_episode_obstructive),
        ),
    }


def targeted_jitter_detection(op: Demonstrations, report: IssueReport) -> dict[str, Any]:
    """Targeted jitter repair: its detection against the jitter labels, and what it changed."""
    mistake = np.asarray(op.annotations["mistake"])
    jitter = mistake == MISTAKE_JITTER
    clean = mistake != MISTAKE_OBSTRUCTIVE
    scores = np.asarray(report.scores)
    flagged = np.asarray(report.is_issue, dtype=bool)
    check = report.info.get("check", {})
    return {
        **precision_recall(flagged, jitter),
        "auroc_vs_jitter": auroc(scores, jitter),
        "auroc_vs_jitter_without_obstructive": auroc(scores[clean], jitter[clean]),
        "precision_vs_any_mistake": (
            float((mistake[flagged] != 0).mean()) if flagged.any() else None
        ),
        "task_band_hz": report.info["task_band_hz"],
        "segments": int(report.summary["segments"]),
        "frames_in_segments": int(report.summary["frames_in_segments"]),
        "refused": bool(check.get("refused", False)),
        "check_difference": check.get("mean_episode_difference"),
        "frames_changed": int(report.summary.get("frames_changed", 0)),
    }


def experience(op: Demonstrations, cv: np.ndarray, change: np.ndarray) -> dict[str, Any]:
    """Figure 7: per-demonstration mean CV error and jitter change against the demo's index."""
    index = op.meta_column("index").astype(float)
    ep = op.episode_index
    cv_mean = np.full(op.n_episodes, np.nan)
    ch_mean = np.zeros(op.n_episodes)
    for i in range(op.n_episodes):
        rows = ep == i
        vals = cv[rows][np.isfinite(cv[rows])]
        cv_mean[i] = vals.mean() if vals.size else np.nan
        ch_mean[i] = change[rows].mean()
    ok = np.isfinite(cv_mean)
    return {
        "index": index.tolist(),
        "cv_error": cv_mean.tolist(),
        "jitter_change": ch_mean.tolist(),
        "corr_cv": correlation(index[ok], cv_mean[ok]),
        "corr_jitter": correlation(index, ch_mean),
    }


def example_paths(op: Demonstrations, cv: np.ndarray, change: np.ndarray) -> dict:
    """Figure 3's examples: the episode with the most frames above the LCC threshold's share
    of high error, and the one with the largest mean jitter change, with per-frame scores.
    """
    out: dict[str, np.ndarray] = {}
    if "gripper_xy" not in op.annotations:
        return out
    xy = np.asarray(op.annotations["gripper_xy"], dtype=np.float32)
    cv_filled = np.where(np.isfinite(cv), cv, -np.inf)
    per_ep_cv = np.array([seg.max() for seg in op.split_by_episode(cv_filled)])
    per_ep_change = np.array([seg.mean() for seg in op.split_by_episode(change)])
    for tag, ep, values in (
        ("lcc", int(np.argmax(per_ep_cv)), cv),
        ("jc", int(np.argmax(per_ep_change)), change),
    ):
        rows = op.episode_slices()[ep]
        out[f"fig3_{tag}_xy"] = xy[rows]
        out[f"fig3_{tag}_score"] = np.nan_to_num(values[rows], nan=0.0).astype(np.float32)
        out[f"fig3_{tag}_mistake"] = np.asarray(op.annotations["mistake"][rows], np.float32)
    return out


def correlation(x: np.ndarray, y: np.ndarray) -> float:
    """Pearson correlation, NaN for fewer than 3 points or a constant side."""
    if len(x) < 3 or np.std(x) == 0 or np.std(y) == 0:
        return float("nan")
    return float(np.corrcoef(x, y)[0, 1])


def operator_metrics(
    op: Demonstrations,
    jitter_change: np.ndarray,
    report: IssueReport | None,
    reports: dict[str, IssueReport],
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Every per-operator figure of the results, and the curves of figures 3-5."""
    info = demo_quality(op)
    curves: dict[str, np.ndarray] = {"jitter_change": np.sort(jitter_change)[::-1]}
    info["jitter_detection"] = jitter_detection(op, jitter_change)
    if report is not None:
        scores = np.asarray(report.scores)
        curves["cv_error"] = np.sort(scores[np.isfinite(scores)])[::-1]
        info["lcc_detection"] = lcc_detection(op, report)
        info["experience"] = experience(op, scores, jitter_change)
        curves.update(example_paths(op, scores, jitter_change))
    if "cbf" in reports:
        info["cbf"] = cbf_detection(op, reports["cbf"])
    if "jitter_targeted" in reports:
        info["jitter_targeted"] = targeted_jitter_detection(op, reports["jitter_targeted"])
    return info, curves


# ------------------------------------------------------------------ over a finished run
def runs_table(results: Chuck2017Results, metric: str = "success_rate") -> dict[str, np.ndarray]:
    """One metric per (unit, treatment); units are (data seed, operator), seeds averaged.

    Returns a dict ``treatment -> (n_units,)`` array, units in a fixed order, so differences
    between treatments are paired by unit.
    """
    units = sorted({(r["data_seed"], r["operator"]) for r in results.runs})
    values: dict[tuple[str, tuple[int, str]], list[float]] = {}
    for r in results.runs:
        values.setdefault((r["treatment"], (r["data_seed"], r["operator"])), []).append(r[metric])
    treatments = list(dict.fromkeys(r["treatment"] for r in results.runs))
    return {t: np.array([np.mean(values.get((t, u), [np.nan])) for u in units]) for t in treatments}


def seeds_of(results: Chuck2017Results) -> Sequence[int]:
    """The training seeds of a run."""
    return sorted({r["train_seed"] for r in results.runs})
