"""Where work runs: on this machine (joblib) or on a Ray cluster; the same tasks, the same results.

The heavy steps of demosift are independent tasks: the fold models of cross-validated prediction
(one task per group of fold models), the blocks of pairs of the 2-D KS tests, the jobs of an
experiment. Each step builds its tasks as plain, picklable payloads and runs one module-level
function over them through a :class:`Backend`; the function and the payloads are the same on
every backend, so a task's result does not depend on where it ran.

Public API::

    get_backend("local" | "ray" | Backend, *, n_jobs=1, address=None, ...) -> Backend
    with opened_backend(...) as backend: ...   the same, closed on exit when made from a name
    backend.map(fn, payloads, *, memory=None, progress=None) -> list (in payload order)
    backend.put(obj) -> a handle the tasks receive in place of ``obj`` (Ray: object store)
    DatasetRef.of(demos) / ref.load()       a dataset named by its file, for workers

Ray is an optional extra (``pip install "demosift[ray]"``); the local backend needs only
joblib.
"""

from demosift.backends.base import Backend, get_backend, opened_backend
from demosift.backends.dataset import DatasetRef, content_fingerprint
from demosift.backends.local import LocalBackend

__all__ = [
    "Backend",
    "DatasetRef",
    "LocalBackend",
    "content_fingerprint",
    "get_backend",
    "opened_backend",
]


def __getattr__(name: str):  # RayBackend without importing ray at ``import demosift``
    if name == "RayBackend":
        from demosift.backends.ray import RayBackend

        return RayBackend
    raise AttributeError(name)
