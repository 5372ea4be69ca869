"""Tasks the Chuck et al. protocol runs on: simulator + expert + operators + train/test states.

A :class:`Task` bundles what the protocol needs of a simulated task: how to simulate the
operators' demonstrations of the training states, the scripted expert that corrects frames
(and whose own success is the ceiling), the environment policies are rolled out in, and the
fixed test initial states. Register another task with :func:`register_task` and name it in
``Chuck2017Config(task=...)``; everything else of the protocol (treatments, training,
evaluation, the report) is shared.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError, did_you_mean


@dataclass(frozen=True)
class Task:
    """One simulated task of the protocol.

    Attributes
    ----------
    name
        The key in :data:`TASKS` (``"part_extraction"``).
    env_id
        The gymnasium id of the environment.
    control_hz
        Control rate of the demonstrations (for the filters' Nyquist limit).
    simulate
        ``simulate(n_operators, n_episodes, image_size, seed, n_jobs) -> Demonstrations``: every
        operator demonstrates the first ``n_episodes`` training states; episodes carry
        ``operator``, ``index`` and ``success`` metadata and a ``mistake`` annotation. Called
        with a keyword ``p_wrong_goal`` only when that is on (a share of each operator's
        episodes demonstrated toward a misread goal, the operators' ``with_wrong_goal``).
    make_expert
        ``make_expert() -> expert`` with ``correct(demos, rows) -> actions`` and
        ``act(state) -> action``.
    make_env
        ``make_env(image_size, obs_mode, max_steps) -> gymnasium.Env``.
    test_states
        ``test_states(n) -> sequence`` of the first ``n`` fixed test initial states.
    max_operators, max_episodes
        How many operators and training states the task has.
    """

    name: str
    env_id: str
    control_hz: float
    simulate: Callable[..., Demonstrations]
    make_expert: Callable[[], Any]
    make_env: Callable[..., Any]
    test_states: Callable[[int], Sequence[Any]]
    max_operators: int
    max_episodes: int


TASKS: dict[str, Task] = {}
"""The registered tasks, by name."""


def register_task(task: Task) -> Task:
    """Add ``task`` to :data:`TASKS` (a name registered twice is an error)."""
    if task.name in TASKS:
        raise ConfigError(f"task {task.name!r} is already registered")
    TASKS[task.name] = task
    return task


def get_task(name: str) -> Task:
    """The registered task ``name`` (a :class:`ConfigError` with a "did you mean" otherwise)."""
    if name not in TASKS:
        raise ConfigError(
            f"unknown task {name!r}; choose from {sorted(TASKS)}." + did_you_mean(name, list(TASKS))
        )
    return TASKS[name]


# ------------------------------------------------------------------ part extraction (the paper)
def _simulate_part_extraction(
    n_operators: int,
    n_episodes: int,
    image_size: int,
    seed: int,
    n_jobs: int,
    *,
    p_wrong_goal: float = 0.0,
) -> Demonstrations:
    from demosift.sim.operators import OPERATOR_PROFILES, simulate_demonstrations, with_wrong_goal

    # off: the default profiles themselves, so the data stay bit-identical
    profiles = with_wrong_goal(OPERATOR_PROFILES, p_wrong_goal) if p_wrong_goal else None
    return simulate_demonstrations(
        n_operators=n_operators,
        n_episodes=n_episodes,
        image_size=image_size,
        seed=seed,
        obs_mode="both",
        n_jobs=n_jobs,
        profiles=profiles,
    )


def _part_extraction_expert() -> Any:
    from demosift.sim.experts import PartExtractionExpert

    return PartExtractionExpert()


def _part_extraction_env(image_size: int, obs_mode: str, max_steps: int) -> Any:
    from demosift.sim.part_extraction import PartExtractionEnv

    return PartExtractionEnv(
        image_size=image_size, obs_mode=obs_mode, render_mode=None, max_steps=max_steps
    )


def _part_extraction_test_states(n: int) -> Sequence[Any]:
    from demosift.sim.part_extraction import initial_states

    return initial_states("test")[:n]


PART_EXTRACTION = register_task(
    Task(
        name="part_extraction",
        env_id="demosift/PartExtraction-v0",
        control_hz=1 / 0.35,
        simulate=_simulate_part_extraction,
        make_expert=_part_extraction_expert,
        make_env=_part_extraction_env,
        test_states=_part_extraction_test_states,
        max_operators=8,
        max_episodes=60,
    )
)


# ------------------------------------------------------------------ FetchPush (the second task)
def _fetch_push_simulate(
    n_operators: int,
    n_episodes: int,
    image_size: int,
    seed: int,
    n_jobs: int,
    *,
    p_wrong_goal: float = 0.0,
) -> Demonstrations:
    from demosift.experiments.fetchpush import simulate

    return simulate(n_operators, n_episodes, image_size, seed, n_jobs, p_wrong_goal=p_wrong_goal)


def _fetch_push_expert() -> Any:
    from demosift.experiments.fetchpush import make_expert

    return make_expert()


def _fetch_push_env(image_size: int, obs_mode: str, max_steps: int) -> Any:
    from demosift.experiments.fetchpush import make_env

    return make_env(image_size, obs_mode, max_steps)


def _fetch_push_test_states(n: int) -> Sequence[Any]:
    from demosift.experiments.fetchpush import test_states

    return test_states(n)


FETCH_PUSH = register_task(
    Task(
        name="fetch_push",
        env_id="demosift/FetchPush-v0",
        control_hz=25.0,
        simulate=_fetch_push_simulate,
        make_expert=_fetch_push_expert,
        make_env=_fetch_push_env,
        test_states=_fetch_push_test_states,
        max_operators=8,
        max_episodes=60,
    )
)
