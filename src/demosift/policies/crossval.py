"""Cross-validated prediction over episodes: the first step of low-confidence correction.

:func:`cross_val_predict` splits the **episodes** (never frames) of each group into ``K + 1``
folds, holds the last out as a test set, and predicts every frame of each of the K training folds
with a policy trained on the other ``K - 1``. The result holds one held-out control per frame
``u_R`` beside the demonstrated ``u_H``; detectors turn ``||u_R - u_H||^2`` into scores.

Glossary (Chuck et al. 2017, section VI-A and Algorithm 1): ``K`` -> ``n_folds``, the
``(K + 1)``-th fold -> fold id ``n_folds`` (``holdout_test_fold``), ``CONTROLS`` / ``u_R`` ->
``heldout_predictions``, ``||CONTROLS(l) - D(l)||^2`` -> ``cv_error``. The paper trains one policy
per operator with 12 folds of 5 trajectories (K = 11): ``groups="operator"``.

The fold models are independent and are trained concurrently: as one batched ensemble, in
``n_jobs`` worker processes, or both (see :mod:`demosift.policies.ensemble`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import torch

from demosift.data.demonstrations import assign_folds
from demosift.errors import ConfigError, DatasetError
from demosift.policies.base import Policy
from demosift.policies.config import DEFAULT_NUM_THREADS, TrainConfig
from demosift.policies.factory import PolicyFactory, as_factory
from demosift.policies.runtime import as_tensor, available_cpus, derive_seeds, torch_threads
from demosift.policies.training import (
    BACKENDS,
    ProgressCallback,
    fit_policies,
    predict_rows,
    squared_error,
)

BackendChoice = Literal["auto", "ensemble", "sequential"]
#: Fold models trained in one batched ensemble at most (bounds memory; speed saturates earlier).
DEFAULT_MAX_ENSEMBLE = 32


@dataclass
class CrossValPrediction:
    """Held-out predictions for every frame and what was trained to get them.

    Attributes
    ----------
    heldout_predictions
        ``N x d`` float32: each frame's control from the fold model that did not see its episode
        (``u_R``); NaN on the test fold when ``holdout_test_fold``.
    cv_error
        ``N`` float64: ``||u_R - u_H||^2``, the raw cross-validation error (NaN on the test fold).
    fold
        ``E`` int64 fold id of each episode: ``0 .. n_folds - 1`` training folds, ``n_folds`` the
        held-out test fold.
    frame_fold
        ``N`` int64: the fold id of each frame's episode.
    group_names
        The groups' labels (``["op0", ...]``; ``[None]`` without groups), in first-seen order.
    episode_group
        ``E`` int64 position of each episode's group in ``group_names``.
    train_errors
        ``G x K``: each fold model's mean squared error on its own training frames.
    test_errors
        ``G x K``: each fold model's mean squared error on its group's test fold (NaN without one).
    heldout_errors
        ``G x K``: mean ``cv_error`` over each fold's held-out frames.
    loss_curves
        ``G x K x iterations`` minibatch losses.
    n_folds, holdout_test_fold, seed, groups, config, policy_config, backend, n_jobs, seconds
        How it was computed (``seconds``: wall time of training and prediction).
    """

    heldout_predictions: np.ndarray
    cv_error: np.ndarray
    fold: np.ndarray
    frame_fold: np.ndarray
    group_names: list[Any]
    episode_group: np.ndarray
    train_errors: np.ndarray
    test_errors: np.ndarray
    heldout_errors: np.ndarray
    loss_curves: np.ndarray
    n_folds: int
    holdout_test_fold: bool
    seed: int
    groups: str | None
    config: TrainConfig
    policy_config: dict[str, Any]
    backend: str
    n_jobs: int
    seconds: float
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def test_fold(self) -> int | None:
        """The test fold's id (``n_folds``), or None when every fold was predicted."""
        return self.n_folds if self.holdout_test_fold else None

    @property
    def is_test(self) -> np.ndarray:
        """``N`` bool: frames of the held-out test fold (no held-out prediction)."""
        if not self.holdout_test_fold:
            return np.zeros(len(self.frame_fold), dtype=bool)
        return self.frame_fold == self.n_folds

    def info(self) -> dict[str, Any]:
        """JSON-able parameters and per-fold figures, for an :class:`IssueReport`'s ``info``."""
        return {
            "n_folds": self.n_folds,
            "holdout_test_fold": self.holdout_test_fold,
            "seed": self.seed,
            "groups": self.groups,
            "group_names": [None if g is None else str(g) for g in self.group_names],
            "episode_fold": self.fold.tolist(),
            "train": self.config.to_dict(),
            "policy": self.policy_config,
            "backend": self.backend,
            "n_jobs": self.n_jobs,
            "train_errors": self.train_errors.tolist(),
            "test_errors": np.where(np.isnan(self.test_errors), None, self.test_errors).tolist(),
            "heldout_errors": self.heldout_errors.tolist(),
            "seconds": self.seconds,
        }


