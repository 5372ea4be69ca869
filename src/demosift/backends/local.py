"""The local backend: tasks in this process (``n_jobs=1``) or in joblib worker processes."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from demosift.backends.base import Backend, TaskProgress
from demosift.errors import ConfigError


class LocalBackend(Backend):
    """Run tasks on this machine.

    Parameters
    ----------
    n_jobs
        1: one after another in this process (no pickling; in-memory datasets are passed as
        they are). More: that many joblib (loky) worker processes, results kept in order.
    """

    name = "local"

    def __init__(self, n_jobs: int = 1) -> None:
        if int(n_jobs) < 1:
            raise ConfigError(f"n_jobs must be at least 1, got {n_jobs}")
        self.n_jobs = int(n_jobs)

    @property
    def parallelism(self) -> int:
        return self.n_jobs

    @property
    def in_process(self) -> bool:
        """True when tasks run in this process (payloads are not copied)."""
        return self.n_jobs == 1

    def map(
        self,
        fn: Callable[[Any], Any],
        payloads: Sequence[Any],
        *,
        memory: int | None = None,
        progress: TaskProgress | None = None,
    ) -> list[Any]:
        """Run ``fn`` over ``payloads``; ``memory`` is ignored (one machine)."""
        total = len(payloads)
        out: list[Any] = []
        if self.n_jobs == 1 or total <= 1:
            for p in payloads:
                out.append(fn(p))
                if progress is not None:
                    progress(len(out), total)
            return out
        from joblib import Parallel, delayed

        stream = Parallel(n_jobs=min(self.n_jobs, total), backend="loky", return_as="generator")
        for result in stream(delayed(fn)(p) for p in payloads):
            out.append(result)
            if progress is not None:
                progress(len(out), total)
        return out

    def describe(self) -> dict[str, Any]:
        return {"backend": self.name, "n_jobs": self.n_jobs}
