"""The scoring network chosen per dataset from the folds' own held-out loss.

Low-confidence scores are the held-out error of fold models (:func:`cross_val_predict`). A fold
model that underfits a task makes the error track how hard a state is to fit rather than whether
the operator erred (on FetchPush the library's default 64 x 64 / 500-step network: every-frame
AUROC 0.707 against the obstructive labels, training loss 0.015 against 0.003 for the task's
policy recipe). ``scorer_capacity="auto"`` picks the network per scored group (operator):

1. every candidate of a fixed ladder (:data:`~demosift.policies.config.SCORER_LADDER`: 64 x 64
   / 500 steps, 128 x 128 / 1,000, 256 x 256 / 2,000) is trained on the first
   :data:`~demosift.policies.config.SCORER_SELECTION_FOLDS` training folds of the group, with the
   same fold assignment and seeds as the scoring run;
2. each candidate's **held-out loss** is the mean ``||u_R - u_H||^2`` over those folds' held-out
   frames (the training loss's quantity; no rollouts, no labels);
3. the rule (:func:`choose_capacity`) is the **one-standard-error rule** (Breiman et al. 1984;
   Hastie, Tibshirani and Friedman, *The Elements of Statistical Learning*, 7.10): the
   smallest candidate whose held-out loss exceeds the lowest by at most one standard error of
   their paired difference, the standard error taken over held-out episodes (frames of one
   episode are not independent). Ties and near-ties so go to the smaller network.

The chosen networks then score every fold (:func:`cross_val_predict` with ``group_models``).
The report records each group's network (``info["scorer_capacity"]["groups"]``, read back by
:meth:`CapacitySelection.from_info`); a selection passed as ``scorer_capacity`` is reused
without training any candidate (``AutoClean``'s later rounds reuse round 1's).

Progress: the whole selection is one stage, :data:`SELECTION_STAGE`, whose count runs once,
never going back, from 0 to the model steps of every candidate (the candidates one after
another) and ends at its total, before the scoring's own stage.

The ladder varies the MLP's width and steps; other policies (the image ``ConvPolicy``, a
callable ``make_policy``) have no ladder and keep their network (the report says so).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from demosift.errors import ConfigError, DemosiftError, did_you_mean
from demosift.policies.config import SCORER_LADDER, SCORER_SELECTION_FOLDS
from demosift.progress import report

SCORER_CAPACITIES = ("default", "auto")
"""``scorer_capacity`` values: the library's default network, or chosen per group."""

SELECTION_STAGE = "choosing the scoring network"
"""The progress stage of :func:`select_capacity` (every candidate's fold models)."""


@dataclass(frozen=True)
class Candidate:
    """One scoring network: MLP hidden sizes and Adam steps."""

    hidden_sizes: tuple[int, ...]
    iterations: int

    @property
    def name(self) -> str:
        """``"64x64/500"``."""
        return "x".join(str(h) for h in self.hidden_sizes) + f"/{self.iterations}"

    def to_dict(self) -> dict[str, Any]:
        """``{"hidden_sizes": [...], "iterations": n}`` (JSON-able)."""
        return {"hidden_sizes": list(self.hidden_sizes), "iterations": int(self.iterations)}

    def factory(self) -> Callable[[Any], Any]:
        """``demos -> MLPPolicy`` of this width."""
        from demosift.policies.factory import build_policy

        sizes = tuple(self.hidden_sizes)
        return lambda demos: build_policy("mlp", demos, hidden_sizes=sizes)

    def train_kwargs(self, base: Mapping[str, Any] | None) -> dict[str, Any]:
        """``base`` training settings with this candidate's steps."""
        return {**dict(base or {}), "iterations": int(self.iterations)}


def ladder(
    candidates: Sequence[tuple[Sequence[int], int]] | None = None,
) -> list[Candidate]:
    """The candidates, smallest first (default :data:`SCORER_LADDER`)."""
    given = SCORER_LADDER if candidates is None else candidates
    out = [Candidate(tuple(int(h) for h in sizes), int(steps)) for sizes, steps in given]
    if not out:
        raise ConfigError("the scorer ladder needs at least one candidate")
    return out


