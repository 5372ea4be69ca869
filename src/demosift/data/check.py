"""Read a whole dataset, images included, and list every problem found (``info --check``).

A normal load stops at the first inconsistency and reads images only when asked. A check reads
everything and keeps going where it can: each episode of an HDF5 file is checked on its own,
and after a successful load every lazily read array (HDF5 images, LeRobot PNG frames) is read
episode by episode, so one corrupt frame per episode is reported for every such episode. Dataset
warnings (actions outside the bounds, irregular timestamps, ...) are collected too.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from demosift.errors import DemosiftError

if TYPE_CHECKING:
    from demosift.data.demonstrations import Demonstrations


@dataclass
class CheckReport:
    """What :func:`check_dataset` found.

    Attributes
    ----------
    problems
        One line per problem (each a :class:`~demosift.errors.DemosiftError` message).
    warnings
        One line per dataset warning.
    frames_read
        Frames of lazily stored arrays that were read and decoded.
    demos
        The loaded dataset, or None when it could not be loaded.
    """

    path: Path
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    frames_read: int = 0
    demos: Demonstrations | None = None

    @property
    def ok(self) -> bool:
        return not self.problems


def check_dataset(
    path: str | Path,
    format: str | None = None,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> CheckReport:
    """Load ``path`` and read every array in it; return all problems found.

    Parameters
    ----------
    path
        Any dataset :func:`demosift.load` reads.
    format
        Skip detection.
    progress
        Called as ``progress(episodes_checked, n_episodes)`` while lazy arrays are read.
    """
    from demosift.data.io import detect_format, load

    path = Path(path)
    report = CheckReport(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            fmt = format or detect_format(path)
            demos = load(path, format=fmt)
        except DemosiftError as exc:
            report.problems.append(str(exc))
            if format == "hdf5" or (format is None and path.suffix.lower() in (".h5", ".hdf5")):
                from demosift.data.formats import hdf5

                more = [p for p in hdf5.episode_problems(path) if p not in report.problems]
                report.problems.extend(more)
            demos = None
        if demos is not None:
            report.demos = demos
            _read_lazy(demos, report, progress)
    report.warnings = [str(w.message) for w in caught]
    return report


def _read_lazy(
    demos: Demonstrations, report: CheckReport, progress: Callable[[int, int], None] | None
) -> None:
    lazy = {k: v for k, v in demos.observations.items() if not isinstance(v, np.ndarray)}
    if not lazy:
        return
    for i, sl in enumerate(demos.episode_slices()):
        for arr in lazy.values():
            try:
                report.frames_read += len(arr[sl.start : sl.stop])
            except DemosiftError as exc:
                report.problems.append(str(exc))
        if progress is not None:
            progress(i + 1, demos.n_episodes)
