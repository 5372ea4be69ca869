"""demosift: find and repair the mistakes in human robot demonstrations.

Start with :func:`load` and :class:`Demonstrations`; cleaning methods live in
:mod:`demosift.clean`, simulators in :mod:`demosift.sim` (their gymnasium ids are registered
on import), the papers' experiments in :mod:`demosift.experiments`.
"""

from demosift._version import __version__
from demosift.data import Demonstrations, Episode, load, save
from demosift.errors import ConfigError, DatasetError, DemosiftError, FormatError
from demosift.sim import register_environments

# gymnasium ids (demosift/PartExtraction-v0, ...) work after `import demosift`, as
# gymnasium-robotics' and Meta-World's do after theirs; string entry points keep it cheap
register_environments()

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
