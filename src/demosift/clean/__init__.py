"""Cleaning methods, one module each, all with the face of :class:`CleaningMethod`."""

from demosift.clean.base import CleaningMethod, CleaningResult, IssueReport

__all__ = ["CleaningMethod", "CleaningResult", "IssueReport"]
