"""Run cleaning methods one after another with one combined report list.

The paper (Chuck et al. 2017, section VI-C) applies low-confidence correction first and jitter
correction second, "because smoothing might increase the complexity of providing human
corrections"; any order is allowed here. Each step sees the previous step's output, so a step
after a removal treatment sees the shortened episodes (a filter then runs across the gap).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from demosift.clean.base import CleaningResult, IssueReport
from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError


class Pipeline:
    """Cleaning methods applied in order.

    Parameters
    ----------
    steps
        Objects with ``clean(demos) -> CleaningResult`` (cleaning methods or other pipelines).

    Examples
    --------
    >>> from demosift.clean import JitterCorrection, LowConfidenceCorrection, Pipeline
    >>> pipe = Pipeline([LowConfidenceCorrection(treatment="robot"), JitterCorrection()])
    >>> result = pipe.clean(demos)  # doctest: +SKIP
    >>> [r.method for r in result.reports]  # doctest: +SKIP
    ['low_confidence', 'jitter']
    """

    def __init__(self, steps: Sequence[Any]) -> None:
        self.steps = list(steps)

    def _check(self) -> None:
        if not self.steps:
            raise ConfigError("a Pipeline needs at least one step")
        for i, step in enumerate(self.steps):
            if not callable(getattr(step, "clean", None)):
                raise ConfigError(
                    f"pipeline step {i} ({step!r}) has no clean(demos) method; pass cleaning "
                    "methods such as JitterCorrection() or LowConfidenceCorrection()"
                )

    def clean(
        self,
        demos: Demonstrations,
        *,
        on_step: Callable[[int, Any], None] | None = None,
        after_step: Callable[[int, Any, Demonstrations, CleaningResult], None] | None = None,
    ) -> CleaningResult:
        """Apply every step in order; reports of all steps, in order, in one list.

        Parameters
        ----------
        demos
            The input dataset (never modified).
        on_step
            Optional callback ``on_step(i, step)`` called before step ``i`` runs.
        after_step
            Optional callback ``after_step(i, step, step_input, result)`` called after step
            ``i`` (to save or check what one step saw and produced).
        """
        self._check()
        reports = []
        current = demos
        for i, step in enumerate(self.steps):
            if on_step is not None:
                on_step(i, step)
            result = step.clean(current)
            if after_step is not None:
                after_step(i, step, current, result)
            current = result.demos
            reports.extend(result.reports)
        return CleaningResult(current, reports)

    def get_params(self) -> dict[str, Any]:
        return {"steps": list(self.steps)}

    def __repr__(self) -> str:
        return f"Pipeline([{', '.join(repr(s) for s in self.steps)}])"


class TreatScores:
    """A pipeline step that treats saved scores instead of scoring again.

    ``clean(demos)`` checks that ``report`` belongs to ``demos`` and returns
    ``method.treat(demos, report)``: the method's threshold and treatment applied to the saved
    scores, nothing retrained. The scores may be of ``scored``, the dataset the pipeline
    started from, when earlier steps only removed frames or episodes: the rows are then joined
    on the stable frame ids (so ``clean --cbf --lcc --scores S`` works after coherence
    filtering dropped episodes).

    Parameters
    ----------
    method
        A method with ``treat(demos, report)`` (:class:`~demosift.clean.LowConfidenceCorrection`).
    report
        The saved scores (:meth:`IssueReport.load`).
    source
        The scores file, named in errors.
    scored
        The dataset the scores were computed on, when it is not the step's input (the
        pipeline's input); checked against the fingerprint the scores file records.
    """

    def __init__(
        self,
        method: Any,
        report: IssueReport,
        source: str | Path | None = None,
        scored: Demonstrations | None = None,
    ) -> None:
        self.method = method
        self.report = report
        self.source = source
        self.scored = scored

    def clean(self, demos: Demonstrations) -> CleaningResult:
        return self.method.treat(demos, self.scores_for(demos))

    def scores_for(self, demos: Demonstrations) -> IssueReport:
        """The saved scores' rows for ``demos`` (a DatasetError when they belong elsewhere)."""
        check_scores_kind(self.report, self.source)
        if self.scored is not None and self.scored is not demos and self.report.ids is not None:
            check_scores_dataset(self.report, self.scored, self.source)
            return self.report.for_ids(demos.frame_ids, source=self.source, demos=demos)
        check_scores_dataset(self.report, demos, self.source)
        return self.report

    def __repr__(self) -> str:
        return f"TreatScores({self.method!r}, source={self.source!r})"


def check_scores_kind(report: IssueReport, path: str | Path | None) -> None:
    """Refuse a scores file that is not a frame-level low-confidence report."""
    from demosift.errors import DatasetError

    if report.method != "low_confidence" or report.level != "frame":
        raise DatasetError(
            f"--scores needs a low-confidence scores file; this is a {report.method!r} report",
            path=path,
        )


def check_scores_dataset(
    report: IssueReport, demos: Demonstrations, path: str | Path | None
) -> None:
    """Refuse scores whose recorded dataset fingerprint is not that of ``demos``."""
    from demosift.clean.corrections import dataset_fingerprint
    from demosift.errors import DatasetError

    expected = report.info.get("dataset_fingerprint")
    if expected and expected != dataset_fingerprint(demos):
        raise DatasetError(
            "the scores were computed on a different dataset (fingerprint "
            f"{expected}, this dataset {dataset_fingerprint(demos)}); score this dataset",
            path=path,
        )
