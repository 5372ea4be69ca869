"""The results object of the Chuck et al. experiment and its files."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from demosift.data.atomic import atomic_file
from demosift.data.metadata import to_jsonable


@dataclass
class Chuck2017Results:
    """Everything the experiment measured; every number in the report comes from here.

    Attributes
    ----------
    config
        The configuration (as a dict).
    runs
        One dict per (data seed, operator, treatment, training seed): ``success_rate``,
        ``successes`` (per test state), ``training_error``, ``n_frames``, ``frames_changed``,
        ``train_seconds``, ``eval_seconds``.
    operators
        One dict per (data seed, operator): demonstration success, mistake shares, LCC and
        jitter detection quality against the simulator's labels, flagged counts, CBF sets,
        and per-episode error summaries (figure 7).
    curves
        Per (data seed, operator): sorted normalised CV errors and jitter control changes
        (figures 4 and 5) are kept in ``curves.npz`` beside ``results.json``.
    expert
        The scripted expert's own success on the test states.
    wall_seconds
        Wall time of this run (cached jobs cost nothing).
    cached_jobs
        Jobs read from the cache instead of run.
    """

    config: dict[str, Any]
    runs: list[dict[str, Any]] = field(default_factory=list)
    operators: list[dict[str, Any]] = field(default_factory=list)
    curves: dict[str, np.ndarray] = field(default_factory=dict)
    expert: dict[str, Any] = field(default_factory=dict)
    wall_seconds: float = 0.0
    cached_jobs: int = 0

    def to_json(self) -> dict[str, Any]:
        return {
            "config": self.config,
            "runs": self.runs,
            "operators": self.operators,
            "expert": self.expert,
            "wall_seconds": self.wall_seconds,
            "cached_jobs": self.cached_jobs,
        }

    def save(self, directory: str | Path) -> Path:
        """Write ``results.json`` and ``curves.npz`` into ``directory`` (atomically)."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        with atomic_file(directory / "results.json") as tmp:
            tmp.write_text(json.dumps(to_jsonable(self.to_json()), indent=1))
        with atomic_file(directory / "curves.npz") as tmp, open(tmp, "wb") as fh:
            np.savez_compressed(fh, **self.curves)
        return directory / "results.json"

    @classmethod
    def load(cls, directory: str | Path) -> Chuck2017Results:
        directory = Path(directory)
        doc = json.loads((directory / "results.json").read_text())
        curves_path = directory / "curves.npz"
        curves = {}
        if curves_path.exists():
            with np.load(curves_path, allow_pickle=False) as z:
                curves = {k: z[k] for k in z.files}
        doc.pop("summary", None)  # derived; recomputed by the report
        return cls(curves=curves, **doc)
