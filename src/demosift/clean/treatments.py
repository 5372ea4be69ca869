"""Treatments for flagged frames (Chuck et al. 2017, section VI-A and figure 6).

Each treatment takes a dataset and a boolean mask of flagged frames and returns a new dataset
in which **only flagged frames** differ; the input is never modified, replaced controls keep the
originals in the ``original_actions`` annotation, and a provenance step records what changed.

=================  ===========================================================================
``remove``         R-A: drop every flagged frame (:func:`remove_flagged`).
``select``         R-S: a reviewer decides which flagged frames to drop; the rest are kept as
                   demonstrated (:func:`remove_selected`).
``robot``          Replace flagged controls by the cross-validated policy's (the held-out
                   prediction, :func:`replace_with_robot`).
``expert``         Replace flagged controls by an :class:`Expert`'s corrected controls
                   (:func:`replace_with_expert`): the simulator's oracle
                   (``demosift.sim.experts.PartExtractionExpert``) or a human reviewer's
                   corrections file (:class:`CorrectionsExpert`).
``none``           Flag only; the dataset is returned unchanged.
=================  ===========================================================================

Corrections files
-----------------
:class:`CorrectionsExpert` reads the format of :mod:`demosift.clean.corrections` (JSON or the
review app's SQLite store): per ``(episode, frame)`` a decision ``correct`` (with ``action``),
``remove`` or ``keep``. As an expert it returns the corrected control for ``correct`` and the
demonstrated control otherwise; frames with a ``remove`` decision are dropped (the expert
treatment honours :meth:`CorrectionsExpert.removals`); as an R-S reviewer it removes the frames
marked ``remove``. Decisions on frames that are not flagged are ignored (and counted).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from demosift.clean.corrections import Corrections, load_corrections
from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError, DatasetError, did_you_mean

TREATMENTS = ("remove", "select", "robot", "expert", "none")


@runtime_checkable
class Expert(Protocol):
    """Anything that can give corrected controls for given frames of a dataset.

    ``correct(demos, rows)`` returns a ``(len(rows), d)`` array: the control the expert would
    have given at each flat frame row. An expert may also offer ``removals(demos, rows) ->
    bool array`` (True = drop this frame); the expert treatment then drops those frames.
    """

    def correct(self, demos: Demonstrations, rows: np.ndarray) -> np.ndarray: ...


Reviewer = Callable[[Demonstrations, np.ndarray], Any]
"""R-S decision: ``reviewer(demos, rows) -> bool array`` of ``len(rows)``, True = remove."""


# ------------------------------------------------------------------------------ helpers
def _flag_rows(demos: Demonstrations, flagged: Any) -> np.ndarray:
    mask = np.asarray(flagged, dtype=bool).reshape(-1)
    if mask.shape != (demos.n_frames,):
        raise ValueError(f"flagged mask has {mask.size} rows, expected {demos.n_frames}")
    return np.flatnonzero(mask)


def _bool_decisions(result: Any, n: int, who: str) -> np.ndarray:
    decision = np.asarray(result)
    if decision.shape != (n,) or decision.dtype != bool:
        raise ConfigError(
            f"{who} must return a boolean array of {n} entries (one per row), got "
            f"shape {decision.shape} dtype {decision.dtype}"
        )
    return decision


def _located(demos: Demonstrations, rows: np.ndarray) -> list[tuple[int, int]]:
    ep, fr = demos.locate(rows)
    return list(zip(ep.tolist(), fr.tolist()))


def _replace(
    demos: Demonstrations, rows: np.ndarray, controls: np.ndarray, *, step: dict[str, Any], who: str
) -> tuple[Demonstrations, dict[str, Any]]:
    controls = np.asarray(controls, dtype=np.float64)
    if controls.shape != (len(rows), demos.action_dim):
        raise ConfigError(
            f"{who} returned controls of shape {controls.shape}, expected "
            f"({len(rows)}, {demos.action_dim})"
        )
    bad = ~np.isfinite(controls).all(axis=1)
    if bad.any():
        ep, fr = demos.locate(rows[np.argmax(bad)])
        raise DatasetError(
            f"{who} gave a NaN or infinite control; it must give a finite control for every "
            "flagged frame",
            path=demos.source,
            episode=demos.episode_label(int(ep)),
            frame=int(fr),
        )
    controls, clipped_rows = demos.clip_to_bounds(controls)
    clipped = int(clipped_rows.sum())
    new = np.array(demos.actions, dtype=np.float32, copy=True)
    new[rows] = controls.astype(np.float32)
    changed = int(np.any(new[rows] != demos.actions[rows], axis=1).sum())
    out = demos.with_actions(new, step={**step, "frames_flagged": int(len(rows))})
    return out, {"frames_flagged": int(len(rows)), "frames_changed": changed, "clipped": clipped}


# ------------------------------------------------------------------------------ treatments
def remove_flagged(
    demos: Demonstrations,
    flagged: Any,
    *,
    reason: str = "flagged frames removed (R-A)",
    gaps: str = "split",
) -> tuple[Demonstrations, dict[str, Any]]:
    """R-A: drop every flagged frame (episodes left empty are dropped too).

    ``gaps`` says what happens inside an episode (:func:`demosift.data.gaps.remove_frames`):
    ``"split"`` it at the removed frames (default), or ``"mask"`` them with ``sample_weight``.
    """
    from demosift.data.gaps import remove_frames

    rows = _flag_rows(demos, flagged)
    if len(rows) == 0:
        return demos, {"frames_removed": 0, "episodes_removed": 0}
    remove = np.zeros(demos.n_frames, dtype=bool)
    remove[rows] = True
    out = remove_frames(demos, remove, gaps=gaps, reason=reason)
    step = out.provenance[-1]
    return out, {
        "frames_removed": int(len(rows)) if gaps != "mask" else 0,
        "frames_masked": int(len(rows)) if gaps == "mask" else 0,
        "episodes_removed": int(step.get("episodes_removed", 0)),
        "episodes_split": int(step.get("episodes_split", 0)),
        "gaps": gaps,
    }


def remove_selected(
    demos: Demonstrations,
    flagged: Any,
    reviewer: Reviewer | Any,
    *,
    reason: str = "flagged frames removed on review (R-S)",
    gaps: str = "split",
) -> tuple[Demonstrations, dict[str, Any]]:
    """R-S: ask ``reviewer`` which flagged frames to drop; the others stay as demonstrated.

    Parameters
    ----------
    reviewer
        A callable ``(demos, rows) -> bool array`` (True = remove) or an object with a
        ``removals(demos, rows)`` method (e.g. :class:`CorrectionsExpert`).
    """
    if reviewer is None:
        raise ConfigError(
            "treatment 'select' needs a reviewer: a callable (demos, rows) -> bool array "
            "(True = remove) or CorrectionsExpert(corrections file)"
        )
    rows = _flag_rows(demos, flagged)
    decide = getattr(reviewer, "removals", reviewer)
    if not callable(decide):
        raise ConfigError(f"reviewer {reviewer!r} is neither callable nor has removals()")
    drop = _bool_decisions(decide(demos, rows), len(rows), "the reviewer")
    mask = np.zeros(demos.n_frames, dtype=bool)
    mask[rows[drop]] = True
    out, info = remove_flagged(demos, mask, reason=reason, gaps=gaps)
    info = {"frames_flagged": int(len(rows)), **info}
    if hasattr(reviewer, "unflagged"):
        info["decisions_on_unflagged_frames"] = int(reviewer.unflagged(demos, flagged))
    return out, info


def replace_with_robot(
    demos: Demonstrations, flagged: Any, heldout_predictions: Any
) -> tuple[Demonstrations, dict[str, Any]]:
    """Replace flagged controls by the cross-validated policy's held-out predictions."""
    if heldout_predictions is None:
        raise ConfigError("treatment 'robot' needs the held-out predictions of the scoring step")
    rows = _flag_rows(demos, flagged)
    preds = np.asarray(heldout_predictions, dtype=np.float64)
    if preds.shape != demos.actions.shape:
        raise ValueError(f"heldout_predictions {preds.shape}, expected {demos.actions.shape}")
    return _replace(
        demos,
        rows,
        preds[rows],
        step={"step": "low_confidence_treatment", "treatment": "robot"},
        who="the cross-validated policy",
    )


