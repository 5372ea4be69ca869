"""One rich progress bar for every long CLI command, fed by the library's progress protocol.

The library calls ``progress(done, total, stage)`` (:mod:`demosift.progress`); this module draws
those calls on stderr, so stdout stays clean for tables and JSON.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from demosift.progress import Progress


@contextmanager
def progress_bar(
    description: str, enabled: bool = True, *, per_stage: bool = False
) -> Iterator[Progress]:
    """Yield a ``progress(done, total, stage="")`` callback drawing a bar with count, elapsed and
    remaining time; a no-op callback when not ``enabled``.

    Parameters
    ----------
    description
        The bar's label until a call names a stage.
    enabled
        False yields a callback that draws nothing.
    per_stage
        One bar per stage name (``"training"``, ``"rollouts"``...) instead of one bar whose
        label follows the latest stage. On that one bar a stage that starts below the count
        already shown (a new stage of its own, e.g. ``--scorer-capacity auto``'s choice of
        network before the rounds) closes the bar and opens the next: a bar never goes back.
    """
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.progress import Progress as RichProgress

    from demosift.cli import err_console

    if not enabled:
        yield lambda done, total, stage="": None
        return
    with RichProgress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        transient=False,
    ) as bar:
        tasks: dict[str, int] = {}
        main = None if per_stage else bar.add_task(description, total=None)
        shown = {"done": 0, "stage": ""}

        def update(done: int, total: int | None, stage: str = "") -> None:
            nonlocal main
            if main is not None:
                if done < shown["done"] and stage != shown["stage"]:
                    bar.stop_task(main)
                    main = bar.add_task(stage or description, total=total)
                shown.update(done=done, stage=stage)
                bar.update(main, completed=done, total=total, description=stage or description)
                return
            name = stage or description
            if name not in tasks:
                tasks[name] = bar.add_task(name, total=total)
            bar.update(tasks[name], completed=done, total=total)

        yield update
