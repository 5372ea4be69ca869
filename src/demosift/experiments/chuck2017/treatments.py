"""The treatments of one operator's demonstrations, as a registry of runners.

A treatment is a function ``run(context) -> Demonstrations`` registered under a name with
:func:`register_treatment`; the experiment trains and evaluates a policy on what every
configured treatment returns. A runner reads what it needs from its
:class:`TreatmentContext` (the operator's data, the data seed's low-confidence scores, the
task's expert, other treatments' results, all computed once and shared).

Adding a variant is one decorated function here (or in any module imported before the
configuration is built)::

    @register_treatment("lcc_knee", "LCC (knee)", needs_scores=True)
    def _lcc_knee(ctx):
        return ctx.lcc("expert", threshold="knee").treat(ctx.op, ctx.report).demos

Registered (names used in results):

============== ==============================================================================
baseline       the raw demonstrations
jitter         JC: 5th-order Butterworth low-pass on each trajectory's controls (0.2 Hz)
lcc            LCC: flagged frames corrected by the expert (the simulator's oracle)
combined       LCC then JC (the paper's order)
lcc_remove     R-A: flagged frames removed
lcc_select     R-S: a simulated reviewer removes the flagged frames it judges wrong
lcc_robot      Robot: flagged frames take the cross-validated policy's control
cbf            coherence-based filtering (Remy et al.): train on the largest candidate set
oracle         every frame relabelled by the expert (an upper bound on cleaning)
jitter_targeted  only the frames with energy above the task's band, filtered without smearing
               deliberate switches, refused when a held-out check finds it harmful
               (:class:`~demosift.clean.jitter_targeted.TargetedJitterCorrection`)
jitter_targeted_forced  the same repair written even where the check refuses it (measures
               the check)
jitter@<hz>    jitter correction at another cutoff (the cutoff sweep; not registered, derived)
============== ==============================================================================
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError

if TYPE_CHECKING:
    from demosift.clean.base import CleaningResult, IssueReport
    from demosift.experiments.chuck2017.config import Chuck2017Config

Runner = Callable[["TreatmentContext"], Demonstrations]


@dataclass(frozen=True)
class Treatment:
    """A registered treatment: its ``name``, report ``label`` and ``run(context)``.

    ``needs_scores`` says the runner reads the data seed's low-confidence report (the run then
    cross-validates every operator first). ``by_default`` False: a diagnostic (it measures another
    treatment) that runs only when named, not in the default list.
    """

    name: str
    label: str
    run: Runner
    needs_scores: bool = False
    by_default: bool = True


TREATMENTS: dict[str, Treatment] = {}
"""Every registered treatment, in registration order (the order of tables and figures)."""


def register_treatment(
    name: str, label: str, *, needs_scores: bool = False, by_default: bool = True
) -> Callable[[Runner], Runner]:
    """Register the decorated ``run(context) -> Demonstrations`` as treatment ``name``."""

    def decorate(run: Runner) -> Runner:
        if name in TREATMENTS or "@" in name:
            raise ConfigError(f"treatment {name!r} is already registered or contains '@'")
        TREATMENTS[name] = Treatment(name, label, run, needs_scores, by_default)
        return run

    return decorate


def sweep_name(cutoff_hz: float) -> str:
    """Treatment name of a cutoff-sweep entry, e.g. ``jitter@0.4``."""
    return f"jitter@{cutoff_hz:g}"


def is_sweep(name: str) -> bool:
    """Whether ``name`` is a cutoff-sweep entry (``jitter@<hz>``)."""
    return name.startswith("jitter@")


def get_treatment(name: str) -> Treatment:
    """The treatment ``name``: a registered one, or a ``jitter@<hz>`` sweep entry."""
    if is_sweep(name):
        cutoff = float(name.split("@", 1)[1])
        return Treatment(name, f"JC {cutoff:g} Hz", lambda ctx: ctx.jitter(cutoff).demos)
    if name not in TREATMENTS:
        raise ConfigError(f"unknown treatment {name!r}; choose from {tuple(TREATMENTS)}")
    return TREATMENTS[name]


def treatment_labels() -> dict[str, str]:
    """Report label of every registered treatment."""
    return {name: t.label for name, t in TREATMENTS.items()}


def needs_scores(names: Any) -> bool:
    """Whether any of the treatments ``names`` reads the low-confidence report."""
    return any(get_treatment(n).needs_scores for n in names)


@dataclass
class TreatmentContext:
    """What the treatment runners of one operator share; each piece is computed once.

    Attributes
    ----------
    config
        The experiment's configuration.
    op
        The operator's raw demonstrations (with a ``source_row`` annotation).
    data_seed
        The data seed (seeds coherence filtering).
    report
        The operator's rows of the data seed's low-confidence report, flagged with the threshold
        computed over all operators; ``None`` when no treatment needs scores.
    expert
        The task's scripted expert.
    reports
        Reports that runners produced (``"cbf"``: the coherence filter's), for the metrics.
    same_as
        Treatment -> the other treatment whose very dataset its runner handed back (the result
        provably equal), for the metrics.
    """

    config: Chuck2017Config
    op: Demonstrations
    data_seed: int
    report: IssueReport | None
    expert: Any
    reports: dict[str, IssueReport] = field(default_factory=dict)
    same_as: dict[str, str] = field(default_factory=dict)
    _memo: dict[Any, Any] = field(default_factory=dict, repr=False)
    auto: tuple[Any, dict[str, float]] | None = None
    """The operator's every-frame scores and the pooled segment thresholds (auto treatments)."""

    def treated(self, name: str) -> Demonstrations:
        """The dataset of treatment ``name`` (run once, then shared)."""
        key = ("treated", name)
        if key not in self._memo:
            self._memo[key] = get_treatment(name).run(self)
        return self._memo[key]

    def jitter(self, cutoff_hz: float | None = None) -> CleaningResult:
        """Jitter correction of the raw data at ``cutoff_hz`` (default: the configured one)."""
        from demosift.clean.jitter import JitterCorrection

        cutoff = self.config.cutoff_hz if cutoff_hz is None else float(cutoff_hz)
        key = ("jitter", cutoff)
        if key not in self._memo:
            jc = JitterCorrection(order=self.config.filter_order, cutoff_hz=cutoff)
            self._memo[key] = jc.clean(self.op)
        return self._memo[key]

    def lcc(self, treatment: str, **changes: Any) -> Any:
        """Low-confidence correction with ``treatment``, flagging what the pooled threshold did."""
        from demosift.experiments.chuck2017.run import low_confidence_method
        from demosift.stats.thresholds import AbsoluteThreshold

        if self.report is None:
            raise ConfigError("LCC treatments need the data seed's low-confidence report")
        threshold = AbsoluteThreshold(float(self.report.info["threshold"]))
        params = {"threshold": threshold, "treatment": treatment, **changes}
        return low_confidence_method(self.config, self.data_seed, self.expert, **params)

    def lcc_treat(self, treatment: str) -> Demonstrations:
        """The operator's data with the flagged frames given ``treatment``."""
        return self.lcc(treatment).treat(self.op, self.report).demos


# ------------------------------------------------------------------ the paper's treatments
@register_treatment("baseline", "Baseline")
def _baseline(ctx: TreatmentContext) -> Demonstrations:
    return ctx.op


@register_treatment("jitter", "JC")
def _jitter(ctx: TreatmentContext) -> Demonstrations:
    return ctx.jitter().demos


@register_treatment("lcc", "LCC (expert)", needs_scores=True)
def _lcc_expert(ctx: TreatmentContext) -> Demonstrations:
    return ctx.lcc_treat("expert")


@register_treatment("combined", "LCC + JC", needs_scores=True)
def _combined(ctx: TreatmentContext) -> Demonstrations:
    from demosift.clean.jitter import JitterCorrection

    jc = JitterCorrection(order=ctx.config.filter_order, cutoff_hz=ctx.config.cutoff_hz)
    return jc.clean(ctx.treated("lcc")).demos


@register_treatment("lcc_remove", "R-A", needs_scores=True)
def _lcc_remove(ctx: TreatmentContext) -> Demonstrations:
    return ctx.lcc_treat("remove")


@register_treatment("lcc_select", "R-S", needs_scores=True)
def _lcc_select(ctx: TreatmentContext) -> Demonstrations:
    return ctx.lcc_treat("select")


@register_treatment("lcc_robot", "Robot", needs_scores=True)
def _lcc_robot(ctx: TreatmentContext) -> Demonstrations:
    return ctx.lcc_treat("robot")


@register_treatment("cbf", "CBF")
def _cbf(ctx: TreatmentContext) -> Demonstrations:
    from demosift.clean.coherence import CoherenceFilter

    result = CoherenceFilter(seed=ctx.data_seed, n_jobs=1).clean(ctx.op)
    ctx.reports["cbf"] = result.report
    return result.demos


@register_treatment("oracle", "Oracle relabel")
def _oracle(ctx: TreatmentContext) -> Demonstrations:
    rows = np.arange(ctx.op.n_frames)
    return ctx.op.with_actions(
        ctx.expert.correct(ctx.op, rows), step={"step": "oracle_relabel", "expert": "scripted"}
    )


@register_treatment("jitter_targeted", "JC targeted")
def _jitter_targeted(ctx: TreatmentContext) -> Demonstrations:
    from demosift.clean.jitter_targeted import TargetedJitterCorrection

    result = TargetedJitterCorrection(seed=ctx.data_seed).clean(ctx.op)
    ctx.reports["jitter_targeted"] = result.report
    return result.demos


@register_treatment("jitter_targeted_forced", "JC targeted (forced)", by_default=False)
def _jitter_targeted_forced(ctx: TreatmentContext) -> Demonstrations:
    """The targeted repair, written even where its do-no-harm check refuses it (measures it)."""
    from demosift.clean.jitter_targeted import TargetedJitterCorrection

    return TargetedJitterCorrection(seed=ctx.data_seed, force=True).clean(ctx.op).demos


def simulated_reviewer(expert: Any, tolerance: float) -> Callable[[Demonstrations, Any], Any]:
    """R-S's reviewer: looks at each flagged frame and removes it when the demonstrated control
    is clearly not what an expert would do there (squared distance > ``tolerance``).
    """
    from demosift.clean.action_error import squared_error

    def review(demos: Demonstrations, rows: Any) -> np.ndarray:
        rows = np.asarray(rows, dtype=np.int64)
        return squared_error(demos.actions[rows], expert.correct(demos, rows)) > tolerance

    return review