def replace_with_expert(
    demos: Demonstrations, flagged: Any, expert: Expert, *, gaps: str = "split"
) -> tuple[Demonstrations, dict[str, Any]]:
    """Replace flagged controls by ``expert.correct(demos, rows)``.

    If the expert also has ``removals(demos, rows)``, the frames it marks are dropped after the
    replacement (a reviewer's ``remove`` decision).
    """
    if expert is None or not callable(getattr(expert, "correct", None)):
        raise ConfigError(
            "treatment 'expert' needs an expert with correct(demos, rows) -> actions: e.g. the "
            "simulator's PartExtractionExpert() or CorrectionsExpert('corrections.json'); "
            "or choose treatment 'robot' or 'remove'"
        )
    rows = _flag_rows(demos, flagged)
    controls = expert.correct(demos, rows) if len(rows) else np.zeros((0, demos.action_dim))
    out, info = _replace(
        demos,
        rows,
        controls,
        step={"step": "low_confidence_treatment", "treatment": "expert"},
        who=f"expert {type(expert).__name__}",
    )
    if hasattr(expert, "decisions") and len(rows):
        decisions = np.asarray(expert.decisions(demos, rows))
        info["decisions"] = {
            name or "unreviewed": int((decisions == name).sum()) for name in np.unique(decisions)
        }
    if hasattr(expert, "unflagged"):
        info["decisions_on_unflagged_frames"] = int(expert.unflagged(demos, flagged))
    removals = getattr(expert, "removals", None)
    if callable(removals) and len(rows):
        drop = _bool_decisions(removals(demos, rows), len(rows), "the expert's removals()")
        mask = np.zeros(out.n_frames, dtype=bool)
        mask[rows[drop]] = True  # replacing actions keeps rows aligned
        out, removed = remove_flagged(
            out, mask, reason="frames the expert chose to remove", gaps=gaps
        )
        info.update(removed)
    return out, info


