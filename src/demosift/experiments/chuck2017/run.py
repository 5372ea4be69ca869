"""Orchestration of the Chuck et al. experiment: jobs, scoring, training, evaluation.

Work is organised in *jobs*, one per (data seed, operator): simulate (once per data seed),
score the operator with low-confidence cross-validation, build every treated dataset
(:mod:`.treatments`), train every (treatment, training seed) policy of that operator (batched
together when the policy class trains faster as an ensemble), and roll each out. Each job's
result is cached (:class:`~demosift.experiments.cache.JobCache`) keyed by a hash of the
configuration, so an interrupted run resumes where it stopped; jobs run in parallel worker
processes with joblib.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError
from demosift.experiments.cache import JobCache
from demosift.experiments.chuck2017.config import Chuck2017Config
from demosift.experiments.chuck2017.metrics import operator_metrics
from demosift.experiments.chuck2017.results import Chuck2017Results
from demosift.experiments.chuck2017.treatments import (
    TreatmentContext,
    needs_scores,
    simulated_reviewer,
)
from demosift.experiments.chuck2017_auto import (
    auto_metrics,
    needs_every_frame_scores,
    pooled_thresholds,
)
from demosift.experiments.tasks import get_task
from demosift.progress import Progress, report


def run_chuck2017(
    config: Chuck2017Config,
    *,
    cache_dir: str | Path | None = None,
    progress: Progress | None = None,
    backend: Any = "local",
) -> Chuck2017Results:
    """Run the experiment (resuming from ``cache_dir`` when given) and return its results.

    Parameters
    ----------
    config
        What to run.
    cache_dir
        Where per-job results and simulated datasets are cached; ``None`` caches nothing.
    progress
        Called as ``progress(jobs_done, jobs_total, stage)`` (:mod:`demosift.progress`).
    backend
        Where the jobs (treat, train, evaluate one operator) run: ``"local"`` (``config.n_jobs``
        joblib processes), ``"ray"`` or a :class:`~demosift.backends.Backend`. A job is a pure
        function of its arguments, so every backend gives the same results; on Ray each job's
        operator dataset and scores travel with the task (one operator, not the dataset).
    """
    from demosift.backends import opened_backend

    if isinstance(backend, str) and backend == "local":
        return _run(config, cache_dir, progress, None)
    with opened_backend(backend) as runner:  # a backend made from a name is closed at the end
        return _run(config, cache_dir, progress, runner)


def _run(
    config: Chuck2017Config,
    cache_dir: str | Path | None,
    progress: Progress | None,
    runner: Any,
) -> Chuck2017Results:
    """:func:`run_chuck2017`'s work; ``runner`` is an open backend, or None for joblib."""
    from joblib import Parallel, delayed

    start = time.perf_counter()
    cache = JobCache(cache_dir, config.fingerprint(), config.to_dict())
    jobs = [(d, op) for d in config.data_seeds for op in range(config.n_operators)]
    total = len(jobs) + 1
    results = Chuck2017Results(config=config.to_dict())

    outputs: dict[tuple[int, int], dict[str, Any]] = {}
    for job in jobs:
        hit = cache.read_json(_job_name(job))
        if hit is not None:
            outputs[job] = hit
    pending = [job for job in jobs if job not in outputs]
    results.cached_jobs = done = len(outputs)
    report(progress, done, total, f"{done} jobs from cache")

    # One data seed at a time: simulation and scoring run their own worker pools, so they must
    # not run inside the job pool's dispatch (a nested pool there deadlocks loky).
    for d in sorted({job[0] for job in pending}):
        seed_jobs = [job for job in pending if job[0] == d]
        job_args = list(_operator_datasets(config, d, seed_jobs, cache, progress, (done, total)))
        n_jobs = max(1, min(config.n_jobs, len(job_args)))
        if runner is None:
            stream = Parallel(n_jobs=n_jobs, return_as="generator_unordered")(
                delayed(run_job)(config, *args) for args in job_args
            )
        else:
            stream = runner.map(run_job_task, [(config, *args) for args in job_args])
        for out in stream:
            key = (out["data_seed"], out["operator_index"])
            outputs[key] = out
            cache.write_json(_job_name(key), out)
            done += 1
            report(progress, done, total, f"data seed {key[0]}, operator {key[1]} done")
    for job in jobs:
        out = outputs[job]
        results.runs.extend(out["runs"])
        results.operators.append(out["operator"])
        for name, arr in out["curves"].items():
            results.curves[name] = np.asarray(arr, dtype=np.float32)
    results.expert = expert_success(config)
    done += 1
    report(progress, done, total, "expert baseline")
    results.wall_seconds = time.perf_counter() - start
    return results


