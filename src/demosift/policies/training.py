"""The training loop: a fixed number of Adam steps on the squared L2 loss.

:func:`train` fits one policy to a dataset. :func:`fit_policies` fits several independent
policies, each on its own rows of shared arrays, either one after another (``"sequential"``) or
as one batched ensemble (``"ensemble"``, :mod:`demosift.policies.ensemble`); both run the same
arithmetic on the same minibatches from the same initial weights, so they give the same models up
to floating-point rounding. Cross-validation (:mod:`demosift.policies.crossval`) is built on it.

Loss (Chuck et al. 2017, section III): ``||u_R - u_H||_2^2`` summed over action dimensions and
averaged over the minibatch. The training error reported is the same quantity averaged over every
training frame after the last step.

Determinism: weights are seeded when a policy is built (or re-initialised), the minibatch order
by ``seed``; on CPU the same seeds and the same number of torch threads give bit-identical
weights. A different thread count changes the order of floating-point sums and so the last
bits, which training can amplify (the default is one thread).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import torch

from demosift.errors import ConfigError, DatasetError
from demosift.policies.base import Policy
from demosift.policies.config import DEFAULT_NUM_THREADS, TrainConfig
from demosift.policies.runtime import as_tensor, gather_rows, torch_threads

Backend = Literal["ensemble", "sequential"]
BACKENDS = ("ensemble", "sequential")
ProgressCallback = Callable[[int, int], None]


@dataclass
class TrainResult:
    """What :func:`train` measured.

    Attributes
    ----------
    loss_curve
        ``(iterations,)`` minibatch loss before each step's update.
    training_error
        Mean squared L2 error ``||u_R - u_H||^2`` over the training frames after training.
    config
        The :class:`TrainConfig` used.
    seed
        The minibatch-order seed.
    n_frames
        Training frames.
    seconds
        Wall time of the optimisation steps (not of the final evaluation).
    """

    loss_curve: np.ndarray
    training_error: float
    config: TrainConfig
    seed: int
    n_frames: int
    seconds: float
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def frames_per_second(self) -> float:
        """Training throughput: frames through forward and backward passes per second."""
        frames = self.config.iterations * min(self.config.batch_size, self.n_frames)
        return frames / self.seconds if self.seconds > 0 else float("inf")

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (the loss curve as a list)."""
        return {
            "training_error": self.training_error,
            "final_loss": float(self.loss_curve[-1]) if len(self.loss_curve) else None,
            "seed": self.seed,
            "n_frames": self.n_frames,
            "seconds": self.seconds,
            "frames_per_second": self.frames_per_second,
            **self.config.to_dict(),
            **self.extra,
        }


