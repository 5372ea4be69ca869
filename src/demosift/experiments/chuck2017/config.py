"""Settings of the Chuck et al. 2017 experiment, its presets, and the paper's numbers."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from demosift.errors import ConfigError, did_you_mean
from demosift.experiments.cache import config_fingerprint
from demosift.experiments.chuck2017.treatments import TREATMENTS, is_sweep, sweep_name
from demosift.experiments.tasks import get_task

#: The paper's figure 1 and 6 numbers (absolute success, percent) for the report.
PAPER_SUCCESS = {"baseline": 62.5, "jitter": 70.0, "lcc": 70.3, "combined": 73.7}
PAPER_DIFFERENCE = {  # figure 1: difference to baseline, percentage points, with SE
    "jitter": (7.5, 2.0),
    "lcc": (7.8, 4.0),
    "combined": (11.2, 2.0),
}
PAPER_TRAINING_ERROR = {  # table I, percent, with SE
    "jitter": (9.87, 0.29),
    "lcc": (18.92, 0.28),
    "combined": (10.89, 0.42),
    "baseline": (20.31, 0.41),
}
CACHE_VERSION = 2


def main_treatments() -> tuple[str, ...]:
    """Every registered treatment but the diagnostics, in registration order (the default of
    ``treatments``).
    """
    return tuple(name for name, t in TREATMENTS.items() if t.by_default)


@dataclass(frozen=True)
class Chuck2017Config:
    """Every setting of the experiment; saved beside the results so a run can be repeated.

    Parameters
    ----------
    task
        The simulated task (:data:`demosift.experiments.tasks.TASKS`; the paper's
        ``"part_extraction"``).
    n_operators, n_episodes
        Simulated operators and demonstrations per operator (paper: 8 x 60).
    n_test_states
        Fixed test initial states per policy (paper: 30).
    max_steps
        Steps per test rollout (paper: 100).
    image_size
        Side of the overhead camera image (paper: 250; 64 by default for speed).
    policy
        ``"conv"`` (the paper's network on images) or ``"mlp"`` (on the state vector).
    treatments
        Treatment names to run (:data:`demosift.experiments.chuck2017.treatments.TREATMENTS`);
        ``baseline`` is always included.
    cutoff_sweep
        Extra jitter-correction cutoffs in Hz (each becomes treatment ``jitter@<hz>``).
    data_seeds, train_seeds
        Seeds of data generation and of policy training; every combination is run.
    n_folds
        ``K`` for low-confidence cross-validation (paper: 11 training folds + 1 test fold).
    threshold
        LCC threshold: a number (normalised error), ``"knee"`` or ``"q0.95"``. Default
        ``"q0.95"``: the paper selected "only 5% of the highest-error data" and reports that its
        0.65 normalised error did that; its normalisation is unstated, so the share is the part
        we can reproduce. The share our 0.65 would flag is reported beside it.
    cutoff_hz, filter_order
        Jitter correction's Butterworth cutoff and order (paper: 0.2 Hz, 5).
    iterations, batch_size, lr
        Policy training (fixed iterations, as the paper compares at fixed iterations);
        ``None`` keeps :class:`demosift.policies.TrainConfig`'s defaults.
    scoring_iterations
        Iterations of the LCC fold models (default: ``iterations``).
    random_shift, weight_decay
        Image policies' DrQ random shift in pixels and Adam's weight decay, for every model the
        run trains (fold models, the auto treatments' rounds, the rollout policies); ``None``
        keeps :class:`demosift.policies.TrainConfig`'s defaults.
    reviewer_tolerance
        The simulated R-S reviewer removes a flagged frame when the squared distance between
        the demonstrated and the expert's control exceeds this (in normalised action units).
    n_jobs
        Parallel worker processes (each trains with one torch thread).
    hidden_sizes
        Hidden layer widths of the evaluated MLP policies (``policy="mlp"`` only; None:
        :data:`demosift.policies.mlp.MLP_HIDDEN_SIZES`). The scoring fold models keep the
        library's default network: this is the task's policy recipe, not the detector's.
    p_wrong_goal
        Share of each operator's episodes demonstrated toward a misread goal from start to end
        (the operators' ``with_wrong_goal``; planted bad episodes, labelled in the episodes'
        ``events``). Default 0: off, the data and the fingerprint are those of a run without
        the setting.
    """

    n_operators: int = 8
    n_episodes: int = 60
    n_test_states: int = 30
    max_steps: int = 100
    image_size: int = 64
    policy: str = "conv"
    treatments: tuple[str, ...] = dataclasses.field(default_factory=main_treatments)
    cutoff_sweep: tuple[float, ...] = (0.1, 0.4, 0.7, 1.0, 1.4)
    data_seeds: tuple[int, ...] = (0,)
    train_seeds: tuple[int, ...] = (0, 1, 2)
    n_folds: int = 11
    threshold: float | str = "q0.95"
    cutoff_hz: float = 0.2
    filter_order: int = 5
    iterations: int | None = None
    batch_size: int | None = None
    lr: float | None = None
    scoring_iterations: int | None = None
    random_shift: int | None = None
    weight_decay: float | None = None
    reviewer_tolerance: float = 0.25
    n_jobs: int = 2
    task: str = "part_extraction"
    hidden_sizes: tuple[int, ...] | None = None
    p_wrong_goal: float = 0.0

    def __post_init__(self) -> None:
        for name in ("n_operators", "n_episodes", "n_test_states", "max_steps", "image_size"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)!r}")
        task = get_task(self.task)
        if self.policy not in ("conv", "mlp"):
            raise ConfigError(f"policy must be 'conv' or 'mlp', got {self.policy!r}")
        for t in self.treatments:
            if t not in TREATMENTS or is_sweep(t):
                raise ConfigError(
                    f"unknown treatment {t!r}; choose from {tuple(TREATMENTS)}."
                    + did_you_mean(t, list(TREATMENTS))
                )
        if "baseline" not in self.treatments:
            object.__setattr__(self, "treatments", ("baseline", *self.treatments))
        object.__setattr__(self, "treatments", tuple(self.treatments))
        if self.hidden_sizes is not None:
            if self.policy != "mlp" or any(int(h) < 1 for h in self.hidden_sizes):
                raise ConfigError(
                    "hidden_sizes needs policy='mlp' and positive widths, got "
                    f"{self.hidden_sizes!r} with policy={self.policy!r}"
                )
            object.__setattr__(self, "hidden_sizes", tuple(int(h) for h in self.hidden_sizes))
        if not 0 <= float(self.p_wrong_goal) < 1:
            raise ConfigError(f"p_wrong_goal must lie in [0, 1), got {self.p_wrong_goal!r}")
        object.__setattr__(self, "p_wrong_goal", float(self.p_wrong_goal))
        object.__setattr__(self, "cutoff_sweep", tuple(float(c) for c in self.cutoff_sweep))
        object.__setattr__(self, "data_seeds", tuple(int(s) for s in self.data_seeds))
        object.__setattr__(self, "train_seeds", tuple(int(s) for s in self.train_seeds))
        if not self.data_seeds or not self.train_seeds:
            raise ConfigError("data_seeds and train_seeds need at least one seed each")
        nyquist = task.control_hz / 2
        for c in (self.cutoff_hz, *self.cutoff_sweep):
            if not 0 < c < nyquist:
                raise ConfigError(f"cutoff {c} Hz must lie in (0, {nyquist:.3f}) (Nyquist)")
        if self.n_episodes < self.n_folds + 1:
            raise ConfigError(
                f"n_episodes ({self.n_episodes}) must be at least n_folds + 1 "
                f"({self.n_folds + 1}): every fold needs an episode"
            )

    def train_options(self, *, scoring: bool = False) -> dict[str, Any]:
        """The training settings that were set (``scoring``: the fold models' iterations)."""
        iterations = (self.scoring_iterations or self.iterations) if scoring else self.iterations
        values = dict(
            iterations=iterations,
            batch_size=self.batch_size,
            lr=self.lr,
            random_shift=self.random_shift,
            weight_decay=self.weight_decay,
        )
        return {k: v for k, v in values.items() if v is not None}

    @property
    def all_treatments(self) -> tuple[str, ...]:
        """Main treatments plus the cutoff sweep's ``jitter@<hz>`` entries."""
        sweep = tuple(sweep_name(c) for c in self.cutoff_sweep if c != self.cutoff_hz)
        return (*self.treatments, *sweep)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> Chuck2017Config:
        """Build from a dict; unknown keys raise :class:`ConfigError` with a "did you mean"."""
        names = [f.name for f in dataclasses.fields(cls)]
        for key in values:
            if key not in names:
                raise ConfigError(f"unknown setting {key!r}." + did_you_mean(key, names))
        converted = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
        return cls(**converted)

    def fingerprint(self) -> str:
        """Hash of every setting that changes a job's result (and of demosift's source).

        Leaves out ``n_jobs`` and ``data_seeds``: a job is one data seed, so adding seeds to a
        run reuses the jobs already cached; and ``p_wrong_goal`` while it is off (0), so the
        configurations from before the setting keep their fingerprints.
        """
        values = {k: v for k, v in self.to_dict().items() if k not in ("n_jobs", "data_seeds")}
        if not values["p_wrong_goal"]:
            del values["p_wrong_goal"]
        return config_fingerprint(values, CACHE_VERSION)

    # -------------------------------------------------------------- presets
    @classmethod
    def paper(cls, **changes: Any) -> Chuck2017Config:
        """The paper's protocol (8 operators x 60 demos, 30 test states) at 64 x 64."""
        return cls(**changes)

    @classmethod
    def demo(cls, **changes: Any) -> Chuck2017Config:
        """A few-minute version for ``demosift demo``: 4 operators x 30 demos, state policy,
        every treatment, 3 training seeds (about 2 minutes on 2 cores).
        """
        values: dict[str, Any] = dict(
            n_operators=4,
            n_episodes=30,
            n_test_states=30,
            image_size=32,
            policy="mlp",
            cutoff_sweep=(0.7,),
            train_seeds=(0, 1, 2),
            n_folds=5,
            iterations=600,
        )
        values.update(changes)
        return cls(**values)

    @classmethod
    def tiny(cls, **changes: Any) -> Chuck2017Config:
        """Seconds-long smoke configuration for tests (numbers mean nothing at this size)."""
        values: dict[str, Any] = dict(
            n_operators=2,
            n_episodes=6,
            n_test_states=3,
            max_steps=25,
            image_size=16,
            policy="mlp",
            cutoff_sweep=(0.7,),
            train_seeds=(0,),
            n_folds=2,
            iterations=30,
            batch_size=32,
            n_jobs=1,
        )
        values.update(changes)
        return cls(**values)

    PRESETS = ("paper", "demo", "tiny")
    """The names of the preset constructors (``demosift reproduce chuck2017 --scale``)."""

    @classmethod
    def preset(cls, name: str, **changes: Any) -> Chuck2017Config:
        """The preset ``name`` (``paper``, ``demo`` or ``tiny``) with some settings changed."""
        if name not in cls.PRESETS:
            raise ConfigError(
                f"--scale must be one of {list(cls.PRESETS)}, got {name!r}."
                + did_you_mean(name, cls.PRESETS)
            )
        return getattr(cls, name)(**changes)
