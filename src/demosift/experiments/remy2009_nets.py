"""The paper's learner: three independent one-hidden-layer networks, one per Cartesian axis.

Remy et al., sec. III-D and IV-C-2 (figure 11): each network reads the end effector's (x, y, z)
and the camera's (X, Y, W) and outputs "the proper differential value for the next movement" of
its own axis; the networks are trained apart "in order to avoid the potential coupling of motion
in the X, Y and Z axis". Back-propagation with learning rate 0.10 and an error limit (tolerance)
of 0.01, 0.02, 0.05 or 0.1; "the best networks in terms of error" are kept.

What each term means here
-------------------------
- **Tolerance (error limit)**: as in classic back-propagation tools, a training sample whose
  output error is within the tolerance produces no weight change (its error counts as zero); one
  network is trained per (axis, tolerance).
- **Learn rate** (Table II): the percentage of training samples whose output is within the
  tolerance after training. **Error**: the mean squared error over the training samples, in the
  action's units (cm per 100 ms step; the actions are already normalised to [-1, 1]).
- **Learning rate 0.10**: plain stochastic gradient descent on ``0.5 e^2`` per sample, summed over
  a mini-batch of ``batch_size`` samples (so each sample moves the weights as in online
  back-propagation with rate 0.10), for ``epochs`` passes in a seeded random order.
- **Best network**: for each axis, the tolerance whose network has the lowest training MSE is the
  one the controller uses.
- **Inputs** are standardised with the training set's mean and standard deviation (stored with the
  weights); hidden units are sigmoids (the classic three-layer network), the output is linear.
- **Grasp**: the paper's networks output only the x, y, z increments, so the rule that closes
  the gripper is ours, read from the same training set (``grasp_rule``): ``"box"`` closes when
  the camera reading looks like the demonstrations' own grasp frames (``W`` at least their
  smallest, the marker as close as at any demonstrated grasp, and ``X``, ``Y`` within three
  standard deviations of their mean); ``"still"`` closes when ``W`` is that close and the arm has
  come to rest (its next move, after the workspace limits, no faster than the fastest step a
  demonstrator took just before closing); ``"either"`` closes on either.

All 12 networks (3 axes x 4 tolerances) train together, as one batch of arrays with the
back-propagation written out; they share no weights and no gradients.

This module lives in ``experiments/``, not ``policies/``: it drives the ReachGrasp simulator
(:func:`rollout`, the grasp rule's workspace limits), and the policies layer knows no simulator.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError, DatasetError

AXES = ("x", "y", "z")
GRASP_RULES = ("still", "box", "either")
PAPER_TOLERANCES = (0.01, 0.02, 0.05, 0.1)


@dataclass
class AxisNetsConfig:
    """Settings of :class:`AxisNets` (the paper's values where it gives them)."""

    n_hidden: int = 10
    learning_rate: float = 0.10
    tolerances: tuple[float, ...] = PAPER_TOLERANCES
    epochs: int = 200
    batch_size: int = 8
    seed: int = 0
    obs_key: str = "state"
    grasp_rule: str = "still"

    def __post_init__(self) -> None:
        self.tolerances = tuple(float(t) for t in self.tolerances)
        if self.n_hidden < 1 or self.epochs < 1 or self.batch_size < 1:
            raise ConfigError("n_hidden, epochs and batch_size must be >= 1")
        if not self.tolerances or min(self.tolerances) < 0:
            raise ConfigError(f"tolerances must be non-negative, got {self.tolerances}")
        if not self.learning_rate > 0:
            raise ConfigError(f"learning_rate must be > 0, got {self.learning_rate}")
        if self.grasp_rule not in GRASP_RULES:
            raise ConfigError(f"grasp_rule must be one of {GRASP_RULES}, got {self.grasp_rule!r}")


@dataclass
class AxisNetsFit:
    """Training figures (the paper's Table II) of one :meth:`AxisNets.fit`.

    ``learn_rate[t][a]`` is the percentage of training samples within tolerance ``t`` for axis
    ``a`` (x, y, z); ``mse[t][a]`` the training mean squared error; ``chosen[a]`` the tolerance
    whose network the controller uses; ``loss_curve[t][a]`` the MSE after each epoch.
    """

    tolerances: list[float]
    learn_rate: list[list[float]]
    mse: list[list[float]]
    chosen: list[float]
    n_samples: int
    loss_curve: list[list[list[float]]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class AxisNets:
    """Three per-axis networks (per tolerance) plus the grasp rule; a controller for ReachGrasp.

    Parameters
    ----------
    config
        :class:`AxisNetsConfig` (or keyword arguments for one).

    Attributes
    ----------
    fit_
        :class:`AxisNetsFit` after :meth:`fit`.
    """

    def __init__(self, config: AxisNetsConfig | None = None, **kwargs: Any) -> None:
        self.config = config if config is not None else AxisNetsConfig(**kwargs)
        n_nets = 3 * len(self.config.tolerances)
        h = self.config.n_hidden
        self._w1 = torch.zeros(n_nets, 6, h, dtype=torch.float64)
        self._b1 = torch.zeros(n_nets, 1, h, dtype=torch.float64)
        self._w2 = torch.zeros(n_nets, h, 1, dtype=torch.float64)
        self._b2 = torch.zeros(n_nets, 1, 1, dtype=torch.float64)
        self._mean = np.zeros(6)
        self._std = np.ones(6)
        self._chosen = np.zeros(3, dtype=np.int64)
        self._grasp_low = np.full(3, np.inf)
        self._grasp_high = np.full(3, -np.inf)
        self._still = 0.0

    # ------------------------------------------------------------------ training
    def fit(
        self, demos: Demonstrations, *, progress: Callable[[int, int], None] | None = None
    ) -> AxisNetsFit:
        """Train on every frame of ``demos`` (``state`` (6,) -> the first three actions)."""
        cfg = self.config
        states = np.asarray(demos.frames(cfg.obs_key), dtype=np.float64)
        if states.ndim != 2 or states.shape[1] != 6:
            raise DatasetError(
                f"AxisNets needs a 6-column {cfg.obs_key!r} (ee x, y, z, image X, Y, W); "
                f"got shape {states.shape}",
                path=demos.source,
                key=cfg.obs_key,
            )
        if demos.action_dim < 3:
            raise DatasetError("AxisNets needs at least 3 action dimensions (dx, dy, dz)")
        targets = np.asarray(demos.actions[:, :3], dtype=np.float64)
        self._fit_grasp_rule(demos, states)
        self._mean = states.mean(axis=0)
        self._std = np.where(states.std(axis=0) > 0, states.std(axis=0), 1.0)
        x_all = torch.from_numpy((states - self._mean) / self._std)
        n = len(x_all)
        tol = torch.tensor(cfg.tolerances, dtype=torch.float64)
        n_tol = len(cfg.tolerances)
        # net k = axis (k // n_tol), tolerance (k % n_tol)
        axis_of = torch.arange(3).repeat_interleave(n_tol)
        tol_of = tol.repeat(3)[:, None]
        y_all = torch.from_numpy(targets).T[axis_of]  # (n_nets, N)
        gen = torch.Generator().manual_seed(int(cfg.seed))
        n_nets, h = 3 * n_tol, cfg.n_hidden
        # classic initialisation: uniform in +-1/sqrt(fan-in)
        self._w1 = (torch.rand(n_nets, 6, h, generator=gen, dtype=torch.float64) * 2 - 1) / 6**0.5
        self._b1 = (torch.rand(n_nets, 1, h, generator=gen, dtype=torch.float64) * 2 - 1) / 6**0.5
        self._w2 = (torch.rand(n_nets, h, 1, generator=gen, dtype=torch.float64) * 2 - 1) / h**0.5
        self._b2 = torch.zeros(n_nets, 1, 1, dtype=torch.float64)
        # Plain back-propagation written out (numpy, float64): the same updates autograd would
        # make, about 50x faster for these tiny networks, whose cost is per-step overhead.
        w1, b1 = self._w1.numpy().copy(), self._b1.numpy().copy()
        w2, b2 = self._w2.numpy().copy(), self._b2.numpy().copy()
        x_np, y_np, tol_np = x_all.numpy(), y_all.numpy(), tol_of.numpy()
        rate = cfg.learning_rate

        def forward(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            hidden = 1.0 / (1.0 + np.exp(-(np.matmul(x, w1) + b1)))  # (n_nets, B, h)
            return hidden, (np.matmul(hidden, w2) + b2)[..., 0]

        curve: list[list[float]] = []
        for epoch in range(cfg.epochs):
            order = torch.randperm(n, generator=gen).numpy()
            for start in range(0, n, cfg.batch_size):
                idx = order[start : start + cfg.batch_size]
                xb = x_np[idx]
                hidden, out = forward(xb)
                err = out - y_np[:, idx]
                err = np.where(np.abs(err) > tol_np, err, 0.0)  # within tolerance: no change
                d_out = err[..., None]  # d(0.5 e^2)/d out, (n_nets, B, 1)
                d_hidden = np.matmul(d_out, w2.transpose(0, 2, 1)) * hidden * (1.0 - hidden)
                w2 -= rate * np.matmul(hidden.transpose(0, 2, 1), d_out)
                b2 -= rate * d_out.sum(axis=1, keepdims=True)
                w1 -= rate * np.einsum("bi,kbh->kih", xb, d_hidden)
                b1 -= rate * d_hidden.sum(axis=1, keepdims=True)
            err = forward(x_np)[1] - y_np
            curve.append((err * err).mean(axis=1).tolist())
            if progress is not None:
                progress(epoch + 1, cfg.epochs)
        self._w1, self._b1 = torch.from_numpy(w1), torch.from_numpy(b1)
        self._w2, self._b2 = torch.from_numpy(w2), torch.from_numpy(b2)
        err = forward(x_np)[1] - y_np
        mse = (err**2).mean(axis=1).reshape(3, n_tol)
        within = (np.abs(err) <= tol_of.numpy()).mean(axis=1).reshape(3, n_tol) * 100
        self._chosen = np.argmin(mse, axis=1)
        curves = np.asarray(curve).reshape(cfg.epochs, 3, n_tol).transpose(2, 1, 0)
        self.fit_ = AxisNetsFit(
            tolerances=list(cfg.tolerances),
            learn_rate=within.T.tolist(),
            mse=mse.T.tolist(),
            chosen=[cfg.tolerances[k] for k in self._chosen],
            n_samples=n,
            loss_curve=curves.tolist(),
        )
        return self.fit_

    def _fit_grasp_rule(self, demos: Demonstrations, states: np.ndarray) -> None:
        grasp_rows = []
        if demos.action_dim >= 4:
            grasp_rows = np.flatnonzero(np.asarray(demos.actions[:, 3]) > 0)
        if len(grasp_rows) == 0:  # no grasp command recorded: the episodes' last frames
            grasp_rows = demos.episode_ends - 1
        xyw = states[grasp_rows, 3:6]
        # the demonstrators' pace just before they closed: the step before each grasp
        before = np.asarray(grasp_rows) - 1
        before = before[before >= 0]
        paces = np.linalg.norm(np.asarray(demos.actions[before, :3], dtype=np.float64), axis=1)
        self._still = float(paces.max()) if paces.size else 0.0
        spread = 3.0 * xyw.std(axis=0, ddof=1) if len(xyw) > 1 else np.zeros(3)
        self._grasp_low = np.r_[xyw[:, :2].mean(axis=0) - spread[:2], xyw[:, 2].min()]
        self._grasp_high = np.r_[xyw[:, :2].mean(axis=0) + spread[:2], np.inf]

    # ------------------------------------------------------------------ control
    def predict(self, states: Any, tolerance: float | None = None) -> np.ndarray:
        """(N, 3) increments for (N, 6) states: each axis's chosen network (or one tolerance)."""
        s = np.atleast_2d(np.asarray(states, dtype=np.float64))
        x = (s - self._mean) / self._std
        n_tol = len(self.config.tolerances)
        if tolerance is None:
            nets = [a * n_tol + int(self._chosen[a]) for a in range(3)]
        else:
            if tolerance not in self.config.tolerances:
                raise ConfigError(f"no network for tolerance {tolerance}")
            k = self.config.tolerances.index(tolerance)
            nets = [a * n_tol + k for a in range(3)]
        w1, b1 = self._w1.numpy()[nets], self._b1.numpy()[nets]
        w2, b2 = self._w2.numpy()[nets], self._b2.numpy()[nets]
        hidden = 1.0 / (1.0 + np.exp(-(np.matmul(x, w1) + b1)))  # (3, N, h)
        return (np.matmul(hidden, w2) + b2)[..., 0].T

    def wants_grasp(self, state: np.ndarray, increment: np.ndarray | None = None) -> bool:
        """Whether to close the gripper at ``state`` (see the module docstring's Grasp).

        ``"still"``: the marker is as close as at the closest demonstrated grasp (``W`` at least
        the training grasps' smallest) and the arm has come to rest: the move it is about to
        make (``increment``, after the workspace's limits) is no faster than the fastest step a
        demonstrator took just before closing. ``"box"`` (the first version): ``W`` as above and
        ``X``, ``Y`` within three standard deviations of the training grasps' mean.
        """
        state = np.asarray(state, dtype=np.float64)
        xyw = state[3:6]
        in_box = bool(np.all(xyw >= self._grasp_low) and np.all(xyw <= self._grasp_high))
        if self.config.grasp_rule == "box" or increment is None:
            return in_box
        if self.config.grasp_rule == "either" and in_box:
            return True
        from demosift.sim.reach_grasp import EE_HIGH, EE_LOW, MAX_STEP_CM

        ee = state[:3]
        moved = np.clip(ee + np.asarray(increment) * MAX_STEP_CM, EE_LOW, EE_HIGH) - ee
        return bool(xyw[2] >= self._grasp_low[2] and np.linalg.norm(moved) <= self._still)

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The (dx, dy, dz, grasp) action for a ReachGrasp observation."""
        state = np.asarray(observation[self.config.obs_key], dtype=np.float64)
        action = np.empty(4, dtype=np.float32)
        action[:3] = np.clip(self.predict(state)[0], -1.0, 1.0)
        action[3] = 1.0 if self.wants_grasp(state, action[:3]) else -1.0
        return action

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> Path:
        """Weights as ``.npz`` plus a JSON config beside it (``<path>.json``); no pickle."""
        from demosift.data.atomic import atomic_file

        path = Path(path)
        arrays = {
            "w1": self._w1.numpy(),
            "b1": self._b1.numpy(),
            "w2": self._w2.numpy(),
            "b2": self._b2.numpy(),
            "mean": self._mean,
            "std": self._std,
            "chosen": self._chosen,
            "grasp_low": self._grasp_low,
            "grasp_high": self._grasp_high,
            "still": np.float64(self._still),
        }
        with atomic_file(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)
        cfg = asdict(self.config)
        cfg["tolerances"] = list(cfg["tolerances"])
        with atomic_file(path.with_suffix(path.suffix + ".json")) as tmp:
            tmp.write_text(json.dumps({"kind": "AxisNets", "config": cfg}, indent=2))
        return path

    @classmethod
    def load(cls, path: str | Path) -> AxisNets:
        """Read what :meth:`save` wrote."""
        path = Path(path)
        meta = json.loads(path.with_suffix(path.suffix + ".json").read_text())
        if meta.get("kind") != "AxisNets":
            raise DatasetError("not an AxisNets file", path=path)
        net = cls(AxisNetsConfig(**meta["config"]))
        with np.load(path, allow_pickle=False) as f:
            net._w1, net._b1 = torch.from_numpy(f["w1"]), torch.from_numpy(f["b1"])
            net._w2, net._b2 = torch.from_numpy(f["w2"]), torch.from_numpy(f["b2"])
            net._mean, net._std, net._chosen = f["mean"], f["std"], f["chosen"]
            net._grasp_low, net._grasp_high = f["grasp_low"], f["grasp_high"]
            net._still = float(f["still"]) if "still" in f.files else 0.0
        return net


@dataclass
class Rollout:
    """One controlled episode: outcome and the end effector's path."""

    success: bool
    outcome: str
    steps: int
    target: list[float]
    path: np.ndarray


def rollout(
    policy: Any,
    behaviour: int,
    *,
    target: Sequence[float],
    start: Sequence[float] | None = None,
    seed: int = 0,
    max_steps: int = 300,
) -> Rollout:
    """Run ``policy.act`` on ``ReachGraspEnv(behaviour)`` from a given target (and start)."""
    from demosift.sim.reach_grasp import ReachGraspEnv

    env = ReachGraspEnv(behaviour=behaviour, max_steps=max_steps)
    obs, info = env.reset(seed=seed, options={"target": target, "start": start})
    path = [info["ee"]]
    while True:
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        path.append(info["ee"])
        if terminated or truncated:
            break
    return Rollout(
        bool(info["success"]), info["outcome"], info["steps"], list(target), np.array(path)
    )
