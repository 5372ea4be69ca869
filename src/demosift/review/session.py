"""What is being reviewed: a dataset, its low-confidence scores, and the expert's corrections.

A :class:`ReviewSession` joins three things:

- the dataset (:class:`~demosift.data.Demonstrations`, images read one frame at a time);
- the low-confidence scores of Chuck et al. (section VI-A): per frame the cross-validation
  error ``||u_R - u_H||^2`` (``cv_error``), the held-out policy's control ``u_R``
  (``heldout_predictions``) and which frames are flagged for the expert (``is_issue``); read
  from a scores file (``demosift score``: an :class:`~demosift.clean.base.IssueReport`) or from a
  dataset carrying ``cv_error`` / ``heldout_predictions`` annotations;
- the corrections database (:class:`~demosift.clean.corrections.CorrectionsStore`), written one
  correction at a time, durably, so a killed server or a closed browser loses at most the write
  in flight.

The review queue is a list of **items**, highest score first: the report's segments (contiguous
runs of suspect frames inside one episode, ``IssueReport.segments``: episode, start, stop,
score) and the flagged frames outside any segment, one item each. A report without segments
gives one item per flagged frame. With an **episode-level report** beside the scores
(:func:`episode_flags_from_report`, e.g. ``demosift score DATA --method coherence``), each
episode it flags is one whole-episode item (kind ``"episode"``, its score the report's),
queued before every other item, the most improbable first (``null_p_value`` when the report has
one, else the highest score); the segments and flagged frames inside it are part of it.
The reviewer decides per frame (a segment's decision is one correction per frame of it), so
the corrections file stays per frame. Frames are named by flat
``row`` on the wire and by ``(episode, frame)`` in the corrections file. Every method validates
its input and raises :class:`ReviewRequestError` (with an HTTP status) rather than writing
anything doubtful.

Glossary: ``u_H`` -> ``demonstrated`` (the dataset's ``actions``), ``u_R`` -> ``policy``
(``heldout_predictions``), ``tau`` -> the scores file's ``info["threshold"]``.
"""

from __future__ import annotations

import math
import secrets
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from demosift.clean.base import IssueReport
from demosift.clean.corrections import (
    DECISIONS,
    Correction,
    CorrectionsStore,
    Recorded,
    dataset_fingerprint,
    dataset_info,
)
from demosift.data.demonstrations import Demonstrations, concat_ranges
from demosift.errors import ConfigError, DatasetError, DemosiftError, FormatError

DEFAULT_TOP_FRACTION = 0.05
"""Share of highest-error frames flagged when a dataset carries no decision (Chuck et al.)."""

MAX_PAGE = 2000
MAX_BATCH = 200
"""Most frames one batch write may decide (a segment's frames, or the page's queued writes)."""
SEGMENT_DTYPE = np.dtype([("episode", "i8"), ("start", "i8"), ("stop", "i8"), ("score", "f8")])
"""``IssueReport.segments``: episode, flat start row, flat stop row (exclusive), score."""
MAX_SHOWN_FRAMES = 64
"""Most frames of a segment the page shows in its strip at once (a window round the frame)."""
META_FIELDS = ("operator", "index", "success", "source", "name")


