"""Simulated tasks (gymnasium environments), scripted experts and simulated human operators.

``import demosift`` registers the environments with gymnasium under versioned ids, with string
entry points so nothing heavy (pymunk, MuJoCo) is imported until an environment is made::

    import gymnasium as gym
    import demosift
    env = gym.make("demosift/PartExtraction-v0", image_size=64)
    env = gym.make("demosift/FetchPush-v0")  # needs the [fetch] extra

Each task's scripted expert (the simulator's oracle, which answers per frame from the state) is
found by environment id with :func:`make_expert`.
"""

from __future__ import annotations

import importlib
from typing import Any

import gymnasium as gym

ENVIRONMENTS = {
    "demosift/PartExtraction-v0": "demosift.sim.part_extraction:PartExtractionEnv",
    "demosift/ReachGrasp-v0": "demosift.sim.reach_grasp:ReachGraspEnv",
    "demosift/FetchPush-v0": "demosift.sim.fetch_push:FetchPushEnv",
}
"""Environment id -> entry point (``module:attribute``)."""

EXPERTS = {
    "demosift/PartExtraction-v0": "demosift.sim.experts:PartExtractionExpert",
    "demosift/FetchPush-v0": "demosift.sim.fetch_push_expert:FetchPushExpert",
}
"""Environment id -> its scripted expert's entry point (tasks with a per-frame oracle)."""


def register_environments() -> None:
    """Register demosift's environments with gymnasium (idempotent)."""
    for env_id, entry_point in ENVIRONMENTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)


def make_expert(env_id: str, **kwargs: Any) -> Any:
    """The scripted expert (oracle) of the task recorded under ``env_id``.

    Raises
    ------
    demosift.errors.ConfigError
        When ``env_id`` has no scripted expert (the message lists the ones that do).
    """
    from demosift.errors import ConfigError, did_you_mean

    if env_id not in EXPERTS:
        raise ConfigError(
            f"no scripted expert for environment {env_id!r}; the simulated tasks with one are "
            f"{sorted(EXPERTS)}." + did_you_mean(str(env_id), list(EXPERTS))
        )
    module_name, _, attr = EXPERTS[env_id].partition(":")
    return getattr(importlib.import_module(module_name), attr)(**kwargs)


register_environments()
