"""demosift: find and repair the mistakes in human robot demonstrations.

Start with :func:`load` and :class:`Demonstrations`; cleaning methods live in
:mod:`demosift.clean`, simulators in :mod:`demosift.sim` (their gymnasium ids are registered
on import), the papers' experiments in :mod:`demosift.experiments`; :func:`find_issues` runs
every detector on a dataset.
"""

from demosift._version import __version__
from demosift.data import Demonstrations, Episode, load, save
from demosift.errors import ConfigError, DatasetError, DemosiftError, FormatError
from demosift.sim import register_environments

# gymnasium ids (demosift/PartExtraction-v0, ...) work after `import demosift`, as
# gymnasium-robotics' and Meta-World's do after theirs; string entry points keep it cheap
register_environments()


def __getattr__(name: str):
    if name == "find_issues":  # imported on first use: it pulls in the cleaning methods
        from demosift.clean.issues import find_issues

        return find_issues
    raise AttributeError(f"module 'demosift' has no attribute {name!r}")


__all__ = [
    "ConfigError",
    "DatasetError",
    "DemosiftError",
    "Demonstrations",
    "Episode",
    "FormatError",
    "find_issues",
    "__version__",
    "load",
    "save",
]
