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
#: so this is a count of steps, never "until converged". Measured on 60 expert demonstrations of
#: demosift/PartExtraction-v0 (3,058 frames, 50 episodes to train, 10 held out): ConvPolicy's
#: held-out error stopped improving after about 250-500 steps (0.06 at 500 vs 0.47 for predicting
#: the mean; more steps overfit), MLPPolicy's kept improving slowly (0.034 at 500, 0.029 at 1000).
#: 500 steps x 64 frames is about 10 passes over a 3,000-frame operator; at paper scale (88 fold
#: models) conv scoring took 373 s (4.2 s per model) and MLP scoring 7.6 s on 2 contended cores.
DEFAULT_ITERATIONS = 500
#: Frames per minibatch, sampled without replacement within each pass over the training frames
#: (32 measured slightly worse held-out error than 64 at the same steps).
DEFAULT_BATCH_SIZE = 64
#: Adam step size: 3e-3 gave lower training and held-out error than 1e-3 at 500 steps for both
#: policies (conv held-out 0.05-0.07 vs 0.07-0.09 over three seeds).
DEFAULT_LR = 3e-3
#: Torch intra-op threads while training. One: on this 2-core machine two threads measured 3-5x
#: *slower* than one for these small models under load; parallelism comes from the batched
#: ensemble or from ``n_jobs`` worker processes instead. None leaves torch's setting alone.
DEFAULT_NUM_THREADS: int | None = 1


@dataclass(frozen=True)
class TrainConfig:
    """How a policy is trained: a fixed number of Adam steps on minibatches of frames.

    Parameters
    ----------
    iterations
        Minibatch steps (default 500).
    batch_size
        Frames per step (default 64). A training set smaller than this is used whole each step.
    lr
        Adam learning rate (default 3e-3).
    weight_decay
        Adam's L2 weight decay (default 0: plain squared L2 loss, as in the paper).
    eval_batch_size
        Frames per forward pass when predicting (memory and speed; predictions agree to
        float32 rounding, ~1e-7, but their last bits can change with it: CPU kernels sum
        in a different order for another batch size).
    random_shift
        Image policies: shift each training image by up to this many pixels in x and y
        (independently per image and step, edges replicated), the random-shift augmentation of
        DrQ (Kostrikov et al. 2020, 4 pixels at 84 x 84); 0: no augmentation. None (default):
        the policy's own :attr:`~demosift.policies.Policy.default_random_shift` (ConvPolicy:
        the image side / 16, 4 pixels at 64 x 64; state policies: 0). Seeded with the
        minibatch order.
    """

    iterations: int = DEFAULT_ITERATIONS
    batch_size: int = DEFAULT_BATCH_SIZE
    lr: float = DEFAULT_LR
    weight_decay: float = 0.0
    eval_batch_size: int = 1024
    random_shift: int | None = None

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
        shift = self.random_shift
        if shift is not None:
            if isinstance(shift, bool) or int(shift) != shift or shift < 0:
                raise ConfigError(f"random_shift must be a non-negative integer, got {shift!r}")
            object.__setattr__(self, "random_shift", int(shift))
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

    def shift_for(self, policy: Any) -> int:
        """The shift ``policy`` trains with (its own default when ``random_shift`` is None)."""
        if self.random_shift is None:
            return int(getattr(policy, "default_random_shift", 0))
        return self.random_shift

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with some fields changed (None values keep the current value)."""
        merged = dataclasses.asdict(self)
        for key, value in changes.items():
            merged[key] = merged.get(key) if value is None else value
        return self.from_kwargs(merged)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


#: The scoring networks ``scorer_capacity="auto"`` chooses from (``--scorer-capacity auto``),
#: smallest first: (MLP hidden sizes, Adam steps). Fixed before any measurement: the library's
#: default network, then twice the width with twice the steps, twice again (four times the
#: width of the default and the steps of issue 10's FetchPush policy recipe's 256 x 256 at half
#: its 4,000 steps). Larger candidates get more steps because a wider network fitted with the
#: default's 500 steps is not yet converged (the FetchPush recipe table:
#: docs/results/fetchpush/README.md).
SCORER_LADDER: tuple[tuple[tuple[int, ...], int], ...] = (
    ((64, 64), 500),
    ((128, 128), 1000),
    ((256, 256), 2000),
)
#: Training folds of each group on which the candidates are compared (folds 0 and 1).
SCORER_SELECTION_FOLDS = 2
