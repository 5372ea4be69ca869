"""Roll a policy out in a gymnasium environment: :func:`evaluate`.

Chuck et al. 2017, section VII-A: the trained network controls the robot from each of a fixed
set of test initial states for at most 100 steps; a rollout succeeds when a part is extracted.
Here success is the environment's ``info["success"]`` at the end of the rollout (for
``demosift/PartExtraction-v0``: set on the terminating step), and a rollout also ends when the
environment truncates it (its ``max_steps`` / time limit) or after ``max_steps`` steps.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from demosift.data.metadata import to_jsonable
from demosift.errors import ConfigError
from demosift.policies.config import DEFAULT_NUM_THREADS
from demosift.policies.runtime import torch_threads


@dataclass
class EvaluationResult:
    """Outcomes of one rollout per initial state.

    Attributes
    ----------
    successes
        ``n`` bool: whether each rollout ended in success.
    lengths
        ``n`` int: steps taken in each rollout.
    returns
        ``n`` float: summed rewards of each rollout.
    initial_states
        What was passed to ``reset`` for each rollout (the initial state, or None).
    seeds
        The ``reset`` seed of each rollout.
    seconds
        Wall time of all rollouts.
    """

    successes: np.ndarray
    lengths: np.ndarray
    returns: np.ndarray
    initial_states: list[Any]
    seeds: list[int]
    seconds: float
    infos: list[dict[str, Any]] = field(default_factory=list)

    @property
    def n_episodes(self) -> int:
        return int(len(self.successes))

    @property
    def success_rate(self) -> float:
        """Share of successful rollouts (NaN for zero rollouts)."""
        return float(np.mean(self.successes)) if len(self.successes) else float("nan")

    @property
    def standard_error(self) -> float:
        """Binomial standard error of :attr:`success_rate`."""
        n = len(self.successes)
        if n == 0:
            return float("nan")
        p = self.success_rate
        return float(np.sqrt(p * (1 - p) / n))

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary with the per-episode outcomes."""
        return {
            "success_rate": self.success_rate,
            "standard_error": self.standard_error,
            "n_episodes": self.n_episodes,
            "successes": [bool(s) for s in self.successes],
            "lengths": [int(v) for v in self.lengths],
            "returns": [float(v) for v in self.returns],
            "seeds": list(self.seeds),
            "seconds": self.seconds,
        }


def _jsonable_info(info: dict[str, Any]) -> dict[str, Any]:
    """The scalar entries of an environment's step info, as JSON types."""
    plain = to_jsonable(info)
    return {k: v for k, v in plain.items() if v is None or isinstance(v, (bool, int, float, str))}


def evaluate(
    policy: Any,
    env: Any,
    initial_states: Sequence[Any] | int,
    *,
    seed: int = 0,
    max_steps: int | None = None,
    num_threads: int | None = DEFAULT_NUM_THREADS,
    progress: Callable[[int, int], None] | None = None,
) -> EvaluationResult:
    """Run one rollout of ``policy`` per initial state and record the outcomes.

    Parameters
    ----------
    policy
        Anything with ``act(observation) -> action`` (a :class:`~demosift.policies.Policy`).
    env
        A gymnasium environment (made with the observation keys the policy reads).
    initial_states
        A sequence of initial states, each passed as ``reset(options={"initial_state": s})``
        (for ``demosift/PartExtraction-v0``: ``initial_states("test")``), or an int ``n`` for
        ``n`` rollouts from the environment's own seeded initial distribution.
    seed
        Rollout ``i`` resets with ``seed + i``.
    max_steps
        Stop a rollout after this many steps even if the environment has not (default: only
        the environment ends rollouts).
    num_threads
        Torch threads while rolling out (default 1; None leaves torch's setting).
    progress
        Called as ``progress(rollouts_done, n)``.

    Returns
    -------
    EvaluationResult
        ``success_rate`` and the per-rollout successes, lengths and returns.
    """
    if isinstance(initial_states, (int, np.integer)):
        if initial_states < 0:
            raise ConfigError(f"the number of rollouts must be >= 0, got {initial_states}")
        states: list[Any] = [None] * int(initial_states)
    else:
        states = list(initial_states)
    if max_steps is not None and int(max_steps) < 1:
        raise ConfigError(f"max_steps must be at least 1, got {max_steps}")
    successes, lengths, returns, infos, seeds = [], [], [], [], []
    start = time.perf_counter()
    with torch_threads(num_threads):
        for i, state in enumerate(states):
            success, steps, total, info = _rollout(policy, env, state, seed + i, max_steps)
            successes.append(success)
            lengths.append(steps)
            returns.append(total)
            infos.append(_jsonable_info(info))
            seeds.append(seed + i)
            if progress is not None:
                progress(i + 1, len(states))
    return EvaluationResult(
        successes=np.asarray(successes, dtype=bool),
        lengths=np.asarray(lengths, dtype=np.int64),
        returns=np.asarray(returns, dtype=np.float64),
        initial_states=states,
        seeds=seeds,
        seconds=time.perf_counter() - start,
        infos=infos,
    )


def _rollout(
    policy: Any, env: Any, state: Any, seed: int, max_steps: int | None
) -> tuple[bool, int, float, dict[str, Any]]:
    """One rollout: (success, steps, summed reward, last info)."""
    options = None if state is None else {"initial_state": state}
    obs, info = env.reset(seed=seed, options=options)
    total, steps, done = 0.0, 0, False
    while not done:
        action = np.asarray(policy.act(obs), dtype=np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        steps += 1
        done = bool(terminated or truncated) or (max_steps is not None and steps >= max_steps)
    return bool(info.get("success", False)), steps, total, info
