"""One call from a dataset to every method's issues: :func:`find_issues` over a registry.

Like cleanlab's ``Datalab.find_issues``: each registered detector scores the dataset (nothing is
repaired), and the result joins every report on the stable ids into one table, one row per
frame, with a ``<name>_score`` and an ``is_<name>_issue`` column per method (an episode-level
method's columns repeat its episode's values on each of the episode's frames).

>>> issues = find_issues(demos, methods=["jitter", "coherence"])  # doctest: +SKIP
>>> issues.to_table().column_names[:3]  # doctest: +SKIP
['frame_id', 'episode_id', 'jitter_score']
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from demosift.clean.base import IssueReport
from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError, did_you_mean

METHODS: dict[str, str] = {
    "low_confidence": "demosift.clean.confidence:LowConfidenceCorrection",
    "jitter": "demosift.clean.jitter:JitterCorrection",
    "jitter_targeted": "demosift.clean.jitter_targeted:TargetedJitterCorrection",
    "coherence": "demosift.clean.coherence:CoherenceFilter",
    "idle_trim": "demosift.clean.idle:IdleTrim",
}
"""Detector name -> ``"module:Class"`` (imported on first use)."""


def register_method(name: str, cls: type | str) -> None:
    """Add a detector (a class, or ``"module:Class"``) to :data:`METHODS` under ``name``."""
    if name in METHODS:
        raise ConfigError(f"a method named {name!r} is already registered")
    METHODS[name] = cls if isinstance(cls, str) else f"{cls.__module__}:{cls.__qualname__}"


def method_class(name: str) -> type:
    """The class registered as ``name`` (a ConfigError with a "did you mean" otherwise)."""
    if name not in METHODS:
        raise ConfigError(
            f"unknown method {name!r}; choose from {sorted(METHODS)}."
            + did_you_mean(name, list(METHODS))
        )
    module, _, qualname = METHODS[name].partition(":")
    return getattr(importlib.import_module(module), qualname)


@dataclass
class Issues:
    """Every method's report on one dataset, joinable on ids.

    Attributes
    ----------
    demos
        The dataset scored.
    reports
        Method name -> :class:`IssueReport`, in the order run.
    """

    demos: Demonstrations
    reports: dict[str, IssueReport]

    def __getitem__(self, name: str) -> IssueReport:
        return self.reports[name]

    def summary(self) -> dict[str, dict[str, Any]]:
        """Per method: level, rows, issues and their share."""
        return {
            name: {
                "level": r.level,
                "rows": len(r.scores),
                "issues": r.n_issues,
                "share": float(r.is_issue.mean()) if len(r.scores) else 0.0,
            }
            for name, r in self.reports.items()
        }

    def to_table(self) -> Any:
        """One row per frame: ``frame_id``, ``episode_id``, ``<name>_score``, ``is_<name>_issue``.

        Each report is joined on its ids (frame ids, or the frame's episode id for an
        episode-level report); a frame a method did not score gets a null score and False.
        """
        import pyarrow as pa

        demos = self.demos
        frame_episode = demos.episode_ids[demos.episode_index]
        columns: dict[str, Any] = {
            "frame_id": pa.array(demos.frame_ids, type=pa.int64()),
            "episode_id": pa.array(frame_episode, type=pa.int64()),
        }
        for name, report in self.reports.items():
            keys = demos.frame_ids if report.level == "frame" else frame_episode
            aligned = report.reindex(np.unique(np.r_[keys, report.ids]))
            rows = aligned.for_ids(keys)
            scores = rows.scores
            columns[f"{name}_score"] = pa.array(scores, mask=~np.isfinite(scores))
            columns[f"is_{name}_issue"] = pa.array(rows.is_issue)
        return pa.table(columns)


def find_issues(
    demos: Demonstrations,
    methods: Iterable[str] | Mapping[str, Mapping[str, Any]] | None = None,
) -> Issues:
    """Score ``demos`` with every named detector (nothing is repaired).

    Parameters
    ----------
    demos
        The dataset (never modified).
    methods
        Names from :data:`METHODS` (default: all), or a mapping name -> constructor arguments,
        e.g. ``{"low_confidence": {"n_folds": 5}, "jitter": {}}``.

    Returns
    -------
    Issues
        The reports, keyed by method name; :meth:`Issues.to_table` joins them on ids.
    """
    if methods is None:
        methods = list(METHODS)
    params = (
        {name: dict(kwargs) for name, kwargs in methods.items()}
        if isinstance(methods, Mapping)
        else {name: {} for name in methods}
    )
    classes = {name: method_class(name) for name in params}  # fail before any work
    reports = {name: classes[name](**kwargs).score(demos) for name, kwargs in params.items()}
    return Issues(demos, reports)
