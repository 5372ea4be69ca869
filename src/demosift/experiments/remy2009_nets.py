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
- **Best network** (``select_by``): ``n_restarts`` networks are trained per (axis,
  tolerance), each from its own seeded initial weights (restart 0 from ``seed`` itself,
  restart ``r`` from ``SeedSequence([seed, r])``; all see the same sample order). ``"train"``
  (the paper: "choose the best networks in terms of error"; it does not say how many it
  trained): per axis, the network of lowest training MSE over every restart and tolerance;
  Table II's figures per tolerance are those of that tolerance's lowest-MSE restart.
  ``"heldout"``: the same by the MSE on demonstrations left out (``n_folds`` folds of
  episodes). ``"rollout"`` (ours, not the paper's): the restart whose controller (per axis, its
  lowest-training-MSE tolerance) grasps most often in closed loop on the simulator from the
  training demonstrations' own targets and starts (plus ``n_own_starts`` more starts per
  target), ties to the lower training MSE: on the pilot seeds, lower open-loop error did not
  mean more grasps.
- **Combine** (ours, not the paper's): ``"best"`` drives each axis with its one kept network;
  ``"mean"`` with the mean output of every restart's own choice for that axis (its tolerance
  of lowest error), an average of ``n_restarts`` independently initialised networks.
- **Inputs** are standardised with the training set's mean and standard deviation (stored with the
  weights); hidden units are sigmoids (the classic three-layer network), the output is linear.
- **Grasp**: the paper's networks output only the x, y, z increments, so the rule that closes
  the gripper is ours, read from the same training set (``grasp_rule``): ``"box"`` closes when
  the camera reading looks like the demonstrations' own grasp frames (``W`` at least their
  smallest, the marker as close as at any demonstrated grasp, and ``X``, ``Y`` within three
  standard deviations of their mean); ``"still"`` closes when ``W`` is that close and the arm has
  come to rest (its next move, after the workspace limits, no faster than the fastest step a
  demonstrator took just before closing); ``"either"`` closes on either.

All ``3 x len(tolerances) x n_restarts`` networks train together, as one batch of arrays with the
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
SELECT_BY = ("train", "heldout", "rollout")
COMBINE = ("best", "mean")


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
    n_restarts: int = 1
    select_by: str = "train"
    n_folds: int = 3
    n_own_starts: int = 2
    combine: str = "best"

    def __post_init__(self) -> None:
        self.tolerances = tuple(float(t) for t in self.tolerances)
        if min(self.n_hidden, self.epochs, self.batch_size, self.n_restarts) < 1:
            raise ConfigError("n_hidden, epochs, batch_size and n_restarts must be >= 1")
        if not self.tolerances or min(self.tolerances) < 0:
            raise ConfigError(f"tolerances must be non-negative, got {self.tolerances}")
        if not self.learning_rate > 0:
            raise ConfigError(f"learning_rate must be > 0, got {self.learning_rate}")
        if self.grasp_rule not in GRASP_RULES:
            raise ConfigError(f"grasp_rule must be one of {GRASP_RULES}, got {self.grasp_rule!r}")
        if self.select_by not in SELECT_BY:
            raise ConfigError(f"select_by must be one of {SELECT_BY}, got {self.select_by!r}")
        if self.combine not in COMBINE:
            raise ConfigError(f"combine must be one of {COMBINE}, got {self.combine!r}")
        if self.combine == "mean" and self.select_by == "rollout":
            raise ConfigError(
                "select_by='rollout' keeps one restart; it cannot be combined with combine='mean'"
            )
        if self.n_folds < 2:
            raise ConfigError(f"n_folds must be >= 2, got {self.n_folds}")


