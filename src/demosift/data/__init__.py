"""The data model (:class:`Demonstrations`, :class:`Episode`), validation and file formats."""

from demosift.data.demonstrations import Demonstrations, Episode
from demosift.data.frames import ConcatFrames
from demosift.data.io import detect_format, load, save
from demosift.data.validation import DatasetWarning, validate

__all__ = [
    "ConcatFrames",
    "DatasetWarning",
    "Demonstrations",
    "Episode",
    "detect_format",
    "load",
    "save",
    "validate",
]
