"""The face every behaviour-cloning policy shares: :class:`Policy`.

A policy is a ``torch.nn.Module`` from one observation key's frames to controls bounded to the
dataset's action box. Subclasses build their layers in :meth:`Policy._build` and map raw
observations to unbounded features in :meth:`Policy.features`; this base class squashes the
output into the box, seeds initialisation, runs batched prediction and rollouts, and describes
itself as a JSON-able config (see :mod:`demosift.policies.io`).

Glossary (Chuck et al. 2017, section III): ``x`` -> an observation frame (``obs_key``),
``u_R = pi_theta(x)`` -> :meth:`Policy.predict` / :meth:`Policy.act`, ``u_H`` -> the dataset's
``actions``.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from demosift.errors import ConfigError, DatasetError
from demosift.policies.runtime import as_tensor, seeded

EnsembleFunction = Callable[
    [Mapping[str, torch.Tensor], Mapping[str, torch.Tensor], torch.Tensor], torch.Tensor
]


def _bounds(low: Sequence[float], high: Sequence[float], action_dim: int) -> tuple[list, list]:
    lo = [float(v) for v in np.asarray(low, dtype=np.float64).reshape(-1)]
    hi = [float(v) for v in np.asarray(high, dtype=np.float64).reshape(-1)]
    if len(lo) != action_dim or len(hi) != action_dim:
        raise ConfigError(
            f"action_low/action_high need {action_dim} values each, got {len(lo)} and {len(hi)}"
        )
    if not all(np.isfinite(lo + hi)) or any(h <= lw for lw, h in zip(lo, hi)):
        raise ConfigError(
            f"action bounds must be finite with low < high in every dimension, got {lo} .. {hi}"
        )
    return lo, hi


def action_box(demos: Any) -> tuple[np.ndarray, np.ndarray]:
    """The dataset's declared action bounds, or the observed range when none are declared."""
    if demos.action_low is not None and demos.action_high is not None:
        return np.asarray(demos.action_low), np.asarray(demos.action_high)
    acts = np.asarray(demos.actions, dtype=np.float64)
    low, high = acts.min(axis=0), acts.max(axis=0)
    pad = np.maximum(1e-3, 0.05 * (high - low))
    return low - pad, high + pad


