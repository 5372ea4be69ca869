"""The face every backend shares: :class:`Backend` and :func:`get_backend`."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from demosift.errors import ConfigError, did_you_mean

#: Backend names accepted by :func:`get_backend` (and ``--backend`` on the command line).
BACKEND_NAMES = ("local", "ray")

TaskProgress = Callable[[int, int], None]


class Backend:
    """Runs a module-level function over a list of payloads and returns the results in order.

    Subclasses implement :meth:`map`; :meth:`put` and :meth:`close` have defaults. A backend is
    a context manager (``with get_backend("ray") as b: ...`` closes what it started).
    """

    name = "backend"

    def map(
        self,
        fn: Callable[[Any], Any],
        payloads: Sequence[Any],
        *,
        memory: int | None = None,
        progress: TaskProgress | None = None,
    ) -> list[Any]:
        """``[fn(p) for p in payloads]``, possibly in parallel, in payload order.

        Parameters
        ----------
        fn
            A module-level function (workers import it by name).
        payloads
            One picklable argument per task.
        memory
            Bytes one task needs at most (Ray schedules by it; the local backend ignores it).
        progress
            Called as ``progress(tasks_done, n_tasks)`` as tasks finish.
        """
        raise NotImplementedError

    def put(self, obj: Any) -> Any:
        """A handle for a large argument shared by many tasks (default: the object itself)."""
        return obj

    @staticmethod
    def get(handle: Any) -> Any:
        """Inside a task: the object behind a :meth:`put` handle."""
        if type(handle).__name__ == "ObjectRef":
            import ray

            return ray.get(handle)
        return handle

    @property
    def parallelism(self) -> int:
        """How many tasks run at once (used to size task lists)."""
        return 1

    def describe(self) -> dict[str, Any]:
        """JSON-able description (for reports' ``info``)."""
        return {"backend": self.name}

    def close(self) -> None:
        """Release what this backend started (worker pools, a local Ray instance)."""

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def get_backend(
    backend: str | Backend = "local",
    *,
    n_jobs: int = 1,
    address: str | None = None,
    **options: Any,
) -> Backend:
    """A :class:`Backend` by name (an instance passes through unchanged).

    Parameters
    ----------
    backend
        ``"local"`` (this machine: in-process for ``n_jobs=1``, else joblib worker processes) or
        ``"ray"`` (a Ray cluster; needs ``pip install "demosift[ray]"``).
    n_jobs
        Local worker processes.
    address
        Ray only: ``"auto"`` (the running cluster), ``"HOST:PORT"`` of a head node, or None
        (the cluster in ``RAY_ADDRESS``, else a new single-machine instance).
    options
        Passed to the backend's class (:class:`~demosift.backends.ray.RayBackend`:
        ``max_retries``, ``num_cpus``, ...).
    """
    if isinstance(backend, Backend):
        return backend
    if backend == "local":
        if address is not None:
            raise ConfigError("address (--ray-address) applies to backend='ray' only")
        from demosift.backends.local import LocalBackend

        return LocalBackend(n_jobs=n_jobs, **options)
    if backend == "ray":
        from demosift.backends.ray import RayBackend

        return RayBackend(address=address, **options)
    raise ConfigError(
        f"unknown backend {backend!r}; expected one of {list(BACKEND_NAMES)} or a Backend."
        + did_you_mean(str(backend), BACKEND_NAMES)
    )


@contextmanager
def opened_backend(
    backend: str | Backend = "local",
    *,
    n_jobs: int = 1,
    address: str | None = None,
    **options: Any,
) -> Iterator[Backend]:
    """:func:`get_backend` as a context: what it made from a name is closed on exit.

    A :class:`Backend` instance passed in is the caller's and stays open (so a function can
    hand the backend it opened to the functions it calls, which open nothing). Use it wherever
    a function accepts ``backend="ray"``: a Ray instance started for one call is shut down when
    the call returns or raises.

    Examples
    --------
    >>> with opened_backend("local") as runner:
    ...     runner.map(abs, [-1, 2])
    [1, 2]
    """
    runner = get_backend(backend, n_jobs=n_jobs, address=address, **options)
    try:
        yield runner
    finally:
        if runner is not backend:
            runner.close()