def _job_name(job: tuple[int, int]) -> str:
    return f"job_d{job[0]}_op{job[1]}.json"


def _operator_datasets(
    config: Chuck2017Config,
    data_seed: int,
    pending: list[tuple[int, int]],
    cache: JobCache,
    progress: Progress | None,
    counts: tuple[int, int],
) -> Iterator[tuple[Any, ...]]:
    """Yield each pending job's arguments, simulating and scoring the data seed once first.

    Low-confidence scores of all operators of a data seed are computed together (one fold set
    and K models per operator, trained concurrently) and thresholded **once over the pooled
    frames**, as the paper applied one threshold to all 29,610 frames: a careless operator gets
    more flagged frames than a careful one.
    """
    report(progress, *counts, f"simulating data seed {data_seed}")
    demos = simulate_dataset(config, data_seed, cache)
    scores = None
    if needs_scores(config.all_treatments):
        report(progress, *counts, f"low-confidence scoring, data seed {data_seed}")
        scores = score_dataset(config, demos, data_seed, cache)
    every = thresholds = None
    if needs_every_frame_scores(config.all_treatments):
        report(progress, *counts, f"scoring every frame, data seed {data_seed}")
        every = score_dataset(config, demos, data_seed, cache, every_frame=True)
        thresholds = pooled_thresholds(every)
    groups = demos.group_indices("operator")
    names = list(groups)
    for seed, op in pending:
        operator = demos.select(groups[names[op]])
        op_report = None if scores is None else operator_report(scores, operator)
        auto = None if every is None else (operator_report(every, operator), thresholds)
        yield seed, op, names[op], operator, op_report, auto


def operator_report(report: Any, operator: Demonstrations) -> Any:
    """The rows of the data seed's report for one operator's frames (joined on frame ids)."""
    sliced = report.for_ids(operator.frame_ids, source=operator.source, demos=operator)
    sliced.summary = {}
    return sliced


def low_confidence_method(
    config: Chuck2017Config, data_seed: int, expert: Any, **changes: Any
) -> Any:
    """The low-confidence correction every job uses (the expert treatment by default)."""
    from demosift.clean.config import ScoringConfig

    scoring = ScoringConfig(
        n_folds=config.n_folds,
        threshold=config.threshold,
        group_by="operator",
        policy=config.policy,
        holdout_test_fold=True,  # the paper's protocol: the (K + 1)-th fold is never treated
        seed=data_seed,
    )
    params: dict[str, Any] = dict(
        train_kwargs=config.train_options(scoring=True),
        treatment="expert",
        expert=expert,
        reviewer=simulated_reviewer(expert, config.reviewer_tolerance),
    )
    params.update(changes)
    return scoring.method(**params)


def score_dataset(
    config: Chuck2017Config,
    demos: Demonstrations,
    data_seed: int,
    cache: JobCache | None = None,
    *,
    every_frame: bool = False,
) -> Any:
    """Low-confidence scores of every operator of one data seed (cached as a scores file).

    The paper's protocol holds a test fold out; ``every_frame`` scores every frame instead
    (the auto treatments' scores, :mod:`demosift.experiments.chuck2017_auto`).
    """
    from demosift.clean.base import IssueReport

    def compute() -> IssueReport:
        expert = get_task(config.task).make_expert()
        method = low_confidence_method(
            config, data_seed, expert, n_jobs=config.n_jobs, holdout_test_fold=not every_frame
        )
        return method.score(demos)

    cache = cache or JobCache(None, "", {})
    name = f"scores{'all' if every_frame else ''}_d{data_seed}.h5"
    return cache.load_or_compute(name, compute, IssueReport.load, lambda r, p: r.save(p))


def _takes_keyword(function: Any, name: str) -> bool:
    """Whether ``function`` accepts the keyword argument ``name``."""
    parameters = inspect.signature(function).parameters.values()
    return any(p.name == name or p.kind is p.VAR_KEYWORD for p in parameters)


