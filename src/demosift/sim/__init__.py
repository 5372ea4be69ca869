"""Simulated tasks (gymnasium environments), scripted experts and simulated human operators.

Importing :mod:`demosift.sim` registers the environments with gymnasium under versioned ids,
with string entry points so nothing heavy is imported until an environment is made::

    import gymnasium as gym
    import demosift.sim
    env = gym.make("demosift/PartExtraction-v0", image_size=64)
"""

from __future__ import annotations

import gymnasium as gym

ENVIRONMENTS = {
    "demosift/PartExtraction-v0": "demosift.sim.part_extraction:PartExtractionEnv",
    "demosift/ReachGrasp-v0": "demosift.sim.reach_grasp:ReachGraspEnv",
}


def register_environments() -> None:
    """Register demosift's environments with gymnasium (idempotent)."""
    for env_id, entry_point in ENVIRONMENTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)


register_environments()
