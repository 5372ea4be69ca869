"""Cleaning methods, one module each, all with the face of :class:`CleaningMethod`.

- :class:`JitterCorrection` (:mod:`demosift.clean.jitter`): Butterworth low-pass per trajectory.
- :class:`TargetedJitterCorrection` (:mod:`demosift.clean.jitter_targeted`): only detected jitter
  repaired, switches kept sharp, a held-out check refuses harmful repairs.
- :class:`LowConfidenceCorrection` (:mod:`demosift.clean.confidence`): cross-validated error,
  threshold, treatment.
- Treatments (:mod:`demosift.clean.treatments`): remove / select / robot / expert, the
  :class:`Expert` protocol and :class:`CorrectionsExpert`.
- :class:`IdleTrim` (:mod:`demosift.clean.idle`): idle starts and ends of episodes trimmed.
- :class:`Pipeline` (:mod:`demosift.clean.pipeline`): methods in order, one report list.
- :func:`find_issues` (:mod:`demosift.clean.issues`): every registered detector on a dataset,
  joined on stable ids (cleanlab's ``Datalab.find_issues``).
- Configuration dataclasses (:mod:`demosift.clean.config`): the settings the CLI exposes.
"""

from demosift.clean.base import CleaningMethod, CleaningResult, IssueReport

# The methods import scipy.signal, torch and numba; load them on first use so that light
# users of this package (the review server reading corrections) start quickly (PEP 562).
_LAZY = {
    "LowConfidenceCorrection": "confidence",
    "action_scale": "action_error",
    "cv_scores": "confidence",
    "low_confidence_frames": "confidence",
    "rethreshold": "confidence",
    "JitterCorrection": "jitter",
    "TargetedJitterCorrection": "jitter_targeted",
    "butterworth_sos": "jitter",
    "filter_episodes": "jitter",
    "Pipeline": "pipeline",
    "CorrectionsExpert": "treatments",
    "Expert": "treatments",
    "apply_treatment": "treatments",
    "remove_flagged": "treatments",
    "remove_selected": "treatments",
    "replace_with_expert": "treatments",
    "replace_with_robot": "treatments",
    "CoherenceFilter": "coherence",
    "IdleTrim": "idle",
    "find_issues": "issues",
    "Issues": "issues",
    "register_method": "issues",
    "ScoringConfig": "config",
    "TreatmentConfig": "config",
    "JitterConfig": "config",
    "CoherenceConfig": "config",
    "TreatScores": "pipeline",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f"demosift.clean.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'demosift.clean' has no attribute {name!r}")


__all__ = [
    "CleaningMethod",
    "CleaningResult",
    "CoherenceConfig",
    "CoherenceFilter",
    "CorrectionsExpert",
    "Expert",
    "IdleTrim",
    "IssueReport",
    "Issues",
    "JitterConfig",
    "JitterCorrection",
    "LowConfidenceCorrection",
    "Pipeline",
    "ScoringConfig",
    "TreatScores",
    "TreatmentConfig",
    "action_scale",
    "apply_treatment",
    "butterworth_sos",
    "cv_scores",
    "filter_episodes",
    "find_issues",
    "low_confidence_frames",
    "register_method",
    "remove_flagged",
    "remove_selected",
    "replace_with_expert",
    "replace_with_robot",
    "rethreshold",
]
