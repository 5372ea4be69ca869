"""Low-confidence correction (Chuck et al. 2017, section VI-A, Algorithm 1).

Frames where a policy trained without them disagrees strongly with the demonstrator are
"low-confidence": likely obstructive actions (overshoot, self-correction). Episodes (never frames)
are split into ``K + 1`` folds; the last is held out as a test set; each of the ``K`` training
folds is predicted by a policy trained on the other ``K - 1``
(:func:`demosift.policies.cross_val_predict`). Every scored frame gets a normalised
cross-validation error; frames above a threshold are flagged and treated
(:mod:`demosift.clean.treatments`: remove, select, robot, expert).

Glossary (paper -> code)
------------------------
``u_H`` -> ``actions`` (demonstrated controls); ``u_R`` -> ``heldout_predictions`` (the
cross-validated policy's controls); ``||u_R - u_H||_2^2`` -> ``cv_error`` (raw);
normalised error -> ``scores``; ``K`` -> ``n_folds``; ``tau`` -> ``threshold``.

Normalisation
-------------
``score[i] = mean_j (u_R[i, j] - u_H[i, j]) ** 2 / s_j ** 2`` with a per-dimension scale ``s``
(:func:`action_scale`):

``"std"`` (default)
    ``s_j`` = the standard deviation of dimension ``j`` of the demonstrated controls over the whole
    dataset (all groups, so one threshold means the same for every operator). A score of 1 is the
    squared error of always predicting the mean control, so the mean score is the share of the
    control variance the cross-validated policy leaves unexplained (``1 - R^2``). Why this and not
    the action box: the paper reports a *mean* training error of 20% on its normalised scale and
    "a significant portion" of frames above 0.5; on a box-normalised scale (``(high - low)^2``) a
    20% mean would be an RMS error of 0.9 per dimension of [-1, 1], a policy that learned nothing,
    and a reversal of a typical half-range control would score only 0.25. On the std scale, with
    Gaussian residuals and ``R^2 = 0.8``, ``P(score > 0.65) = exp(-0.65 / 0.2) ~ 4%``, consistent
    with the paper's 0.65 flagging about 5%. (A reasoned guess: the paper does not say.)
``"box"``
    ``s_j = high_j - low_j``, the declared action bounds (the observed range when a bound is
    missing), so scores lie in [0, 1] with 1 only when every dimension is at opposite bounds.

A zero scale (a constant dimension) is replaced by 1.

Unscored frames
---------------
Frames of the held-out test fold have no held-out prediction: their ``heldout_predictions`` are
NaN, their score is NaN, they are never flagged and never treated (Algorithm 1 loops over the
``K`` training folds only). Thresholds are computed over the scored frames. This is the
experiments' evaluation device (``holdout_test_fold=True``); by default every frame is scored
(``K``-fold cross-validation, no test fold).

References
----------
Chuck et al., "Statistical Data Cleaning for Deep Learning of Automation Tasks from
Demonstrations", CASE 2017, section VI-A, Algorithm 1, figure 4.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from demosift.clean.action_error import (
    NORMALISATIONS,
    action_scale,
    normalised_squared_error,
    squared_error,
)
from demosift.clean.base import CleaningMethod, CleaningResult, Interval, IssueReport, Options
from demosift.clean.corrections import dataset_fingerprint
from demosift.clean.scoring import SCORER_CAPACITIES, CapacitySelection
from demosift.clean.treatments import TREATMENTS
from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError, DatasetError
from demosift.stats.thresholds import (
    ThresholdRule,
    as_threshold_rule,
    flag,
    rule_info,
)

UNSCORED_NOTE = "frames of the held-out test fold: score NaN, never flagged or treated"


# ------------------------------------------------------------------------------ pure functions
def cv_scores(
    actions: Any, heldout_predictions: Any, *, scale: Any = None, normalisation: str = "std"
) -> np.ndarray:
    """Normalised cross-validation error per frame (module docstring); NaN where unpredicted.

    ``scale`` defaults to :func:`action_scale` of ``actions`` with ``normalisation`` (the box
    normalisation then uses the observed range; pass ``scale`` to use declared bounds).
    """
    if scale is None:
        scale = action_scale(actions, method=normalisation)
    return normalised_squared_error(heldout_predictions, actions, scale)


def low_confidence_frames(
    actions: Any,
    heldout_predictions: Any,
    threshold: float | str | ThresholdRule = 0.65,
    *,
    scale: Any = None,
    normalisation: str = "std",
) -> np.ndarray:
    """Boolean mask of frames whose normalised cross-validation error exceeds the threshold.

    Parameters
    ----------
    actions
        N x d demonstrated controls ``u_H``.
    heldout_predictions
        N x d held-out predictions ``u_R`` (NaN rows: unscored, never flagged).
    threshold
        A number (absolute), ``"knee"``, ``"q0.95"`` or a rule from
        :mod:`demosift.stats.thresholds`; rules are computed over the scored frames.
    scale, normalisation
        See :func:`cv_scores`.
    """
    scores = cv_scores(actions, heldout_predictions, scale=scale, normalisation=normalisation)
    rule = as_threshold_rule(threshold)
    if not np.isfinite(scores).any():
        return np.zeros(len(scores), dtype=bool)
    return flag(scores, rule.compute(scores))


def threshold_summary(scores: np.ndarray, is_issue: np.ndarray, tau: float) -> dict[str, Any]:
    """Counts and shares of a thresholded score array (NaN = unscored)."""
    scored = np.isfinite(scores)
    n_scored = int(scored.sum())
    n_flagged = int(is_issue.sum())
    return {
        "frames": int(len(scores)),
        "frames_scored": n_scored,
        "frames_unscored": int(len(scores) - n_scored),
        "frames_flagged": n_flagged,
        "flagged_share": float(n_flagged / n_scored) if n_scored else 0.0,
        "threshold": float(tau),
        "mean_score": float(np.mean(scores[scored])) if n_scored else float("nan"),
        "median_score": float(np.median(scores[scored])) if n_scored else float("nan"),
    }


def rethreshold(report: IssueReport, threshold: float | str | ThresholdRule) -> IssueReport:
    """A copy of a low-confidence report flagged with another threshold (nothing recomputed).

    Works on a report loaded from a scores file (:meth:`IssueReport.load`): the per-frame scores
    are kept, only ``is_issue``, ``info["threshold"]`` / ``threshold_rule`` and the summary
    change.
    """
    rule = as_threshold_rule(threshold)
    scores = np.asarray(report.scores, dtype=np.float64)
    if not np.isfinite(scores).any():
        raise DatasetError("the report has no scored frames to threshold")
    tau = rule.compute(scores)
    is_issue = flag(scores, tau)
    described = rule_info(rule)
    info = {
        **report.info,
        "threshold": tau,
        "threshold_rule": described["rule"],
        "threshold_parameter": described["parameter"],
    }
    summary = {**report.summary, **threshold_summary(scores, is_issue, tau)}
    groups = report.arrays.get("group")
    if groups is not None and "groups" in report.info:
        summary["flagged_per_group"] = _flagged_per_group(report.info["groups"], groups, is_issue)
    return IssueReport(
        method=report.method,
        level=report.level,
        scores=scores,
        is_issue=is_issue,
        info=info,
        arrays=dict(report.arrays),
        summary=summary,
        segments=report.segments,  # the report's own mistake segments, beside the new threshold
        ids=report.ids,
    )


def _segments_of(
    scores: np.ndarray, episode_ends: np.ndarray
) -> tuple[np.ndarray, np.ndarray, dict]:
    """The report's mistake segments (:mod:`demosift.clean.segments`, default thresholds), so
    the review app can show whole runs; none when too few frames are scored to fit the null.
    """
    from demosift.clean.segments import empty_segments, hysteresis_segments, null_thresholds

    if np.isfinite(scores).sum() < 4:
        return empty_segments(), np.full(len(scores), -1, dtype=np.int64), {}
    thresholds = null_thresholds(scores)
    table, segment = hysteresis_segments(
        scores, episode_ends, thresholds["high"], thresholds["low"]
    )
    return table, segment, thresholds


def _flagged_per_group(names: list[Any], group: np.ndarray, is_issue: np.ndarray) -> dict:
    return {str(n): int(is_issue[group == g].sum()) for g, n in enumerate(names)}


# ------------------------------------------------------------------------------ the method
TREATMENT_NAMES = TREATMENTS

SCORING_PARAMETERS = (
    "n_folds", "group_by", "make_policy", "train_kwargs", "normalisation", "holdout_test_fold",
    "seed", "n_jobs", "progress", "backend", "device", "scorer_capacity",
)  # fmt: skip
"""The cross-validated scoring's parameters of :class:`LowConfidenceCorrection`, which
:class:`~demosift.clean.auto.AutoClean` takes with the same names and defaults and passes on."""


class LowConfidenceCorrection(CleaningMethod):
    """Flag frames with high cross-validation error and treat them (Algorithm 1).

    Parameters
    ----------
    n_folds
        ``K``: the number of training folds (paper: 11, plus one test fold = 12 folds of 5
        episodes per operator).
    threshold
        ``tau``: a number (absolute normalised error, paper 0.65), ``"knee"``, ``"q0.95"``,
        ``"null"`` / ``"null:0.01"`` or a rule from :mod:`demosift.stats.thresholds`. Default
        ``"null"``: the score a correct frame exceeds with probability 1% under a Gamma null
        fitted to the lower half of the scores (:mod:`demosift.stats.null`), so the share
        flagged follows the share of frames that are wrong, on any task (the paper's absolute
        0.65 flags 24% of our part-extraction frames).
    treatment
        ``"expert"`` (default: the expert's corrected control), ``"robot"`` (the
        cross-validated policy's control), ``"remove"`` (R-A), ``"select"`` (R-S: ``reviewer``
        decides which flagged frames to remove) or ``"none"`` (flag only).
    expert
        An :class:`~demosift.clean.treatments.Expert` (``correct(demos, rows) -> actions``), e.g.
        the simulator's ``PartExtractionExpert`` or
        :class:`~demosift.clean.treatments.CorrectionsExpert`; required for ``"expert"``.
    reviewer
        For ``"select"``: a callable ``(demos, rows) -> bool`` (True = remove) or an object with
        ``removals(demos, rows)`` (a :class:`~demosift.clean.treatments.CorrectionsExpert`).
    group_by
        Episode metadata key to score per group (default ``"operator"``: one set of fold policies
        per operator, as the paper trains one policy per operator); ``None`` scores the whole
        dataset at once. Episodes whose value is None (e.g. no operator recorded) form one group.
    make_policy
        ``"auto"`` (default: a ``ConvPolicy`` when the dataset has ``image`` observations, else an
        ``MLPPolicy``), ``"mlp"``, ``"conv"`` or a callable ``demos -> Policy``; passed to
        :func:`demosift.policies.cross_val_predict`, which trains the fold models concurrently.
    train_kwargs
        Training settings for every fold policy (iterations, batch_size, lr, ...).
    normalisation
        ``"std"`` (default) or ``"box"``; see the module docstring.
    holdout_test_fold
        Keep a ``(K + 1)``-th fold as an unscored, untreated test set (the paper's protocol and
        the experiments'). Default False: every frame is scored (``K`` folds), as a user cleaning
        their own data wants.
    seed
        Seeds the fold assignment and training.
    n_jobs
        Worker processes for fold training (default 1: one batched ensemble in-process).
    progress
        Optional ``progress(done, total)`` callback for training.
    gaps
        How removed frames leave an episode (treatments that remove frames): ``"split"`` it at
        them (default) or ``"mask"`` them with a ``sample_weight`` annotation; see
        :mod:`demosift.data.gaps`.
    backend
        Where the fold tasks run: ``"local"`` (default), ``"ray"`` or a
        :class:`~demosift.backends.Backend` (the same scores on every backend).
    device
        ``"cpu"`` (default), ``"cuda"`` or ``"auto"``: where fold models train and predict.
    scorer_capacity
        ``"default"`` (the library's network, :data:`~demosift.policies.config.DEFAULT_ITERATIONS`
        steps) or ``"auto"``: per group, the smallest network of a fixed ladder whose held-out
        loss on two folds is within one standard error of the lowest (the one-standard-error
        rule, :mod:`demosift.clean.scoring`); the choice is in ``info["scorer_capacity"]``
        and each group's training settings in ``info["train_kwargs"]["per_group"]``. A
        :class:`~demosift.clean.scoring.CapacitySelection` (an earlier run's,
        ``CapacitySelection.from_info(report.info["scorer_capacity"])``) scores with its
        networks again without selecting.
    """

    name = "low_confidence"
    _parameter_constraints = {  # threshold: any rule spelling, read by as_threshold_rule
        "n_folds": [Interval(int, 2, None)],
        "treatment": [Options(*TREATMENT_NAMES)],
        "group_by": [str, None],
        "make_policy": [Options("auto", "mlp", "conv"), callable, None],
        "train_kwargs": [dict, None],
        "normalisation": [Options(*NORMALISATIONS)],
        "holdout_test_fold": ["boolean"],
        "seed": [Interval(int, None, None)],
        "n_jobs": [Interval(int, 1, None), None],
        "progress": [callable, None],
        "scorer_capacity": [Options(*SCORER_CAPACITIES), CapacitySelection],
    }

    def __init__(
        self,
        n_folds: int = 11,
        threshold: float | str | ThresholdRule = "null",
        treatment: str = "expert",
        expert: Any = None,
        *,
        reviewer: Any = None,
        group_by: str | None = "operator",
        make_policy: str | Callable[..., Any] | None = None,
        train_kwargs: dict[str, Any] | None = None,
        normalisation: str = "std",
        holdout_test_fold: bool = False,
        seed: int = 0,
        n_jobs: int = 1,
        progress: Callable[[int, int], None] | None = None,
        gaps: str = "split",
        backend: Any = "local",
        device: str = "cpu",
        scorer_capacity: str = "default",
    ) -> None:
        self.scorer_capacity = scorer_capacity
        self.n_folds = n_folds
        self.threshold = threshold
        self.treatment = treatment
        self.expert = expert
        self.reviewer = reviewer
        self.group_by = group_by
        self.make_policy = make_policy
        self.train_kwargs = train_kwargs
        self.normalisation = normalisation
        self.holdout_test_fold = holdout_test_fold
        self.seed = seed
        self.n_jobs = n_jobs
        self.progress = progress
        self.gaps = gaps
        self.backend = backend
        self.device = device

    # --------------------------------------------------------------- validation
    def _check(self) -> ThresholdRule:
        self._validate_params()  # the _parameter_constraints above
        return as_threshold_rule(self.threshold)

    def _groups(self, demos: Demonstrations) -> dict[Any, np.ndarray]:
        from demosift.clean.base import group_indices

        return group_indices(
            demos,
            self.group_by,
            verb="score",
            hint="(lerobot's dataset tools drop demosift's episode metadata; demosift recovers "
            "the operator from the 'demosift.operator' column where it was written.)",
        )

    # --------------------------------------------------------------- scoring
    def score(self, demos: Demonstrations) -> IssueReport:
        """Cross-validate, score every frame and flag; nothing is repaired.

        Returns the scores-file report: method ``"low_confidence"``, ``scores`` = normalised
        error (NaN on the test fold), ``arrays`` = ``heldout_predictions`` (N x d),
        ``cv_error`` (raw squared error), ``fold`` (per frame; the test fold is ``n_folds``),
        ``group`` (per frame, an index into ``info["groups"]``). ``info["cross_validation"]``
        holds each fold model's training, test and held-out errors.
        """
        rule = self._check()
        groups = self._groups(demos)
        k_plus_1 = self.n_folds + 1 if self.holdout_test_fold else self.n_folds
        for name, episodes in groups.items():
            if len(episodes) < k_plus_1:
                label = "the dataset" if name is None else f"{self.group_by} {name!r}"
                raise ConfigError(
                    f"{label} has {len(episodes)} episodes, fewer than the {k_plus_1} folds "
                    f"asked for (n_folds={self.n_folds}"
                    f"{' + 1 test fold' if self.holdout_test_fold else ''}); lower n_folds"
                    + (" or pass group_by=None" if name is not None else "")
                )
        from demosift.policies import cross_val_predict

        make_policy = self.make_policy if self.make_policy is not None else "auto"
        common = dict(
            n_folds=int(self.n_folds),
            seed=int(self.seed),
            train_kwargs=self.train_kwargs,
            groups=self.group_by,
            holdout_test_fold=bool(self.holdout_test_fold),
            n_jobs=int(self.n_jobs),
            progress=self.progress,
            backend=self.backend,
            device=self.device,
        )
        selection, group_models = self._select_capacity(demos, make_policy, common, list(groups))
        cvp = cross_val_predict(demos, make_policy, group_models=group_models, **common)
        report = self.report_from_predictions(
            demos,
            cvp.heldout_predictions,
            cvp.frame_fold,
            rule=rule,
            group=cvp.episode_group[demos.episode_index],
            group_names=list(cvp.group_names),
        )
        cv_info = cvp.info()
        networks = cv_info.get("group_models")
        report.info["train_kwargs"] = (
            cv_info.get("train", report.info["train_kwargs"])
            if networks is None  # one network for every group; else each group's own
            else {"per_group": {g: n["train"] for g, n in networks.items()}}
        )
        report.info["cross_validation"] = cv_info
        report.info["scorer_capacity"] = (
            {"mode": "default"} if selection is None else selection.info()
        )
        return report

    def _select_capacity(
        self, demos: Demonstrations, make_policy: Any, common: dict[str, Any], groups: list[Any]
    ) -> tuple[Any, dict | None]:
        """``scorer_capacity="auto"``: each group's network (:mod:`demosift.clean.scoring`);
        a given selection is reused for ``groups`` (nothing selected again).
        """
        if isinstance(self.scorer_capacity, CapacitySelection):
            selection = self.scorer_capacity.reuse(groups)
        elif self.scorer_capacity != "auto":
            return None, None
        else:
            from demosift.clean.scoring import select_capacity

            options = {k: v for k, v in common.items() if k not in ("groups",)}
            selection = select_capacity(
                demos, make_policy=make_policy, groups=self.group_by, **options
            )
        if not selection.applied:
            return selection, None
        return selection, selection.group_models(self.train_kwargs)

    def report_from_predictions(
        self,
        demos: Demonstrations,
        heldout_predictions: Any,
        fold: Any,
        *,
        rule: ThresholdRule | None = None,
        group: Any = None,
        group_names: list[Any] | None = None,
    ) -> IssueReport:
        """Build the report from held-out predictions computed elsewhere.

        Parameters
        ----------
        demos
            The scored dataset.
        heldout_predictions
            N x d held-out predictions (NaN rows: unscored).
        fold
            N per-frame fold ids.
        rule
            Threshold rule (default: this object's ``threshold``).
        group, group_names
            Per-frame group index and the groups' names (default: one group).
        """
        rule = rule if rule is not None else self._check()
        preds = np.asarray(heldout_predictions, dtype=np.float64)
        if preds.shape != demos.actions.shape:
            raise ValueError(
                f"heldout_predictions {preds.shape} and actions {demos.actions.shape} differ"
            )
        scale = action_scale(
            demos.actions,
            method=self.normalisation,
            low=demos.action_low,
            high=demos.action_high,
        )
        raw = squared_error(demos.actions, preds)
        scores = normalised_squared_error(preds, demos.actions, scale)
        if not np.isfinite(scores).any():
            raise DatasetError("no frame received a held-out prediction", path=demos.source)
        tau = rule.compute(scores)
        is_issue = flag(scores, tau)
        group = np.zeros(demos.n_frames, np.int64) if group is None else np.asarray(group)
        group_names = [None] if group_names is None else list(group_names)
        described = rule_info(rule)
        info = {
            "dataset_path": (None if demos.source is None else str(Path(demos.source).resolve())),
            "dataset_fingerprint": dataset_fingerprint(demos),
            "threshold": tau,
            "threshold_rule": described["rule"],
            "threshold_parameter": described["parameter"],
            "n_folds": int(self.n_folds),
            "test_fold": int(self.n_folds) if self.holdout_test_fold else None,
            "holdout_test_fold": bool(self.holdout_test_fold),
            "normalisation": self.normalisation,
            "scale": scale.tolist(),
            "score": "mean over action dimensions of (u_R - u_H)^2 / scale^2",
            "unscored": UNSCORED_NOTE,
            "group_by": self.group_by,
            "groups": [None if g is None else str(g) for g in group_names],
            "seed": int(self.seed),
            "train_kwargs": dict(self.train_kwargs or {}),
        }
        summary = threshold_summary(scores, is_issue, tau)
        summary["flagged_per_group"] = _flagged_per_group(info["groups"], group, is_issue)
        segments, segment, segment_thresholds = _segments_of(scores, demos.episode_ends)
        if segment_thresholds:
            info["segment_thresholds"] = segment_thresholds
            summary["segments"] = int(len(segments))
            summary["frames_in_segments"] = int((segment >= 0).sum())
        return IssueReport(
            method=self.name,
            level="frame",
            scores=scores,
            is_issue=is_issue,
            info=info,
            arrays={
                "heldout_predictions": preds.astype(np.float32),
                "cv_error": raw,
                "fold": np.asarray(fold, dtype=np.int64),
                "group": group.astype(np.int64),
                "segment": segment,
            },
            summary=summary,
            segments=segments,
        )

    # --------------------------------------------------------------- repairing
    def treat(self, demos: Demonstrations, report: IssueReport) -> CleaningResult:
        """Apply this object's threshold and treatment to a report (e.g. a loaded scores file).

        The report's scores are re-thresholded with ``self.threshold`` (nothing is retrained),
        the dataset gets the annotations ``cv_error`` (raw), ``heldout_predictions`` and
        ``low_confidence`` (flagged), and the flagged frames are treated.
        """
        from demosift.clean.treatments import apply_treatment

        self._check()
        self._check_treatment()
        if report.level != "frame" or len(report.scores) != demos.n_frames:
            raise DatasetError(
                f"the scores cover {len(report.scores)} {report.level}s but the dataset has "
                f"{demos.n_frames} frames; score this dataset first",
                path=demos.source,
            )
        report = rethreshold(report, self.threshold)
        preds = report.arrays.get("heldout_predictions")
        annotated = demos
        if preds is not None:
            annotated = demos.with_annotations(
                cv_error=np.asarray(report.arrays.get("cv_error", report.scores)),
                heldout_predictions=np.asarray(preds, dtype=np.float32),
                low_confidence=report.is_issue,
            )
        cleaned, treatment_info = apply_treatment(
            self.treatment,
            annotated,
            report.is_issue,
            heldout_predictions=preds,
            expert=self.expert,
            reviewer=self.reviewer,
            gaps=self.gaps,
            reason=f"low-confidence correction ({report.info.get('threshold_rule')} threshold "
            f"{report.info.get('threshold'):.4g})",
        )
        report.summary["treatment"] = treatment_info
        report.info["treatment"] = self.treatment
        return CleaningResult(cleaned, [report])

    def _check_treatment(self) -> None:
        """Fail before any training when the treatment lacks what it needs."""
        if self.treatment == "expert" and not callable(getattr(self.expert, "correct", None)):
            raise ConfigError(
                "treatment 'expert' needs an expert with correct(demos, rows) -> actions: e.g. "
                "the simulator's PartExtractionExpert() or CorrectionsExpert('corrections.json')"
                "; or choose treatment 'robot', 'remove', 'select' or 'none'"
            )
        if self.treatment == "select" and self.reviewer is None:
            raise ConfigError(
                "treatment 'select' needs reviewer=: a callable (demos, rows) -> bool array "
                "(True = remove) or CorrectionsExpert('corrections.json')"
            )

    def clean(self, demos: Demonstrations) -> CleaningResult:
        """Score, flag and treat the flagged frames; returns the repaired copy and the report.

        The treatment's requirements (an ``expert``, a ``reviewer``) are checked before training.
        """
        self._check()
        self._check_treatment()
        return self.treat(demos, self.score(demos))
