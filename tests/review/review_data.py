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
) -> Scored:
    """Save a make_demos dataset (``data_name``: .npz or .h5) and its scores file (.h5)."""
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
    scores_path = report.save(directory / "scores.h5")
    return Scored(data=data, scores=scores_path, report=report)


class ReviewServer:
    """`python -m demosift review ... --port 0` as a subprocess; knows its URL and token."""

    def __init__(self, *args: str) -> None:
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "COLUMNS": "250"}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "demosift", "review", *args, "--port", "0"],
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

    def client(self, tab: str) -> httpx.Client:
        headers = {"X-Review-Token": self.token, "X-Review-Client": tab}
        return httpx.Client(base_url=self.base, headers=headers, timeout=20)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)
