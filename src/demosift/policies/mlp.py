"""State-based behaviour cloning: :class:`MLPPolicy` (state vector -> bounded controls)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from demosift.errors import ConfigError, DatasetError
from demosift.policies.base import EnsembleFunction, Policy, action_box

MLP_HIDDEN_SIZES = (64, 64)


class MLPPolicy(Policy):
    """A fully connected network from the ``state`` vector to controls in the action box.

    Inputs are standardised with a per-dimension mean and standard deviation fitted on the
    training frames (:meth:`fit_normalization`, called by :func:`~demosift.policies.train`) and
    stored in the policy as buffers, so a saved policy carries them.

    Parameters
    ----------
    state_dim
        Length ``k`` of the state vector.
    action_dim
        Number of control dimensions ``d``.
    action_low, action_high
        The action box (default ``[-1, 1]`` per dimension).
    hidden_sizes
        Widths of the hidden layers, ReLU after each (default ``(64, 64)``).
    seed
        Seeds weight initialisation.
    """

    kind = "mlp"
    obs_key = "state"
    # Small layers: per-step cost is dispatch overhead, so K models batched into one ensemble
    # train 2.4-6.3x faster than one after another (benchmarks/bench_crossval.py).
    preferred_backend = "ensemble"

    def __init__(
        self,
        state_dim: int,
        action_dim: int = 2,
        action_low: Sequence[float] | None = None,
        action_high: Sequence[float] | None = None,
        *,
        hidden_sizes: Sequence[int] = MLP_HIDDEN_SIZES,
        seed: int = 0,
    ) -> None:
        if int(state_dim) < 1:
            raise ConfigError(f"state_dim must be at least 1, got {state_dim}")
        sizes = [int(h) for h in hidden_sizes]
        if any(h < 1 for h in sizes):
            raise ConfigError(f"hidden_sizes must be positive, got {list(hidden_sizes)}")
        self.state_dim = int(state_dim)
        self.hidden_sizes = sizes
        super().__init__(action_dim, action_low, action_high, seed=seed)
        self.register_buffer("input_mean", torch.zeros(self.state_dim))
        self.register_buffer("input_std", torch.ones(self.state_dim))

    def _build(self) -> None:
        layers: list[nn.Module] = []
        width = self.state_dim
        for h in self.hidden_sizes:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        layers.append(nn.Linear(width, self.action_dim))
        self.net = nn.Sequential(*layers)

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        x = (obs.to(torch.float32) - self.input_mean) / self.input_std
        return self.net(x)

    def ensemble_function(self) -> EnsembleFunction:
        """:meth:`forward` for K stacked models on ``K x B x k`` states (batched matmuls)."""
        names = [f"net.{i}" for i, m in enumerate(self.net) if isinstance(m, nn.Linear)]

        def forward(
            params: Mapping[str, torch.Tensor],
            buffers: Mapping[str, torch.Tensor],
            obs: torch.Tensor,
        ) -> torch.Tensor:
            h = (obs.to(torch.float32) - buffers["input_mean"][:, None]) / buffers["input_std"][
                :, None
            ]
            for j, name in enumerate(names):
                w, b = params[f"{name}.weight"], params[f"{name}.bias"]
                h = torch.baddbmm(b[:, None], h, w.transpose(1, 2))
                if j < len(names) - 1:
                    h = torch.relu(h)
            return Policy.squash_stacked(h, buffers)

        return forward

    @torch.no_grad()
    def fit_normalization(self, obs: torch.Tensor) -> None:
        """Set the input mean and standard deviation from training states (N x k)."""
        x = obs.to(torch.float64)
        std = x.std(dim=0, unbiased=False) if len(x) > 1 else torch.ones(self.state_dim)
        self.input_mean.copy_(x.mean(dim=0).to(torch.float32))
        self.input_std.copy_(torch.where(std > 1e-6, std, torch.ones_like(std)).to(torch.float32))

    def architecture(self) -> dict[str, Any]:
        return {"state_dim": self.state_dim, "hidden_sizes": list(self.hidden_sizes)}

    def check_observations(self, shape: tuple[int, ...], dtype: Any, *, source: Any = None) -> None:
        if shape != (self.state_dim,):
            raise DatasetError(
                f"MLPPolicy expects state vectors of length {self.state_dim}, the dataset's "
                f"'state' frames have shape {shape}",
                path=source,
                key="state",
            )
        if not np.issubdtype(np.dtype(dtype), np.number):
            raise DatasetError(f"'state' must be numeric, got {dtype}", path=source, key="state")

    @classmethod
    def from_demos(cls, demos: Any, **kwargs: Any) -> MLPPolicy:
        """A policy sized for a dataset's ``state`` frames and action box."""
        if "state" not in demos.observations:
            raise DatasetError(
                "MLPPolicy needs a 'state' observation; the dataset has "
                f"{sorted(demos.observations) or 'none'}",
                path=demos.source,
                key="state",
            )
        shape = demos.observations["state"].shape
        if len(shape) != 2:
            raise DatasetError(
                f"'state' frames must be vectors (N x k), got shape {tuple(shape)}",
                path=demos.source,
                key="state",
            )
        low, high = action_box(demos)
        return cls(shape[1], demos.action_dim, low, high, **kwargs)