def simulate_dataset(
    config: Chuck2017Config, data_seed: int, cache: JobCache | None = None
) -> Demonstrations:
    """The simulated demonstrations of one data seed (cached as HDF5 when ``cache`` is set)."""
    from demosift.data.io import load

    def compute() -> Demonstrations:
        task = get_task(config.task)
        planted = {"p_wrong_goal": config.p_wrong_goal} if config.p_wrong_goal else {}
        if planted and not _takes_keyword(task.simulate, "p_wrong_goal"):
            raise ConfigError(
                f"p_wrong_goal={config.p_wrong_goal}: task {config.task!r}'s simulate takes no "
                "p_wrong_goal keyword; set p_wrong_goal=0 or add the keyword to the task"
            )
        return task.simulate(
            config.n_operators, config.n_episodes, config.image_size, data_seed, config.n_jobs,
            **planted,
        )  # fmt: skip

    cache = cache or JobCache(None, "", {})
    return cache.load_or_compute(
        f"demos_d{data_seed}.h5", compute, lambda p: load(p, lazy=False), lambda d, p: d.save(p)
    )


# ============================================================================ one job
def run_job_task(payload: tuple) -> dict[str, Any]:
    """:func:`run_job` with its arguments as one payload (a backend task)."""
    return run_job(*payload)


def run_job(
    config: Chuck2017Config,
    data_seed: int,
    operator: int,
    op_name: str,
    op: Demonstrations,
    report: Any,
    auto: tuple[Any, dict[str, float]] | None = None,
) -> dict[str, Any]:
    """Treat, train and evaluate one operator of one data seed (in a worker process).

    ``auto``: the operator's every-frame scores and the pooled segment thresholds, for the
    auto treatments.
    """
    import torch

    torch.set_num_threads(1)
    op = op.with_annotations(source_row=np.arange(op.n_frames, dtype=np.int64))
    treated, info, curves = build_treatments(config, op, data_seed, report, auto)
    runs = train_and_evaluate(config, op, treated, data_seed)
    for r in runs:
        r["operator"] = op_name
        r["operator_index"] = operator
    info.update(operator=op_name, operator_index=operator, data_seed=data_seed)
    prefix = f"d{data_seed}_{op_name}"
    return {
        "data_seed": data_seed,
        "operator_index": operator,
        "runs": runs,
        "operator": info,
        "curves": {f"{prefix}_{k}": v.tolist() for k, v in curves.items()},
    }


def build_treatments(
    config: Chuck2017Config,
    op: Demonstrations,
    data_seed: int,
    report: Any = None,
    auto: tuple[Any, dict[str, float]] | None = None,
) -> tuple[dict[str, Demonstrations], dict[str, Any], dict[str, np.ndarray]]:
    """Every treated version of one operator's data, plus detection info and curves.

    ``report`` is the operator's slice of the data seed's low-confidence scores, flagged with
    the threshold computed over all operators (see :func:`_operator_datasets`).
    """
    if report is None and needs_scores(config.all_treatments):
        raise ValueError("LCC treatments need the data seed's low-confidence report")
    expert = get_task(config.task).make_expert()
    ctx = TreatmentContext(config, op, data_seed, report, expert, auto=auto)
    treated = {name: ctx.treated(name) for name in config.all_treatments}
    change = np.asarray(ctx.jitter().report.scores)
    info, curves = operator_metrics(op, change, report, ctx.reports)
    if auto is not None:
        info["auto"] = auto_metrics(ctx)
    return treated, info, curves


