"""The training defaults, in one place: :class:`TrainConfig`.

Every function that trains a policy (:func:`~demosift.policies.train`,
:func:`~demosift.policies.cross_val_predict`, the ``demosift train`` command) reads its defaults
from here. They were chosen by measurement on this project's CPU machine (2 shared cores) so
that scoring one 60-episode operator with K = 11 fold models finishes in reasonable time while
the models still fit the demonstrations; see ``benchmarks/bench_crossval.py`` and the numbers in
its docstring.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from demosift.errors import ConfigError, did_you_mean

#: Minibatch steps per model. The paper compares training error at a fixed number of iterations,
#: so this is a count of steps, never "until converged".
DEFAULT_ITERATIONS = 1000
#: Frames per minibatch, sampled without replacement within each pass over the training frames.
DEFAULT_BATCH_SIZE = 64
#: Adam step size.
DEFAULT_LR = 1e-3


@dataclass(frozen=True)
class TrainConfig:
    """How a policy is trained: a fixed number of Adam steps on minibatches of frames.

    Parameters
    ----------
    iterations
        Minibatch steps (default 1000).
    batch_size
        Frames per step (default 64). A training set smaller than this is used whole each step.
    lr
        Adam learning rate (default 1e-3).
    weight_decay
        Adam's L2 weight decay (default 0: plain squared L2 loss, as in the paper).
    eval_batch_size
        Frames per forward pass when predicting (memory only; no effect on results).
    """

    iterations: int = DEFAULT_ITERATIONS
    batch_size: int = DEFAULT_BATCH_SIZE
    lr: float = DEFAULT_LR
    weight_decay: float = 0.0
    eval_batch_size: int = 1024

    def __post_init__(self) -> None:
        for name in ("iterations", "batch_size", "eval_batch_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ConfigError(f"{name} must be a positive integer, got {value!r}")
            object.__setattr__(self, name, int(value))
        if not float(self.lr) > 0:
            raise ConfigError(f"lr must be positive, got {self.lr!r}")
        if not float(self.weight_decay) >= 0:
            raise ConfigError(f"weight_decay must be non-negative, got {self.weight_decay!r}")
        object.__setattr__(self, "lr", float(self.lr))
        object.__setattr__(self, "weight_decay", float(self.weight_decay))

    @classmethod
    def from_kwargs(cls, kwargs: Mapping[str, Any] | TrainConfig | None = None) -> TrainConfig:
        """Build from a mapping of field values (None values keep the default).

        Unknown keys raise :class:`ConfigError` with a "did you mean".
        """
        if isinstance(kwargs, TrainConfig):
            return kwargs
        fields = [f.name for f in dataclasses.fields(cls)]
        values = {}
        for key, value in dict(kwargs or {}).items():
            if key not in fields:
                raise ConfigError(
                    f"unknown training option {key!r}; expected one of {fields}."
                    + did_you_mean(key, fields)
                )
            if value is not None:
                values[key] = value
        return cls(**values)

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with some fields changed (None values keep the current value)."""
        merged = dataclasses.asdict(self)
        for key, value in changes.items():
            merged[key] = merged.get(key) if value is None else value
        return self.from_kwargs(merged)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)
