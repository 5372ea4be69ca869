"""Cleaning methods, one module each, all with the face of :class:`CleaningMethod`.

- :class:`JitterCorrection` (:mod:`demosift.clean.jitter`): Butterworth low-pass per trajectory.
- :class:`LowConfidenceCorrection` (:mod:`demosift.clean.confidence`): cross-validated error,
  threshold, treatment.
- Treatments (:mod:`demosift.clean.treatments`): remove / select / robot / expert, the
  :class:`Expert` protocol and :class:`CorrectionsExpert`.
- :class:`Pipeline` (:mod:`demosift.clean.pipeline`): methods in order, one report list.
"""

from demosift.clean.base import CleaningMethod, CleaningResult, IssueReport
from demosift.clean.confidence import (
    LowConfidenceCorrection,
    action_scale,
    cv_scores,
    low_confidence_frames,
    rethreshold,
)
from demosift.clean.jitter import JitterCorrection, butterworth_sos, filter_episodes
from demosift.clean.pipeline import Pipeline
from demosift.clean.treatments import (
    CorrectionsExpert,
    Expert,
    apply_treatment,
    remove_flagged,
    remove_selected,
    replace_with_expert,
    replace_with_robot,
)

__all__ = [
    "CleaningMethod",
    "CleaningResult",
    "CorrectionsExpert",
    "Expert",
    "IssueReport",
    "JitterCorrection",
    "LowConfidenceCorrection",
    "Pipeline",
    "action_scale",
    "apply_treatment",
    "butterworth_sos",
    "cv_scores",
    "filter_episodes",
    "low_confidence_frames",
    "remove_flagged",
    "remove_selected",
    "replace_with_expert",
    "replace_with_robot",
    "rethreshold",
]
