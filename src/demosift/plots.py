"""Figures (matplotlib, Agg backend, PNG) for cleaning reports and experiments.

- :func:`sorted_scores_figure` / :func:`plot_sorted_scores`: a score curve sorted ascending
  against rank, with the threshold line and the flagged share shaded: the paper's figure 4
  (normalised cross-validation error) and figure 5 (normalised jitter control change).
- :func:`plot_report`: the right one of those for an :class:`~demosift.clean.IssueReport`.
- :func:`plot_success_rates`: bars with standard errors (figures 1 and 6).
- :func:`plot_path_scores`: a 2-D path coloured by a per-frame score (figure 3).
- :func:`plot_score_trend`: per-episode values against demonstration order (figure 7).

Every ``plot_*`` function writes a PNG atomically and returns its path; the ``*_figure``
functions return the :class:`matplotlib.figure.Figure` so callers (and tests) can inspect it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from demosift.clean.base import IssueReport


def _figure(width: float = 6.0, height: float = 4.0) -> Figure:
    from matplotlib.figure import Figure

    # A bare Figure draws with the Agg canvas and never touches pyplot's global state.
    return Figure(figsize=(width, height), dpi=100, layout="constrained")


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG to ``path`` atomically; returns the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from demosift.data.atomic import atomic_file

    path = Path(path)
    FigureCanvasAgg(fig)
    with atomic_file(path) as tmp:
        fig.savefig(tmp, format="png")
    return path


def sorted_scores_figure(
    scores: Any,
    threshold: float | None = None,
    *,
    title: str = "Sorted normalised cross-validation error",
    ylabel: str = "normalised error",
    label: str | None = None,
    log_y: bool = False,
) -> Figure:
    """Ascending sorted scores against rank, threshold line and flagged share shaded.

    Parameters
    ----------
    scores
        Per-frame scores; NaN (unscored) values are left out and counted in the legend.
    threshold
        ``tau``: drawn as a horizontal line; frames with ``score > tau`` are shaded.
    title, ylabel, label
        Texts; ``label`` names the curve in the legend.
    log_y
        Logarithmic y axis (useful for heavy tails; zeros are then not drawn).
    """
    values = np.asarray(scores, dtype=np.float64).reshape(-1)
    finite = np.sort(values[np.isfinite(values)])
    n, unscored = finite.size, values.size - finite.size
    fig = _figure()
    ax = fig.add_subplot(1, 1, 1)
    rank = np.arange(n)
    ax.plot(rank, finite, color="C0", lw=1.5, label=label or f"{n} frames")
    if threshold is not None and n:
        above = finite > threshold
        n_above = int(above.sum())
        first = int(np.argmax(above)) if n_above else n
        ax.axhline(threshold, color="C3", lw=1.0, ls="--", label=f"threshold {threshold:.3g}")
        if n_above:
            ax.axvspan(
                first,
                n - 1,
                color="C3",
                alpha=0.15,
                label=f"flagged: {n_above} ({100 * n_above / n:.1f}%)",
            )
    if log_y:
        ax.set_yscale("log")
    ax.set_xlabel("rank (frames sorted by score)" + (f"; {unscored} unscored" if unscored else ""))
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.set_xlim(0, max(n - 1, 1))
    ax.legend(loc="upper left", frameon=False)
    ax.grid(alpha=0.3)
    return fig


def plot_sorted_scores(
    scores: Any, path: str | Path, threshold: float | None = None, **kwargs: Any
) -> Path:
    """Write :func:`sorted_scores_figure` as a PNG; returns the path."""
    return save_figure(sorted_scores_figure(scores, threshold, **kwargs), path)


def plot_report(report: IssueReport, path: str | Path) -> Path:
    """Figure 4 for a low-confidence report, figure 5 for a jitter report, else a sorted curve."""
    if report.method == "low_confidence":
        return plot_sorted_scores(
            report.scores,
            path,
            report.info.get("threshold"),
            title="Sorted normalised cross-validation error (fig. 4)",
            ylabel=f"normalised CV error ({report.info.get('normalisation', '?')})",
        )
    if report.method == "jitter":
        return plot_sorted_scores(
            report.scores,
            path,
            None,
            title="Sorted normalised control change of jitter correction (fig. 5)",
            ylabel=f"normalised control change ({report.info.get('normalisation', '?')})",
        )
    return plot_sorted_scores(
        report.scores,
        path,
        report.info.get("threshold"),
        title=f"Sorted {report.method} scores",
        ylabel="score",
    )


def plot_success_rates(
    names: Sequence[str],
    means: Sequence[float],
    errors: Sequence[float] | None,
    path: str | Path,
    *,
    title: str = "Success rate on the test initial states",
    ylabel: str = "success rate",
    baseline: float | None = None,
) -> Path:
    """Bar chart of means with error bars (e.g. success rate per treatment, figures 1 and 6)."""
    fig = _figure(max(4.0, 1.2 * len(names) + 1.5), 4.0)
    ax = fig.add_subplot(1, 1, 1)
    x = np.arange(len(names))
    ax.bar(x, means, yerr=None if errors is None else errors, color="C0", capsize=4)
    if baseline is not None:
        ax.axhline(baseline, color="0.3", ls="--", lw=1, label=f"baseline {baseline:.3g}")
        ax.legend(frameon=False)
    ax.set_xticks(x, list(names), rotation=20, ha="right")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    return save_figure(fig, path)


def plot_path_scores(
    xy: Any,
    scores: Any,
    path: str | Path,
    *,
    threshold: float | None = None,
    title: str = "Demonstrated path coloured by score",
) -> Path:
    """One episode's 2-D path coloured by per-frame score (figure 3).

    ``xy`` is e.g. the ``gripper_xy`` annotation; frames above ``threshold`` are circled.
    """
    xy = np.asarray(xy, dtype=np.float64)
    values = np.asarray(scores, dtype=np.float64)
    fig = _figure(5.0, 4.5)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(xy[:, 0], xy[:, 1], color="0.2", lw=1)
    finite = np.isfinite(values)
    sc = ax.scatter(xy[finite, 0], xy[finite, 1], c=values[finite], cmap="viridis", s=14, zorder=3)
    fig.colorbar(sc, ax=ax, label="score")
    if threshold is not None:
        hot = finite & (values > threshold)
        ax.scatter(
            xy[hot, 0], xy[hot, 1], s=80, facecolors="none", edgecolors="C0", lw=1.5, zorder=4
        )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title)
    return save_figure(fig, path)


def plot_score_trend(
    x: Any,
    y: Any,
    path: str | Path,
    *,
    title: str = "Error against demonstration order",
    xlabel: str = "demonstration index",
    ylabel: str = "mean normalised error",
) -> Path:
    """Scatter of per-episode values against order with a least-squares line (figure 7)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    ok = np.isfinite(x) & np.isfinite(y)
    fig = _figure()
    ax = fig.add_subplot(1, 1, 1)
    ax.scatter(x[ok], y[ok], s=10, alpha=0.6)
    if ok.sum() >= 2 and np.ptp(x[ok]) > 0:
        slope, intercept = np.polyfit(x[ok], y[ok], 1)
        grid = np.linspace(x[ok].min(), x[ok].max(), 50)
        ax.plot(grid, slope * grid + intercept, color="C3", label=f"slope {slope:.3g}")
        ax.legend(frameon=False)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    return save_figure(fig, path)
