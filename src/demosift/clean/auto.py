"""The recommended pipeline: segments, an expert queue under a budget, rounds until stable.

:class:`AutoClean` is what ``demosift clean DATA -o OUT --auto`` runs. Each **round**:

1. **Score** every frame with the cross-validated policy error of low-confidence correction
   (:class:`~demosift.clean.confidence.LowConfidenceCorrection`, every frame scored, no test
   fold), on the data the previous round cleaned.
2. **Thresholds** (round 1 only, then kept fixed so rounds can converge): a Gamma null fitted to
   the lower half of the round-1 scores gives the seed threshold ``high`` (a correct frame
   exceeds it with probability ``seed_p`` = 1%) and the growth threshold ``low``
   (``grow_p`` = 20%) (:func:`demosift.clean.segments.null_thresholds`).
3. **Episodes** whose median frame score exceeds ``high`` are dropped whole
   (:mod:`demosift.clean.episodes`); in round 1, optionally also those whose states are novel
   (``novel_episodes``) or that are incoherent with their group (``coherent_episodes``).
4. **Segments**: seeded above ``high``, grown over the neighbours while above ``low``, at most
   ``max_grow`` frames beyond a seed (:func:`demosift.clean.segments.hysteresis_segments`).
5. **Expert queue** (when an expert is given), segments in order of their mean score. By
   default (``expert_answers="edges"``) the expert is asked only where the fallback would be
   wrong: the fallback treats every flagged segment, and the expert is asked about the frames
   just **outside** each segment's edges, frame by frame outward while it disagrees with the
   demonstrated control (normalised squared difference above ``low``), at most ``max_grow``
   frames a side. The frames it finds wrong get the fallback's treatment too (the mistake
   went on past the segment, where the scores alone would have kept it); the frames it agrees
   with stay. Other answer modes ask about the segment's frames themselves and relabel them
   with the expert's controls (``"correct"``, ``"replace"``, ``"recover"``) or remove what it
   disagrees with (``"remove"``, ``"extent"``).
6. **Fallback** for the segments the expert did not review: ``remove`` (default), ``robot``
   (the cross-validated policy's control) or ``keep``.

Why the expert does not relabel by default
------------------------------------------
Measured on part extraction (dev data seed 100, validation initial states, state MLP, 10% of
frames asked): relabelling the asked frames with the expert's controls lost 6 to 8 points of
downstream success against simply removing every flagged segment, whatever was done with the
frames it agreed with (kept: -7.5, removed: -5.8, relabelled too: -6.9; asking the lowest-
scored segments first: -6.7), although it left fewer labelled mistakes in the data and few of
them beside a relabelled frame. A few percent of expert controls at the mistakes' states, beside
the operators' own controls at the neighbouring states, teach the policy two targets there;
the same relabelling pays only when it covers most of the data (every frame: the oracle). So at
a small budget the expert's answers are worth most where they change what the fallback does.

Rounds stop when a round flags no frame that an earlier round had not flagged, or after
``max_rounds``. Frames an expert answered are never asked about or treated again.

Budget
------
``budget`` is the share of the input's frames the expert may be asked about (every asked frame
counts, the extension probes too), over all rounds. ``"auto"``: the expert reviews the queue
in order until the answers show that it has run dry: once the asked frames of the most recent
segments (at least ``max(20, 1%)`` of the frames) were mostly left unchanged by the expert
(fewer than half of them disagreed with the demonstration), the queue stops; the rest falls
back. Without an expert there is no queue and every segment gets the fallback.

Frame identity
--------------
Rounds are joined on the frames' stable ids (``Demonstrations.frame_ids``): every round's
segments and treatments are reported in the input's rows, and the summary report carries the
input's ``frame_ids``.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from demosift.clean.action_error import action_scale, normalised_squared_error
from demosift.clean.base import SEGMENT_DTYPE, CleaningMethod, CleaningResult, IssueReport
from demosift.clean.episodes import bad_episodes, episode_scores
from demosift.clean.segments import (
    DEFAULT_GROW_P,
    DEFAULT_MAX_GROW,
    DEFAULT_SEED_P,
    hysteresis_segments,
    null_thresholds,
)
from demosift.config import Config, option
from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError, did_you_mean

FALLBACKS = ("remove", "robot", "keep")
EXPERT_ANSWERS = ("correct", "replace", "remove", "extent", "recover", "edges")
#: Per-frame treatment codes in the report's ``arrays["treatment"]``.
TREATMENT_CODES = {
    "none": 0,
    "expert": 1,
    "robot": 2,
    "removed": 3,
    "kept": 4,
    "episode_dropped": 5,
    "expert_removed": 6,
    "expert_kept": 7,
}
AUTO_WINDOW_SHARE = 0.01
AUTO_WINDOW_MIN = 20
AUTO_MIN_HIT_RATE = 0.5


class AutoClean(CleaningMethod):
    """Segments, an expert queue under a budget, and rounds until the flags stop changing.

    Parameters
    ----------
    budget
        Share of the input's frames the expert may be asked about (``0.1`` = 10%), ``"auto"``
        (see the module docstring) or None (no expert: every segment gets ``fallback``).
    expert
        An :class:`~demosift.clean.treatments.Expert` (``correct(demos, rows)``, optionally
        ``removals(demos, rows)``); required with a budget.
    fallback
        What happens to flagged segments the expert does not review: ``"remove"`` (default),
        ``"robot"`` or ``"keep"``.
    max_rounds
        Round limit (default 3).
    seed_p, grow_p, max_grow
        The segment thresholds' null probabilities and the growth bound
        (:mod:`demosift.clean.segments`).
    drop_episodes
        Apply the episode rule (default True).
    novel_episodes
        Also drop, in round 1, the episodes whose states are far from everybody else's
        (:func:`demosift.clean.episodes.novel_episodes` on the ``state`` observation, compared
        across ``group_by`` groups): demonstrations of the wrong goal, which the policy error
        can miss. Default False (measured on planted bad episodes, not yet on rollouts).
    coherent_episodes
        Also drop, in round 1, the episodes incoherent with the rest of their ``group_by``
        group (:func:`demosift.clean.episodes.incoherent_episodes`: the phase distance of the
        ``state`` observation and actions, a Gamma null over the group's episodes at a
        family-wise 5%): a demonstration that does something else throughout. Nothing is
        trained. Default False (docs/results/episode-rules: detection measured, no rollouts).
    extend
        Let the expert's disagreement at a segment's edge grow the segment (default True).
    expert_answers
        What the expert is asked and how its answers are used: ``"edges"`` (default: the
        fallback treats each segment, the expert is asked about the frames outward from its
        edges, and those it finds wrong get the fallback's treatment too; see the module
        docstring), ``"correct"`` (each segment's frames are asked: the expert's control where
        it disagrees with the demonstrated one, the demonstrated control where it agrees),
        ``"replace"`` (the expert's control on every asked frame), ``"recover"`` (the
        segment is removed as the fallback would, the expert's controls where it disagrees
        are kept), ``"remove"`` (drop the frames the expert disagrees with) or ``"extent"``
        (the segment and the frames beyond its edges the expert disagrees with are dropped).
    queue_order
        ``"score"`` (default: the segments with the highest mean score first, the expected
        error a correction removes) or ``"uncertain"`` (the lowest-scored flagged segments
        first: where the fallback's decision is least clear-cut, so an answer is worth most
        relative to the fallback; not yet measured downstream).
    thresholds
        ``{"high": ..., "low": ...}`` to use instead of fitting them on round 1 (e.g. pooled
        over a larger dataset).
    n_folds, group_by, make_policy, train_kwargs, normalisation, seed, n_jobs, progress
        Passed to :class:`~demosift.clean.confidence.LowConfidenceCorrection` for scoring.
    holdout_test_fold
        Keep the experiments' held-out fold unscored and untreated (default False: score
        every frame).
    gaps
        Frames removed inside an episode: ``"split"`` it there (default, as every removal in
        demosift; the parts get fresh episode ids) or ``"join"`` the rest
        (:func:`demosift.data.gaps.remove_frames`).
    backend, device
        Where the fold models train (:class:`~demosift.clean.confidence.LowConfidenceCorrection`).
    scorer_capacity
        The fold models' network: ``"default"`` or ``"auto"`` (chosen per group from the folds'
        held-out loss, :mod:`demosift.clean.scoring`, in the first round, and reused by the
        later rounds: ``info["rounds"][i]["scorer_capacity"]`` says ``"selected"`` or
        ``"reused"``, and so does a provenance record ``auto_clean_scoring`` per round:
        nested in the ``rounds`` of the step that split the episodes at the gaps, when one did).
    """

    name = "auto"

    def __init__(
        self,
        *,
        budget: float | str | None = None,
        expert: Any = None,
        fallback: str = "remove",
        max_rounds: int = 3,
        seed_p: float = DEFAULT_SEED_P,
        grow_p: float = DEFAULT_GROW_P,
        max_grow: int | None = DEFAULT_MAX_GROW,
        drop_episodes: bool = True,
        novel_episodes: bool = False,
        coherent_episodes: bool = False,
        extend: bool = True,
        expert_answers: str = "edges",
        queue_order: str = "score",
        thresholds: dict[str, float] | None = None,
        n_folds: int = 11,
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
        self.gaps = gaps
        self.backend = backend
        self.device = device
        self.budget = budget
        self.expert = expert
        self.fallback = fallback
        self.max_rounds = max_rounds
        self.seed_p = seed_p
        self.grow_p = grow_p
        self.max_grow = max_grow
        self.drop_episodes = drop_episodes
        self.novel_episodes = novel_episodes
        self.coherent_episodes = coherent_episodes
        self.extend = extend
        self.expert_answers = expert_answers
        self.queue_order = queue_order
        self.thresholds = thresholds
        self.n_folds = n_folds
        self.group_by = group_by
        self.make_policy = make_policy
        self.train_kwargs = train_kwargs
        self.normalisation = normalisation
        self.holdout_test_fold = holdout_test_fold
        self.seed = seed
        self.n_jobs = n_jobs
        self.progress = progress

    # ------------------------------------------------------------------ checks
    def _check(self) -> None:
        from demosift.clean.scoring import check_capacity

        check_capacity(self.scorer_capacity)
        if self.expert_answers not in EXPERT_ANSWERS:
            raise ConfigError(
                f"expert_answers must be one of {EXPERT_ANSWERS}, got {self.expert_answers!r}."
                + did_you_mean(str(self.expert_answers), EXPERT_ANSWERS)
            )
        if self.queue_order not in ("score", "uncertain"):
            raise ConfigError(
                f"queue_order must be 'score' or 'uncertain', got {self.queue_order!r}"
            )
        if self.gaps not in ("split", "join"):
            raise ConfigError(f"gaps must be 'split' or 'join' for AutoClean, got {self.gaps!r}")
        if self.fallback not in FALLBACKS:
            raise ConfigError(
                f"fallback must be one of {FALLBACKS}, got {self.fallback!r}."
                + did_you_mean(str(self.fallback), FALLBACKS)
            )
        if int(self.max_rounds) != self.max_rounds or self.max_rounds < 1:
            raise ConfigError(f"max_rounds must be a positive integer, got {self.max_rounds!r}")
        if self.budget is not None:
            if isinstance(self.budget, str):
                if self.budget != "auto":
                    raise ConfigError(
                        f"budget must be a share in (0, 1] or 'auto', got {self.budget!r}"
                    )
            elif not 0 < float(self.budget) <= 1:
                raise ConfigError(
                    f"budget must be a share in (0, 1] or 'auto', got {self.budget!r}"
                )
            if not callable(getattr(self.expert, "correct", None)):
                raise ConfigError(
                    "a budget needs an expert with correct(demos, rows) -> actions: "
                    "--corrections FILE (from `demosift review`) or --oracle (simulated data)"
                )
        if self.fallback == "robot" and self.holdout_test_fold:
            pass  # robot needs held-out predictions; the test fold has none and is never treated

    def _scorer(self, round_index: int | None = None, selection: Any = None) -> Any:
        """Round ``round_index``'s scoring; ``selection``: an earlier round's scoring networks."""
        from demosift.clean.confidence import SCORING_PARAMETERS, LowConfidenceCorrection

        params = {name: getattr(self, name) for name in SCORING_PARAMETERS}  # the same names
        if round_index is not None:
            params["progress"] = self._round_progress(round_index)
        params["backend"] = getattr(self, "_open_backend", None) or self.backend
        if selection is not None:
            params["scorer_capacity"] = selection
        return LowConfidenceCorrection(threshold="null", treatment="none", **params)

    # ------------------------------------------------------------------ running
    def score(self, demos: Demonstrations) -> IssueReport:
        """Round 1's scores and segments, nothing treated (the report a reviewer works from)."""
        self._check()
        report = self._scorer().score(demos)
        thresholds = self.thresholds or null_thresholds(
            report.scores, seed_p=self.seed_p, grow_p=self.grow_p
        )
        segments, segment = hysteresis_segments(
            report.scores, demos.episode_ends, thresholds["high"], thresholds["low"],
            max_grow=self.max_grow,
        )  # fmt: skip
        report.segments = segments
        report.arrays["segment"] = segment
        report.is_issue = segment >= 0
        report.info["segment_thresholds"] = thresholds
        report.summary["segments"] = int(len(segments))
        report.summary["frames_in_segments"] = int((segment >= 0).sum())
        return report

    def clean(
        self, demos: Demonstrations, *, first_report: IssueReport | None = None
    ) -> CleaningResult:
        """Run the rounds; returns the cleaned copy, each round's scores report and the summary.

        Parameters
        ----------
        demos
            The input (never modified).
        first_report
            Round 1's low-confidence scores of ``demos`` computed elsewhere (e.g. a scores
            file, or scores pooled over a larger dataset); later rounds rescore.
        """
        self._check()
        self._check_data(demos)  # before round 1's training, not after it
        if isinstance(self.backend, str) and self.backend == "local":
            return self._clean(demos, first_report)
        from demosift.backends import opened_backend

        # one backend (one Ray instance) for every round's scoring, closed when made from a name;
        # workers read each round's data from a file, so rounds after the first are written to a
        # scratch folder beside the input (the storage every node already reads), removed after
        with opened_backend(self.backend) as backend, _scratch_folder(demos) as scratch:
            self._open_backend, self._scratch = backend, scratch
            try:
                return self._clean(demos, first_report)
            finally:
                self._open_backend = self._scratch = None

    def _check_data(self, demos: Demonstrations) -> None:
        """The round-1 episode rules that read the ``state`` observation need one."""
        if "state" in demos.observations:
            return
        for rule in ("novel_episodes", "coherent_episodes"):
            if getattr(self, rule):
                raise ConfigError(
                    f"{rule} needs a 'state' observation; this dataset has "
                    f"{sorted(demos.observations)}"
                )

    def _clean(self, demos: Demonstrations, first_report: IssueReport | None) -> CleaningResult:
        """:meth:`clean`'s rounds (the backend, when not local, already open)."""
        self._progress_unit: int | None = None  # one round's work, learned from its scoring
        self._budget_limited = False  # whether the budget ever stopped a question
        n = demos.n_frames
        current = demos
        scale = action_scale(
            demos.actions, method=self.normalisation, low=demos.action_low, high=demos.action_high
        )
        budget_frames = self._budget_frames(n)
        treatment = np.zeros(n, dtype=np.int8)  # per input row, TREATMENT_CODES
        flagged_round = np.full(n, -1, dtype=np.int64)  # first round that flagged the row
        answered = np.zeros(n, dtype=bool)  # rows the expert answered (never treated again)
        first_scores = np.full(n, np.nan)
        first_preds = None
        all_segments: list[tuple[int, int, int, float]] = []
        rounds: list[dict[str, Any]] = []
        reports: list[IssueReport] = []
        thresholds = dict(self.thresholds) if self.thresholds else None
        queries = 0
        queue_open = True
        history: list[tuple[int, int]] = []  # (asked, disagreed) per reviewed segment
        stop_reason = "round limit"
        selection = None  # scorer_capacity="auto": the first round's networks, reused after
        for r in range(int(self.max_rounds)):
            if r == 0 and first_report is not None:
                report = first_report
            else:
                if r > 0 and getattr(self, "_scratch", None) is not None:
                    current = _reloaded(current, self._scratch / f"round{r + 1}.h5")
                report = self._scorer(r, selection).score(current)
            capacity = report.info.get("scorer_capacity", {})
            if self.scorer_capacity == "auto" and capacity.get("mode") == "auto":
                # the same networks every round, as the same thresholds: the rounds then rescore
                # cleaner data on one scale, and the candidates train once
                if selection is None:
                    from demosift.clean.scoring import CapacitySelection

                    selection = CapacitySelection.from_info(capacity)
                used = "reused" if capacity.get("reused") else "selected"
                networks = {g: c["chosen_name"] for g, c in capacity.get("groups", {}).items()}
                current = current.with_step(
                    {"step": "auto_clean_scoring", "round": r + 1, "scorer_capacity": used,
                     "networks": networks}
                )  # fmt: skip
            rows_in = demos.rows_of(current.frame_ids)  # stable ids -> the input's rows
            scores = np.asarray(report.scores, dtype=np.float64)
            if r == 0:
                first_scores[rows_in] = scores
                first_preds = report.arrays.get("heldout_predictions")
                if thresholds is None:
                    thresholds = null_thresholds(scores, seed_p=self.seed_p, grow_p=self.grow_p)
            high, low = float(thresholds["high"]), float(thresholds["low"])
            exclude = answered[rows_in]
            # episodes wrong throughout
            drop_ep = np.zeros(current.n_episodes, dtype=bool)
            dropped_by: dict[str, list[int]] = {}  # rule -> stable ids of the episodes it drops
            if self.drop_episodes:
                ep_score = episode_scores(np.where(exclude, np.nan, scores), current.episode_ends)
                drop_ep = bad_episodes(ep_score, high)
                dropped_by["median_error"] = current.episode_ids[drop_ep].tolist()
            if self.novel_episodes and r == 0:
                novel = self._novel(current)
                dropped_by["novel"] = current.episode_ids[novel].tolist()
                drop_ep |= novel
            if self.coherent_episodes and r == 0:
                incoherent = self._incoherent(current, scores)
                dropped_by["incoherent"] = current.episode_ids[incoherent].tolist()
                drop_ep |= incoherent
            in_dropped = drop_ep[current.episode_index]
            segments, segment = hysteresis_segments(
                scores, current.episode_ends, high, low, max_grow=self.max_grow,
                exclude=exclude | in_dropped,
            )  # fmt: skip
            flagged = (segment >= 0) | in_dropped
            new = flagged & (flagged_round[rows_in] < 0)
            round_info: dict[str, Any] = {
                "round": r + 1,
                "frames": int(current.n_frames),
                "frames_scored": int(np.isfinite(scores).sum()),
                "segments": int(len(segments)),
                "frames_in_segments": int((segment >= 0).sum()),
                "episodes_dropped": int(drop_ep.sum()),
                "episodes_dropped_by": dropped_by,
                "frames_flagged": int(flagged.sum()),
                "frames_newly_flagged": int(new.sum()),
                "mean_score": float(np.nanmean(scores)),
            }
            if self.scorer_capacity == "auto" and capacity.get("mode") == "auto":
                round_info["scorer_capacity"] = used
            report.segments = segments
            report.arrays["segment"] = segment
            report.summary["segments"] = int(len(segments))  # auto's, as .segments (not the
            report.summary["frames_in_segments"] = int((segment >= 0).sum())  # scorer's own)
            report.info["segment_thresholds"] = thresholds
            report.info["round"] = r + 1
            reports.append(report)
            if not new.any():
                rounds.append(round_info)
                stop_reason = "flags stopped changing"
                break
            flagged_round[rows_in[new]] = r + 1
            for s in segments:
                a, b = rows_in[s["start"]], rows_in[s["stop"] - 1] + 1
                all_segments.append(
                    (int(demos.episode_index[a]), int(a), int(b), float(s["score"]))
                )
            # ---- the expert queue
            new_actions = np.array(current.actions, dtype=np.float32, copy=True)
            remove = in_dropped.copy()
            reviewed_seg = np.zeros(len(segments), dtype=bool)
            asked_rows: list[int] = []
            expert_drop: list[int] = []
            agreed_rows: list[int] = []
            edge_wrong: list[int] = []  # "edges": probed frames the expert found wrong
            if self.expert is not None and self.budget is not None and queue_open:
                asked_now = np.zeros(current.n_frames, dtype=bool)
                order = np.arange(len(segments))
                if self.queue_order == "uncertain":  # the least clear-cut segments first
                    order = order[::-1]
                for k in order:
                    s = segments[k]
                    if budget_frames is not None and queries >= budget_frames:
                        queue_open = False
                        self._budget_limited = True
                        break
                    if self.expert_answers == "edges":  # the fallback treats the segment;
                        # the expert finds where the mistake really ends
                        probed, _, wrong = self._walk_out(
                            current, int(s["start"]), int(s["stop"]) - 1, True, True, scale,
                            low, exclude | in_dropped | asked_now | (segment >= 0),
                            None if budget_frames is None else budget_frames - queries,
                        )  # fmt: skip
                        asked_now[probed] = True
                        queries += len(probed)
                        asked_rows.extend(probed.tolist())
                        agreed_rows.extend(probed[~wrong].tolist())
                        edge_wrong.extend(probed[wrong].tolist())
                        found = rows_in[probed[wrong]]
                        flagged_round[found[flagged_round[found] < 0]] = r + 1
                        history.append((len(probed), int(wrong.sum())))
                        if self.budget == "auto" and self._queue_dry(history, n):
                            queue_open = False
                            break
                        continue
                    rows = np.arange(s["start"], s["stop"])
                    rows = rows[~asked_now[rows]]  # an earlier extension may have asked some
                    if rows.size == 0:
                        reviewed_seg[k] = True
                        continue
                    if budget_frames is not None and queries + len(rows) > budget_frames:
                        self._budget_limited = True
                        continue  # a smaller segment further down may still fit
                    got, extra, disagreed = self._ask(
                        current, rows, scale, low, exclude | in_dropped | asked_now,
                        None if budget_frames is None else budget_frames - queries - len(rows),
                    )  # fmt: skip
                    asked = np.r_[rows, extra].astype(np.int64)
                    asked_now[asked] = True
                    queries += len(asked)
                    if self.expert_answers == "replace":
                        new_actions[asked] = got
                    elif self.expert_answers == "correct":
                        new_actions[asked[disagreed]] = got[disagreed]
                    elif self.expert_answers == "remove":  # what the expert disagrees with
                        expert_drop.extend(asked[disagreed].tolist())
                    elif self.expert_answers == "recover":  # the fallback's removal stands;
                        # the expert's controls where it disagrees are kept as recovery data
                        new_actions[asked[disagreed]] = got[disagreed]
                        expert_drop.extend(rows[~disagreed[: len(rows)]].tolist())
                    else:  # "extent": the segment and the run the expert found beyond it go
                        expert_drop.extend(np.r_[rows, extra[disagreed[len(rows) :]]].tolist())
                    asked_rows.extend(asked.tolist())
                    wrong_rows = rows_in[asked[disagreed]]  # the expert found these wrong
                    flagged_round[wrong_rows[flagged_round[wrong_rows] < 0]] = r + 1
                    if self.expert_answers != "replace":
                        agreed_rows.extend(asked[~disagreed].tolist())
                    reviewed_seg[k] = True
                    removals = getattr(self.expert, "removals", None)
                    if callable(removals):
                        drop = np.asarray(removals(current, asked), dtype=bool)
                        expert_drop.extend(asked[drop].tolist())
                    history.append((len(asked), int(disagreed.sum())))
                    if self.budget == "auto" and self._queue_dry(history, n):
                        queue_open = False
                        break
            asked_arr = np.asarray(asked_rows, dtype=np.int64)
            answered[rows_in[asked_arr]] = True
            treatment[rows_in[asked_arr]] = TREATMENT_CODES["expert"]
            treatment[rows_in[np.asarray(agreed_rows, dtype=np.int64)]] = TREATMENT_CODES[
                "expert_kept"
            ]
            # ---- the fallback for unreviewed segments
            unreviewed = np.zeros(current.n_frames, dtype=bool)
            for k in np.flatnonzero(~reviewed_seg):
                unreviewed[segments["start"][k] : segments["stop"][k]] = True
            unreviewed[asked_arr] = False
            code = {"remove": "removed", "robot": "robot", "keep": "kept"}[self.fallback]
            treatment[rows_in[unreviewed]] = TREATMENT_CODES[code]
            if self.fallback == "remove":
                remove |= unreviewed
            elif self.fallback == "robot":
                preds = np.asarray(report.arrays["heldout_predictions"], dtype=np.float32)
                ok = unreviewed & np.isfinite(preds).all(axis=1)
                new_actions[ok] = preds[ok]
            if edge_wrong:  # the mistake went on past the segment: the fallback's treatment
                ew = np.asarray(edge_wrong, dtype=np.int64)
                if self.fallback == "remove":
                    remove[ew] = True
                    treatment[rows_in[ew]] = TREATMENT_CODES["expert_removed"]
                elif self.fallback == "robot":
                    preds = np.asarray(report.arrays["heldout_predictions"], dtype=np.float32)
                    ew = ew[np.isfinite(preds[ew]).all(axis=1)]
                    new_actions[ew] = preds[ew]
                    treatment[rows_in[ew]] = TREATMENT_CODES["robot"]
            treatment[rows_in[in_dropped]] = TREATMENT_CODES["episode_dropped"]
            if expert_drop:
                remove[np.asarray(expert_drop)] = True
                treatment[rows_in[np.asarray(expert_drop)]] = TREATMENT_CODES["expert_removed"]
            if self.fallback != "remove" or asked_arr.size:
                new_actions = self._clip(current, new_actions)
                current = current.with_actions(
                    new_actions,
                    step={
                        "step": "auto_clean_round",
                        "round": r + 1,
                        "expert_frames": int(asked_arr.size),
                        "fallback": self.fallback,
                    },
                )
            if remove.any():
                if remove.all():
                    raise ConfigError(
                        "every frame was flagged for removal; use --fallback robot or keep, or "
                        "check the scores (is the policy learning anything?)"
                    )
                # rounds score whole demonstrations (folds by episode), so the rest of an
                # episode stays one episode here; the gaps are split once, at the end
                current = current.keep_frames(
                    ~remove, reason=f"auto-clean round {r + 1}: flagged segments / episodes"
                )
            round_info.update(
                expert_queries=int(asked_arr.size),
                expert_segments=int(reviewed_seg.sum()),
                fallback_frames=int(unreviewed.sum()),
                frames_removed=int(remove.sum()),
                queries_total=int(queries),
            )
            rounds.append(round_info)
        unit = getattr(self, "_progress_unit", None)
        if self.progress is not None and unit:  # the bar ends full, saying why the rounds ended
            total = int(self.max_rounds) * unit
            self.progress(total, total, f"{len(rounds)} round(s): {stop_reason}")
        cleaned = self._split_gaps(demos, current) if self.gaps == "split" else current
        summary_report = self._summary_report(
            demos, first_scores, first_preds, flagged_round, treatment, all_segments,
            thresholds or {}, rounds, queries, budget_frames, stop_reason,
        )  # fmt: skip
        return CleaningResult(cleaned, [*reports, summary_report])

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _split_gaps(demos: Demonstrations, current: Demonstrations) -> Demonstrations:
        """``current`` with every episode split where frames were removed inside it."""
        kept = np.zeros(demos.n_frames, dtype=bool)
        kept[demos.rows_of(current.frame_ids)] = True
        parts = demos.keep_frames(kept, reason="auto-clean: removed frames", split_gaps=True)
        if parts.n_episodes == current.n_episodes or not np.array_equal(
            parts.frame_ids, current.frame_ids
        ):
            return current  # nothing removed inside an episode
        # the same frames in the same order, episodes split at the gaps: the cleaned controls
        # on the split frames (original_actions: the input's), the rounds' steps recorded
        return parts.with_actions(
            np.asarray(current.actions),
            step={
                "step": "auto_clean",
                "rounds": current.provenance[len(demos.provenance) :],
            },
        )

    def _budget_frames(self, n: int) -> int | None:
        if self.budget is None or self.expert is None:
            return 0
        if self.budget == "auto":
            return None
        return int(np.floor(float(self.budget) * n))

    def _ask(
        self,
        demos: Demonstrations,
        rows: np.ndarray,
        scale: np.ndarray,
        low: float,
        blocked: np.ndarray,
        spare: int | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ask the expert about ``rows`` (one segment), extending past edges it disagrees at.

        Returns the controls for the segment's rows then the extension rows, the extension
        rows, and whether the expert disagreed with each asked frame (same order).
        """
        got = np.asarray(self.expert.correct(demos, rows), dtype=np.float64)
        demonstrated = np.asarray(demos.actions[rows], dtype=np.float64)
        disagree = normalised_squared_error(got, demonstrated, scale) > low
        if not (self.extend and len(rows)):
            return got.astype(np.float32), np.zeros(0, np.int64), disagree
        extra, extra_got, extra_disagree = self._walk_out(
            demos, int(rows[0]), int(rows[-1]), bool(disagree[0]), bool(disagree[-1]),
            scale, low, blocked, spare,
        )  # fmt: skip
        controls = np.vstack([got, extra_got]) if len(extra) else got
        return controls.astype(np.float32), extra, np.r_[disagree, extra_disagree].astype(bool)

    def _walk_out(
        self,
        demos: Demonstrations,
        first: int,
        last: int,
        left: bool,
        right: bool,
        scale: np.ndarray,
        low: float,
        blocked: np.ndarray,
        spare: int | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ask frame by frame outward from rows ``first``..``last`` (one episode): before
        ``first`` when ``left``, after ``last`` when ``right``, while the expert disagrees with
        the demonstrated control, at most ``max_grow`` frames a side, never into ``blocked``
        rows, at most ``spare`` frames in all (None: no limit).

        Returns the asked rows, the expert's controls there and whether it disagreed.
        """
        ep = int(demos.episode_index[first])
        lo_row, hi_row = int(demos.episode_starts[ep]), int(demos.episode_ends[ep])
        limit = self.max_grow if self.max_grow is not None else hi_row - lo_row
        rows: list[int] = []
        controls: list[np.ndarray] = []
        disagree: list[bool] = []
        for direction, go, row in ((-1, left, first - 1), (+1, right, last + 1)):
            steps = 0
            while go and lo_row <= row < hi_row and steps < limit and not blocked[row]:
                if spare is not None and len(rows) >= spare:
                    self._budget_limited = True
                    break
                answer = np.asarray(self.expert.correct(demos, np.array([row])), np.float64)[0]
                rows.append(row)
                controls.append(answer)
                d = normalised_squared_error(
                    answer[None], np.asarray(demos.actions[[row]], dtype=np.float64), scale
                )[0]
                go = bool(d > low)
                disagree.append(go)
                row += direction
                steps += 1
        got = np.asarray(controls, dtype=np.float64).reshape(-1, demos.actions.shape[1])
        return np.asarray(rows, dtype=np.int64), got, np.asarray(disagree, dtype=bool)

    def _novel(self, demos: Demonstrations) -> np.ndarray:
        """Episodes of ``demos`` far from every other group's states (see ``novel_episodes``)."""
        from demosift.clean.episodes import novel_episodes, state_novelty

        groups = None
        if self.group_by and all(self.group_by in m for m in demos.episode_meta):
            groups = [m[self.group_by] for m in demos.episode_meta]
        novelty = state_novelty(demos.observations["state"], demos.episode_ends, groups)
        return novel_episodes(novelty, demos.episode_ends)

    def _incoherent(self, demos: Demonstrations, scores: np.ndarray) -> np.ndarray:
        """Episodes of ``demos`` incoherent with their group (see ``coherent_episodes``).

        Every episode takes part in the comparison; only scored ones (with a finite frame
        score: not the held-out test fold) can be dropped.
        """
        from demosift.clean.episodes import incoherent_episodes

        drop, _ = incoherent_episodes(demos, group_by=self.group_by)
        scored = np.zeros(demos.n_episodes, dtype=bool)
        scored[np.unique(demos.episode_index[np.isfinite(scores)])] = True
        return drop & scored

    def _round_progress(self, r: int) -> Callable[..., None] | None:
        """Round ``r``'s scoring progress as a stretch of one bar across every round.

        Each round trains the same fold models (the same work), so round ``r`` of
        ``max_rounds`` fills the ``r``-th share of the bar, labelled with the round; rounds that
        stop early leave the rest, which :meth:`clean` fills when it finishes.
        """
        if self.progress is None:
            return None
        outer, rounds = self.progress, int(self.max_rounds)

        def update(done: int, total: int | None, stage: str = "") -> None:
            from demosift.clean.scoring import SELECTION_STAGE

            if stage == SELECTION_STAGE:  # round 1's choice of network: a stage of its own
                outer(done, total, f"round {r + 1}/{rounds}: {stage}")
                return
            if not total:
                outer(done, total, f"round {r + 1}/{rounds}: {stage or 'training fold policies'}")
                return
            self._progress_unit = int(total)
            outer(
                r * int(total) + int(done),
                rounds * int(total),
                f"round {r + 1}/{rounds}: {stage or 'training fold policies'}",
            )

        return update

    @staticmethod
    def _queue_dry(history: list[tuple[int, int]], n: int) -> bool:
        window = max(AUTO_WINDOW_MIN, int(AUTO_WINDOW_SHARE * n))
        asked = disagreed = 0
        for a, d in reversed(history):
            asked += a
            disagreed += d
            if asked >= window:
                return disagreed < AUTO_MIN_HIT_RATE * asked
        return False

    @staticmethod
    def _clip(demos: Demonstrations, actions: np.ndarray) -> np.ndarray:
        if demos.action_low is None and demos.action_high is None:
            return actions
        low = -np.inf if demos.action_low is None else demos.action_low
        high = np.inf if demos.action_high is None else demos.action_high
        return np.clip(actions, low, high).astype(np.float32)

    def _summary_report(
        self,
        demos: Demonstrations,
        scores: np.ndarray,
        preds: Any,
        flagged_round: np.ndarray,
        treatment: np.ndarray,
        segments: list[tuple[int, int, int, float]],
        thresholds: dict[str, float],
        rounds: list[dict[str, Any]],
        queries: int,
        budget_frames: int | None,
        stop_reason: str,
    ) -> IssueReport:
        n = demos.n_frames
        seg = np.array(segments, dtype=SEGMENT_DTYPE) if segments else np.zeros(0, SEGMENT_DTYPE)
        order = np.lexsort((seg["start"], -seg["score"])) if len(seg) else np.zeros(0, int)
        seg = seg[order]
        segment = np.full(n, -1, dtype=np.int64)
        for k in range(len(seg) - 1, -1, -1):  # the best-scored segment wins an overlap
            segment[seg["start"][k] : seg["stop"][k]] = k
        flagged = flagged_round > 0
        counts = {name: int((treatment == code).sum()) for name, code in TREATMENT_CODES.items()}
        n_scored = int(np.isfinite(scores).sum())
        arrays: dict[str, np.ndarray] = {
            "segment": segment,
            "round": flagged_round,
            "treatment": treatment,
        }
        if preds is not None:
            arrays["heldout_predictions"] = np.asarray(preds, dtype=np.float32)
        return IssueReport(
            method=self.name,
            level="frame",
            scores=scores,
            is_issue=flagged,
            info={
                "segment_thresholds": thresholds,
                "budget": self.budget,
                "budget_frames": budget_frames,
                # False: the budget never stopped a question, so any larger budget gives
                # exactly this result
                "budget_limited": bool(self._budget_limited),
                "fallback": self.fallback,
                "max_rounds": int(self.max_rounds),
                "max_grow": self.max_grow,
                "extend": bool(self.extend),
                "expert_answers": self.expert_answers,
                "queue_order": self.queue_order,
                "drop_episodes": bool(self.drop_episodes),
                "novel_episodes": bool(self.novel_episodes),
                "coherent_episodes": bool(self.coherent_episodes),
                "rounds": rounds,
                "stop_reason": stop_reason,
                "treatment_codes": TREATMENT_CODES,
                "holdout_test_fold": bool(self.holdout_test_fold),
                "scores": "round-1 low-confidence scores (normalised cross-validation error)",
            },
            arrays=arrays,
            summary={
                "frames": n,
                "frames_scored": n_scored,
                "frames_flagged": int(flagged.sum()),
                "flagged_share": float(flagged.sum() / n_scored) if n_scored else 0.0,
                "segments": int(len(seg)),
                "rounds": len(rounds),
                "queries": int(queries),
                "query_share": float(queries / n) if n else 0.0,
                **{f"frames_{k}": v for k, v in counts.items() if k != "none"},
            },
            segments=seg,
        )


@contextmanager
def _scratch_folder(demos: Demonstrations) -> Iterator[Path]:
    """A temporary folder beside ``demos``' file (else the system's), removed on exit."""
    parent = Path(demos.source).resolve().parent if demos.source else None
    try:
        folder = tempfile.TemporaryDirectory(prefix=".demosift-auto-rounds-", dir=parent)
    except OSError:  # a read-only input folder: a single-node cluster still sees /tmp
        folder = tempfile.TemporaryDirectory(prefix="demosift-auto-rounds-")
    with folder as path:
        yield Path(path)


def _reloaded(demos: Demonstrations, path: Path) -> Demonstrations:
    """``demos`` saved to ``path`` and loaded back, so distributed workers can read it."""
    from demosift.data.io import load

    demos.save(path)
    return load(path)


# ------------------------------------------------------------------------------ configuration
def _parse_budget(value: Any) -> float | str | None:
    if value is None or value == "auto":
        return value
    try:
        share = float(value)
    except (TypeError, ValueError):
        raise ConfigError(
            f"--budget must be a share such as 0.1, or 'auto'; got {value!r}"
        ) from None
    if not 0 < share <= 1:
        raise ConfigError(f"--budget is a share of the frames in (0, 1], got {value}")
    return share


@dataclass(frozen=True)
class AutoConfig(Config):
    """The settings of ``demosift clean --auto`` beside scoring's and the expert's.

    The scoring settings come from :class:`~demosift.clean.config.ScoringConfig` (folds,
    policy, training, ``--holdout-test-fold``) and the expert from
    :class:`~demosift.clean.config.TreatmentConfig` (``--corrections`` / ``--oracle``).
    """

    budget: str | None = field(
        default=None,
        metadata=option(
            "--budget",
            help="With --auto: the share of frames the expert may be asked about (0.1 = 10%) "
            "or 'auto'; needs --corrections FILE or --oracle.",
            type=str | None,
        ),
    )
    fallback: str = field(
        default="remove",
        metadata=option(
            "--fallback",
            help="With --auto: what flagged segments nobody reviewed get: remove (default), "
            "robot (the cross-validated policy's control) or keep.",
        ),
    )
    rounds: int = field(
        default=3,
        metadata=option("--rounds", help="With --auto: at most this many score-and-treat rounds."),
    )
    novel_episodes: bool = field(
        default=False,
        metadata=option(
            "--novel-episodes",
            help="With --auto: also drop, in round 1, whole demonstrations whose states are far "
            "from every other operator's (a misread goal the policy error misses; needs a "
            "'state' observation and, to compare people, --group-by).",
        ),
    )

    coherent_episodes: bool = field(
        default=False,
        metadata=option(
            "--coherent-episodes",
            help="With --auto: also drop, in round 1, whole demonstrations incoherent with the "
            "rest of their --group-by group (phase distance of state and actions, Gamma null, "
            "family-wise 5%; nothing trained; docs/results/episode-rules).",
        ),
    )

    def __post_init__(self) -> None:
        _parse_budget(self.budget)
        if self.fallback not in FALLBACKS:
            raise ConfigError(
                f"--fallback must be one of {', '.join(FALLBACKS)}, got {self.fallback!r}."
                + did_you_mean(str(self.fallback), FALLBACKS)
            )
        if int(self.rounds) != self.rounds or self.rounds < 1:
            raise ConfigError(f"--rounds must be a positive integer, got {self.rounds!r}")

    def method(self, scoring: Any, expert: Any = None, **changes: Any) -> AutoClean:
        """An :class:`AutoClean` scoring with ``scoring``'s settings and asking ``expert``."""
        budget = _parse_budget(self.budget)
        if budget is not None and expert is None:
            raise ConfigError(
                "--budget needs an expert: --corrections FILE (from `demosift review`) or "
                "--oracle (simulated data); without one, drop --budget"
            )
        if expert is not None and budget is None:
            raise ConfigError("an expert was given but no --budget; pass --budget 0.1 (or auto)")
        params: dict[str, Any] = dict(
            budget=budget,
            expert=expert,
            fallback=self.fallback,
            max_rounds=int(self.rounds),
            novel_episodes=bool(self.novel_episodes),
            coherent_episodes=bool(self.coherent_episodes),
            **scoring.scoring_arguments(),  # --threshold is not one: AutoClean fits its own
        )
        params.update(changes)
        return AutoClean(**params)