def apply_treatment(
    name: str,
    demos: Demonstrations,
    flagged: Any,
    *,
    heldout_predictions: Any = None,
    expert: Expert | None = None,
    reviewer: Any = None,
    reason: str | None = None,
    gaps: str = "split",
) -> tuple[Demonstrations, dict[str, Any]]:
    """Dispatch to one of the treatments by name; returns ``(dataset, what changed)``.

    ``gaps`` is how removed frames leave an episode: split at them, or masked
    (:func:`demosift.data.gaps.remove_frames`).
    """
    if name not in TREATMENTS:
        raise ConfigError(
            f"unknown treatment {name!r}; choose one of {TREATMENTS}."
            + did_you_mean(name, TREATMENTS)
        )
    if name == "none":
        _flag_rows(demos, flagged)
        return demos, {"treatment": "none"}
    if name == "remove":
        out, info = remove_flagged(
            demos, flagged, gaps=gaps, **({"reason": reason} if reason else {})
        )
    elif name == "select":
        out, info = remove_selected(demos, flagged, reviewer, gaps=gaps)
    elif name == "robot":
        out, info = replace_with_robot(demos, flagged, heldout_predictions)
    else:
        out, info = replace_with_expert(demos, flagged, expert, gaps=gaps)  # type: ignore[arg-type]
    return out, {"treatment": name, **info}


# ------------------------------------------------------------------------------ corrections
class CorrectionsExpert:
    """An :class:`Expert` (and R-S reviewer) that applies a corrections file.

    Parameters
    ----------
    corrections
        A :class:`~demosift.clean.corrections.Corrections`, or the path of a ``.json`` /
        ``.sqlite`` corrections file.
    check_dataset
        Check the corrections' dataset fingerprint and frame positions against the dataset
        they are applied to (default True); a mismatch raises
        :class:`~demosift.errors.DatasetError`.

    Notes
    -----
    For each asked row: ``correct`` -> the corrected action; ``keep``, ``remove`` and
    unreviewed frames -> the demonstrated action (:meth:`correct`); ``remove`` -> True in
    :meth:`removals`.
    """

    def __init__(self, corrections: Corrections | str | Path, *, check_dataset: bool = True):
        self.path = None if isinstance(corrections, Corrections) else Path(corrections)
        self.corrections = (
            corrections if isinstance(corrections, Corrections) else load_corrections(corrections)
        )
        self.check_dataset = check_dataset

    def __repr__(self) -> str:
        where = f"{self.path}" if self.path else "in memory"
        return f"CorrectionsExpert({len(self.corrections)} corrections, {where})"

    def _check(self, demos: Demonstrations) -> None:
        if self.check_dataset:
            self.corrections.check_matches(demos, path=self.path)

    def decisions(self, demos: Demonstrations, rows: Any) -> np.ndarray:
        """Each row's decision: ``"correct"``, ``"remove"``, ``"keep"`` or ``""`` (unreviewed)."""
        self._check(demos)
        rows = np.asarray(rows, dtype=np.int64)
        out = np.empty(len(rows), dtype=object)
        for i, key in enumerate(_located(demos, rows)):
            c = self.corrections.get(key)
            out[i] = "" if c is None else c.decision
        return out.astype(str)

    def correct(self, demos: Demonstrations, rows: Any) -> np.ndarray:
        """Corrected controls at the given flat rows (the demonstrated ones where none)."""
        self._check(demos)
        rows = np.asarray(rows, dtype=np.int64)
        out = np.array(demos.actions[rows], dtype=np.float64)
        for i, key in enumerate(_located(demos, rows)):
            c = self.corrections.get(key)
            if c is not None and c.decision == "correct":
                out[i] = c.action
        return out

    def removals(self, demos: Demonstrations, rows: Any) -> np.ndarray:
        """True for rows the reviewer decided to remove."""
        return self.decisions(demos, rows) == "remove"

    def unflagged(self, demos: Demonstrations, flagged: Any) -> int:
        """How many decisions name frames outside ``flagged`` (they are not applied)."""
        mask = np.asarray(flagged, dtype=bool)
        keys = list(self.corrections)
        if not keys:
            return 0
        ep = np.array([k[0] for k in keys])
        fr = np.array([k[1] for k in keys])
        return int((~mask[demos.flat_index(ep, fr)]).sum())