class Policy(nn.Module):
    """Base class of demosift's behaviour-cloning policies.

    Parameters
    ----------
    action_dim
        Number of control dimensions ``d``.
    action_low, action_high
        The action box; outputs are ``low + (tanh(z) + 1) / 2 * (high - low)``.
    seed
        Seeds weight initialisation (torch's global random state is left untouched).

    Attributes
    ----------
    kind
        The registry name written to saved configs (``"mlp"``, ``"conv"``).
    obs_key
        The observation key the policy reads (``"state"``, ``"image"``).
    preferred_backend
        How :func:`~demosift.policies.cross_val_predict` trains fold models of this class by
        default (``backend="auto"``).
    """

    kind: ClassVar[str] = "policy"
    obs_key: ClassVar[str] = "state"
    #: The cross-validation backend measured faster for this class (``benchmarks/
    #: bench_crossval.py``): ``"ensemble"`` or ``"sequential"``.
    preferred_backend: ClassVar[str] = "ensemble"

    def __init__(
        self,
        action_dim: int,
        action_low: Sequence[float] | None = None,
        action_high: Sequence[float] | None = None,
        *,
        seed: int = 0,
    ) -> None:
        super().__init__()
        if int(action_dim) < 1:
            raise ConfigError(f"action_dim must be at least 1, got {action_dim}")
        self.action_dim = int(action_dim)
        low = [-1.0] * self.action_dim if action_low is None else action_low
        high = [1.0] * self.action_dim if action_high is None else action_high
        self.action_low, self.action_high = _bounds(low, high, self.action_dim)
        self.seed = int(seed)
        #: JSON-able record attached by :func:`~demosift.policies.load_policy` (training, data).
        self.metadata: dict[str, Any] = {}
        lo = torch.tensor(self.action_low, dtype=torch.float32)
        hi = torch.tensor(self.action_high, dtype=torch.float32)
        self.register_buffer("_action_centre", (hi + lo) / 2)
        self.register_buffer("_action_half_range", (hi - lo) / 2)
        with seeded(self.seed):
            self._build()

    # ----------------------------------------------------------------- subclass hooks
    def _build(self) -> None:
        """Create the layers (runs under :func:`seeded`)."""
        raise NotImplementedError

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        """Map a batch of raw observations to ``B x d`` unbounded outputs."""
        raise NotImplementedError

    def ensemble_function(self) -> EnsembleFunction:
        """A function computing :meth:`forward` for K models with stacked weights at once.

        The function takes ``(params, buffers, obs)``: name -> tensor mappings with a leading
        model dimension (``torch.func.stack_module_state``) and ``K x B x ...`` observations, and
        returns ``K x B x d`` controls. The default maps :meth:`forward` over the models with
        ``torch.func.vmap``; subclasses override it where a hand-batched version is faster.
        """
        from torch.func import functional_call, vmap

        template = copy.deepcopy(self).to("meta")

        def one(p: dict, b: dict, x: torch.Tensor) -> torch.Tensor:
            return functional_call(template, (p, b), (x,))

        return vmap(one)

    @staticmethod
    def squash_stacked(z: torch.Tensor, buffers: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Map stacked unbounded outputs ``K x B x d`` into each model's action box."""
        centre = buffers["_action_centre"][:, None]
        return centre + buffers["_action_half_range"][:, None] * torch.tanh(z)

    def fit_normalization(self, obs: torch.Tensor) -> None:
        """Fit input statistics on training observations (default: nothing to fit)."""

    def augment(self, obs: torch.Tensor, shift: int, generator: torch.Generator) -> torch.Tensor:
        """A training minibatch, augmented (default: unchanged; images: random shifts)."""
        return obs

    @property
    def default_random_shift(self) -> int:
        """The augmentation a :class:`TrainConfig` with ``random_shift=None`` uses (0: none)."""
        return 0

    def architecture(self) -> dict[str, Any]:
        """The constructor arguments beyond the action box and seed (JSON-able)."""
        return {}

    def check_observations(self, shape: tuple[int, ...], dtype: Any, *, source: Any = None) -> None:
        """Raise :class:`DatasetError` unless frames of this shape and dtype fit the policy."""

    # ----------------------------------------------------------------- the model
    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Bounded controls ``B x d`` for a batch of raw observations."""
        return self._action_centre + self._action_half_range * torch.tanh(self.features(obs))

    def reset_parameters(self, seed: int) -> None:
        """Re-initialise every layer's weights from ``seed`` (buffers of statistics are kept)."""
        self.seed = int(seed)
        with seeded(self.seed):
            for module in self.modules():
                if module is not self and hasattr(module, "reset_parameters"):
                    module.reset_parameters()

    def clone(self, seed: int | None = None) -> Policy:
        """An independent copy; with ``seed`` its weights are re-initialised from that seed."""
        twin = copy.deepcopy(self)
        if seed is not None:
            twin.reset_parameters(seed)
        return twin

    @property
    def config(self) -> dict[str, Any]:
        """Everything needed to rebuild this policy's architecture (JSON-able)."""
        return {
            "kind": self.kind,
            "obs_key": self.obs_key,
            "action_dim": self.action_dim,
            "action_low": list(self.action_low),
            "action_high": list(self.action_high),
            "seed": self.seed,
            **self.architecture(),
        }

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> Policy:
        """Build an untrained policy from :attr:`config` (unknown keys raise ConfigError)."""
        args = dict(config)
        kind = args.pop("kind", cls.kind)
        if kind != cls.kind:
            raise ConfigError(f"config is for a {kind!r} policy, not {cls.kind!r}")
        obs_key = args.pop("obs_key", cls.obs_key)
        if obs_key != cls.obs_key:
            raise ConfigError(f"{cls.__name__} reads {cls.obs_key!r}, config says {obs_key!r}")
        try:
            return cls(**args)
        except TypeError as exc:
            raise ConfigError(f"invalid {cls.__name__} config: {exc}") from None

    # ----------------------------------------------------------------- using it
    def observations_of(self, demos: Any) -> np.ndarray:
        """The dataset's frames for :attr:`obs_key` (in memory), checked against this policy."""
        self.check_dataset(demos)
        return demos.frames(self.obs_key)

    def check_dataset(self, demos: Any) -> None:
        """Raise :class:`DatasetError` unless the dataset's frames and actions fit this policy.

        Reads shapes and dtypes only (lazy frames stay on disk).
        """
        frames = demos.observations.get(self.obs_key)
        if frames is None:
            raise DatasetError(
                f"{type(self).__name__} reads observation {self.obs_key!r}, but the dataset has "
                f"{sorted(demos.observations) or 'no observations'}; choose a policy for one of "
                "those (--policy mlp reads 'state', --policy conv reads 'image')",
                path=demos.source,
                key=self.obs_key,
            )
        self.check_observations(tuple(frames.shape[1:]), frames.dtype, source=demos.source)
        if demos.action_dim != self.action_dim:
            raise DatasetError(
                f"the policy outputs {self.action_dim} action dimensions, the dataset has "
                f"{demos.action_dim}",
                path=demos.source,
                key="actions",
            )

    @torch.no_grad()
    def predict(self, observations: Any, *, batch_size: int = 1024) -> np.ndarray:
        """Controls for N observation frames (an array, or a dataset), as N x d float32."""
        if hasattr(observations, "observations") and hasattr(observations, "episode_ends"):
            observations = self.observations_of(observations)
        x = as_tensor(np.asarray(observations))
        was_training = self.training
        self.eval()
        try:
            out = [self(x[i : i + batch_size]) for i in range(0, len(x), batch_size)]
        finally:
            self.train(was_training)
        if not out:
            return np.zeros((0, self.action_dim), dtype=np.float32)
        return torch.cat(out).numpy().astype(np.float32, copy=False)

    def act(self, observation: Any) -> np.ndarray:
        """The control for one observation: a gymnasium observation dict or a bare frame.

        Returns a ``(d,)`` float32 array inside the action box, ready for ``env.step``.
        """
        if isinstance(observation, Mapping):
            if self.obs_key not in observation:
                raise KeyError(
                    f"the observation has keys {sorted(observation)}; this policy reads "
                    f"{self.obs_key!r} (make the environment with obs_mode including it)"
                )
            observation = observation[self.obs_key]
        frame = np.asarray(observation)
        return self.predict(frame[None])[0]
