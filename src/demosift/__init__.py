"""demosift: find and repair the mistakes in human robot demonstrations.

Start with :func:`load` and :class:`Demonstrations`; cleaning methods live in
:mod:`demosift.clean`, simulators in :mod:`demosift.sim`, the papers' experiments in
:mod:`demosift.experiments`.
"""

from demosift._version import __version__
from demosift.data import Demonstrations, Episode, load, save
from demosift.errors import ConfigError, DatasetError, DemosiftError, FormatError

__all__ = [
    "ConfigError",
    "DatasetError",
    "DemosiftError",
    "Demonstrations",
    "Episode",
    "FormatError",
    "__version__",
    "load",
    "save",
]
