"""The contract every detector and cleaning method shares.

Every detector produces an :class:`IssueReport`: per frame (or per episode) a ``score`` with a
documented direction, a boolean ``is_issue``, and the method's ``info`` (thresholds, fold
assignment, ...), plus a dataset-level ``summary``. Reports, plots, treatments and the review app
read only this table. Every cleaning method returns a :class:`CleaningResult` holding a **new**
:class:`~demosift.data.Demonstrations` and its report; the input is never mutated.
"""

from __future__ import annotations

import inspect
import json
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from demosift.data.demonstrations import Demonstrations

REPORT_FORMAT_VERSION = 1
SEGMENT_DTYPE = np.dtype([("episode", "i8"), ("start", "i8"), ("stop", "i8"), ("score", "f8")])
"""Contract 3: one row per segment (repeated in :mod:`demosift.clean.segments`)."""


def _as_segments(value: Any) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype == SEGMENT_DTYPE:
        return arr
    out = np.zeros(len(arr), dtype=SEGMENT_DTYPE)
    if len(arr):
        for name in SEGMENT_DTYPE.names:
            out[name] = arr[name]
    return out


@dataclass
class IssueReport:
    """One detector's findings.

    Attributes
    ----------
    method
        The method's name (``"low_confidence"``, ``"jitter"``, ``"coherence"``...).
    level
        ``"frame"`` (N rows) or ``"episode"`` (E rows).
    scores
        Float array, one per frame or episode; **higher means more suspect**.
    is_issue
        Boolean array of the same length: the method's decision.
    info
        JSON-able parameters and decisions (threshold used, fold ids, ...).
    arrays
        Other per-row arrays worth keeping (``heldout_predictions``, ``control_change``...).
    summary
        Dataset-level figures (counts, shares, threshold value).
    segments
        Contiguous suspect runs (:data:`demosift.clean.segments.SEGMENT_DTYPE`: ``episode``,
        ``start``, ``stop`` flat rows of the scored dataset, stop exclusive, ``score``), sorted
        by score descending; 0 rows when the method does not segment. ``arrays["segment"]``
        (int64, -1 = none) indexes each frame into it.
    """

    method: str
    level: Literal["frame", "episode"]
    scores: np.ndarray
    is_issue: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    segments: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=SEGMENT_DTYPE))

    def __post_init__(self) -> None:
        self.segments = _as_segments(self.segments)
        self.scores = np.asarray(self.scores, dtype=np.float64)
        self.is_issue = np.asarray(self.is_issue, dtype=bool)
        if self.scores.shape != self.is_issue.shape:
            raise ValueError(
                f"scores {self.scores.shape} and is_issue {self.is_issue.shape} differ"
            )
        if self.level not in ("frame", "episode"):
            raise ValueError(f"level must be 'frame' or 'episode', got {self.level!r}")

    @property
    def n_issues(self) -> int:
        return int(self.is_issue.sum())

    def save(self, path: str | Path) -> Path:
        """Write the report to an HDF5 file (group ``report``), atomically.

        Layout: ``report/scores``, ``report/is_issue``, ``report/segments`` (compound
        :data:`SEGMENT_DTYPE`), ``report/arrays/<name>``; attributes
        ``method``, ``level``, ``info`` and ``summary`` (JSON strings), ``format_version``.
        """
        import h5py

        from demosift.data.atomic import atomic_file
        from demosift.data.metadata import to_jsonable

        path = Path(path)
        with atomic_file(path) as tmp, h5py.File(tmp, "w") as f:
            g = f.create_group("report")
            g.attrs["format_version"] = REPORT_FORMAT_VERSION
            g.attrs["method"] = self.method
            g.attrs["level"] = self.level
            g.attrs["info"] = json.dumps(to_jsonable(self.info))
            g.attrs["summary"] = json.dumps(to_jsonable(self.summary))
            g.create_dataset("scores", data=self.scores)
            g.create_dataset("is_issue", data=self.is_issue)
            g.create_dataset("segments", data=self.segments)
            arrays = g.create_group("arrays")
            for name, arr in self.arrays.items():
                arrays.create_dataset(name, data=np.asarray(arr))
        return path

    @classmethod
    def load(cls, path: str | Path) -> IssueReport:
        """Read a report written by :meth:`save`."""
        import h5py

        from demosift.errors import FormatError

        path = Path(path)
        try:
            with h5py.File(path, "r") as f:
                if "report" not in f:
                    raise FormatError("no 'report' group: not a demosift scores file", path=path)
                g = f["report"]
                version = int(g.attrs.get("format_version", -1))
                if version != REPORT_FORMAT_VERSION:
                    raise FormatError(
                        f"report format_version {version} is not supported "
                        f"(expected {REPORT_FORMAT_VERSION})",
                        path=path,
                    )
                return cls(
                    method=str(g.attrs["method"]),
                    level=str(g.attrs["level"]),  # type: ignore[arg-type]
                    scores=g["scores"][:],
                    is_issue=g["is_issue"][:],
                    info=json.loads(g.attrs["info"]),
                    arrays={k: v[:] for k, v in g["arrays"].items()},
                    summary=json.loads(g.attrs["summary"]),
                    segments=g["segments"][:] if "segments" in g else np.zeros(0, SEGMENT_DTYPE),
                )
        except OSError as exc:
            raise FormatError(f"cannot read scores file ({exc})", path=path) from None


@dataclass
class CleaningResult:
    """A cleaned dataset and the reports of the methods that produced it, in order."""

    demos: Demonstrations
    reports: list[IssueReport]

    @property
    def report(self) -> IssueReport:
        """The last method's report (the only one for a single method)."""
        return self.reports[-1]


class CleaningMethod(ABC):
    """Base of every cleaning method: parameters in ``__init__``, work in ``score``/``clean``.

    Subclasses store their constructor arguments unchanged as attributes of the same name
    (scikit-learn's convention), so :meth:`get_params` can list them.
    """

    name: str = "method"

    @abstractmethod
    def score(self, demos: Demonstrations) -> IssueReport:
        """Find issues without repairing them."""

    @abstractmethod
    def clean(self, demos: Demonstrations) -> CleaningResult:
        """Find issues and return a repaired copy of ``demos``."""

    def get_params(self) -> dict[str, Any]:
        """The constructor arguments and their current values."""
        sig = inspect.signature(type(self).__init__)
        return {p: getattr(self, p) for p in sig.parameters if p != "self" and hasattr(self, p)}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"