def check_capacity(value: Any) -> str:
    """``value`` if it is a :data:`SCORER_CAPACITIES` name, else a ConfigError."""
    if value not in SCORER_CAPACITIES:
        raise ConfigError(
            f"scorer_capacity must be one of {', '.join(SCORER_CAPACITIES)}, got {value!r}."
            + did_you_mean(str(value), SCORER_CAPACITIES)
        )
    return str(value)


def has_ladder(make_policy: Any, demos: Any) -> bool:
    """Whether the ladder applies: the policy is (or resolves to) the state MLP."""
    from demosift.policies.factory import resolve_kind

    if not isinstance(make_policy, str):
        return False
    return resolve_kind(make_policy, demos) == "mlp"


# ------------------------------------------------------------------------------ the rule
def paired_excess(errors: np.ndarray, best: np.ndarray, episode: np.ndarray) -> tuple[float, float]:
    """Mean of ``errors - best`` over frames and its standard error over episodes.

    Parameters
    ----------
    errors, best
        ``F`` per-frame held-out errors of two networks on the same frames.
    episode
        ``F`` episode of each frame: the units of the standard error (a cluster-robust
        standard error of the frame mean, so correlated frames of one episode count once).

    Returns
    -------
    (excess, se)
        ``se`` is 0 with fewer than two episodes.
    """
    diff = np.asarray(errors, np.float64) - np.asarray(best, np.float64)
    n = len(diff)
    if n == 0:
        raise ValueError("no held-out frames to compare networks on")
    mean = float(diff.mean())
    units, index = np.unique(np.asarray(episode), return_inverse=True)
    if len(units) < 2:
        return mean, 0.0
    sums = np.bincount(index, weights=diff)
    counts = np.bincount(index)
    residual = sums - counts * mean
    m = len(units)
    return mean, float(np.sqrt(m / (m - 1) * np.sum(residual**2)) / n)


def choose_capacity(errors: np.ndarray, episode: np.ndarray) -> dict[str, Any]:
    """The one-standard-error rule over candidates ordered smallest first.

    A candidate with a non-finite held-out loss (its training diverged) is never chosen; when
    every candidate's is, a :class:`~demosift.errors.DemosiftError` says so.

    Parameters
    ----------
    errors
        ``C x F`` held-out error of each candidate (smallest network first) on the same ``F``
        frames.
    episode
        ``F`` episode of each frame.

    Returns
    -------
    dict
        ``chosen`` (candidate index), ``best`` (lowest held-out loss), ``heldout_loss`` (per
        candidate), ``excess`` and ``excess_se`` (per candidate: its loss minus the best's and
        the standard error of that paired difference over episodes).
    """
    errors = np.asarray(errors, dtype=np.float64)
    if errors.ndim != 2 or errors.shape[1] != len(episode):
        raise ValueError(f"errors must be C x F with F = {len(episode)}, got {errors.shape}")
    losses = errors.mean(axis=1)
    finite = np.isfinite(losses)
    if not finite.any():
        raise DemosiftError(
            "every candidate scoring network's held-out loss is NaN or infinite (its training "
            "diverged); lower --lr or use --scorer-capacity default"
        )
    # a candidate whose fold models diverged (a non-finite loss) is never chosen
    best = int(np.argmin(np.where(finite, losses, np.inf)))
    excess, se = zip(*(paired_excess(e, errors[best], episode) for e in errors))
    chosen = next(c for c in range(len(errors)) if finite[c] and excess[c] <= se[c])
    return {
        "chosen": chosen,
        "best": best,
        "heldout_loss": losses.tolist(),
        "excess": list(excess),
        "excess_se": list(se),
    }


