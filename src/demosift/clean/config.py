"""The settings of the cleaning methods as configuration dataclasses.

The library (``ScoringConfig(...).method()``), the experiments and the CLI build the methods
from these, so every default and every option's help is declared once. A field with
:func:`~demosift.config.option` metadata is an option of each CLI command that takes the
configuration; add a setting by adding a field here and passing it on in ``method()``.

============================ =======================================================
:class:`ScoringConfig`        low-confidence scoring (``score``, ``clean --lcc``)
:class:`TreatmentConfig`      what LCC does with flagged frames (``clean --lcc``)
:class:`JitterConfig`         jitter correction (``clean --jitter``)
:class:`TargetedJitterConfig` targeted jitter repair (``clean --jitter-targeted``)
:class:`CoherenceConfig`      coherence-based filtering (``clean --cbf``)
============================ =======================================================
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from demosift.config import Config, option
from demosift.errors import ConfigError, did_you_mean

POLICY_KINDS = ("auto", "mlp", "conv")
NORMALISATIONS = ("std", "box")
CUTOFF_MEANINGS = ("single_pass", "zero_phase")
LCC_TREATMENTS = ("expert", "robot", "remove", "select")
DEFAULT_THRESHOLD = "null"
"""The score a correct frame exceeds 1% of the time (Gamma null of the lower half of the
scores, :class:`demosift.stats.thresholds.NullThreshold`): a sane share on any dataset, where
the paper's absolute 0.65 flags 24% of the simulated part-extraction frames."""


def _seed_field() -> Any:
    return field(
        default=0,
        metadata=option("--seed", help="Seeds every random step (folds, training, filtering)."),
    )


def _normalisation_field() -> Any:
    return field(
        default="std",
        metadata=option("--normalisation", help="Action scale: std (default) or box (bounds)."),
    )


