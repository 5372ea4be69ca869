"""Gymnasium-Robotics' FetchPush on MuJoCo as a demosift task (``demosift/FetchPush-v0``).

The second task of the experiments, so that nothing in demosift is tuned to one simulator: the
public ``FetchPush-v4`` environment of gymnasium-robotics 1.4.2 (Plappert et al. 2018), a 7-DoF
Fetch arm with a closed gripper that pushes a 5 cm block to a target on a table, physics by
MuJoCo (``mujoco<3.4``; the Fetch models fail to load on 3.4+). This module wraps it without
changing its physics, control or success test:

- **control**: ``action = (dx, dy, dz)`` in ``[-1, 1]^3``, a hand controller's deflection on
  three axes: 1.0 moves the gripper's mocap target :data:`DISPLACEMENT_PER_UNIT` = 1.5 cm per
  step (0.375 m/s), sent to FetchPush as its first three action entries scaled by
  :data:`FETCH_ACTION_SCALE` (FetchPush's 1.0 is 5 cm per step, 1.25 m/s, faster than a person
  steers a gripper near a block). FetchPush's fourth entry, the gripper command, is ignored by
  the push task (the gripper is blocked closed) and is always sent as 0. One step is 20 MuJoCo
  substeps of 2 ms = 0.04 s (25 Hz).
- **observation** ``state`` (float32, :data:`STATE_NAMES`, 20 values), built from FetchPush's
  observation dict: the gripper's position, the block's x-y, the block relative to the gripper,
  the block's yaw modulo the cube's quarter-turn symmetry (``cos 4 psi``, ``sin 4 psi``), the
  block's velocity relative to the gripper and the gripper's velocity (both in metres per step,
  as FetchPush scales them), the goal's x-y and the goal relative to the block. Left out of
  FetchPush's 25-value ``observation``: the finger joints and their velocities (constant: the
  push task blocks the gripper), the block's height and the goal's (on the table, constant but
  for millimetres of contact noise that a per-dimension standardisation would blow up), and
  the block's Euler angles (they wrap at +-pi); the angular velocity is left out with them.
- **success**: FetchPush's own test, the block's centre within 5 cm of the goal
  (``info["is_success"]``). Like part extraction, an episode **terminates** on the step that
  succeeds and is truncated after ``max_steps`` (default :data:`MAX_STEPS` = 200 steps = 8 s;
  the registered ``FetchPush-v4`` truncates at 50 steps, 2 s, too short for teleoperation at a
  person's pace: the human-paced scripted expert needs 65-70 steps in the median and up to 140,
  the simulated operators 100-170 on average).
- **initial states**: FetchPush's distribution (block and goal each uniform within 15 cm of the
  gripper's start in x and y, the block at least 10 cm from the gripper), except that draws
  whose block already lies within 10 cm of the goal are redrawn (FetchPush allows a goal solved
  at reset; a demonstration needs a push of at least 5 cm). :func:`initial_states` gives the
  fixed, seeded train (60) and test (30) states of the experiments' protocol.

Seeding: ``reset(seed=s)`` seeds the environment's generator (``super().reset(seed=s)``), which
draws the initial state (unless ``options["initial_state"]`` fixes it) and the inner FetchPush's
reset seed; MuJoCo itself is deterministic, so a seed fixes the episode.

References
----------
Plappert et al., "Multi-Goal Reinforcement Learning: Challenging Robotics Environments and
Request for Research", arXiv:1802.09464 (2018); gymnasium-robotics' ``FetchPush-v4``
documentation (``gymnasium_robotics/envs/fetch/push.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from demosift.errors import ConfigError
from demosift.sim.starts import check_split, draw_split, resolve_initial_state

ENV_ID = "demosift/FetchPush-v0"
STEP_SECONDS = 0.04
"""One control step: 20 MuJoCo substeps of 2 ms (FetchPush's 25 Hz)."""
MAX_STEPS = 200
FETCH_DISPLACEMENT_PER_UNIT = 0.05
"""Metres of mocap-target displacement per step of FetchPush's own unit action."""
DISPLACEMENT_PER_UNIT = 0.015
"""Metres of mocap-target displacement per step of this task's unit action."""
FETCH_ACTION_SCALE = DISPLACEMENT_PER_UNIT / FETCH_DISPLACEMENT_PER_UNIT
SUCCESS_DISTANCE = 0.05
"""FetchPush's ``distance_threshold``: the block's centre within this of the goal (metres)."""
INITIAL_GRIPPER_XYZ = (1.34554063, 0.74902434, 0.41361671)
"""Where FetchPush-v4 settles the gripper at reset (gymnasium-robotics 1.4.2, measured; a test
checks it against the environment)."""
TABLE_HEIGHT = 0.4246997490299934
"""The block centre's height resting on the table (FetchPush's ``height_offset``)."""
BLOCK_HALF_SIZE = 0.025
OBJECT_RANGE = 0.15
TARGET_RANGE = 0.15
MIN_GRIPPER_DISTANCE = 0.1
"""FetchPush redraws blocks closer than this to the gripper's start (metres, in x-y)."""
MIN_PUSH_DISTANCE = 0.1
"""We also redraw states whose block starts within this of the goal (metres, in x-y)."""
N_TRAIN, N_TEST = 60, 30
ACTION_NAMES = ("dx", "dy", "dz")

STATE_NAMES: tuple[str, ...] = (
    "gripper_x",
    "gripper_y",
    "gripper_z",
    "block_x",
    "block_y",
    "block_rel_x",
    "block_rel_y",
    "block_rel_z",
    "block_yaw_cos4",
    "block_yaw_sin4",
    "block_vel_rel_x",
    "block_vel_rel_y",
    "block_vel_rel_z",
    "gripper_vel_x",
    "gripper_vel_y",
    "gripper_vel_z",
    "goal_x",
    "goal_y",
    "goal_rel_x",
    "goal_rel_y",
)
"""Names of the ``state`` observation's entries (metres; velocities in metres per step)."""
STATE_DIM = len(STATE_NAMES)
GRIPPER = slice(0, 3)
BLOCK_XY = slice(3, 5)
GOAL_XY = slice(16, 18)
GOAL_REL_XY = slice(18, 20)


@dataclass(frozen=True)
class PushState:
    """Where an episode starts: the block's x-y on the table and the goal (the gripper always
    starts at FetchPush's settled home position).

    Attributes
    ----------
    block_xy
        Block centre (metres, world frame).
    goal_xyz
        Goal position (metres; on the table: ``z`` = :data:`TABLE_HEIGHT`).
    index
        Position in its split (-1 for a state not from a fixed split).
    split
        ``"train"``, ``"test"`` or ``"random"``.
    """

    block_xy: tuple[float, float]
    goal_xyz: tuple[float, float, float]
    index: int = -1
    split: str = "random"

    def __post_init__(self) -> None:
        if len(self.block_xy) != 2 or len(self.goal_xyz) != 3:
            raise ConfigError(
                f"a push state needs block_xy (2 values) and goal_xyz (3), got "
                f"{self.block_xy!r} and {self.goal_xyz!r}"
            )
        values = (*self.block_xy, *self.goal_xyz)
        if not all(np.isfinite(v) for v in values):
            raise ConfigError(f"push state values must be finite, got {values!r}")

    @property
    def push_distance(self) -> float:
        """How far (x-y, metres) the block must travel to the goal's centre."""
        return float(np.hypot(*(np.subtract(self.goal_xyz[:2], self.block_xy))))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description (stored as episode metadata ``initial_state``)."""
        return {
            "block_xy": [float(v) for v in self.block_xy],
            "goal_xyz": [float(v) for v in self.goal_xyz],
            "index": int(self.index),
            "split": self.split,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PushState:
        """Inverse of :meth:`to_dict`."""
        return cls(
            block_xy=tuple(float(v) for v in data["block_xy"]),
            goal_xyz=tuple(float(v) for v in data["goal_xyz"]),
            index=int(data.get("index", -1)),
            split=str(data.get("split", "random")),
        )


def sample_push_state(
    rng: np.random.Generator, *, index: int = -1, split: str = "random"
) -> PushState:
    """Draw a start from FetchPush's distribution (see the module docstring).

    The block is the gripper's start plus an offset uniform in ``[-0.15, 0.15]^2``, redrawn
    while closer than 10 cm to the gripper (FetchPush's rule); the goal is the gripper's start
    plus an offset uniform in ``[-0.15, 0.15]^2`` on the table; a pair with the block within
    :data:`MIN_PUSH_DISTANCE` of the goal is redrawn whole.
    """
    home = np.asarray(INITIAL_GRIPPER_XYZ[:2])
    while True:
        block = home
        while np.hypot(*(block - home)) < MIN_GRIPPER_DISTANCE:
            block = home + rng.uniform(-OBJECT_RANGE, OBJECT_RANGE, size=2)
        goal = home + rng.uniform(-TARGET_RANGE, TARGET_RANGE, size=2)
        if np.hypot(*(goal - block)) >= MIN_PUSH_DISTANCE:
            return PushState(
                block_xy=(float(block[0]), float(block[1])),
                goal_xyz=(float(goal[0]), float(goal[1]), TABLE_HEIGHT),
                index=index,
                split=split,
            )


@lru_cache(maxsize=16)
def _initial_states(split: str, seed: int) -> tuple[PushState, ...]:
    # 7 = the FetchPush task's stream, so its states never coincide with another task's draws
    return draw_split(
        sample_push_state, split, seed, {"train": N_TRAIN, "test": N_TEST}[split], (7,)
    )


def initial_states(split: str = "train", seed: int = 0) -> list[PushState]:
    """The fixed, seeded starts of the protocol: 60 for ``"train"``, 30 for ``"test"``.

    Train and test come from independent random streams of the same seed, so they never share
    a state. The same ``(split, seed)`` always gives the same list.
    """
    check_split(split)
    return list(_initial_states(split, int(seed)))


def state_vector(fetch_obs: dict[str, np.ndarray], block_yaw: float) -> np.ndarray:
    """The ``state`` (STATE_DIM,) float32 from FetchPush's observation dict and the block's yaw."""
    o = fetch_obs["observation"]
    goal = fetch_obs["desired_goal"]
    block = fetch_obs["achieved_goal"]
    return np.concatenate(
        [
            o[0:3],  # gripper position
            o[3:5],  # block x-y
            o[6:9],  # block relative to the gripper
            [np.cos(4 * block_yaw), np.sin(4 * block_yaw)],
            o[14:17],  # block velocity relative to the gripper
            o[20:23],  # gripper velocity
            goal[:2],
            goal[:2] - block[:2],
        ]
    ).astype(np.float32)


class FetchPushEnv(gym.Env):
    """FetchPush-v4 with a 3-axis action, a ``state`` vector and fixed initial states.

    Parameters
    ----------
    obs_mode
        ``"state"`` (the only mode: the Fetch scene is rendered by MuJoCo's OpenGL renderer,
        which the experiments do not need).
    render_mode
        None or ``"rgb_array"`` (FetchPush's MuJoCo camera; needs an OpenGL context, e.g.
        ``MUJOCO_GL=egl``).
    max_steps
        Truncate after this many steps (default :data:`MAX_STEPS`).

    Notes
    -----
    ``reset(seed=..., options={"initial_state": s})`` starts from ``s``, a :class:`PushState`,
    its dict or an index into ``initial_states("train")``; without it a start is drawn with the
    environment's seeded generator. ``info`` carries ``success`` (bool), ``distance`` (block to
    goal, metres) and ``steps``. The reward is 1.0 on the step that succeeds and 0 otherwise.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        obs_mode: str = "state",
        render_mode: str | None = None,
        max_steps: int = MAX_STEPS,
    ) -> None:
        if obs_mode != "state":
            raise ConfigError(
                f"demosift/FetchPush-v0 offers obs_mode='state' only, got {obs_mode!r}"
            )
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        if int(max_steps) < 1:
            raise ConfigError(f"max_steps must be positive, got {max_steps}")
        try:
            from gymnasium_robotics.envs.fetch.push import MujocoFetchPushEnv
        except ImportError as exc:  # pragma: no cover - depends on the installation
            raise ConfigError(
                "demosift/FetchPush-v0 needs gymnasium-robotics and mujoco<3.4: "
                "pip install 'demosift[fetch]'"
            ) from exc
        self.obs_mode = obs_mode
        self.render_mode = render_mode
        self.max_steps = int(max_steps)
        self.observation_space = spaces.Dict(
            {"state": spaces.Box(-np.inf, np.inf, (STATE_DIM,), np.float32)}
        )
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self._fetch = MujocoFetchPushEnv(reward_type="sparse", render_mode=render_mode)
        self._initial_state: PushState | None = None
        self._steps = 0
        self._state = np.zeros(STATE_DIM, dtype=np.float32)
        self._distance = float("inf")

    def _observe(self, fetch_obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        fetch = self._fetch
        rotation = fetch._utils.get_site_xmat(fetch.model, fetch.data, "object0")
        yaw = float(np.arctan2(rotation[1, 0], rotation[0, 0]))
        self._state = state_vector(fetch_obs, yaw)
        # FetchPush's own success test: 3-D distance of the block's centre to the goal
        self._distance = float(
            np.linalg.norm(fetch_obs["achieved_goal"] - fetch_obs["desired_goal"])
        )
        return {"state": self._state.copy()}

    def _info(self) -> dict[str, Any]:
        distance = self._distance
        return {"success": distance < SUCCESS_DISTANCE, "distance": distance, "steps": self._steps}

    # ------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        initial = resolve_initial_state(
            (options or {}).get("initial_state"),
            PushState,
            sample_push_state,
            self.np_random,
            lambda: initial_states("train"),
        )
        fetch = self._fetch
        fetch.reset(seed=int(self.np_random.integers(2**31)))
        # place the block and the goal as FetchPush's own _reset_sim / _sample_goal do
        utils = fetch._utils
        qpos = utils.get_joint_qpos(fetch.model, fetch.data, "object0:joint").copy()
        qpos[:2] = initial.block_xy
        utils.set_joint_qpos(fetch.model, fetch.data, "object0:joint", qpos)
        fetch.goal = np.asarray(initial.goal_xyz, dtype=np.float64).copy()
        fetch._mujoco.mj_forward(fetch.model, fetch.data)
        self._initial_state = initial
        self._steps = 0
        return self._observe(fetch._get_obs()), self._info()

    @property
    def initial_state(self) -> PushState | None:
        """The start of the current episode."""
        return self._initial_state

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._initial_state is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be 3 finite numbers (dx, dy, dz), got {action!r}")
        fetch_action = np.zeros(4, dtype=np.float64)
        fetch_action[:3] = FETCH_ACTION_SCALE * np.clip(a, -1.0, 1.0)
        fetch_obs, _, _, _, _ = self._fetch.step(fetch_action)
        self._steps += 1
        obs = self._observe(fetch_obs)
        info = self._info()
        success = bool(info["success"])
        truncated = (not success) and self._steps >= self.max_steps
        return obs, float(success), success, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return self._fetch.render()

    def close(self) -> None:
        self._fetch.close()