class ReviewRequestError(DemosiftError, ValueError):
    """A request the review app refuses; ``status`` is the HTTP status to answer with."""

    def __init__(self, message: str, status: int = 422, *, item: int | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.item = item


@dataclass(frozen=True)
class ReviewInputs:
    """Scores for every frame of a dataset, wherever they came from.

    Attributes
    ----------
    scores
        N floats, higher = more suspect (NaN where not scored, e.g. the held-out test fold).
    is_issue
        N booleans: the frames flagged for the expert.
    heldout_predictions
        N x d held-out policy controls ``u_R`` (NaN where unknown).
    cv_error
        N raw squared errors, or None.
    fold
        N fold ids, or None.
    info
        The scores' metadata (threshold, rule, ...), JSON-able.
    segments
        Contiguous suspect runs (:data:`SEGMENT_DTYPE`), or None / 0 rows for none.
    """

    scores: np.ndarray
    is_issue: np.ndarray
    heldout_predictions: np.ndarray
    cv_error: np.ndarray | None = None
    fold: np.ndarray | None = None
    info: dict[str, Any] | None = None
    segments: np.ndarray | None = None


@dataclass(frozen=True)
class EpisodeFlags:
    """An episode-level report's verdict on every episode of the reviewed dataset.

    Attributes
    ----------
    flagged
        E booleans: the episodes the report flags (``is_issue``), reviewed first, whole.
    score
        E floats, the report's ``scores`` (the coherence report: mean distance to the group).
    p_value
        E floats, the report's ``arrays["null_p_value"]`` (NaN when it has none).
    method
        The report's method name (``"coherence"``).
    """

    flagged: np.ndarray
    score: np.ndarray
    p_value: np.ndarray
    method: str


def episode_flags_from_report(
    report: IssueReport, demos: Demonstrations, path: str | Path
) -> EpisodeFlags:
    """Take an episode-level report (read from ``path``) for ``demos``, joined on episode ids.

    Raises :class:`~demosift.errors.FormatError` for a frame-level report and
    :class:`~demosift.errors.DatasetError` when it scored another dataset.
    """
    path = Path(path)
    if report.level != "episode":
        raise FormatError(
            f"--episode-scores needs an episode-level report (e.g. `demosift score DATA "
            f"--method coherence`); this is a {report.method!r} report at {report.level!r} level",
            path=path,
        )
    expected = report.info.get("dataset_fingerprint")
    if expected and expected != dataset_fingerprint(demos):
        raise DatasetError(
            f"the episode scores were computed on a different dataset (fingerprint {expected}, "
            f"{demos.source} has {dataset_fingerprint(demos)}); score this dataset with "
            "`demosift score DATA --method coherence`",
            path=path,
        )
    if report.ids is None:
        if len(report.scores) != demos.n_episodes:
            raise DatasetError(
                f"the episode scores cover {len(report.scores)} episodes, the dataset has "
                f"{demos.n_episodes}",
                path=path,
            )
        mine = report
    else:
        mine = report.for_ids(demos.episode_ids, source=path)
    p = mine.arrays.get("null_p_value")
    return EpisodeFlags(
        flagged=np.asarray(mine.is_issue, dtype=bool),
        score=np.asarray(mine.scores, dtype=np.float64),
        p_value=np.full(demos.n_episodes, np.nan) if p is None else np.asarray(p, np.float64),
        method=str(report.method),
    )


def is_scores_file(path: str | Path) -> bool:
    """True when ``path`` is an HDF5 file holding an IssueReport (a ``report`` group)."""
    path = Path(path)
    if not path.is_file():
        return False
    import h5py

    if not h5py.is_hdf5(path):
        return False
    with h5py.File(path, "r") as f:
        return "report" in f


def default_corrections_path(path: str | Path) -> Path:
    """``<stem>.corrections.sqlite`` beside the scores file or dataset."""
    path = Path(path)
    return path.with_name(f"{path.stem if path.suffix else path.name}.corrections.sqlite")


def _as_rows(array: Any, n: int, name: str, source: Path, *, ndim: int | None = None) -> np.ndarray:
    arr = np.asarray(array)
    if arr.shape[:1] != (n,) or (ndim is not None and arr.ndim != ndim):
        raise DatasetError(
            f"{name} has shape {arr.shape}; expected {n} rows (one per frame of the dataset)"
            + ("" if ndim is None else f" and {ndim} dimensions"),
            path=source,
            key=name,
        )
    return arr


def inputs_from_report(report: IssueReport, demos: Demonstrations, path: Path) -> ReviewInputs:
    """Take the scores of a scores file (``demosift score``, read from ``path``) for ``demos``.

    Checks that the report is frame-level low-confidence scores of this very dataset.
    """
    if report.method != "low_confidence" or report.level != "frame":
        raise FormatError(
            f"this is a {report.method!r} report at {report.level!r} level; the review app "
            "needs frame-level low-confidence scores (made by `demosift score`)",
            path=path,
        )
    expected = report.info.get("dataset_fingerprint")
    if expected and expected != dataset_fingerprint(demos):
        raise DatasetError(
            f"the scores were computed on a different dataset (fingerprint {expected}, "
            f"{demos.source} has {dataset_fingerprint(demos)}); score this dataset, or pass the "
            "scored one with --data",
            path=path,
        )
    n, d = demos.n_frames, demos.action_dim
    if "heldout_predictions" not in report.arrays:
        raise FormatError(
            "scores file has no arrays/heldout_predictions (the cross-validated policy's "
            f"controls); it has {sorted(report.arrays) or 'no arrays'}",
            path=path,
        )
    preds = _as_rows(report.arrays["heldout_predictions"], n, "heldout_predictions", path, ndim=2)
    if preds.shape[1] != d:
        raise FormatError(
            f"heldout_predictions have {preds.shape[1]} columns, the dataset's actions {d}",
            path=path,
        )
    cv_error = report.arrays.get("cv_error")
    fold = report.arrays.get("fold")
    segments = getattr(report, "segments", None)
    if segments is None:
        segments = _stored_segments(path)
    return ReviewInputs(
        scores=_as_rows(report.scores, n, "scores", path).astype(np.float64),
        is_issue=_as_rows(report.is_issue, n, "is_issue", path).astype(bool),
        heldout_predictions=preds.astype(np.float64),
        cv_error=None if cv_error is None else _as_rows(cv_error, n, "cv_error", path),
        fold=None if fold is None else _as_rows(fold, n, "fold", path),
        info=dict(report.info),
        segments=None if segments is None else check_segments(segments, demos, path),
    )


def _stored_segments(path: Path) -> np.ndarray | None:
    """``report/segments`` of a scores file, for an IssueReport class that does not read it."""
    import h5py

    with h5py.File(path, "r") as f:
        found = f.get("report/segments")
        return None if found is None else np.asarray(found[()])


def check_segments(segments: Any, demos: Demonstrations, path: Path) -> np.ndarray:
    """Validate segments against the dataset; returns them as :data:`SEGMENT_DTYPE`.

    Each must lie inside one episode (``start < stop``, flat rows) and none may overlap.
    """
    arr = np.asarray(segments)
    names = arr.dtype.names or ()
    missing = [k for k in SEGMENT_DTYPE.names if k not in names]
    if arr.ndim != 1 or missing:
        raise FormatError(
            f"segments must be a 1-D table with fields {list(SEGMENT_DTYPE.names)}; found "
            f"shape {arr.shape} and fields {list(names)}",
            path=path,
            key="segments",
        )
    out = np.empty(len(arr), dtype=SEGMENT_DTYPE)
    for k in SEGMENT_DTYPE.names:
        out[k] = arr[k]
    n, e = demos.n_frames, demos.n_episodes
    for i, (episode, start, stop, _) in enumerate(out.tolist()):
        if not 0 <= episode < e:
            raise FormatError(
                f"segment {i} names episode {episode}; the dataset has 0..{e - 1}",
                path=path,
                key="segments",
            )
        lo = int(demos.episode_starts[episode])
        hi = lo + int(demos.episode_lengths[episode])
        if not lo <= start < stop <= hi:
            raise FormatError(
                f"segment {i} spans rows {start}..{stop} (stop exclusive), not inside episode "
                f"{episode} (rows {lo}..{hi}) of {n} rows",
                path=path,
                key="segments",
                episode=int(episode),
            )
    by_start = np.argsort(out["start"], kind="stable")
    overlap = np.flatnonzero(out["start"][by_start][1:] < out["stop"][by_start][:-1])
    if overlap.size:
        a, b = by_start[overlap[0]], by_start[overlap[0] + 1]
        raise FormatError(
            f"segments {a} and {b} overlap (rows {out['start'][a]}..{out['stop'][a]} and "
            f"{out['start'][b]}..{out['stop'][b]})",
            path=path,
            key="segments",
        )
    return out


def inputs_from_annotations(
    demos: Demonstrations, *, top_fraction: float = DEFAULT_TOP_FRACTION
) -> ReviewInputs:
    """Scores from a dataset's ``cv_error`` (and ``heldout_predictions``) annotations.

    The flagged frames are the ``low_confidence`` annotation when the dataset has one (what
    low-confidence correction writes), else the ``top_fraction`` highest-error scored frames
    (the paper flagged 5%).
    """
    source = Path(demos.source or "dataset")
    if "cv_error" not in demos.annotations:
        raise DatasetError(
            "no scores to review: pass a scores file made by `demosift score`, or a dataset "
            f"with a 'cv_error' annotation (this one has {sorted(demos.annotations) or 'none'})",
            path=demos.source,
        )
    if not 0 < top_fraction <= 1:
        raise ConfigError(f"top_fraction must lie in (0, 1], got {top_fraction}")
    n = demos.n_frames
    cv_error = _as_rows(demos.annotations["cv_error"], n, "cv_error", source).astype(np.float64)
    cv_error = cv_error.reshape(n, -1).sum(axis=1) if cv_error.ndim > 1 else cv_error
    if "heldout_predictions" in demos.annotations:
        preds = _as_rows(
            demos.annotations["heldout_predictions"], n, "heldout_predictions", source, ndim=2
        ).astype(np.float64)
    else:
        preds = np.full((n, demos.action_dim), np.nan)
    if "low_confidence" in demos.annotations:
        flagged = _as_rows(demos.annotations["low_confidence"], n, "low_confidence", source)
        is_issue = flagged.astype(bool).reshape(n)
        rule = "the dataset's low_confidence annotation"
    else:
        scored = np.isfinite(cv_error)
        n_flag = int(math.ceil(top_fraction * scored.sum()))
        is_issue = np.zeros(n, dtype=bool)
        if n_flag:
            candidates = np.flatnonzero(scored)
            top = candidates[np.argsort(-cv_error[candidates], kind="stable")[:n_flag]]
            is_issue[top] = True
        rule = f"top {top_fraction:g} of cv_error"
    info = {"threshold_rule": rule, "source": "annotations"}
    return ReviewInputs(cv_error, is_issue, preds, cv_error=cv_error, info=info)


def _json_action(values: np.ndarray) -> list[float] | None:
    values = np.asarray(values, dtype=np.float64)
    if not np.isfinite(values).all():
        return None
    return [round(float(v), 6) for v in values]


def _finite_or_none(value: Any) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


class ReviewSession:
    """A dataset, its scores and the corrections store, with the review order and resume point.

    Parameters
    ----------
    demos
        The dataset under review (never modified).
    inputs
        Its scores (:func:`inputs_from_report` or :func:`inputs_from_annotations`).
    corrections_path
        The SQLite corrections database (created if missing; checked against the dataset's
        fingerprint when it exists).
    reviewer
        Name stored with every correction.
    title
        Shown in the page header (defaults to the dataset's file name).
    episodes
        An episode-level report's flags (:func:`episode_flags_from_report`): the flagged
        episodes are queued first, each as one whole-episode item.
    """

    def __init__(
        self,
        demos: Demonstrations,
        inputs: ReviewInputs,
        corrections_path: str | Path,
        *,
        reviewer: str = "",
        title: str | None = None,
        episodes: EpisodeFlags | None = None,
    ) -> None:
        self.demos = demos
        self.inputs = inputs
        self.episodes = episodes
        self.reviewer = reviewer
        self.title = title or Path(demos.source or "dataset").name
        self.corrections_path = Path(corrections_path)
        n = demos.n_frames
        self.episode_of = demos.episode_index
        self.starts = demos.episode_starts
        self._build_queue()
        self.rank = np.full(n, -1, dtype=np.int64)
        self.rank[self.order] = np.arange(len(self.order))
        self.image_key = _image_key(demos)
        self.state_key = "state" if "state" in demos.observations else None
        self.path_xy = _path_xy(demos)
        self.pad_low, self.pad_high = _pad_range(demos, inputs.heldout_predictions)
        self._state_range: tuple[np.ndarray, np.ndarray] | None = None
        self.store = CorrectionsStore(self.corrections_path, dataset_info(demos))
        self.instance = secrets.token_hex(6)  # tells the page a restarted server from this one

    def _build_queue(self) -> None:
        """The review items (segments, and flagged frames outside them), highest score first.

        Sets ``segments``, ``item_kind`` (``"segment"`` / ``"frame"``), ``item_start``,
        ``item_stop`` (flat rows, stop exclusive), ``item_score``, ``item_offset`` (where each
        item's rows begin in ``order``), ``order`` (every row to review, item after item) and
        ``item_of`` (row -> item, -1 outside the queue).
        """
        n = self.demos.n_frames
        scores = np.where(np.isfinite(self.inputs.scores), self.inputs.scores, -np.inf)
        segments = self.inputs.segments
        self.segments = (
            np.zeros(0, dtype=SEGMENT_DTYPE) if segments is None else np.asarray(segments)
        )
        # whole episodes an episode-level report flags: one item each, first, the rest of
        # the queue inside them folded into them
        flagged_ep = np.zeros(self.demos.n_episodes, dtype=bool)
        if self.episodes is not None:
            flagged_ep = self.episodes.flagged
        in_flagged = flagged_ep[self.episode_of]
        self.segments = self.segments[~flagged_ep[self.segments["episode"]]]
        in_segment = np.zeros(n, dtype=bool)
        for start, stop in zip(self.segments["start"].tolist(), self.segments["stop"].tolist()):
            in_segment[start:stop] = True
        loose = np.flatnonzero(self.inputs.is_issue & ~in_segment & ~in_flagged)
        whole = np.flatnonzero(flagged_ep)
        seg_score = np.where(np.isfinite(self.segments["score"]), self.segments["score"], -np.inf)
        starts = np.concatenate([self.segments["start"], loose]).astype(np.int64)
        stops = np.concatenate([self.segments["stop"], loose + 1]).astype(np.int64)
        item_scores = np.concatenate([seg_score, scores[loose]])
        kind = np.array(["segment"] * len(self.segments) + ["frame"] * len(loose), dtype=object)
        by = np.lexsort((starts, -item_scores))
        raw_scores = np.concatenate([self.segments["score"], self.inputs.scores[loose]])
        segment_index = np.r_[np.arange(len(self.segments)), np.full(len(loose), -1)]
        if whole.size:  # the most improbable episode first (lowest p, then highest score)
            ep = self.episodes
            p = np.where(np.isfinite(ep.p_value[whole]), ep.p_value[whole], np.inf)
            s = np.where(np.isfinite(ep.score[whole]), ep.score[whole], -np.inf)
            whole = whole[np.lexsort((whole, -s, p))]
        self.item_kind = np.concatenate([np.array(["episode"] * whole.size, object), kind[by]])
        self.item_start = np.concatenate([self.starts[whole], starts[by]]).astype(np.int64)
        self.item_stop = np.concatenate(
            [self.starts[whole] + self.demos.episode_lengths[whole], stops[by]]
        ).astype(np.int64)
        ep_scores = self.episodes.score[whole] if whole.size else np.zeros(0)
        self.item_score = np.concatenate([ep_scores, raw_scores[by]])
        self.item_segment = np.concatenate([np.full(whole.size, -1), segment_index[by]]).astype(
            np.int64
        )
        by = np.arange(len(self.item_start))
        lengths = self.item_stop - self.item_start
        self.item_offset = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
        self.order = (
            concat_ranges(self.item_start, self.item_stop)
            if len(by)
            else np.zeros(0, dtype=np.int64)
        ).astype(np.int64)
        self.item_of = np.full(n, -1, dtype=np.int64)
        self.item_of[self.order] = np.repeat(np.arange(len(by)), lengths)

    # ------------------------------------------------------------------ construction
    @classmethod
    def open(
        cls,
        path: str | Path,
        *,
        corrections: str | Path | None = None,
        data: str | Path | None = None,
        reviewer: str = "",
        top_fraction: float = DEFAULT_TOP_FRACTION,
        episode_scores: str | Path | None = None,
    ) -> ReviewSession:
        """Open a scores file or a scored dataset for review.

        Parameters
        ----------
        path
            A scores file (``demosift score``; its ``info["dataset_path"]`` names the dataset)
            or a dataset with ``cv_error`` (and ``heldout_predictions``) annotations.
        corrections
            The corrections database; default ``<stem of path>.corrections.sqlite`` beside it.
        data
            The dataset, overriding the scores file's ``dataset_path`` (when files moved).
        reviewer
            Name stored with every correction.
        top_fraction
            For a dataset without a decision: the share of highest-error frames to flag.
        episode_scores
            An episode-level report (``demosift score DATA --method coherence``) whose flagged
            episodes are reviewed first, whole.
        """
        from demosift.data.io import load

        path = Path(path)
        if not path.exists():
            raise FormatError("no such scores file or dataset", path=path)
        if is_scores_file(path):
            report = IssueReport.load(path)
            demos = load(Path(data) if data is not None else _dataset_path_of(report, path))
            inputs = inputs_from_report(report, demos, path)
        elif data is not None:
            raise ConfigError(
                f"--data names the dataset of a scores file, but {path} is a dataset already"
            )
        else:
            demos = load(path)
            inputs = inputs_from_annotations(demos, top_fraction=top_fraction)
        episodes = None
        if episode_scores is not None:
            episode_scores = Path(episode_scores)
            if not is_scores_file(episode_scores):
                raise FormatError(
                    "--episode-scores is not a scores file (make one with `demosift score DATA "
                    "--method coherence`)",
                    path=episode_scores,
                )
            found = IssueReport.load(episode_scores)
            episodes = episode_flags_from_report(found, demos, episode_scores)
        return cls(
            demos,
            inputs,
            corrections if corrections is not None else default_corrections_path(path),
            reviewer=reviewer,
            title=path.name,
            episodes=episodes,
        )

    def close(self) -> None:
        """Close the corrections database and release the dataset's files.

        Every saved correction is already on disk; closing loses nothing.
        """
        from demosift.data.io import close as close_dataset

        self.store.close()
        close_dataset(self.demos)

    # ------------------------------------------------------------------ identifying frames
    @property
    def n_flagged(self) -> int:
        """Frames to review: the flagged frames and every frame of a segment."""
        return len(self.order)

    @property
    def n_items(self) -> int:
        """Entries of the review queue (a segment counts once)."""
        return len(self.item_start)

    def check_row(self, row: int) -> int:
        """Return ``row`` if the dataset has it, else raise a 404 :class:`ReviewRequestError`."""
        n = self.demos.n_frames
        if not 0 <= row < n:
            raise ReviewRequestError(
                f"unknown frame row {row}: the dataset has rows 0..{n - 1}", 404
            )
        return int(row)

    def check_episode(self, episode: int) -> int:
        n = self.demos.n_episodes
        if not 0 <= episode < n:
            raise ReviewRequestError(
                f"unknown episode {episode}: the dataset has episodes 0..{n - 1}", 404
            )
        return int(episode)

    def row_of(self, episode: int, frame: int) -> int:
        """Flat row of ``(episode, frame)``; 404 when the dataset has no such frame."""
        self.check_episode(episode)
        length = int(self.demos.episode_lengths[episode])
        if not 0 <= frame < length:
            raise ReviewRequestError(
                f"unknown frame {frame} of episode {episode}: it has frames 0..{length - 1}", 404
            )
        return int(self.starts[episode] + frame)

    def key_of(self, row: int) -> tuple[int, int]:
        episode = int(self.episode_of[row])
        return episode, int(row - self.starts[episode])

    # ------------------------------------------------------------------ reading
    def summary(self) -> dict[str, Any]:
        """What the page needs first: sizes, action names and bounds, progress, resume row."""
        demos = self.demos
        info = self.inputs.info or {}
        return {
            "title": self.title,
            "dataset": demos.source,
            "corrections": str(self.corrections_path),
            "n_frames": demos.n_frames,
            "n_episodes": demos.n_episodes,
            "n_flagged": self.n_flagged,
            "n_items": self.n_items,
            "n_segments": len(self.segments),
            "n_episode_items": int(np.count_nonzero(self.item_kind == "episode")),
            **self.progress(),
            "action_dim": demos.action_dim,
            "action_names": demos.action_names,
            "action_low": _json_action(self.pad_low),
            "action_high": _json_action(self.pad_high),
            "bounds_declared": demos.action_low is not None and demos.action_high is not None,
            "has_image": self.image_key is not None,
            "has_policy": bool(np.isfinite(self.inputs.heldout_predictions).any()),
            "path_source": "gripper_xy" if "gripper_xy" in demos.annotations else "state[:2]",
            "threshold": info.get("threshold"),
            "threshold_rule": info.get("threshold_rule"),
            "control_hz": demos.control_hz,
            "resume_row": self.resume_row(),
            "journal_id": self.journal_head(),
            "store_id": self.store.store_id,
            "instance": self.instance,
        }

    def queue_page(self, offset: int = 0, limit: int = 500) -> dict[str, Any]:
        """One page of the review queue (items: segments and loose flagged frames).

        Compact columns: ``kind``, ``episode``, ``start_row``, ``stop_row`` (exclusive),
        ``start`` and ``stop`` (frames within the episode, stop exclusive), ``score``.
        """
        if offset < 0 or not 1 <= limit <= MAX_PAGE:
            raise ReviewRequestError(
                f"offset must be >= 0 and limit in 1..{MAX_PAGE}; got offset={offset}, "
                f"limit={limit}",
                400,
            )
        take = slice(offset, offset + limit)
        start, stop = self.item_start[take], self.item_stop[take]
        episodes = self.episode_of[start]
        first = self.starts[episodes]
        return {
            "offset": offset,
            "total": self.n_items,
            "kind": self.item_kind[take].tolist(),
            "episode": episodes.tolist(),
            "start_row": start.tolist(),
            "stop_row": stop.tolist(),
            "start": (start - first).tolist(),
            "stop": (stop - first).tolist(),
            "score": [_round_or_none(v) for v in self.item_score[take]],
        }

    def item(self, index: int) -> dict[str, Any]:
        """One queue item: its kind, episode, rows and score (``index`` in 0..n_items-1)."""
        if not 0 <= index < self.n_items:
            raise ReviewRequestError(
                f"unknown queue item {index}: the queue has {self.n_items} items", 404
            )
        start, stop = int(self.item_start[index]), int(self.item_stop[index])
        episode = int(self.episode_of[start])
        first = int(self.starts[episode])
        return {
            "index": int(index),
            "kind": str(self.item_kind[index]),
            "segment": int(self.item_segment[index]),
            "episode": episode,
            "start_row": start,
            "stop_row": stop,
            "start": start - first,
            "stop": stop - first,
            "score": _round_or_none(self.item_score[index]),
            **self._episode_item_facts(index),
        }

    def _episode_item_facts(self, index: int) -> dict[str, Any]:
        """For a whole-episode item: which report flagged it and its p-value."""
        if self.item_kind[index] != "episode" or self.episodes is None:
            return {}
        episode = int(self.episode_of[self.item_start[index]])
        return {
            "flagged_by": self.episodes.method,
            "p_value": _finite_or_none(self.episodes.p_value[episode]),
        }

    def flagged_page(self, offset: int = 0, limit: int = 500) -> dict[str, Any]:
        """One page of the review order as compact columns (row, episode, frame, score)."""
        if offset < 0 or not 1 <= limit <= MAX_PAGE:
            raise ReviewRequestError(
                f"offset must be >= 0 and limit in 1..{MAX_PAGE}; got offset={offset}, "
                f"limit={limit}",
                400,
            )
        rows = self.order[offset : offset + limit]
        episodes = self.episode_of[rows]
        scores = self.inputs.scores[rows]
        return {
            "offset": offset,
            "total": self.n_flagged,
            "row": rows.tolist(),
            "episode": episodes.tolist(),
            "frame": (rows - self.starts[episodes]).tolist(),
            "score": [_round_or_none(v) for v in scores],
        }

    def frame(self, row: int) -> dict[str, Any]:
        """Everything the page shows about one frame (no pixels: those are fetched apart)."""
        row = self.check_row(row)
        demos, inputs = self.demos, self.inputs
        episode, frame = self.key_of(row)
        length = int(demos.episode_lengths[episode])
        first = int(self.starts[episode])
        index = int(self.item_of[row])
        item = self.item(index) if index >= 0 else None
        if item is not None and item["kind"] in ("segment", "episode"):
            # the segment's frames and two on each side (its extent may be wrong), or a
            # window round this frame when the segment is longer than the strip
            lo, hi = max(0, item["start"] - 2), min(length, item["stop"] + 2)
            if hi - lo > MAX_SHOWN_FRAMES:
                lo = max(lo, min(frame - MAX_SHOWN_FRAMES // 2, hi - MAX_SHOWN_FRAMES))
                hi = lo + MAX_SHOWN_FRAMES
        else:
            lo, hi = max(0, frame - 4), min(length, frame + 5)
        neighbour_rows = np.arange(lo, hi) + first
        found = self.store.get(episode, frame)
        correction = None if found is None else _correction_json(found)
        state = None
        if self.state_key is not None:
            vec = np.asarray(demos.observations[self.state_key][row], dtype=np.float64).ravel()
            state = [round(float(v), 5) for v in vec[:64]]
        meta = demos.episode_meta[episode]
        return {
            "row": row,
            "episode": episode,
            "frame": frame,
            "episode_length": length,
            "rank": int(self.rank[row]) if self.rank[row] >= 0 else None,
            "flagged": bool(self.rank[row] >= 0),
            "item": item,
            "score": _finite_or_none(inputs.scores[row]),
            "cv_error": None if inputs.cv_error is None else _finite_or_none(inputs.cv_error[row]),
            "fold": None if inputs.fold is None else int(inputs.fold[row]),
            "demonstrated": _json_action(demos.actions[row]),
            "policy": _json_action(inputs.heldout_predictions[row]),
            "state": state,
            "correction": correction,
            "meta": {k: meta.get(k) for k in META_FIELDS if k in meta},
            "neighbours": [
                {
                    "row": int(r),
                    "frame": int(r - self.starts[episode]),
                    "flagged": bool(self.rank[r] >= 0),
                    "in_item": bool(index >= 0 and self.item_of[r] == index),
                    "demonstrated": _json_action(demos.actions[r]),
                    "policy": _json_action(inputs.heldout_predictions[r]),
                }
                for r in neighbour_rows
            ],
        }

    def episode(self, episode: int) -> dict[str, Any]:
        """An episode's rows, its flagged frames (in time order) and metadata."""
        episode = self.check_episode(episode)
        start, length = int(self.starts[episode]), int(self.demos.episode_lengths[episode])
        flagged = np.flatnonzero(self.rank[start : start + length] >= 0)
        meta = self.demos.episode_meta[episode]
        return {
            "episode": episode,
            "start_row": start,
            "length": length,
            "flagged_frames": flagged.tolist(),
            "meta": {k: meta.get(k) for k in META_FIELDS if k in meta},
        }

    def corrections_snapshot(self) -> dict[str, Any]:
        """Every stored decision as compact columns, plus the journal head to poll from."""
        head = self.journal_head()
        found = self.store.read()
        out: dict[str, list[Any]] = {"row": [], "decision": [], "action": []}
        for (episode, frame), c in found.items():
            try:
                row = self.row_of(episode, frame)
            except ReviewRequestError:
                continue  # cannot happen for a store whose fingerprint matched
            out["row"].append(row)
            out["decision"].append(c.decision)
            out["action"].append(None if c.action is None else list(c.action))
        return {**out, "journal_id": head}

    def changes(self, since: int) -> dict[str, Any]:
        """Journal entries after id ``since`` (what other tabs wrote), oldest first."""
        if since < 0:
            raise ReviewRequestError(f"since must be >= 0, got {since}", 400)
        entries = self.store.changes(since, limit=5000)
        head = entries[-1].id if len(entries) == 5000 else self.journal_head()
        changes = []
        for entry in entries:
            try:
                row = self.row_of(entry.episode, entry.frame)
            except ReviewRequestError:
                continue
            changes.append(
                {
                    "id": entry.id,
                    "row": row,
                    "decision": entry.decision,
                    "action": None if entry.action is None else list(entry.action),
                    "client": entry.client,
                }
            )
        return {
            "changes": changes,
            "journal_id": head,
            **self.progress(),
            "store_id": self.store.store_id,
            "instance": self.instance,
        }

    def reviewed_count(self) -> int:
        """How many frames of the queue have a decision."""
        reviewed = self._reviewed_rows()
        return int(np.count_nonzero(self.rank[reviewed] >= 0)) if reviewed.size else 0

    def progress(self) -> dict[str, int]:
        """Frames of the queue decided (``reviewed``), and segments with every frame decided."""
        reviewed = self._reviewed_rows()
        done = np.zeros(self.demos.n_frames, dtype=bool)
        done[reviewed] = True
        segment_items = np.flatnonzero(self.item_kind == "segment")
        complete = 0
        for index in segment_items.tolist():
            if done[self.item_start[index] : self.item_stop[index]].all():
                complete += 1
        return {
            "reviewed": int(np.count_nonzero(done[self.order])),
            "reviewed_segments": complete,
        }

    def resume_row(self) -> int | None:
        """Where the expert left off.

        The first unreviewed queued frame after the last one decided (wrapping round), else
        the last decided; None when the queue is empty.
        """
        if not self.n_flagged:
            return None
        reviewed_rows = self._reviewed_rows()
        done = np.zeros(self.n_flagged, dtype=bool)
        ranks = self.rank[reviewed_rows] if reviewed_rows.size else np.zeros(0, np.int64)
        done[ranks[ranks >= 0]] = True
        last = self._last_decided_rank()
        start = 0 if last is None else last + 1
        todo = np.flatnonzero(~np.roll(done, -start))
        if todo.size:
            return int(self.order[(start + todo[0]) % self.n_flagged])
        return int(self.order[last if last is not None else 0])

    # ------------------------------------------------------------------ pictures
    def image_png(self, row: int) -> bytes:
        """The frame's image, or a bar plot of its state when the dataset has no images."""
        from demosift.review import render

        row = self.check_row(row)
        if self.image_key is not None:
            return render.image_png(np.asarray(self.demos.observations[self.image_key][row]))
        if self.state_key is None:
            raise ReviewRequestError("this dataset has neither images nor a state to draw", 404)
        low, high = self._state_bounds()
        state = np.asarray(self.demos.observations[self.state_key][row], dtype=np.float64).ravel()
        names = self.demos.attrs.get("state_names") or [f"s{i}" for i in range(len(state))]
        return render.state_png(state, low, high, names)

    def path_png(self, episode: int, mark: int | None = None, size: int = 320) -> bytes:
        """The episode's gripper path: flagged frames circled, segments wide, ``mark`` marked."""
        from demosift.review import render

        episode = self.check_episode(episode)
        start, length = int(self.starts[episode]), int(self.demos.episode_lengths[episode])
        if mark is not None and not 0 <= mark < length:
            raise ReviewRequestError(
                f"mark {mark} is outside episode {episode} (frames 0..{length - 1})", 400
            )
        if not 64 <= size <= 1024:
            raise ReviewRequestError(f"size must lie in 64..1024 pixels, got {size}", 400)
        rows = slice(start, start + length)
        in_segment = None
        if len(self.segments):
            in_segment = (self.item_of[rows] >= 0) & (
                self.item_kind[self.item_of[rows]] == "segment"
            )
        return render.path_png(
            self.path_xy[rows],
            flagged=self.rank[rows] >= 0,
            mark=mark,
            segments=in_segment,
            size=size,
        )

    # ------------------------------------------------------------------ writing
    def validate_action(self, action: Sequence[float] | None, decision: str) -> list[float] | None:
        """Check a corrected control: present exactly for ``correct``, finite, within bounds."""
        if decision not in DECISIONS:
            raise ReviewRequestError(f"decision must be one of {list(DECISIONS)}, got {decision!r}")
        if decision != "correct":
            if action is not None:
                raise ReviewRequestError(f"a {decision!r} decision takes no action; send null")
            return None
        if action is None:
            raise ReviewRequestError("a 'correct' decision needs an action (a list of numbers)")
        values = np.asarray(action, dtype=np.float64)
        d = self.demos.action_dim
        if values.shape != (d,):
            raise ReviewRequestError(
                f"action has {values.size} values; this dataset's actions have {d} "
                f"({', '.join(self.demos.action_names)})"
            )
        if not np.isfinite(values).all():
            raise ReviewRequestError("action values must be finite numbers")
        low, high = self.demos.action_low, self.demos.action_high
        for j, name in enumerate(self.demos.action_names):
            lo = -np.inf if low is None else float(low[j])
            hi = np.inf if high is None else float(high[j])
            if not lo <= values[j] <= hi:
                raise ReviewRequestError(
                    f"action {name} = {values[j]:g} is outside the dataset's bounds "
                    f"[{lo:g}, {hi:g}]"
                )
        return [float(v) for v in values]

    def save(
        self,
        episode: int,
        frame: int,
        decision: str,
        action: Sequence[float] | None = None,
        *,
        client: str = "",
        request: str | None = None,
    ) -> dict[str, Any]:
        """Store one decision durably (latest per frame wins; every write journalled).

        Returns the stored correction, the one it replaced (for undo), the journal id and the
        progress count. Nothing is written when the request is invalid. A ``request`` id seen
        before is answered as it was, without writing again (a retried write).
        """
        batch = self.save_many(
            [
                {
                    "episode": episode,
                    "frame": frame,
                    "decision": decision,
                    "action": action,
                    "request": request,
                }
            ],
            client=client,
        )
        progress = {k: batch[k] for k in ("reviewed", "reviewed_segments")}
        return {**batch["saved"][0], **progress}

    def forget(
        self, episode: int, frame: int, *, client: str = "", request: str | None = None
    ) -> dict[str, Any]:
        """Undo a frame back to 'not reviewed' (journalled as ``undo``)."""
        return self.save(episode, frame, None, None, client=client, request=request)  # type: ignore[arg-type]

    def save_many(self, items: Sequence[dict[str, Any]], *, client: str = "") -> dict[str, Any]:
        """Store several frames' decisions in one transaction: all of them, or none.

        Each item is ``{"episode", "frame", "decision" (None forgets), "action", "request"}``.
        Every item is checked before anything is written; the first bad one is named
        (``item`` in the error) and nothing is stored.
        """
        if not 1 <= len(items) <= MAX_BATCH:
            raise ReviewRequestError(f"send 1..{MAX_BATCH} decisions at once, got {len(items)}")
        writes = []
        seen: set[tuple[int, int]] = set()
        for i, it in enumerate(items):
            try:
                row = self.row_of(it["episode"], it["frame"])
                key = (int(it["episode"]), int(it["frame"]))
                if key in seen:
                    raise ReviewRequestError("the same frame twice in one batch; send it once")
                seen.add(key)
                decision = it["decision"]
                if decision is None:
                    if it.get("action") is not None:
                        raise ReviewRequestError("an undo (decision null) takes no action")
                    correction = None
                else:
                    values = self.validate_action(it.get("action"), decision)
                    correction = Correction(*key, decision, values, self.reviewer)
            except ReviewRequestError as exc:
                where = (
                    ""
                    if len(items) == 1
                    else f"item {i} (episode {it['episode']}, frame {it['frame']}): "
                )
                raise ReviewRequestError(f"{where}{exc}", exc.status, item=i) from None
            writes.append((row, key, correction, it.get("request")))
        try:
            done = self.store.write([(k, c, r) for _, k, c, r in writes], client=client)
        except ValueError as exc:  # a request id reused for another frame
            raise ReviewRequestError(str(exc), 409) from None
        return {
            "saved": [_recorded_json(row, rec) for (row, *_), rec in zip(writes, done)],
            "journal_id": self.journal_head(),
            **self.progress(),
        }

    # ------------------------------------------------------------------ internals
    def _reviewed_rows(self) -> np.ndarray:
        arr = self.store.keys()
        if not len(arr):
            return np.zeros(0, dtype=np.int64)
        ok = (arr[:, 0] >= 0) & (arr[:, 0] < self.demos.n_episodes)
        arr = arr[ok]
        ok = (arr[:, 1] >= 0) & (arr[:, 1] < self.demos.episode_lengths[arr[:, 0]])
        arr = arr[ok]
        return self.starts[arr[:, 0]] + arr[:, 1]

    def _last_decided_rank(self) -> int | None:
        for episode, frame in self.store.recently_decided(200):
            try:
                rank = self.rank[self.row_of(episode, frame)]
            except ReviewRequestError:
                continue
            if rank >= 0:
                return int(rank)
        return None

    def journal_head(self) -> int:
        """The id of the latest journal entry (0 for an empty journal)."""
        return self.store.journal_head()

    def _state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if self._state_range is None:
            from demosift.data.frames import iter_batches

            lows, highs = [], []
            for block in iter_batches(self.demos.observations[self.state_key], 8192):
                flat = np.asarray(block, dtype=np.float64).reshape(len(block), -1)
                lows.append(flat.min(axis=0))
                highs.append(flat.max(axis=0))
            self._state_range = (np.min(lows, axis=0), np.max(highs, axis=0))
        return self._state_range


def _round_or_none(value: Any) -> float | None:
    value = float(value)
    return round(value, 4) if math.isfinite(value) else None


def _recorded_json(row: int, rec: Recorded) -> dict[str, Any]:
    return {
        "row": row,
        "correction": None if rec.correction is None else _correction_json(rec.correction),
        "previous": None if rec.previous is None else _correction_json(rec.previous),
        "journal_id": rec.journal_id,
        "replayed": rec.replayed,
    }


def _correction_json(c: Correction) -> dict[str, Any]:
    return {
        "decision": c.decision,
        "action": None if c.action is None else list(c.action),
        "reviewer": c.reviewer,
        "updated_at": c.updated_at,
    }


def _dataset_path_of(report: IssueReport, scores_path: Path) -> Path:
    named = report.info.get("dataset_path")
    if not named:
        raise FormatError(
            "scores file does not say which dataset it scores (no info['dataset_path']); "
            "pass the dataset with --data",
            path=scores_path,
        )
    candidate = Path(named)
    if not candidate.is_absolute():
        candidate = scores_path.parent / candidate
    if not candidate.exists():
        beside = scores_path.parent / Path(named).name
        if beside.exists():
            return beside
        raise FormatError(
            f"the scored dataset {named} does not exist (moved?); pass it with --data",
            path=scores_path,
        )
    return candidate


def _image_key(demos: Demonstrations) -> str | None:
    if "image" in demos.observations:
        return "image"
    for key, arr in demos.observations.items():
        shape = tuple(arr.shape[1:])
        if len(shape) == 3 and shape[-1] in (1, 3, 4) and min(shape[:2]) >= 8:
            return key
    return None


def _path_xy(demos: Demonstrations) -> np.ndarray:
    """N x 2 positions drawn as the episode's path: ``gripper_xy``, else the state's first two."""
    if "gripper_xy" in demos.annotations:
        xy = np.asarray(demos.annotations["gripper_xy"], dtype=np.float64)
        if xy.ndim == 2 and xy.shape[1] >= 2:
            return xy[:, :2]
    if "state" in demos.observations:
        from demosift.data.frames import as_numpy

        state = as_numpy(demos.observations["state"]).astype(np.float64).reshape(demos.n_frames, -1)
        if state.shape[1] >= 2:
            return state[:, :2]
        if state.shape[1] == 1:  # one state dimension: plot it against time
            return np.column_stack([demos.frame_in_episode, state[:, 0]]).astype(np.float64)
    return np.column_stack([demos.frame_in_episode, np.zeros(demos.n_frames)]).astype(np.float64)


def _pad_range(demos: Demonstrations, predictions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The range the control pad shows: the declared action bounds, else the data's extent."""
    if demos.action_low is not None and demos.action_high is not None:
        return demos.action_low.astype(np.float64), demos.action_high.astype(np.float64)
    values = np.concatenate([demos.actions, np.nan_to_num(predictions, nan=0.0)])
    extent = np.abs(values).max(axis=0) * 1.2
    extent = np.where(extent > 0, extent, 1.0)
    low = demos.action_low if demos.action_low is not None else -extent
    high = demos.action_high if demos.action_high is not None else extent
    return np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
