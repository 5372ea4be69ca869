"""Shared by the simulator benchmarks (``bench_sim.py``, ``bench_fetch_push.py``): step rates.

Not a benchmark itself; the scripts import it from their own folder.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np


def steps_per_second(
    make: Callable[[], tuple[Any, Callable]], seconds: float, seed: int = 0
) -> float:
    """Steps per second of ``env`` under random actions for ``seconds`` (resets included).

    ``make()`` returns ``(env, sample)`` where ``sample(rng)`` draws one action.
    """
    env, sample = make()
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    n, start = 0, time.perf_counter()
    while True:
        _, _, terminated, truncated, _ = env.step(sample(rng))
        n += 1
        if terminated or truncated:
            env.reset()
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            break
    env.close()
    return n / elapsed