def _choose(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ConfigError(
            f"{name} must be one of {', '.join(choices)}, got {value!r}."
            + did_you_mean(str(value), choices)
        )


@dataclass(frozen=True)
class ScoringConfig(Config):
    """Low-confidence scoring (Chuck et al. 2017, section VI-A): folds, training, threshold.

    ``threshold=None`` means :data:`DEFAULT_THRESHOLD` (the null rule), or, where saved scores
    are treated again (``clean --scores``), the threshold those scores were flagged with.
    """

    n_folds: int = field(
        default=11,
        metadata=option("--folds", help="K folds of episodes (+1 with --holdout-test-fold)."),
    )
    threshold: str | float | None = field(
        default=None,
        metadata=option(
            "--threshold",
            help="What to flag: null (default: what a correct frame exceeds 1% of the time, "
            "from the scores' own distribution; null:0.05 for 5%), 0.65 (absolute normalised "
            "error, the paper's), q0.95 (the top 5%) or knee (the knee of the sorted curve).",
            type=str | None,
        ),
    )
    group_by: str | None = field(
        default="operator",
        metadata=option(
            "--group-by",
            help="Episode metadata key to score per group ('operator'); 'none' scores all at once.",
            type=str,
        ),
    )
    normalisation: str = _normalisation_field()
    policy: str = field(
        default="auto", metadata=option("--policy", help="auto, mlp (state) or conv (image).")
    )
    iterations: int | None = field(
        default=None, metadata=option("--iterations", help="Training steps per model.")
    )
    batch_size: int | None = field(
        default=None, metadata=option("--batch-size", help="Frames per step.")
    )
    lr: float | None = field(default=None, metadata=option("--lr", help="Adam learning rate."))
    random_shift: int | None = field(
        default=None,
        metadata=option(
            "--random-shift",
            help="Image policies: DrQ random-shift augmentation of up to this many pixels "
            "(default: the image side / 16, 4 at 64 x 64, measured to cut conv overfitting; "
            "0: none); an error on data without an 'image' observation (--policy auto scores "
            "it with the state MLP).",
            needs=("--policy=auto|--policy=conv",),
        ),
    )
    holdout_test_fold: bool = field(
        default=False,
        metadata=option(
            "--holdout-test-fold/--no-test-fold",
            help="Keep a (K+1)-th fold of episodes unscored and untreated (the experiments' "
            "evaluation device) or score every frame (the default).",
        ),
    )
    seed: int = _seed_field()
    # ---- issue 10: the scoring network chosen per dataset (demosift.clean.scoring)
    scorer_capacity: str = field(
        default="default",
        metadata=option(
            "--scorer-capacity",
            help="The fold models' network: default (MLP 64x64, 500 steps) or auto (per "
            "group, the smallest network of a fixed ladder, 64x64/500, 128x128/1000, "
            "256x256/2000, whose held-out loss on two folds is within one standard error of "
            "the lowest; state MLP only; the ladder sets the steps, so --iterations is refused, "
            "--lr and --batch-size still apply; --auto chooses in its first round and keeps "
            "that network).",
        ),
    )

    def __post_init__(self) -> None:
        from demosift.clean.scoring import SCORER_CAPACITIES
        from demosift.stats.thresholds import as_threshold_rule

        _choose("--scorer-capacity", self.scorer_capacity, SCORER_CAPACITIES)

        if isinstance(self.group_by, str) and self.group_by.lower() == "none":
            object.__setattr__(self, "group_by", None)
        if int(self.n_folds) != self.n_folds or self.n_folds < 2:
            raise ConfigError(f"--folds must be an integer >= 2, got {self.n_folds!r}")
        _choose("--policy", self.policy, POLICY_KINDS)
        _choose("--normalisation", self.normalisation, NORMALISATIONS)
        if self.threshold is not None:
            try:  # fails now, not after minutes of training
                as_threshold_rule(self.threshold)
            except ConfigError as exc:
                raise ConfigError(f"--threshold {self.threshold}: {exc}") from None

    def check_data(self, demos: Any) -> None:
        """Fail before any training when a setting cannot act on ``demos``.

        ``--random-shift`` shifts images: it acts only when the scoring policy is the image
        policy, which ``--policy auto`` picks for data with an ``image`` observation only.
        """
        if self.random_shift is None:
            return
        from demosift.policies.factory import resolve_kind

        if resolve_kind(self.policy, demos) != "conv":
            where = "" if demos.source is None else f" {demos.source}"
            raise ConfigError(
                f"--random-shift shifts images, but the dataset{where} has no 'image' "
                f"observation ({', '.join(sorted(demos.observations))}), so --policy "
                f"{self.policy} scores with the state MLP and nothing would shift; drop "
                "--random-shift"
            )

    @property
    def threshold_rule(self) -> Any:
        """The threshold rule (:mod:`demosift.stats.thresholds`); the null rule when none is set."""
        from demosift.stats.thresholds import as_threshold_rule

        return as_threshold_rule(DEFAULT_THRESHOLD if self.threshold is None else self.threshold)

    @property
    def train_kwargs(self) -> dict[str, Any]:
        """The training settings that were set (the others keep TrainConfig's defaults)."""
        values = (
            ("iterations", self.iterations),
            ("batch_size", self.batch_size),
            ("lr", self.lr),
            ("random_shift", self.random_shift),
        )
        return {k: v for k, v in values if v is not None}

    def scoring_arguments(self) -> dict[str, Any]:
        """The cross-validated scoring's arguments, the same for every method that scores
        (:class:`~demosift.clean.LowConfidenceCorrection`, ``AutoClean``).
        """
        return dict(
            n_folds=self.n_folds,
            group_by=self.group_by,
            make_policy=self.policy,
            train_kwargs=self.train_kwargs,
            normalisation=self.normalisation,
            holdout_test_fold=self.holdout_test_fold,
            seed=self.seed,
            scorer_capacity=self.scorer_capacity,
        )

    def method(self, **changes: Any) -> Any:
        """A :class:`~demosift.clean.LowConfidenceCorrection` with these settings.

        ``changes`` sets its other arguments (``treatment``, ``expert``, ``progress``...).
        """
        from demosift.clean.confidence import LowConfidenceCorrection

        params: dict[str, Any] = dict(
            self.scoring_arguments(), threshold=self.threshold_rule, treatment="none"
        )
        params.update(changes)
        return LowConfidenceCorrection(**params)


@dataclass(frozen=True)
class TreatmentConfig(Config):
    """What low-confidence correction does with the flagged frames, and who corrects them."""

    treatment: str = field(
        default="expert",
        metadata=option("--treatment", help="LCC treatment: expert, robot, remove or select."),
    )
    corrections: Path | None = field(
        default=None,
        metadata=option(
            "--corrections", help="Corrections file (.json/.sqlite) for expert or select."
        ),
    )
    oracle: bool = field(
        default=False,
        metadata=option("--oracle", help="Use the simulator's expert (simulated datasets only)."),
    )
    gaps: str = field(
        default="split",
        metadata=option(
            "--gaps",
            help="Frames removed inside an episode: split it there (default; sequence windows "
            "never span the cut) or mask (keep them, sample_weight 0).",
        ),
    )

    def __post_init__(self) -> None:
        _choose("--treatment", self.treatment, LCC_TREATMENTS)
        _choose("--gaps", self.gaps, ("split", "mask"))
        if self.corrections is not None and self.oracle:
            raise ConfigError("choose --corrections FILE or --oracle, not both")

    def check(self) -> None:
        """Fail when the treatment lacks who corrects the frames (only needed with --lcc)."""
        if self.treatment == "select" and self.corrections is None:
            raise ConfigError("--treatment select needs --corrections FILE (the reviewer's)")
        if self.treatment == "expert" and self.corrections is None and not self.oracle:
            raise ConfigError(
                "--treatment expert needs --corrections FILE (from `demosift review`) or "
                "--oracle (simulated data); or choose --treatment robot, remove or select"
            )

    def method_arguments(self, demos: Any = None) -> dict[str, Any]:
        """``treatment``, ``expert`` and ``reviewer`` for LowConfidenceCorrection.

        ``demos`` (when given) is checked against ``--oracle``: the simulator's expert only
        knows its own environment.
        """
        self.check()
        expert = reviewer = None
        if self.treatment == "select":
            from demosift.clean.treatments import CorrectionsExpert

            reviewer = CorrectionsExpert(self.corrections)
        elif self.treatment == "expert":
            expert = self._expert(demos)
        return {
            "treatment": self.treatment,
            "expert": expert,
            "reviewer": reviewer,
            "gaps": self.gaps,
        }

    def _expert(self, demos: Any) -> Any:
        if self.corrections is not None:
            from demosift.clean.treatments import CorrectionsExpert

            return CorrectionsExpert(self.corrections)
        from demosift.sim import EXPERTS, make_expert

        env_id = "demosift/PartExtraction-v0" if demos is None else demos.attrs.get("env_id")
        if env_id not in EXPERTS:
            raise ConfigError(
                "--oracle is a simulator's scripted expert; this dataset's env_id is "
                f"{env_id!r}, and only {sorted(EXPERTS)} have one. Use --corrections"
            )
        try:
            return make_expert(env_id)
        except ImportError as exc:
            raise ConfigError(f"the simulator's expert is not available ({exc})") from None


@dataclass(frozen=True)
class JitterConfig(Config):
    """Jitter correction (Chuck et al. 2017, Algorithm 2): a Butterworth low-pass per trajectory."""

    cutoff_hz: float = field(
        default=0.2, metadata=option("--cutoff-hz", help="Low-pass cutoff in Hz.")
    )
    order: int = field(default=5, metadata=option("--order", help="Butterworth filter order."))
    cutoff_meaning: str = field(
        default="single_pass",
        metadata=option(
            "--cutoff-meaning",
            help="single_pass: one pass is -3 dB at the cutoff (paper); zero_phase: the "
            "forward-backward result is.",
        ),
    )
    causal: bool = field(
        default=False,
        metadata=option("--causal", help="Causal filtering (delays controls)."),
    )
    exclude: tuple[str, ...] = field(
        default=(),
        metadata=option(
            "--exclude", help="Action dimension not to filter (repeatable).", type=list[str]
        ),
    )
    normalisation: str = _normalisation_field()

    def __post_init__(self) -> None:
        object.__setattr__(self, "exclude", tuple(self.exclude))
        _choose("--cutoff-meaning", self.cutoff_meaning, CUTOFF_MEANINGS)
        _choose("--normalisation", self.normalisation, NORMALISATIONS)

    def method(self, **changes: Any) -> Any:
        """A :class:`~demosift.clean.JitterCorrection` with these settings."""
        from demosift.clean.jitter import JitterCorrection

        params: dict[str, Any] = dict(
            order=self.order,
            cutoff_hz=self.cutoff_hz,
            zero_phase=not self.causal,
            exclude=self.exclude,
            cutoff_meaning=self.cutoff_meaning,
            normalisation=self.normalisation,
        )
        params.update(changes)
        return JitterCorrection(**params)


@dataclass(frozen=True)
class TargetedJitterConfig(Config):
    """Targeted jitter repair: only frames with energy above the task's own band, checked."""

    force: bool = field(
        default=False,
        metadata=option(
            "--jitter-force",
            help="With --jitter-targeted: write the repair even when the held-out check finds "
            "it harmful.",
        ),
    )
    detector: str = field(
        default="response",
        metadata=option(
            "--jitter-detector",
            help="With --jitter-targeted: response (default: deviation from the controls of "
            "the next response time, read from the data; flags split by a two-component "
            "mixture, so they stay sane where most frames are jittery), band (energy above the "
            "task's band) or lead (deviation from the control given --reaction-delay seconds "
            "later).",
        ),
    )
    flag_rule: str = field(
        default="auto",
        metadata=option(
            "--jitter-flag-rule",
            help="With --jitter-targeted: how scores become flags. auto (default: the "
            "detector's own; mixture for response, null for band and lead), mixture (first "
            "test whether the controls carry jitter at all, a frame-to-frame remnant or "
            "oscillating bursts; if so, split the deviations by a two-component mixture; "
            "otherwise flag nothing), split (the mixture without that test: it always splits, "
            "even data without jitter) or null (what a frame without jitter exceeds 1% of the "
            "time, from the lower half of the scores).",
        ),
    )
    reaction_delay: float = field(
        default=0.3,
        metadata=option(
            "--reaction-delay",
            help="With --jitter-detector lead: the operators' reaction delay in seconds "
            "(default 0.3).",
            needs=("--jitter-detector=lead",),
        ),
    )
    check_alpha: float = field(
        default=0.05,
        metadata=option(
            "--jitter-check-alpha",
            help="With --jitter-targeted: the held-out check refuses the repair when a "
            "one-sided paired test over episodes finds it worse at this level (default 0.05).",
        ),
    )
    seed: int = _seed_field()

    def __post_init__(self) -> None:
        from demosift.clean.jitter_targeted import DETECTORS, FLAG_RULES

        _choose("--jitter-detector", self.detector, DETECTORS)
        _choose("--jitter-flag-rule", self.flag_rule, ("auto", *FLAG_RULES))
        if not self.reaction_delay > 0:
            raise ConfigError(f"--reaction-delay must be positive, got {self.reaction_delay}")
        if not 0 < self.check_alpha < 1:
            raise ConfigError(f"--jitter-check-alpha must lie in (0, 1), got {self.check_alpha}")

    def method(self, **changes: Any) -> Any:
        """A :class:`~demosift.clean.jitter_targeted.TargetedJitterCorrection`; the control rate
        is the dataset's (``clean --control-hz`` sets it on the dataset).
        """
        from demosift.clean.jitter_targeted import TargetedJitterCorrection

        params: dict[str, Any] = dict(
            force=self.force,
            detector=self.detector,
            flag_rule=None if self.flag_rule == "auto" else self.flag_rule,
            reaction_delay=self.reaction_delay,
            check_alpha=self.check_alpha,
            seed=self.seed,
        )
        params.update(changes)
        return TargetedJitterCorrection(**params)


CBF_RULES = {
    "median": "components",
    "majority": "majority",
    "outlier": "outlier",
    "gamma_null": "gamma_null",
}
"""``--cbf-rule`` -> :class:`~demosift.clean.CoherenceFilter` ``set_rule``."""


@dataclass(frozen=True)
class CoherenceConfig(Config):
    """Coherence-based filtering (Remy et al.): keep the largest set of coherent episodes."""

    mark: bool = field(
        default=False,
        metadata=option(
            "--cbf-mark", help="With --cbf: keep every episode, write filter keys instead."
        ),
    )
    rule: str = field(
        default="median",
        metadata=option(
            "--cbf-rule",
            help="median: the paper's rule (pairs at or below the median D are coherent; "
            "sets are joined through any shared episode); majority: each episode must be "
            "coherent with a majority of its set; outlier: no graph, an episode is dropped "
            "when its mean dissimilarity to the others exceeds the median by 3 scaled MADs; "
            "gamma_null: no graph, an episode is dropped when its mean dissimilarity is "
            "improbable (p < 0.05 / episodes) under a Gamma fitted to the lower half of the "
            "episodes' mean dissimilarities (keeps clean data whole more often; "
            "docs/results/remy2009).",
        ),
    )
    statistic: str = field(
        default="ks2d",
        metadata=option(
            "--cbf-statistic",
            help="ks2d: the paper's 2-D KS statistic of the (sensing, action) frames; phase: "
            "the distance of the episodes resampled to a common phase (sees when an episode "
            "does what it does; demosift.stats.phase).",
        ),
    )
    seed: int = _seed_field()
    graph: str = field(
        default="all",
        metadata=option(
            "--cbf-graph",
            help="all: test every pair of episodes (the paper); knn: only each episode's "
            "nearest episodes, for large datasets (demosift.stats.ks_graph).",
        ),
    )
    n_neighbors: int = field(
        default=10,
        metadata=option(
            "--cbf-neighbors",
            help="With --cbf-graph knn: episodes tested per episode.",
            needs=("--cbf-graph=knn",),
        ),
    )
    sensing: tuple[str, ...] = field(
        default=("state",),
        metadata=option(
            "--cbf-key",
            help="With --cbf: the observation(s) compared beside the actions (repeatable; "
            "default state; an image key is reduced to its principal components, so "
            "image-only data: --cbf-key image).",
            type=list[str],
        ),
    )

    def __post_init__(self) -> None:
        sensing = (self.sensing,) if isinstance(self.sensing, str) else tuple(self.sensing)
        object.__setattr__(self, "sensing", sensing)
        if not sensing:
            raise ConfigError("--cbf-key needs at least one observation key")
        _choose("--cbf-graph", self.graph, ("all", "knn"))
        _choose("--cbf-rule", self.rule, tuple(CBF_RULES))
        from demosift.clean.coherence import STATISTICS

        _choose("--cbf-statistic", self.statistic, STATISTICS)
        if self.statistic == "phase" and self.graph == "knn":
            raise ConfigError("--cbf-graph knn needs --cbf-statistic ks2d")
        if self.graph == "knn" and self.rule != "median":
            raise ConfigError(
                f"--cbf-graph knn forms its sets as connected components (the median rule); "
                f"--cbf-rule {self.rule} needs --cbf-graph all"
            )

    def method(self, **changes: Any) -> Any:
        """A :class:`~demosift.clean.CoherenceFilter` with these settings."""
        from demosift.clean.coherence import CoherenceFilter

        params: dict[str, Any] = dict(
            sensing=self.sensing[0] if len(self.sensing) == 1 else list(self.sensing),
            mode="mark" if self.mark else "drop",
            set_rule=CBF_RULES[self.rule],
            statistic=self.statistic,
            seed=self.seed,
            graph=self.graph,
            n_neighbors=self.n_neighbors,
        )
        params.update(changes)
        return CoherenceFilter(**params)

    def check_keys(self, demos: Any) -> None:
        """Fail, naming ``--cbf-key`` and the dataset's observations, when a key is not one
        (before any other step runs; :func:`~demosift.clean.coherence.check_sensing_keys`).
        """
        from demosift.clean.coherence import check_sensing_keys

        check_sensing_keys(demos, self.sensing)
