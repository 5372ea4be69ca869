"""Cross-validated prediction over episodes: the first step of low-confidence correction.

:func:`cross_val_predict` splits the **episodes** (never frames) of each group into ``K + 1``
folds, holds the last out as a test set, and predicts every frame of each of the K training folds
with a policy trained on the other ``K - 1``. The result holds one held-out control per frame
``u_R`` beside the demonstrated ``u_H``; detectors turn ``||u_R - u_H||^2`` into scores.

Glossary (Chuck et al. 2017, section VI-A and Algorithm 1): ``K`` -> ``n_folds``, the
``(K + 1)``-th fold -> fold id ``n_folds`` (``holdout_test_fold``), ``CONTROLS`` / ``u_R`` ->
``heldout_predictions``, ``||CONTROLS(l) - D(l)||^2`` -> ``cv_error``. The paper trains one policy
per operator with 12 folds of 5 trajectories (K = 11): ``groups="operator"``.

The fold models are independent. They are trained in tasks (the fold models of one group, at
most ``max_ensemble`` per task), each task as one batched ensemble or one model after another
(``training``, see :mod:`demosift.policies.ensemble`), the tasks on a backend: this process,
``n_jobs`` local worker processes, or a Ray cluster (:mod:`demosift.backends`). The same seeds
give the same numbers on every backend.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import torch

from demosift.backends import Backend, DatasetRef, LocalBackend, get_backend
from demosift.data.demonstrations import assign_folds
from demosift.data.frames import take_rows
from demosift.errors import ConfigError, DatasetError
from demosift.policies.base import Policy
from demosift.policies.config import DEFAULT_NUM_THREADS, TrainConfig
from demosift.policies.factory import PolicyFactory, as_factory
from demosift.policies.runtime import (
    as_tensor,
    available_cpus,
    derive_seeds,
    resolve_device,
    torch_threads,
)
from demosift.policies.training import (
    BACKENDS,
    ProgressCallback,
    fit_policies,
    predict_rows,
    squared_error,
)

TrainingChoice = Literal["auto", "ensemble", "sequential"]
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
    n_folds, holdout_test_fold, seed, groups, config, policy_config, training, n_jobs, seconds
        How it was computed (``training``: ``"ensemble"`` or ``"sequential"``; ``seconds``: wall
        time of training and prediction).
    backend
        Where the tasks ran (:meth:`demosift.backends.Backend.describe`).
    extra
        ``tasks`` (how many), ``task_seconds``, ``task_memory_bytes`` (the per-task bound
        declared to the scheduler), ``device``.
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
    training: str
    n_jobs: int
    seconds: float
    backend: dict[str, Any] = field(default_factory=lambda: {"backend": "local"})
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
            "training": self.training,
            "backend": self.backend,
            "n_jobs": self.n_jobs,
            **{k: v for k, v in self.extra.items() if k != "task_seconds"},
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


@dataclass
class _InMemory:
    """The dataset itself, for tasks that run in this process (nothing is copied)."""

    demos: Any

    def load(self) -> Any:
        return self.demos


@dataclass
class FoldTask:
    """One task of cross-validated prediction: some fold models of one group.

    ``jobs`` hold row positions *within* ``rows`` (the group's flat frame rows, the only rows
    the task reads); ``data`` is the dataset (in this process) or a
    :class:`~demosift.backends.DatasetRef` that the worker opens itself.
    """

    group: int
    jobs: list[_FoldJob]
    rows: np.ndarray
    data: Any
    template: Policy
    config: TrainConfig
    training: str
    max_ensemble: int | None
    num_threads: int | None
    device: str


@dataclass
class FoldTaskResult:
    """What a :class:`FoldTask` sends back: numbers only (no models, no frames)."""

    heldout_predictions: list[np.ndarray]
    train_errors: list[float]
    test_errors: list[float]
    heldout_errors: list[float]
    curves: list[np.ndarray]
    seconds: float


def run_fold_task(task: FoldTask) -> FoldTaskResult:
    """Train a task's fold models on its group's frames and predict their held-out frames.

    A pure function of the task: the same payload gives the same numbers on any backend (with
    the same torch thread count, on the same kind of CPU).
    """
    start = time.perf_counter()
    demos = task.data.load()
    obs = demos.observations[task.template.obs_key]
    device = torch.device(resolve_device(task.device))
    with torch_threads(task.num_threads):
        # only the group's rows are read (lazily from an HDF5 file's per-episode datasets)
        x = as_tensor(np.asarray(take_rows(obs, task.rows))).to(device)
        y = as_tensor(np.asarray(demos.actions)[task.rows].astype(np.float32)).to(device)
        policies = [task.template.clone(seed=j.init_seed).to(device) for j in task.jobs]
        curves = fit_policies(
            policies, x, y, [j.train_rows for j in task.jobs], [j.batch_seed for j in task.jobs],
            task.config, backend=task.training, max_ensemble=task.max_ensemble,
        )  # fmt: skip
        out = FoldTaskResult([], [], [], [], list(curves), 0.0)
        batch = task.config.eval_batch_size
        for job, policy in zip(task.jobs, policies):
            pred = predict_rows(policy, x, job.heldout_rows, batch)
            out.heldout_predictions.append(pred.cpu().numpy())
            out.heldout_errors.append(_mean_error(pred, y, job.heldout_rows))
            out.train_errors.append(
                _mean_error(predict_rows(policy, x, job.train_rows, batch), y, job.train_rows)
            )
            out.test_errors.append(
                _mean_error(predict_rows(policy, x, job.test_rows, batch), y, job.test_rows)
                if len(job.test_rows)
                else float("nan")
            )
    out.seconds = time.perf_counter() - start
    return out


def _mean_error(pred: torch.Tensor, y: torch.Tensor, rows: np.ndarray) -> float:
    target = y[torch.as_tensor(rows, device=y.device)]
    return float(squared_error(pred, target).mean())


def _episode_rows(starts: np.ndarray, lengths: np.ndarray, episodes: np.ndarray) -> np.ndarray:
    from demosift.data.demonstrations import concat_ranges

    episodes = np.asarray(episodes, dtype=np.int64)
    return concat_ranges(starts[episodes], starts[episodes] + lengths[episodes])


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


def _local_rows(group_rows: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Positions of ``rows`` inside the sorted ``group_rows`` (no copy when they are 0..n-1)."""
    if len(group_rows) and group_rows[0] == 0 and group_rows[-1] == len(group_rows) - 1:
        return rows  # the group is every frame (groups=None): positions are the rows
    return np.searchsorted(group_rows, rows).astype(np.int64)