# ------------------------------------------------------------------------------ selection
@dataclass
class CapacitySelection:
    """Which network scores each group, and the held-out losses it was chosen on.

    Attributes
    ----------
    candidates
        The ladder, smallest first.
    group_names
        The groups' labels (as :func:`cross_val_predict` names them).
    choices
        Per group, :func:`choose_capacity`'s result (plus ``frames`` and ``episodes`` compared).
    folds
        The training folds the candidates were compared on.
    seconds
        Wall time of the candidates' training and prediction.
    applied
        False when the policy has no ladder (the default network scores; ``reason`` says why).
    reused
        True when this selection was made before (an earlier round, a saved report) and
        scores again without training any candidate.
    """

    candidates: list[Candidate]
    group_names: list[Any]
    choices: list[dict[str, Any]]
    folds: tuple[int, ...]
    seconds: float
    applied: bool = True
    reason: str = ""
    reused: bool = False

    def chosen(self, group: Any) -> Candidate:
        """The candidate that scores ``group``."""
        return self.candidates[self.choices[self.group_names.index(group)]["chosen"]]

    def reuse(self, group_names: Sequence[Any] | None = None) -> CapacitySelection:
        """The same choice, to score again without selecting (``reused``, no seconds spent).

        ``group_names`` are the groups of the data scored now (a later round may have lost
        one); they are matched to this selection's by their labels as strings (a saved report
        stores strings), and each needs a recorded choice.
        """
        if not self.applied:  # no ladder: the default network again
            return dataclasses.replace(self, reused=True)
        if group_names is None:
            group_names = self.group_names
        by_label = {str(g): c for g, c in zip(self.group_names, self.choices)}
        missing = [g for g in group_names if str(g) not in by_label]
        if missing:
            raise ConfigError(
                f"the scoring-network selection has no choice for group(s) {missing}; it chose "
                f"for {list(by_label)}: select again (scorer_capacity='auto')"
            )
        return dataclasses.replace(
            self,
            group_names=list(group_names),
            choices=[by_label[str(g)] for g in group_names],
            seconds=0.0,
            reused=True,
        )

    @classmethod
    def from_info(cls, info: Mapping[str, Any]) -> CapacitySelection:
        """The selection a report recorded (``report.info["scorer_capacity"]``), to reuse.

        Group labels come back as the strings the report stores (an ``operator`` value).
        """
        if info.get("mode") != "auto":
            raise ConfigError(
                f"the report's scorer_capacity is {info.get('mode')!r}, not a selection to reuse"
            )
        if not info.get("applied", False):
            return cls([], [], [], (), 0.0, applied=False, reason=info.get("reason", ""))
        candidates = [
            Candidate(tuple(c["hidden_sizes"]), int(c["iterations"])) for c in info["ladder"]
        ]
        groups = info["groups"]
        choices = [
            {k: v for k, v in c.items() if k not in ("chosen_name", "hidden_sizes", "iterations")}
            for c in groups.values()
        ]
        return cls(candidates, list(groups), choices, tuple(info["folds"]), float(info["seconds"]))

    def group_models(self, train_kwargs: Mapping[str, Any] | None) -> dict[Any, tuple]:
        """``cross_val_predict(group_models=...)``: each group's chosen network."""
        return {
            g: (self.chosen(g).factory(), self.chosen(g).train_kwargs(train_kwargs))
            for g in self.group_names
        }

    def info(self) -> dict[str, Any]:
        """JSON-able record for a report's ``info["scorer_capacity"]``."""
        if not self.applied:
            return {"mode": "auto", "applied": False, "reason": self.reason, "reused": self.reused}
        return {
            "mode": "auto",
            "applied": True,
            "reused": self.reused,
            "rule": "one standard error (paired over held-out episodes), smallest network first",
            "candidates": [c.name for c in self.candidates],
            "ladder": [c.to_dict() for c in self.candidates],
            "folds": list(self.folds),
            "seconds": self.seconds,
            "groups": {
                str(g): {
                    **c,
                    "chosen_name": self.candidates[c["chosen"]].name,
                    **self.candidates[c["chosen"]].to_dict(),
                }
                for g, c in zip(self.group_names, self.choices)
            },
        }


