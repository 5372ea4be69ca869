"""Shared by the review tests: a scored dataset, and `demosift review` run as a real process.

The scored dataset is built the way `demosift score` builds one: held-out predictions come from a
real fit (scikit-learn Ridge, cross-validated over episodes), not invented numbers, and the
scores file is a real IssueReport HDF5 file.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
from sklearn.linear_model import Ridge
from sklearn.model_selection import GroupKFold, cross_val_predict

from demosift.clean.base import IssueReport
from demosift.clean.corrections import dataset_fingerprint
from demosift.data.synthetic import make_demos


@dataclass
class Scored:
    data: Path
    scores: Path
    report: IssueReport
    segments: np.ndarray | None = None


def make_scored(
    directory: Path,
    *,
    n_episodes: int = 24,
    length: int = 40,
    image_size: int | None = 32,
    outlier_fraction: float = 0.1,
    flag_fraction: float = 0.05,
    n_folds: int = 6,
    seed: int = 0,
    data_name: str = "demos.npz",
    segment_reach: int | None = None,
) -> Scored:
    """Save a make_demos dataset (``data_name``: .npz or .h5) and its scores file (.h5).

    With ``segment_reach`` the report also carries segments (contract 3 of the shared
    contracts: ``IssueReport.segments``, saved as ``report/segments``): each flagged frame
    grown by ``segment_reach`` frames on each side within its episode, overlapping runs merged,
    scored by their highest frame score, sorted by score. (A stand-in for the detector's own
    segments, so the app is tested against the contract before that detector lands.)
    """
    demos = make_demos(
        n_episodes=n_episodes,
        length=length,
        image_size=image_size,
        outlier_fraction=outlier_fraction,
        seed=seed,
    )
    data = directory / data_name
    demos.save(data)
    state = np.asarray(demos.observations["state"], dtype=np.float64)
    groups = demos.episode_index
    cv = GroupKFold(n_splits=n_folds)
    predictions = cross_val_predict(Ridge(alpha=1.0), state, demos.actions, groups=groups, cv=cv)
    fold = np.empty(demos.n_frames, dtype=np.int64)
    for f, (_, test) in enumerate(cv.split(state, groups=groups)):
        fold[test] = f
    cv_error = ((predictions - demos.actions) ** 2).sum(axis=1)
    scores = cv_error / cv_error.max()
    threshold = float(np.quantile(scores, 1 - flag_fraction))
    report = IssueReport(
        method="low_confidence",
        level="frame",
        scores=scores,
        is_issue=scores > threshold,
        info={
            "dataset_path": str(data.resolve()),
            "dataset_fingerprint": dataset_fingerprint(demos),
            "threshold": threshold,
            "threshold_rule": f"quantile {1 - flag_fraction:g}",
            "n_folds": n_folds,
            "normalisation": "max",
        },
        arrays={
            "heldout_predictions": predictions.astype(np.float32),
            "cv_error": cv_error,
            "fold": fold,
        },
    )
    segments = None
    if segment_reach is not None:
        segments = grow_segments(demos, report.scores, report.is_issue, segment_reach)
        if hasattr(report, "segments"):  # IssueReport knows segments (contract 3 landed)
            report.segments = segments
    scores_path = report.save(directory / "scores.h5")
    if segments is not None and not hasattr(report, "segments"):
        import h5py

        with h5py.File(scores_path, "a") as f:
            f["report"].create_dataset("segments", data=segments)
    return Scored(data=data, scores=scores_path, report=report, segments=segments)


SEGMENT_DTYPE = np.dtype([("episode", "i8"), ("start", "i8"), ("stop", "i8"), ("score", "f8")])


def grow_segments(demos, scores: np.ndarray, is_issue: np.ndarray, reach: int) -> np.ndarray:
    """Flagged frames grown by ``reach`` frames each side inside their episode, runs merged."""
    runs: list[list[float]] = []
    for row in np.flatnonzero(is_issue).tolist():
        episode = int(demos.episode_index[row])
        lo = int(demos.episode_starts[episode])
        hi = lo + int(demos.episode_lengths[episode])
        start, stop = max(lo, row - reach), min(hi, row + reach + 1)
        if runs and runs[-1][0] == episode and start <= runs[-1][2]:
            runs[-1][2] = max(runs[-1][2], stop)
        else:
            runs.append([episode, start, stop])
    out = np.array([(e, a, b, float(np.max(scores[a:b]))) for e, a, b in runs], dtype=SEGMENT_DTYPE)
    return out[np.argsort(-out["score"], kind="stable")]


class ReviewServer:
    """`python -m demosift review ... --port 0` as a subprocess; knows its URL and token."""

    def __init__(self, *args: str, port: int = 0, src: str | None = None) -> None:
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "COLUMNS": "250"}
        if src is not None:  # another copy of demosift (a benchmark's baseline)
            env["PYTHONPATH"] = src
        self.args = args
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "demosift", "review", *args, "--port", str(port)],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
        )
        self.lines: list[str] = []
        found = threading.Event()

        def read() -> None:
            for line in self.proc.stdout:  # type: ignore[union-attr]
                self.lines.append(line)
                if "open http://" in line:
                    found.set()
            found.set()

        threading.Thread(target=read, daemon=True).start()
        if not found.wait(30) or not any("open http://" in x for x in self.lines):
            self.proc.kill()
            raise AssertionError(f"server did not start: {''.join(self.lines)}")
        url = next(x for x in self.lines if "open http://" in x).split("open ", 1)[1].strip()
        self.url = url
        self.base, query = url.split("/?", 1)
        self.token = query.removeprefix("token=")
        self.port = int(self.base.rsplit(":", 1)[1])

    def client(self, tab: str) -> httpx.Client:
        headers = {"X-Review-Token": self.token, "X-Review-Client": tab}
        return httpx.Client(base_url=self.base, headers=headers, timeout=20)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)