@dataclass
class AxisNetsFit:
    """Training figures (the paper's Table II) of one :meth:`AxisNets.fit`.

    ``learn_rate[t][a]`` is the percentage of training samples within tolerance ``t`` for axis
    ``a`` (x, y, z); ``mse[t][a]`` the training mean squared error; ``chosen[a]`` the tolerance
    whose network the controller uses; ``loss_curve[t][a]`` the MSE after each epoch. With
    several restarts, every figure is that of the lowest-MSE restart of its (tolerance, axis)
    (``restart[t][a]``), and ``mse_restarts[t][a]`` lists every restart's final MSE.
    """

    tolerances: list[float]
    learn_rate: list[list[float]]
    mse: list[list[float]]
    chosen: list[float]
    n_samples: int
    loss_curve: list[list[list[float]]] = field(default_factory=list)
    restart: list[list[int]] = field(default_factory=list)
    mse_restarts: list[list[list[float]]] = field(default_factory=list)
    heldout_mse: list[list[float]] = field(default_factory=list)
    own_successes: list[int] = field(default_factory=list)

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
        n_nets = 3 * len(self.config.tolerances) * self.config.n_restarts
        h = self.config.n_hidden
        self._w1 = torch.zeros(n_nets, 6, h, dtype=torch.float64)
        self._b1 = torch.zeros(n_nets, 1, h, dtype=torch.float64)
        self._w2 = torch.zeros(n_nets, h, 1, dtype=torch.float64)
        self._b2 = torch.zeros(n_nets, 1, 1, dtype=torch.float64)
        self._mean = np.zeros(6)
        self._std = np.ones(6)
        self._chosen = np.zeros(3, dtype=np.int64)  # per axis: the flat index of its network
        self._members = self._chosen[None, :].copy()  # (restarts, 3), averaged by "mean"
        self._restart = np.zeros((len(self.config.tolerances), 3), dtype=np.int64)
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
        n_restarts = cfg.n_restarts
        # net k = restart (k // (3 n_tol)), axis (k // n_tol % 3), tolerance (k % n_tol)
        axis_of = torch.arange(3).repeat_interleave(n_tol).repeat(n_restarts)
        tol_of = tol.repeat(3 * n_restarts)[:, None]
        y_all = torch.from_numpy(targets).T[axis_of]  # (n_nets, N)
        gen = torch.Generator().manual_seed(int(cfg.seed))
        per_restart, h = 3 * n_tol, cfg.n_hidden
        n_nets = per_restart * n_restarts
        # classic initialisation: uniform in +-1/sqrt(fan-in); restart 0 draws from ``gen`` (as a
        # single network always did), restart r >= 1 from its own seeded generator
        inits = []
        for r in range(n_restarts):
            g = gen
            if r > 0:
                entropy = np.random.SeedSequence([int(cfg.seed), r]).generate_state(1)[0]
                g = torch.Generator().manual_seed(int(entropy))
            inits.append(
                (
                    (torch.rand(per_restart, 6, h, generator=g, dtype=torch.float64) * 2 - 1)
                    / 6**0.5,
                    (torch.rand(per_restart, 1, h, generator=g, dtype=torch.float64) * 2 - 1)
                    / 6**0.5,
                    (torch.rand(per_restart, h, 1, generator=g, dtype=torch.float64) * 2 - 1)
                    / h**0.5,
                )
            )
        self._w1 = torch.cat([w for w, _, _ in inits])
        self._b1 = torch.cat([b for _, b, _ in inits])
        self._w2 = torch.cat([w for _, _, w in inits])
        self._b2 = torch.zeros(n_nets, 1, 1, dtype=torch.float64)
        x_np, y_np, tol_np = x_all.numpy(), y_all.numpy(), tol_of.numpy()
        init = (self._w1.numpy(), self._b1.numpy(), self._w2.numpy(), self._b2.numpy())
        (w1, b1, w2, b2), curve = _backprop(
            init, x_np, y_np, tol_np, gen, cfg.epochs, cfg.batch_size, cfg.learning_rate, progress
        )
        heldout = None
        if cfg.select_by == "heldout":
            heldout = self._heldout_mse(demos, init, x_np, y_np, tol_np)
        self._w1, self._b1 = torch.from_numpy(w1), torch.from_numpy(b1)
        self._w2, self._b2 = torch.from_numpy(w2), torch.from_numpy(b2)
        err = _forward((w1, b1, w2, b2), x_np)[1] - y_np
        mse_all = (err**2).mean(axis=1).reshape(n_restarts, 3, n_tol)
        within_all = (np.abs(err) <= tol_np).mean(axis=1).reshape(n_restarts, 3, n_tol) * 100
        # the error that picks the networks: training MSE (the paper) or held-out MSE
        crit = mse_all if heldout is None else heldout.reshape(n_restarts, 3, n_tol)
        best_restart = np.argmin(crit, axis=0)  # (3, n_tol): per axis and tolerance
        own_successes: list[int] = []
        if cfg.select_by == "rollout":
            self._w1, self._b1 = torch.from_numpy(w1), torch.from_numpy(b1)
            self._w2, self._b2 = torch.from_numpy(w2), torch.from_numpy(b2)
            own_successes = self._own_successes(demos, mse_all)
            # most successes on the training situations; ties: the lowest training MSE
            key = [
                (-own_successes[r], float(mse_all[r].min(axis=1).sum())) for r in range(n_restarts)
            ]
            best_restart[:] = min(range(n_restarts), key=key.__getitem__)
        axes, tols = np.meshgrid(np.arange(3), np.arange(n_tol), indexing="ij")
        mse = mse_all[best_restart, axes, tols]
        within = within_all[best_restart, axes, tols]
        best_tol = np.argmin(crit[best_restart, axes, tols], axis=1)
        self._chosen = (
            best_restart[np.arange(3), best_tol] * per_restart + np.arange(3) * n_tol + best_tol
        )
        self._restart = best_restart.T.copy()
        # every restart's own choice per axis (its tolerance of lowest criterion), for "mean"
        own_tol = np.argmin(crit, axis=2)  # (n_restarts, 3)
        self._members = (
            np.arange(n_restarts)[:, None] * per_restart + np.arange(3) * n_tol + own_tol
        )
        curves = np.asarray(curve).reshape(cfg.epochs, n_restarts, 3, n_tol)
        curves = curves[:, best_restart, axes, tols].transpose(2, 1, 0)
        self.fit_ = AxisNetsFit(
            tolerances=list(cfg.tolerances),
            learn_rate=within.T.tolist(),
            mse=mse.T.tolist(),
            chosen=[cfg.tolerances[k] for k in best_tol],
            n_samples=n,
            loss_curve=curves.tolist(),
            restart=best_restart.T.tolist(),
            mse_restarts=mse_all.transpose(2, 1, 0).tolist(),
            heldout_mse=([] if heldout is None else crit[best_restart, axes, tols].T.tolist()),
            own_successes=own_successes,
        )
        return self.fit_

    def _own_successes(self, demos: Demonstrations, mse_all: np.ndarray) -> list[int]:
        """Per restart: grasps in closed loop from the training demonstrations' own situations.

        Each restart's controller (per axis, its tolerance of lowest training MSE) is rolled out
        on the simulator from every training episode's target and start (episode meta
        ``behaviour``, ``target``, ``start``), plus ``n_own_starts`` more starts per target drawn
        from the behaviour's start distribution (seeded by ``seed`` and the episode).
        """
        from demosift.sim.reach_grasp import sample_start

        cfg = self.config
        n_tol = len(cfg.tolerances)
        situations = []
        for i, meta in enumerate(demos.episode_meta):
            missing = [k for k in ("behaviour", "target", "start") if k not in meta]
            if missing:
                raise DatasetError(
                    f"select_by='rollout' needs the episodes' {missing} in their meta "
                    "(ReachGrasp demonstrations record them); use select_by='train'",
                    path=demos.source,
                    episode=i,
                )
            behaviour, target = int(meta["behaviour"]), np.asarray(meta["target"], float)
            situations.append((behaviour, target, np.asarray(meta["start"], float)))
            rng = np.random.default_rng([int(cfg.seed), 11, i])
            for _ in range(cfg.n_own_starts):
                situations.append((behaviour, target, sample_start(behaviour, target, rng)))
        chosen = self._chosen.copy()
        out = []
        for r in range(cfg.n_restarts):
            self._chosen = np.array(
                [r * 3 * n_tol + a * n_tol + int(np.argmin(mse_all[r, a])) for a in range(3)]
            )
            out.append(
                sum(
                    rollout(self, b, target=t, start=s0, seed=k).success
                    for k, (b, t, s0) in enumerate(situations)
                )
            )
        self._chosen = chosen
        return out

    def _heldout_mse(
        self,
        demos: Demonstrations,
        init: tuple[np.ndarray, ...],
        x: np.ndarray,
        y: np.ndarray,
        tol: np.ndarray,
    ) -> np.ndarray:
        """Every network's MSE on demonstrations it did not see (``n_folds`` folds of episodes).

        Each fold trains copies of the same initial weights on the other folds' episodes (its
        own seeded sample order) and scores the held-out episodes' frames; returns the pooled
        held-out MSE per network, (n_nets,).
        """
        cfg = self.config
        n_folds = min(cfg.n_folds, demos.n_episodes)
        if n_folds < 2:
            raise DatasetError(
                f"select_by='heldout' needs at least 2 demonstrations, got {demos.n_episodes}"
            )
        episode_of = np.repeat(np.arange(demos.n_episodes), demos.episode_lengths)
        perm = np.random.default_rng([int(cfg.seed), 7]).permutation(demos.n_episodes)
        fold_of_episode = np.empty(demos.n_episodes, dtype=np.int64)
        fold_of_episode[perm] = np.arange(demos.n_episodes) % n_folds
        fold_of = fold_of_episode[episode_of]
        sq_sum = np.zeros(len(y))
        for k in range(n_folds):
            train, test = fold_of != k, fold_of == k
            entropy = np.random.SeedSequence([int(cfg.seed), 1000 + k]).generate_state(1)[0]
            gen = torch.Generator().manual_seed(int(entropy))
            weights, _ = _backprop(
                init,
                x[train],
                y[:, train],
                tol,
                gen,
                cfg.epochs,
                cfg.batch_size,
                cfg.learning_rate,
                None,
            )
            err = _forward(weights, x[test])[1] - y[:, test]
            sq_sum += (err**2).sum(axis=1)
        return sq_sum / len(x)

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
        if tolerance is None and self.config.combine == "mean":
            members = self._members
            out = self._forward_nets(x, [int(k) for k in members.ravel()])  # (N, R * 3)
            return out.reshape(len(x), *members.shape).mean(axis=1)
        if tolerance is None:
            nets = [int(k) for k in self._chosen]
        else:
            if tolerance not in self.config.tolerances:
                raise ConfigError(f"no network for tolerance {tolerance}")
            k = self.config.tolerances.index(tolerance)
            nets = [int(self._restart[k, a]) * 3 * n_tol + a * n_tol + k for a in range(3)]
        return self._forward_nets(x, nets)

    def _forward_nets(self, x: np.ndarray, nets: list[int]) -> np.ndarray:
        """(N, len(nets)) outputs of the networks ``nets`` on standardised x."""
        w1, b1 = self._w1.numpy()[nets], self._b1.numpy()[nets]
        w2, b2 = self._w2.numpy()[nets], self._b2.numpy()[nets]
        with np.errstate(over="ignore"):  # a saturated unit: exp overflows to inf, the unit to 0
            hidden = 1.0 / (1.0 + np.exp(-(np.matmul(x, w1) + b1)))  # (nets, N, h)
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
            "chosen_net": self._chosen,
            "members": self._members,
            "restart": self._restart,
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
            net._mean, net._std = f["mean"], f["std"]
            if "chosen_net" in f.files:
                net._chosen, net._restart = f["chosen_net"], f["restart"]
                net._members = f["members"]
            else:  # written before restarts: one network per (axis, tolerance)
                net._chosen = np.arange(3) * len(net.config.tolerances) + f["chosen"]
                net._members = net._chosen[None, :].copy()
            net._grasp_low, net._grasp_high = f["grasp_low"], f["grasp_high"]
            net._still = float(f["still"]) if "still" in f.files else 0.0
        return net


