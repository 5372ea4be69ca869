"""The one progress protocol of demosift: ``progress(done, total, stage)``.

The library stays quiet unless asked: long-running functions take an optional ``progress``
callback and call it as ``progress(done, total, stage)`` where ``done`` of ``total`` units of
work are finished and ``stage`` names what is running (``"training fold policies"``,
``"rollouts"``, ...). A callback written for two arguments still works where a function calls
it as ``progress(done, total)``; use :func:`report` to call a callback that may be ``None``.
The CLI draws these calls as rich progress bars (:func:`demosift.cli.progress.progress_bar`).
"""

from __future__ import annotations

from typing import Protocol


class Progress(Protocol):
    """``progress(done, total, stage="")``: ``done`` of ``total`` units finished in ``stage``."""

    def __call__(self, done: int, total: int | None, stage: str = "") -> None: ...


def report(progress: Progress | None, done: int, total: int | None, stage: str = "") -> None:
    """Call ``progress(done, total, stage)`` when a callback was given."""
    if progress is not None:
        progress(done, total, stage)