def _tasks(
    jobs: list[_FoldJob],
    episode_rows: np.ndarray,
    models_per_task: int,
) -> list[tuple[int, np.ndarray, list[_FoldJob]]]:
    """Split the fold models into tasks: consecutive folds of one group, at most
    ``models_per_task`` each.

    The split depends only on the plan, never on the backend or on ``n_jobs``, so every backend
    trains the same batched ensembles and gets the same numbers.
    """
    tasks = []
    for g in sorted({j.group for j in jobs}):
        group_jobs = [j for j in jobs if j.group == g]
        rows = episode_rows[g]
        for start in range(0, len(group_jobs), models_per_task):
            part = group_jobs[start : start + models_per_task]
            local = [
                _FoldJob(
                    group=j.group,
                    fold=j.fold,
                    train_rows=_local_rows(rows, j.train_rows),
                    heldout_rows=_local_rows(rows, j.heldout_rows),
                    test_rows=_local_rows(rows, j.test_rows),
                    init_seed=j.init_seed,
                    batch_seed=j.batch_seed,
                )
                for j in part
            ]
            tasks.append((g, rows, local))
    return tasks


def _frame_nbytes(demos: Any, key: str) -> int:
    arr = demos.observations[key]
    return int(np.prod(arr.shape[1:], dtype=np.int64)) * np.dtype(arr.dtype).itemsize


def task_memory_bytes(n_rows: int, frame_nbytes: int, n_models: int, policy: Policy) -> int:
    """The memory bound of one fold task, as declared to the scheduler.

    The task holds its group's frames (uint8 images are kept as uint8) and actions, one
    minibatch-sized float copy per model, and per model its weights, gradients and Adam's two
    moments (4 copies of the parameters), plus 256 MiB for the interpreter and torch.
    """
    params = sum(p.numel() for p in policy.parameters())
    return int(n_rows * (frame_nbytes + 64) + n_models * 16 * params + (256 << 20))


def resolve_training(training: str, policy: Policy) -> str:
    """``"auto"`` -> the policy class's faster way (:attr:`Policy.preferred_backend`)."""
    if training == "auto":
        return policy.preferred_backend
    if training not in BACKENDS:
        raise ConfigError(f"training must be 'auto' or one of {BACKENDS}, got {training!r}")
    return training


#: Kept for callers of the old name.
resolve_backend = resolve_training


def _data_for(demos: Any, runner: Backend) -> Any:
    """How tasks get the dataset: itself in this process, else a reference to its file."""
    if isinstance(runner, LocalBackend):
        if runner.in_process:
            return _InMemory(demos)
        try:
            return DatasetRef.of(demos)
        except ConfigError:  # built in memory: joblib pickles it to the workers
            return _InMemory(demos)
    return DatasetRef.of(demos)