@dataclass
class _FoldJob:
    group: int
    fold: int
    train_rows: np.ndarray
    heldout_rows: np.ndarray
    test_rows: np.ndarray
    init_seed: int
    batch_seed: int


def _episode_rows(starts: np.ndarray, lengths: np.ndarray, episodes: np.ndarray) -> np.ndarray:
    if len(episodes) == 0:
        return np.zeros(0, dtype=np.int64)
    return np.concatenate([np.arange(starts[e], starts[e] + lengths[e]) for e in episodes])


def _groups_of(demos: Any, groups: str | Sequence[Any] | None) -> tuple[list[Any], np.ndarray]:
    if groups is None:
        return [None], np.zeros(demos.n_episodes, dtype=np.int64)
    if isinstance(groups, str):
        if not any(groups in m for m in demos.episode_meta):
            raise ConfigError(
                f"no episode has metadata {groups!r} to group by; pass groups=None to "
                f"cross-validate over the whole dataset"
            )
        labels = [m.get(groups) for m in demos.episode_meta]
    else:
        labels = list(groups)
        if len(labels) != demos.n_episodes:
            raise ConfigError(
                f"groups has {len(labels)} labels for {demos.n_episodes} episodes; give one "
                "label per episode or a metadata key such as 'operator'"
            )
    names: list[Any] = []
    index: dict[Any, int] = {}
    episode_group = np.empty(demos.n_episodes, dtype=np.int64)
    for i, label in enumerate(labels):
        if label not in index:
            index[label] = len(names)
            names.append(label)
        episode_group[i] = index[label]
    return names, episode_group


def _plan(
    demos: Any,
    names: list[Any],
    episode_group: np.ndarray,
    n_folds: int,
    seed: int,
    holdout_test_fold: bool,
) -> tuple[np.ndarray, list[_FoldJob]]:
    total_folds = n_folds + 1 if holdout_test_fold else n_folds
    starts, lengths = demos.episode_starts, demos.episode_lengths
    fold = np.empty(demos.n_episodes, dtype=np.int64)
    jobs = []
    for g, name in enumerate(names):
        members = np.flatnonzero(episode_group == g)
        if len(members) < total_folds:
            where = "the dataset" if name is None else f"group {name!r}"
            raise DatasetError(
                f"{where} has {len(members)} episodes, too few for {total_folds} folds "
                f"(n_folds={n_folds}{' + 1 test fold' if holdout_test_fold else ''}); "
                "lower n_folds or group by something coarser",
                path=demos.source,
            )
        rng = np.random.default_rng(seed if len(names) == 1 else [seed, g])
        fold[members] = assign_folds(len(members), total_folds, rng)
        test_eps = members[fold[members] == n_folds] if holdout_test_fold else members[:0]
        test_rows = _episode_rows(starts, lengths, test_eps)
        for k in range(n_folds):
            heldout_eps = members[fold[members] == k]
            train_eps = members[(fold[members] != k) & (fold[members] < n_folds)]
            init_seed, batch_seed = derive_seeds(seed, g, k)
            jobs.append(
                _FoldJob(
                    group=g,
                    fold=k,
                    train_rows=_episode_rows(starts, lengths, train_eps),
                    heldout_rows=_episode_rows(starts, lengths, heldout_eps),
                    test_rows=test_rows,
                    init_seed=init_seed,
                    batch_seed=batch_seed,
                )
            )
    return fold, jobs


