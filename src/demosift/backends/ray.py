"""The Ray backend: tasks on a Ray cluster, retried when a worker or a node dies.

Each task is one ``ray.remote`` call of the step's module-level function with
``max_retries`` (Ray re-runs a task whose worker process or node died; an exception raised by
the task itself is not retried, it is an error to report) and the per-task ``num_cpus`` and
``memory`` the scheduler reserves. Tasks are pure functions of their payload, so a retried
task returns what the first attempt would have.

Data: the tasks of cross-validated prediction read the dataset from its file (every node must
see the same path: shared storage) and only the rows they need; nothing larger than a task's
own payload and a few shared arrays (:meth:`RayBackend.put`, e.g. the 2-D point sets of
coherence filtering) goes through the object store.

Every node needs demosift importable (``pip install "demosift[ray]"`` on each node, or a
``runtime_env``); see ``docs/scaling.md``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

from demosift.backends.base import Backend, TaskProgress
from demosift.errors import ConfigError

#: Task retries after a worker or node failure (Ray's default for tasks is 3 as well).
DEFAULT_MAX_RETRIES = 3


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:  # pragma: no cover - the extra is installed in CI
        raise ConfigError(
            'backend="ray" needs Ray: pip install "demosift[ray]" (or use backend="local")'
        ) from None
    return ray


class RayBackend(Backend):
    """Run tasks on a Ray cluster.

    Parameters
    ----------
    address
        ``"auto"`` (the cluster started on this machine with ``ray start``), ``"HOST:PORT"``
        (a head node's GCS address), or None: ``RAY_ADDRESS`` when set, else a new Ray instance
        on this machine. :meth:`close` disconnects (and stops an instance it started); a Ray
        session the caller had already initialised is used and left alone.
    max_retries
        Re-runs of a task whose worker or node died (default 3).
    num_cpus
        CPUs reserved per task (default 1; the tasks use that many torch / numba threads).
    num_gpus
        GPUs reserved per task (default 0; 1 with ``device="cuda"`` puts each fold task on a
        GPU node).
    init_kwargs
        Extra arguments to ``ray.init`` (``runtime_env``, ``num_cpus`` of a new instance, ...).
    """

    name = "ray"

    def __init__(
        self,
        address: str | None = None,
        *,
        max_retries: int = DEFAULT_MAX_RETRIES,
        num_cpus: float = 1,
        num_gpus: float = 0,
        init_kwargs: dict[str, Any] | None = None,
    ) -> None:
        if int(max_retries) < 0:
            raise ConfigError(f"max_retries must be >= 0, got {max_retries}")
        if not float(num_cpus) > 0:
            raise ConfigError(f"num_cpus per task must be positive, got {num_cpus}")
        self.address = address
        self.max_retries = int(max_retries)
        self.num_cpus = float(num_cpus)
        self.num_gpus = float(num_gpus)
        self.init_kwargs = dict(init_kwargs or {})
        self._started = False

    # ---------------------------------------------------------------- connection
    def connect(self) -> Any:
        """Connect to (or start) the cluster once; returns the ``ray`` module."""
        ray = _import_ray()
        if ray.is_initialized():
            return ray
        address = self.address or os.environ.get("RAY_ADDRESS") or None
        kwargs = {
            "include_dashboard": False,
            "log_to_driver": False,
            "configure_logging": False,
            **self.init_kwargs,
        }
        try:
            ray.init(address=address, **kwargs)
        except ConnectionError as exc:
            raise ConfigError(
                f"cannot reach a Ray cluster at {address!r}: {exc}. Start one with "
                "`ray start --head` (then --ray-address auto) or give --ray-address HOST:PORT"
            ) from None
        self._started = True
        return ray

    @property
    def parallelism(self) -> int:
        ray = self.connect()
        cpus = float(ray.cluster_resources().get("CPU", 1))
        return max(1, int(cpus // self.num_cpus))

    # ---------------------------------------------------------------- tasks
    def put(self, obj: Any) -> Any:
        """Store ``obj`` once in the object store; tasks receive the reference."""
        return self.connect().put(obj)

    def map(
        self,
        fn: Callable[[Any], Any],
        payloads: Sequence[Any],
        *,
        memory: int | None = None,
        progress: TaskProgress | None = None,
    ) -> list[Any]:
        """Submit one task per payload, wait for all, return the results in payload order.

        A task that fails with its own exception raises it here (Ray's ``RayTaskError`` wraps
        it); a task whose worker or node died is retried up to ``max_retries`` times first.
        """
        ray = self.connect()
        options: dict[str, Any] = {
            "num_cpus": self.num_cpus,
            "max_retries": self.max_retries,
            "retry_exceptions": False,
        }
        if memory is not None:
            options["memory"] = int(memory)
        if self.num_gpus:
            options["num_gpus"] = self.num_gpus
        remote = ray.remote(fn).options(**options)
        refs = [remote.remote(p) for p in payloads]
        if progress is not None:
            pending, total = list(refs), len(refs)
            while pending:
                _, pending = ray.wait(pending, num_returns=1)
                progress(total - len(pending), total)
        return ray.get(refs)

    def describe(self) -> dict[str, Any]:
        return {
            "backend": self.name,
            "address": self.address,
            "max_retries": self.max_retries,
            "num_cpus_per_task": self.num_cpus,
            "num_gpus_per_task": self.num_gpus,
        }

    def close(self) -> None:
        """Disconnect if this backend connected (a cluster it joined keeps running)."""
        if self._started:
            ray = _import_ray()
            if ray.is_initialized():
                ray.shutdown()
            self._started = False
