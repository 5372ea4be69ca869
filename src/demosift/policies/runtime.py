"""Torch runtime helpers shared by the policy modules: seeding, thread limits, tensors.

Nothing here touches global state for longer than a ``with`` block: :func:`seeded` forks torch's
random state, :func:`torch_threads` restores the previous thread count on exit.
"""

from __future__ import annotations

import contextlib
import os
import warnings
from collections.abc import Iterator

import numpy as np
import torch


@contextlib.contextmanager
def seeded(seed: int) -> Iterator[None]:
    """Run the block with torch's CPU random state set to ``seed``, then restore the old state.

    Layer constructors and ``reset_parameters`` draw from torch's global generator; wrapping them
    here makes weight initialisation a pure function of ``seed`` without leaking global state.
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        yield


def available_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS reports one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def torch_threads(n_threads: int | None) -> Iterator[None]:
    """Limit torch's intra-op threads to ``n_threads`` inside the block (None: leave as is)."""
    if n_threads is None:
        yield
        return
    previous = torch.get_num_threads()
    torch.set_num_threads(max(1, int(n_threads)))
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def gather_rows(x: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
    """``x[rows]`` for an integer tensor ``rows`` of any shape: rows copied, bit for bit.

    ``index_select`` on the flattened rows, reshaped: on CPU it copies whole rows where
    advanced indexing copies element by element (uint8 image minibatches of 64 x 64 x 64 x 3:
    0.08 ms vs 1.05 ms on this project's CPU, a fifth of a conv model's step).
    """
    flat = x.index_select(0, rows.reshape(-1))
    return flat.reshape(*rows.shape, *x.shape[1:])


def as_tensor(values: np.ndarray) -> torch.Tensor:
    """A CPU tensor sharing memory with ``values`` where possible (float64 becomes float32).

    Read-only arrays (a dataset's frames) are shared, not copied: demosift's training code
    only ever reads these tensors (minibatches are gathered copies), so torch's warning about
    non-writable arrays does not apply and is silenced here.
    """
    arr = np.asarray(values)
    if arr.dtype == np.float64:
        arr = arr.astype(np.float32)
    if not arr.flags.c_contiguous:
        arr = np.ascontiguousarray(arr)
    if arr.flags.writeable:
        return torch.from_numpy(arr)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return torch.from_numpy(arr)


def derive_seeds(seed: int, *path: int) -> tuple[int, int]:
    """Two independent 31-bit seeds (weights, minibatch order) for one model at ``path``.

    ``path`` names the model, e.g. ``(group, fold)``; the same ``seed`` and ``path`` always give
    the same pair, whatever else is trained alongside it.
    """
    state = np.random.SeedSequence([int(seed), *map(int, path)]).generate_state(2)
    return int(state[0] & 0x7FFFFFFF), int(state[1] & 0x7FFFFFFF)


def resolve_device(device: str | torch.device | None = "cpu") -> str:
    """``"cpu"``, ``"cuda"``, ``"cuda:N"`` or ``"auto"`` (cuda when available) -> a device name.

    Raises :class:`~demosift.errors.ConfigError` for a CUDA device on a machine without one.
    """
    from demosift.errors import ConfigError

    name = "cpu" if device is None else str(device)
    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda"):
        if not torch.cuda.is_available():
            raise ConfigError(
                f"device={name!r} but torch sees no CUDA GPU here (torch {torch.__version__}); "
                "use --device cpu, or install a CUDA build of torch on a machine with a GPU"
            )
        return name
    if name != "cpu":
        raise ConfigError(f"device must be 'cpu', 'cuda', 'cuda:N' or 'auto', got {name!r}")
    return name