def select_capacity(
    demos: Any,
    *,
    make_policy: str = "mlp",
    candidates: Sequence[tuple[Sequence[int], int]] | None = None,
    n_selection_folds: int = SCORER_SELECTION_FOLDS,
    n_folds: int = 11,
    seed: int = 0,
    groups: str | None = "operator",
    holdout_test_fold: bool = False,
    train_kwargs: Mapping[str, Any] | None = None,
    **cross_val_kwargs: Any,
) -> CapacitySelection:
    """Train each candidate on a few folds of every group and choose one network per group.

    Parameters
    ----------
    demos
        The dataset to score.
    make_policy
        The scoring policy's name (``"mlp"``, ``"auto"``); the ladder applies to the state MLP
        only (otherwise the selection is not applied and says why).
    candidates
        ``[(hidden_sizes, iterations), ...]`` smallest first (default :data:`SCORER_LADDER`).
    n_selection_folds
        Compare on training folds ``0 .. n_selection_folds - 1`` of each group.
    n_folds, seed, groups, holdout_test_fold
        The scoring run's cross-validation (the same fold assignment and fold-model seeds).
    train_kwargs
        Training settings besides the steps (``lr``, ``batch_size``...), as the scoring uses.
    **cross_val_kwargs
        ``backend``, ``n_jobs``, ``device``, ``progress``... for :func:`cross_val_predict`.
    """
    from demosift.policies import cross_val_predict

    ladder_ = ladder(candidates)
    if not has_ladder(make_policy, demos):
        return CapacitySelection(
            ladder_, [], [], (), 0.0, applied=False,
            reason=f"no ladder for policy {make_policy!r} (the state MLP only): default kept",
        )  # fmt: skip
    steps = dict(train_kwargs or {}).get("iterations")
    if steps is not None:  # the ladder sets the steps: they would be ignored
        raise ConfigError(
            "scorer_capacity='auto' trains each network of its ladder for the ladder's own "
            f"steps, so iterations={steps} would have no effect: drop it, or use "
            "scorer_capacity='default'"
        )
    k = int(n_selection_folds)
    if not 1 <= k <= int(n_folds):
        raise ConfigError(f"n_selection_folds must lie in 1..{n_folds}, got {k}")
    folds = tuple(range(k))
    progress = _SelectionProgress(cross_val_kwargs.pop("progress", None), ladder_)
    start = time.perf_counter()
    runs = [
        cross_val_predict(
            demos,
            c.factory(),
            n_folds=n_folds,
            seed=seed,
            groups=groups,
            holdout_test_fold=holdout_test_fold,
            train_kwargs=c.train_kwargs(train_kwargs),
            folds=folds,
            progress=progress.candidate(i),
            **cross_val_kwargs,
        )  # fmt: skip
        for i, c in enumerate(ladder_)
    ]
    seconds = time.perf_counter() - start
    progress.finish()
    first = runs[0]
    frame_group = first.episode_group[demos.episode_index]
    compared = np.isin(first.frame_fold, folds)
    errors = np.stack([r.cv_error for r in runs])  # C x N, NaN outside the compared folds
    choices = []
    for g in range(len(first.group_names)):
        rows = np.flatnonzero(compared & (frame_group == g))
        episode = demos.episode_index[rows]
        choice = choose_capacity(errors[:, rows], episode)
        choice.update(frames=int(len(rows)), episodes=int(len(np.unique(episode))))
        choices.append(choice)
    return CapacitySelection(ladder_, list(first.group_names), choices, folds, seconds)


class _SelectionProgress:
    """Every candidate's fold-model progress as one :data:`SELECTION_STAGE` that never goes back.

    Candidate ``i`` fills the stretch of the stage its steps weigh (``steps[i] / sum(steps)``),
    as far as the share ``done / total`` its own calls report: nothing is assumed of their
    units. The stage's total comes from the first call: ``cross_val_predict`` counts model
    steps (``jobs x steps[i]``), so it is ``jobs x sum(steps)`` and the counts are model steps.
    The count is kept from going back, and :meth:`finish` ends the stage at its total.
    """

    def __init__(self, progress: Any, candidates: list[Candidate]) -> None:
        self.progress = progress
        self.steps = [int(c.iterations) for c in candidates]
        self.total: int | None = None
        self.done = 0

    def candidate(self, index: int) -> Any:
        """Candidate ``index``'s ``progress(done, total, stage)`` (None without a progress)."""
        if self.progress is None:
            return None
        steps, before = self.steps, sum(self.steps[:index])

        def update(done: int, total: int | None, stage: str = "") -> None:
            if not total:
                return
            if self.total is None:
                self.total = max(1, round(int(total) * sum(steps) / steps[index]))
            share = min(max(float(done) / float(total), 0.0), 1.0)
            count = round(self.total * (before + share * steps[index]) / sum(steps))
            self.done = max(self.done, min(int(count), self.total))
            report(self.progress, self.done, self.total, SELECTION_STAGE)

        return update

    def finish(self) -> None:
        """The stage at its total (whatever the candidates' calls reached)."""
        if self.total is not None and self.done < self.total:
            self.done = self.total
            report(self.progress, self.done, self.total, SELECTION_STAGE)
