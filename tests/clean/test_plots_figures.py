import numpy as np
from PIL import Image

from demosift.clean import IssueReport
from demosift.plots import (
    plot_path_scores,
    plot_report,
    plot_score_trend,
    plot_sorted_scores,
    plot_success_rates,
    sorted_scores_figure,
)


def test_sorted_curve_draws_sorted_scores_threshold_and_flagged_share():
    rng = np.random.default_rng(0)
    scores = np.concatenate([rng.exponential(0.2, 500), [np.nan] * 20])
    fig = sorted_scores_figure(scores, 0.65)
    ax = fig.axes[0]
    curve, hline = ax.lines[0], ax.lines[1]
    y = curve.get_ydata()
    assert len(y) == 500 and np.all(np.diff(y) >= 0)
    assert np.allclose(hline.get_ydata(), 0.65)
    n_above = int((scores > 0.65).sum())
    (span,) = ax.patches
    x0 = span.get_x()
    assert x0 == 500 - n_above
    assert f"flagged: {n_above}" in " ".join(t.get_text() for t in ax.get_legend().get_texts())
    assert "20 unscored" in ax.get_xlabel()


def _is_png(path, min_size=(200, 150)):
    with Image.open(path) as im:
        assert im.format == "PNG"
        assert im.size[0] >= min_size[0] and im.size[1] >= min_size[1]
        assert len(set(np.asarray(im.convert("L")).reshape(-1).tolist())) > 5  # not blank


def test_plot_functions_write_pngs(tmp_path):
    rng = np.random.default_rng(1)
    scores = rng.exponential(0.3, 300)
    _is_png(plot_sorted_scores(scores, tmp_path / "fig4.png", 0.65))
    lcc = IssueReport("low_confidence", "frame", scores, scores > 0.65, info={"threshold": 0.65})
    _is_png(plot_report(lcc, tmp_path / "lcc.png"))
    jc = IssueReport("jitter", "frame", scores, scores > 0)
    _is_png(plot_report(jc, tmp_path / "jc.png"))
    _is_png(
        plot_success_rates(["base", "JC", "LCC"], [0.6, 0.7, 0.7], [0.02] * 3, tmp_path / "b.png")
    )
    xy = np.cumsum(rng.normal(size=(40, 2)), axis=0)
    _is_png(plot_path_scores(xy, scores[:40], tmp_path / "path.png", threshold=0.5))
    _is_png(plot_score_trend(np.arange(60), rng.normal(size=60), tmp_path / "trend.png"))
    assert not list(tmp_path.glob(".*tmp*"))