def batch_schedule(n_rows: int, iterations: int, batch_size: int, seed: int) -> np.ndarray:
    """Minibatch row positions ``(iterations, b)`` with ``b = min(batch_size, n_rows)``.

    Passes over the rows in a fresh random order each time (sampling without replacement within a
    pass), so every training frame is seen equally often.
    """
    if n_rows < 1:
        raise ValueError("cannot train on zero frames")
    b = min(batch_size, n_rows)
    rng = np.random.default_rng(seed)
    needed = iterations * b
    passes = -(-needed // n_rows)
    order = np.concatenate([rng.permutation(n_rows) for _ in range(passes)])[:needed]
    return order.reshape(iterations, b)


def squared_error(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Per-frame ``||pred - target||^2`` over the last dimension."""
    return (pred - target).square().sum(dim=-1)


def _report_every(iterations: int) -> int:
    return max(1, iterations // 100)


def augmentation_generator(batch_seed: int) -> torch.Generator:
    """The random stream of a model's augmentation (derived from its minibatch seed)."""
    return torch.Generator().manual_seed(
        int(np.random.SeedSequence([int(batch_seed), 1]).generate_state(1)[0])
    )


def _fit_one(
    policy: Policy,
    x: torch.Tensor,
    y: torch.Tensor,
    schedule: torch.Tensor,
    config: TrainConfig,
    tick: Callable[[int], None],
    generator: torch.Generator | None = None,
) -> np.ndarray:
    optimizer = torch.optim.Adam(
        policy.parameters(), lr=config.lr, weight_decay=config.weight_decay, fused=True
    )
    iterations = len(schedule)
    curve = torch.empty(iterations, device=x.device)
    every = _report_every(iterations)
    policy.train()
    for i in range(iterations):
        rows = schedule[i]
        obs = gather_rows(x, rows)
        if config.random_shift and generator is not None:
            obs = policy.augment(obs, config.random_shift, generator)
        loss = squared_error(policy(obs), gather_rows(y, rows)).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        curve[i] = loss.detach()
        if (i + 1) % every == 0 or i + 1 == iterations:
            tick(i + 1)
    return curve.cpu().numpy()


def fit_policies(
    policies: Sequence[Policy],
    x: torch.Tensor,
    y: torch.Tensor,
    row_sets: Sequence[np.ndarray],
    batch_seeds: Sequence[int],
    config: TrainConfig,
    *,
    backend: Backend = "ensemble",
    max_ensemble: int | None = None,
    progress: ProgressCallback | None = None,
) -> list[np.ndarray]:
    """Train several independent policies in place, policy ``k`` on rows ``row_sets[k]``.

    Parameters
    ----------
    policies
        Initialised policies (for ``"ensemble"``: the same class and architecture).
    x, y
        Shared observation frames and target controls (N rows each).
    row_sets
        Training rows of each policy (flat row indices into ``x``/``y``).
    batch_seeds
        Minibatch-order seed of each policy.
    config
        Iterations, batch size, learning rate.
    backend
        ``"ensemble"``: one batched model (``torch.func`` stacking + ``vmap``) per chunk of
        ``max_ensemble`` policies; ``"sequential"``: one after another.
    progress
        Called as ``progress(model_iterations_done, total)``.

    Returns
    -------
    list of numpy.ndarray
        Each policy's loss curve ``(iterations,)``.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if not (len(policies) == len(row_sets) == len(batch_seeds)):
        raise ValueError("policies, row_sets and batch_seeds must have the same length")
    total = len(policies) * config.iterations
    done_before = 0

    def ticker(n_models: int) -> Callable[[int], None]:
        def tick(i: int) -> None:
            if progress is not None:
                progress(done_before + n_models * i, total)

        return tick

    schedules = []
    generators = [augmentation_generator(s) for s in batch_seeds]
    for policy, rows, seed in zip(policies, row_sets, batch_seeds):
        rows = np.asarray(rows, dtype=np.int64)
        order = batch_schedule(len(rows), config.iterations, config.batch_size, int(seed))
        schedules.append(torch.from_numpy(rows[order]).to(x.device))
        if type(policy).fit_normalization is not Policy.fit_normalization:
            policy.fit_normalization(x[torch.from_numpy(rows).to(x.device)])
    curves: list[np.ndarray] = []
    if backend == "sequential":
        for policy, schedule, gen in zip(policies, schedules, generators):
            curves.append(_fit_one(policy, x, y, schedule, config, ticker(1), gen))
            done_before += config.iterations
        return curves

    from demosift.policies.ensemble import fit_ensemble

    chunk = len(policies) if max_ensemble is None else max(1, int(max_ensemble))
    for start in range(0, len(policies), chunk):
        part = list(policies[start : start + chunk])
        group_schedules = schedules[start : start + chunk]
        group_gens = generators[start : start + chunk]
        sizes = {s.shape[1] for s in group_schedules}
        if len(sizes) > 1:  # a training set smaller than batch_size: batch sizes differ
            for policy, schedule, gen in zip(part, group_schedules, group_gens):
                curves.append(_fit_one(policy, x, y, schedule, config, ticker(1), gen))
                done_before += config.iterations
            continue
        curves.extend(
            fit_ensemble(part, x, y, group_schedules, config, ticker(len(part)), group_gens)
        )
        done_before += len(part) * config.iterations
    return curves


def training_frames(policy: Policy, demos: Any) -> tuple[torch.Tensor, torch.Tensor]:
    """The policy's observation frames and the dataset's actions, as tensors."""
    x = as_tensor(policy.observations_of(demos))
    y = as_tensor(np.asarray(demos.actions, dtype=np.float32))
    return x, y


#: A prediction batch's float32 input stays under this many bytes: 1,024 frames of 96 x 96 x 3
#: images are 113 MB as float32, the largest allocation of scoring an image dataset.
EVAL_BATCH_BYTES = 32 << 20


def eval_batch_rows(batch_size: int, frame_shape: Sequence[int]) -> int:
    """Rows per prediction batch: ``batch_size``, fewer where frames are large (images).

    At most :data:`EVAL_BATCH_BYTES` of float32 input per batch, at least one frame.
    """
    per_frame = 4 * int(np.prod(frame_shape, dtype=np.int64))
    return max(1, min(int(batch_size), EVAL_BATCH_BYTES // max(per_frame, 1)))


@torch.no_grad()
def predict_rows(
    policy: Policy, x: torch.Tensor, rows: np.ndarray, batch_size: int = 1024
) -> torch.Tensor:
    """The policy's controls for rows of ``x`` (eval mode, no gradients), as a tensor.

    ``batch_size`` rows per forward pass at most. Large frames (images) go in fewer rows
    (:func:`eval_batch_rows`), split into equal batches: no small last batch, which CPU kernels
    may compute along another path (bits differ from a large batch's). The policy's train/eval
    mode is restored afterwards. ``x``, the policy and the result share one device.
    """
    n = len(rows)
    capped = eval_batch_rows(batch_size, x.shape[1:])
    if capped < batch_size:  # equal batches of at most `capped` rows
        k = -(-n // capped)
        bounds = (np.arange(k + 1) * n) // max(k, 1)
    else:
        bounds = np.r_[np.arange(0, n, batch_size), n]
    was_training = policy.training
    policy.eval()
    try:
        idx = torch.as_tensor(np.asarray(rows, dtype=np.int64), device=x.device)
        parts = [
            policy(gather_rows(x, idx[int(lo) : int(hi)]))
            for lo, hi in zip(bounds[:-1], bounds[1:])
            if hi > lo
        ]
    finally:
        policy.train(was_training)
    if not parts:
        return torch.zeros((0, policy.action_dim), device=x.device)
    return torch.cat(parts)


def train(
    policy: Policy,
    demos: Any,
    *,
    iterations: int | None = None,
    batch_size: int | None = None,
    lr: float | None = None,
    seed: int = 0,
    config: TrainConfig | None = None,
    rows: np.ndarray | None = None,
    num_threads: int | None = DEFAULT_NUM_THREADS,
    progress: ProgressCallback | None = None,
) -> TrainResult:
    """Fit ``policy`` (in place) to a dataset's frames by behaviour cloning.

    Parameters
    ----------
    policy
        An initialised :class:`Policy`; its current weights are the starting point. Input
        statistics (``MLPPolicy``) are refitted on the training frames.
    demos
        A :class:`~demosift.data.Demonstrations` with the policy's observation key.
    iterations, batch_size, lr
        Override the :class:`TrainConfig` defaults (500 steps, 64 frames, 3e-3).
    seed
        Seeds the minibatch order (weights are seeded when the policy is built).
    config
        A full :class:`TrainConfig`; the keyword overrides apply on top.
    rows
        Train on these flat frame rows only (default: every frame).
    num_threads
        Torch intra-op threads while training (default 1, measured fastest for these models on
        this machine; None leaves torch's setting).
    progress
        Called as ``progress(iterations_done, iterations)``.

    Returns
    -------
    TrainResult
        Loss curve, final training error, throughput.

    References
    ----------
    Chuck et al. 2017, section III (loss) and table I (training error at fixed iterations).
    """
    cfg = (config or TrainConfig()).replace(iterations=iterations, batch_size=batch_size, lr=lr)
    x, y = training_frames(policy, demos)
    train_rows = np.arange(len(y)) if rows is None else np.asarray(rows, dtype=np.int64)
    if train_rows.size == 0:
        raise DatasetError("no training frames selected", path=demos.source)
    with torch_threads(num_threads):
        start = time.perf_counter()
        (curve,) = fit_policies(
            [policy], x, y, [train_rows], [seed], cfg, backend="sequential", progress=progress
        )
        seconds = time.perf_counter() - start
        pred = predict_rows(policy, x, train_rows, cfg.eval_batch_size)
        error = float(squared_error(pred, y[torch.from_numpy(train_rows).to(y.device)]).mean())
    return TrainResult(
        loss_curve=curve,
        training_error=error,
        config=cfg,
        seed=int(seed),
        n_frames=int(train_rows.size),
        seconds=seconds,
    )
