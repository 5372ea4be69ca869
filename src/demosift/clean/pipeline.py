"""Run cleaning methods one after another with one combined report list.

The paper (Chuck et al. 2017, section VI-C) applies low-confidence correction first and jitter
correction second, "because smoothing might increase the complexity of providing human
corrections"; any order is allowed here. Each step sees the previous step's output, so a step
after a removal treatment sees the shortened episodes (a filter then runs across the gap).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from demosift.clean.base import CleaningResult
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
    ) -> CleaningResult:
        """Apply every step in order; reports of all steps, in order, in one list.

        Parameters
        ----------
        demos
            The input dataset (never modified).
        on_step
            Optional callback ``on_step(i, step)`` called before step ``i`` runs.
        """
        self._check()
        reports = []
        current = demos
        for i, step in enumerate(self.steps):
            if on_step is not None:
                on_step(i, step)
            result = step.clean(current)
            current = result.demos
            reports.extend(result.reports)
        return CleaningResult(current, reports)

    def get_params(self) -> dict[str, Any]:
        return {"steps": list(self.steps)}

    def __repr__(self) -> str:
        return f"Pipeline([{', '.join(repr(s) for s in self.steps)}])"