def train_and_evaluate(
    config: Chuck2017Config,
    op: Demonstrations,
    treated: dict[str, Demonstrations],
    data_seed: int,
) -> list[dict[str, Any]]:
    """Train one policy per (treatment, training seed) and roll each out on the test states.

    All the operator's models train together through
    :func:`demosift.policies.training.fit_policies` (one batched ensemble when the policy class
    is faster that way): every treated dataset is a subset of the operator's frames with its
    own controls, so the models share one observation tensor.

    A treatment that hands back the very dataset of another (the baseline's, when a do-no-harm
    check refuses a repair) shares that dataset's policy and rollouts: models at different
    positions of one batched ensemble differ in the last bits of their weights (the batched GEMM
    sums in a position-dependent order; 2e-7 measured on FetchPush), and closed-loop rollouts
    amplify that into several points of success, noise a paired difference of an unchanged
    dataset must not carry.
    """
    import torch

    from demosift.policies.config import TrainConfig
    from demosift.policies.factory import build_policy
    from demosift.policies.runtime import derive_seeds
    from demosift.policies.training import fit_policies, predict_rows, squared_error

    cfg = TrainConfig.from_kwargs(config.train_options())
    names = [n for n in config.all_treatments if n in treated]
    distinct: dict[int, str] = {}  # id(dataset) -> the first treatment that returned it
    for name in names:
        distinct.setdefault(id(treated[name]), name)
    trained = list(distinct.values())
    obs_key = "image" if config.policy == "conv" else "state"
    x_op = torch.from_numpy(np.array(op.frames(obs_key)))  # a writable copy
    source_rows, targets, offsets = [], [], [0]
    for name in trained:
        t = treated[name]
        source_rows.append(np.asarray(t.annotations["source_row"], dtype=np.int64))
        targets.append(np.asarray(t.actions, dtype=np.float32))
        offsets.append(offsets[-1] + t.n_frames)
    x = x_op[torch.from_numpy(np.concatenate(source_rows))]
    y = torch.from_numpy(np.concatenate(targets))
    policies, row_sets, batch_seeds, keys = [], [], [], []
    architecture = {} if config.hidden_sizes is None else {"hidden_sizes": config.hidden_sizes}
    for ti, name in enumerate(trained):
        rows = np.arange(offsets[ti], offsets[ti + 1])
        for s in config.train_seeds:
            init_seed, batch_seed = derive_seeds(s, data_seed)
            policies.append(build_policy(config.policy, op, seed=init_seed, **architecture))
            row_sets.append(rows)
            batch_seeds.append(batch_seed)
            keys.append((name, s))
    backend = policies[0].preferred_backend
    t0 = time.perf_counter()
    fit_policies(policies, x, y, row_sets, batch_seeds, cfg, backend=backend)
    train_seconds = (time.perf_counter() - t0) / len(policies)
    # (trained treatment, seed) -> training error, rollouts
    measured: dict[tuple[str, int], tuple[float, Any]] = {}
    for policy, rows, (name, s) in zip(policies, row_sets, keys):
        pred = predict_rows(policy, x, rows, cfg.eval_batch_size)
        err = float(squared_error(pred, y[torch.from_numpy(rows)]).mean())
        measured[(name, s)] = (err, evaluate_policy(config, policy))
    runs = []
    for name, s in ((n, s) for n in names for s in config.train_seeds):
        t = treated[name]
        err, evaluation = measured[(distinct[id(t)], s)]
        original = t.annotations.get("original_actions")
        changed = 0 if original is None else int(np.any(original != t.actions, axis=1).sum())
        runs.append(
            {
                "data_seed": data_seed,
                "treatment": name,
                "train_seed": s,
                "success_rate": float(np.mean(evaluation.successes)),
                "successes": np.asarray(evaluation.successes, dtype=bool).tolist(),
                "lengths": np.asarray(evaluation.lengths).tolist(),
                "training_error": err,
                "n_frames": int(t.n_frames),
                "frames_removed": int(op.n_frames - t.n_frames),
                "frames_changed": changed,
                "train_seconds": train_seconds,
                "eval_seconds": float(evaluation.seconds),
            }
        )
    return runs


def _rollouts(config: Chuck2017Config, policy: Any, obs_mode: str) -> Any:
    """Roll ``policy`` out once per fixed test initial state of the task."""
    from demosift.policies.evaluation import evaluate

    task = get_task(config.task)
    env = task.make_env(config.image_size, obs_mode, config.max_steps)
    try:
        return evaluate(policy, env, task.test_states(config.n_test_states), seed=0)
    finally:
        env.close()


def evaluate_policy(config: Chuck2017Config, policy: Any) -> Any:
    """Roll a policy out on the fixed test initial states."""
    return _rollouts(config, policy, "image" if config.policy == "conv" else "state")


class _ExpertPolicy:
    """The task's scripted expert acting from the state vector (the ceiling of cleaning)."""

    def __init__(self, expert: Any) -> None:
        self.expert = expert

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return self.expert.act(observation["state"])


def expert_success(config: Chuck2017Config) -> dict[str, Any]:
    """The scripted expert's own success on the test states."""
    result = _rollouts(config, _ExpertPolicy(get_task(config.task).make_expert()), "state")
    return {
        "success_rate": float(np.mean(result.successes)),
        "successes": np.asarray(result.successes, dtype=bool).tolist(),
    }