def cross_val_predict(
    demos: Any,
    make_policy: str | PolicyFactory = "auto",
    *,
    n_folds: int = 11,
    seed: int = 0,
    train_kwargs: Mapping[str, Any] | TrainConfig | None = None,
    groups: str | Sequence[Any] | None = None,
    holdout_test_fold: bool = True,
    training: TrainingChoice = "auto",
    backend: str | Backend = "local",
    n_jobs: int = 1,
    num_threads: int | None = DEFAULT_NUM_THREADS,
    max_ensemble: int | None = DEFAULT_MAX_ENSEMBLE,
    device: str = "cpu",
    progress: ProgressCallback | None = None,
    folds: Sequence[int] | None = None,
    group_models: Mapping[Any, tuple[str | PolicyFactory, Any]] | None = None,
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
        Fold model ``(group g, fold k)`` gets seeds derived from ``(seed, g, k)`` alone.
    train_kwargs
        :class:`~demosift.policies.TrainConfig` fields (``iterations``, ``batch_size``, ``lr``,
        ...) or a ``TrainConfig``; unset fields keep the documented defaults.
    groups
        ``None``: cross-validate over the whole dataset. A metadata key (``"operator"``: one set
        of folds and models per operator, as in the paper) or one label per episode.
    holdout_test_fold
        True (the paper): ``K + 1`` folds, the last held out as a test set and not predicted
        (NaN). False: ``K`` folds, every frame predicted.
    training
        How the fold models of one task train together: ``"ensemble"`` (one batched model),
        ``"sequential"`` (one after another) or ``"auto"`` (the faster of the two for this
        policy class, as measured by ``benchmarks/bench_crossval.py``).
    backend
        Where the tasks run: ``"local"`` (this machine, ``n_jobs`` processes), ``"ray"`` (a Ray
        cluster: ``RAY_ADDRESS`` or a new local instance) or a
        :class:`~demosift.backends.Backend` (``RayBackend(address="auto")``). A task is the fold
        models of one group (at most ``max_ensemble``); the split never depends on the backend,
        so every backend returns the same numbers. Distributed workers read the dataset from
        its file (see :class:`~demosift.backends.DatasetRef`), only their group's rows.
    n_jobs
        Worker processes of the local backend.
    num_threads
        Torch intra-op threads per task (default 1, measured fastest here:
        :data:`~demosift.policies.config.DEFAULT_NUM_THREADS`). None: torch's setting.
    max_ensemble
        At most this many fold models in one task (and one batched ensemble).
    device
        ``"cpu"``, ``"cuda"`` (``"cuda:1"``...) or ``"auto"`` (cuda when available): where
        each task trains and predicts. Results on a GPU differ from CPU ones in the last bits.
    progress
        Called as ``progress(model_iterations_done, total)`` as tasks finish.
    folds
        Train and predict only these training folds (ids in ``0 .. n_folds - 1``) of every
        group; the other folds' frames stay NaN (unpredicted), and their errors and loss curves
        NaN. The fold assignment and every fold model's seeds are those of the full run, so
        fold ``k`` here is the same model as fold ``k`` of a run over every fold (used to
        compare candidate networks on a few folds: :mod:`demosift.clean.scoring`). None: all.
    group_models
        Per-group networks: ``{group label: (make_policy, train_kwargs)}`` replaces
        ``make_policy`` / ``train_kwargs`` for the fold models of the groups named (the others
        keep them); recorded in ``extra["group_models"]``. Loss curves of groups trained for
        fewer steps than the longest are NaN-padded.

    Returns
    -------
    CrossValPrediction

    References
    ----------
    Chuck et al. 2017, section VI-A and Algorithm 1.
    """
    if backend in BACKENDS or backend == "auto":
        raise ConfigError(
            f"backend={backend!r} now names where tasks run ('local' or 'ray'); pass "
            f"training={backend!r} for how fold models train together"
        )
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
    template.check_dataset(demos)
    used_training = resolve_training(training, template)
    names, episode_group = _groups_of(demos, groups)
    fold, jobs = _plan(demos, names, episode_group, n_folds, int(seed), holdout_test_fold)
    if folds is not None:
        wanted = _fold_subset(folds, n_folds)
        jobs = [j for j in jobs if j.fold in wanted]
    templates, configs = _group_networks(demos, names, template, config, group_models)
    runner = get_backend(backend, n_jobs=n_jobs)
    # a distributed backend's workers resolve the device themselves (the driver may have no GPU)
    used_device = resolve_device(device) if isinstance(runner, LocalBackend) else str(device)
    threads = num_threads
    if threads is None and isinstance(runner, LocalBackend) and not runner.in_process:
        threads = max(1, available_cpus() // n_jobs)

    start = time.perf_counter()
    starts, lengths = demos.episode_starts, demos.episode_lengths
    group_rows = [
        _episode_rows(starts, lengths, np.flatnonzero(episode_group == g))
        for g in range(len(names))
    ]
    per_task = len(jobs) if max_ensemble is None else max(1, int(max_ensemble))
    planned = _tasks(jobs, group_rows, per_task)
    data = _data_for(demos, runner)
    payloads = [
        FoldTask(g, task_jobs, rows, data, templates[g], configs[g],
                 resolve_training(training, templates[g]), max_ensemble, threads, used_device)
        for g, rows, task_jobs in planned
    ]  # fmt: skip
    frame_bytes = _frame_nbytes(demos, template.obs_key)
    memory = max(
        task_memory_bytes(len(rows), frame_bytes, len(task_jobs), templates[g])
        for g, rows, task_jobs in planned
    )
    models_done = np.cumsum([len(t[2]) * configs[t[0]].iterations for t in planned])
    total_work = int(models_done[-1]) if len(models_done) else 0

    def tick(done: int, _total: int) -> None:
        if progress is not None:
            progress(int(models_done[done - 1]), total_work)

    try:
        results = runner.map(run_fold_task, payloads, memory=memory, progress=tick)
    finally:
        if runner is not backend:
            runner.close()

    n_groups = len(names)
    heldout = np.full((demos.n_frames, demos.action_dim), np.nan, dtype=np.float32)
    train_errors = np.full((n_groups, n_folds), np.nan)
    test_errors = np.full((n_groups, n_folds), np.nan)
    heldout_errors = np.full((n_groups, n_folds), np.nan)
    longest = max(c.iterations for c in configs)
    loss_curves = np.full((n_groups, n_folds, longest), np.nan, dtype=np.float32)
    task_seconds = []
    for (g, rows, task_jobs), res in zip(planned, results):
        task_seconds.append(res.seconds)
        for i, job in enumerate(task_jobs):
            k = job.fold
            heldout[rows[job.heldout_rows]] = res.heldout_predictions[i]
            heldout_errors[g, k] = res.heldout_errors[i]
            train_errors[g, k] = res.train_errors[i]
            test_errors[g, k] = res.test_errors[i]
            loss_curves[g, k, : len(res.curves[i])] = res.curves[i]
    seconds = time.perf_counter() - start
    y_np = np.asarray(demos.actions, dtype=np.float32)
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
        training=used_training,
        n_jobs=n_jobs,
        seconds=seconds,
        backend=runner.describe(),
        extra={
            "tasks": len(payloads),
            "task_seconds": task_seconds,
            "task_memory_bytes": memory,
            "device": used_device,
            **({} if folds is None else {"folds_fitted": sorted(wanted)}),
            **({"group_models": _networks_info(names, templates, configs)} if group_models else {}),
        },
    )


def _fold_subset(folds: Sequence[int], n_folds: int) -> set[int]:
    """``folds`` checked: training fold ids in ``0 .. n_folds - 1``, at least one."""
    wanted = {int(k) for k in folds}
    if not wanted or any(k < 0 or k >= n_folds for k in wanted):
        raise ConfigError(
            f"folds must name training folds in 0..{n_folds - 1}, got {sorted(wanted)}"
        )
    return wanted


def _networks_info(
    names: list[Any], templates: list[Policy], configs: list[TrainConfig]
) -> dict[str, Any]:
    """Each group's network and training settings, JSON-able, keyed on the group's label."""
    return {
        str(name): {"policy": templates[g].config, "train": configs[g].to_dict()}
        for g, name in enumerate(names)
    }


def _group_networks(
    demos: Any,
    names: list[Any],
    template: Policy,
    config: TrainConfig,
    group_models: Mapping[Any, tuple[str | PolicyFactory, Any]] | None,
) -> tuple[list[Policy], list[TrainConfig]]:
    """Each group's template policy and training settings (``group_models`` over the defaults)."""
    templates = [template] * len(names)
    configs = [config] * len(names)
    for label, (make, kwargs) in dict(group_models or {}).items():
        if label not in names:
            raise ConfigError(
                f"group_models names group {label!r}, which no episode has; groups: {names}"
            )
        g = names.index(label)
        policy = as_factory(make)(demos)
        if not isinstance(policy, Policy):
            raise ConfigError(
                f"group_models[{label!r}] built {type(policy).__name__}, not a Policy"
            )
        policy.check_dataset(demos)
        templates[g], configs[g] = policy, TrainConfig.from_kwargs(kwargs)
    return templates, configs