def _train_chunk(
    policies: list[Policy],
    x: Any,
    y: Any,
    row_sets: list[np.ndarray],
    batch_seeds: list[int],
    config: TrainConfig,
    backend: str,
    max_ensemble: int | None,
    n_threads: int | None,
) -> tuple[list[dict[str, torch.Tensor]], list[np.ndarray]]:
    """Train some fold models (runs in a joblib worker when ``n_jobs > 1``)."""
    with torch_threads(n_threads):
        xt = x if isinstance(x, torch.Tensor) else as_tensor(x)
        yt = y if isinstance(y, torch.Tensor) else as_tensor(y)
        curves = fit_policies(
            policies, xt, yt, row_sets, batch_seeds, config, backend=backend,
            max_ensemble=max_ensemble,
        )  # fmt: skip
    return [p.state_dict() for p in policies], curves


def resolve_backend(backend: str, policy: Policy) -> str:
    """``"auto"`` -> the policy class's faster backend (:attr:`Policy.preferred_backend`)."""
    if backend == "auto":
        return policy.preferred_backend
    if backend not in BACKENDS:
        raise ConfigError(f"backend must be 'auto' or one of {BACKENDS}, got {backend!r}")
    return backend


def cross_val_predict(
    demos: Any,
    make_policy: str | PolicyFactory = "auto",
    *,
    n_folds: int = 11,
    seed: int = 0,
    train_kwargs: Mapping[str, Any] | TrainConfig | None = None,
    groups: str | Sequence[Any] | None = None,
    holdout_test_fold: bool = True,
    backend: BackendChoice = "auto",
    n_jobs: int = 1,
    num_threads: int | None = DEFAULT_NUM_THREADS,
    max_ensemble: int | None = DEFAULT_MAX_ENSEMBLE,
    progress: ProgressCallback | None = None,
) -> CrossValPrediction:
    """Predict every training-fold frame with a policy that never saw its episode.

    Parameters
    ----------
    demos
        A :class:`~demosift.data.Demonstrations`.
    make_policy
        ``"mlp"``, ``"conv"``, ``"auto"`` (``conv`` when the dataset has images) or a callable
        ``demos -> Policy``, called once with the whole dataset; every fold model is a clone of
        that policy with its weights re-initialised from its own seed.
    n_folds
        ``K``, the number of training folds (default 11, the paper's 12 folds minus the test fold).
    seed
        Seeds the fold assignment, each fold model's initial weights and its minibatch order.
        Fold model ``(group g, fold k)`` gets seeds derived from ``(seed, g, k)`` alone, so its
        result does not depend on the backend or on which other models train beside it.
    train_kwargs
        :class:`~demosift.policies.TrainConfig` fields (``iterations``, ``batch_size``, ``lr``,
        ...) or a ``TrainConfig``; unset fields keep the documented defaults.
    groups
        ``None``: cross-validate over the whole dataset. A metadata key (``"operator"``: one set
        of folds and models per operator, as in the paper) or one label per episode.
    holdout_test_fold
        True (the paper): ``K + 1`` folds, the last held out as a test set and not predicted
        (NaN). False: ``K`` folds, every frame predicted.
    backend
        How the fold models train together: ``"ensemble"`` (one batched model), ``"sequential"``
        (one after another) or ``"auto"`` (the faster of the two for this policy class, as
        measured by ``benchmarks/bench_crossval.py``).
    n_jobs
        Worker processes (joblib, loky); each trains a share of the fold models.
    num_threads
        Torch intra-op threads per process while training and predicting (default 1, measured
        fastest here: :data:`~demosift.policies.config.DEFAULT_NUM_THREADS`). None: leave
        torch's setting in-process, and give each worker ``available CPUs // n_jobs``.
    max_ensemble
        At most this many models in one batched ensemble (memory bound).
    progress
        Called as ``progress(model_iterations_done, total)`` during training.

    Returns
    -------
    CrossValPrediction

    References
    ----------
    Chuck et al. 2017, section VI-A and Algorithm 1.
    """
    if int(n_folds) < 2:
        raise ConfigError(f"n_folds must be at least 2 (train on K - 1 folds), got {n_folds}")
    if int(n_jobs) < 1:
        raise ConfigError(f"n_jobs must be at least 1, got {n_jobs}")
    n_folds, n_jobs = int(n_folds), int(n_jobs)
    config = TrainConfig.from_kwargs(train_kwargs)
    factory: Callable[[Any], Policy] = as_factory(make_policy)
    template = factory(demos)
    if not isinstance(template, Policy):
        raise ConfigError(f"make_policy returned {type(template).__name__}, not a Policy")
    used_backend = resolve_backend(backend, template)
    names, episode_group = _groups_of(demos, groups)
    fold, jobs = _plan(demos, names, episode_group, n_folds, int(seed), holdout_test_fold)

    start = time.perf_counter()
    x_np = template.observations_of(demos)
    y_np = np.asarray(demos.actions, dtype=np.float32)
    policies = [template.clone(seed=job.init_seed) for job in jobs]
    row_sets = [job.train_rows for job in jobs]
    batch_seeds = [job.batch_seed for job in jobs]
    if n_jobs == 1:
        x, y = as_tensor(x_np), as_tensor(y_np)
        with torch_threads(num_threads):
            curves = fit_policies(
                policies, x, y, row_sets, batch_seeds, config, backend=used_backend,
                max_ensemble=max_ensemble, progress=progress,
            )  # fmt: skip
    else:
        from joblib import Parallel, delayed

        threads = num_threads if num_threads is not None else max(1, available_cpus() // n_jobs)
        chunks = [c for c in np.array_split(np.arange(len(jobs)), n_jobs) if len(c)]
        tasks = (
            delayed(_train_chunk)(
                [policies[i] for i in c],
                x_np,
                y_np,
                [row_sets[i] for i in c],
                [batch_seeds[i] for i in c],
                config,
                used_backend,
                max_ensemble,
                threads,
            )  # fmt: skip
            for c in chunks
        )
        results = Parallel(n_jobs=n_jobs, backend="loky", return_as="generator")(tasks)
        curves = [np.zeros(0)] * len(jobs)
        done = 0
        for c, (states, chunk_curves) in zip(chunks, results):
            for i, state, curve in zip(c, states, chunk_curves):
                policies[i].load_state_dict(state)
                curves[i] = curve
            done += len(c) * config.iterations
            if progress is not None:
                progress(done, len(jobs) * config.iterations)
        x, y = as_tensor(x_np), as_tensor(y_np)

    n_groups = len(names)
    heldout = np.full((demos.n_frames, demos.action_dim), np.nan, dtype=np.float32)
    train_errors = np.full((n_groups, n_folds), np.nan)
    test_errors = np.full((n_groups, n_folds), np.nan)
    heldout_errors = np.full((n_groups, n_folds), np.nan)
    loss_curves = np.zeros((n_groups, n_folds, config.iterations), dtype=np.float32)
    with torch_threads(num_threads):
        for job, policy, curve in zip(jobs, policies, curves):
            g, k = job.group, job.fold
            loss_curves[g, k] = curve
            pred = predict_rows(policy, x, job.heldout_rows, config.eval_batch_size)
            heldout[job.heldout_rows] = pred.numpy()
            heldout_errors[g, k] = float(squared_error(pred, y[job.heldout_rows]).mean())
            pred = predict_rows(policy, x, job.train_rows, config.eval_batch_size)
            train_errors[g, k] = float(squared_error(pred, y[job.train_rows]).mean())
            if len(job.test_rows):
                pred = predict_rows(policy, x, job.test_rows, config.eval_batch_size)
                test_errors[g, k] = float(squared_error(pred, y[job.test_rows]).mean())
    seconds = time.perf_counter() - start
    cv_error = np.sum((heldout.astype(np.float64) - y_np) ** 2, axis=1)
    return CrossValPrediction(
        heldout_predictions=heldout,
        cv_error=cv_error,
        fold=fold,
        frame_fold=fold[demos.episode_index],
        group_names=names,
        episode_group=episode_group,
        train_errors=train_errors,
        test_errors=test_errors,
        heldout_errors=heldout_errors,
        loss_curves=loss_curves,
        n_folds=n_folds,
        holdout_test_fold=bool(holdout_test_fold),
        seed=int(seed),
        groups=groups if isinstance(groups, str) or groups is None else "labels",
        config=config,
        policy_config=template.config,
        backend=used_backend,
        n_jobs=n_jobs,
        seconds=seconds,
    )