def _forward(weights: tuple[np.ndarray, ...], x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hidden activations (n_nets, B, h) and outputs (n_nets, B) of every network."""
    w1, b1, w2, b2 = weights
    with np.errstate(over="ignore"):  # a saturated unit: exp overflows to inf, the unit to 0
        hidden = 1.0 / (1.0 + np.exp(-(np.matmul(x, w1) + b1)))
    return hidden, (np.matmul(hidden, w2) + b2)[..., 0]


def _backprop(
    init: tuple[np.ndarray, ...],
    x: np.ndarray,
    y: np.ndarray,
    tol: np.ndarray,
    gen: torch.Generator,
    epochs: int,
    batch_size: int,
    rate: float,
    progress: Callable[[int, int], None] | None,
) -> tuple[tuple[np.ndarray, ...], list[list[float]]]:
    """Train copies of ``init`` on ``x`` (N, 6) -> ``y`` (n_nets, N); the MSE after each epoch.

    Plain back-propagation written out (numpy, float64): the same updates autograd would make,
    about 50x faster for these tiny networks, whose cost is per-step overhead. A sample whose
    error is within its network's ``tol`` (n_nets, 1) changes nothing.
    """
    w1, b1, w2, b2 = (np.array(a, dtype=np.float64, copy=True) for a in init)
    weights = (w1, b1, w2, b2)
    n = len(x)
    curve: list[list[float]] = []
    for epoch in range(epochs):
        order = torch.randperm(n, generator=gen).numpy()
        for start in range(0, n, batch_size):
            idx = order[start : start + batch_size]
            xb = x[idx]
            hidden, out = _forward(weights, xb)
            err = out - y[:, idx]
            err = np.where(np.abs(err) > tol, err, 0.0)  # within tolerance: no change
            d_out = err[..., None]  # d(0.5 e^2)/d out, (n_nets, B, 1)
            d_hidden = np.matmul(d_out, w2.transpose(0, 2, 1)) * hidden * (1.0 - hidden)
            w2 -= rate * np.matmul(hidden.transpose(0, 2, 1), d_out)
            b2 -= rate * d_out.sum(axis=1, keepdims=True)
            w1 -= rate * np.einsum("bi,kbh->kih", xb, d_hidden)
            b1 -= rate * d_hidden.sum(axis=1, keepdims=True)
        err = _forward(weights, x)[1] - y
        curve.append((err * err).mean(axis=1).tolist())
        if progress is not None:
            progress(epoch + 1, epochs)
    return weights, curve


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
