"""The scripted expert of ``demosift/FetchPush-v0``: an oracle that works from the state alone.

The expert pushes the block along the straight line from the block to the goal. Its plan,
recomputed from the ``state`` vector at every step (no memory, so it answers for any frame of
anybody's demonstration):

1. **lift**: when the gripper is low and the straight way to the push point would touch the
   block, rise to the travel height first;
2. **approach**: move to the push point, :attr:`FetchPushExpert.standoff` behind the block on
   the goal line, at the travel height (or low, when the way there is clear of the block);
3. **descend**: over the push point, lower the gripper to the block's height;
4. **push**: with the gripper low and lined up behind the block, move it to where it will be
   when the block sits on the goal, correcting sideways drift on the way.

Each phase heads for a waypoint; the expert's control is a proportional command toward it,
``gain`` times the remaining displacement in action units (1 unit = 1.5 cm per step), clipped
to the unit ball (a 3-axis hand controller's travel): far from a waypoint it moves at the
controller's full speed, near it it slows down proportionally. ``gain`` = 0.15 per 40 ms step is
a crossover frequency of 3.75 rad/s, inside the 2-5 rad/s of people closing a position loop
(McRuer and Jex 1967), so the simulated operators' gains and delays
(:mod:`demosift.sim.fetch_push_operators`) are relative to a human-paced expert.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from demosift.errors import DatasetError
from demosift.sim.fetch_push import (
    BLOCK_HALF_SIZE,
    BLOCK_XY,
    DISPLACEMENT_PER_UNIT,
    GOAL_XY,
    GRIPPER,
    STATE_DIM,
    TABLE_HEIGHT,
)

if TYPE_CHECKING:
    from demosift.data.demonstrations import Demonstrations

PHASES = ("lift", "approach", "descend", "push")
LATERAL_WEIGHT = 3.0
"""How much faster the push corrects the gripper's sideways offset than it advances."""


@dataclass(frozen=True)
class PushPlan:
    """What the expert would do in a state.

    Attributes
    ----------
    phase
        One of :data:`PHASES`.
    increment
        Desired (dx, dy, dz) change in action units, before the gain and the unit-ball clip.
    waypoint
        The gripper position (metres) the phase heads for.
    """

    phase: str
    increment: tuple[float, float, float]
    waypoint: tuple[float, float, float]


def clip_to_ball(command: Any) -> np.ndarray:
    """Scale a vector into the unit ball, keeping its direction (the controller's travel)."""
    a = np.asarray(command, dtype=np.float64)
    norm = float(np.linalg.norm(a))
    return (a / norm if norm > 1.0 else a).astype(np.float32)


class FetchPushExpert:
    """Scripted oracle for ``demosift/FetchPush-v0``, acting from the ``state`` vector.

    Parameters
    ----------
    gain
        Share of the remaining displacement commanded per step (see the module docstring).
    standoff
        Distance (metres, x-y) from the block's centre to the push point behind it.
    push_height
        Gripper height above the block's centre while pushing (metres; negative = lower).
    travel_height
        Gripper height above the block's centre when passing over it (metres).
    line_tolerance
        Sideways distance (metres) from the goal line within which the gripper counts as lined
        up behind the block.

    Notes
    -----
    Satisfies the cleaning module's ``Expert`` protocol through :meth:`correct`.
    """

    def __init__(
        self,
        gain: float = 0.15,
        standoff: float = 0.06,
        push_height: float = -0.01,
        travel_height: float = 0.08,
        line_tolerance: float = 0.025,
        contact: float = 0.03,
    ) -> None:
        self.gain = gain
        self.standoff = standoff
        self.push_height = push_height
        self.travel_height = travel_height
        self.line_tolerance = line_tolerance
        self.contact = contact

    def get_params(self) -> dict[str, Any]:
        return {
            "gain": self.gain,
            "standoff": self.standoff,
            "push_height": self.push_height,
            "travel_height": self.travel_height,
            "line_tolerance": self.line_tolerance,
            "contact": self.contact,
        }

    # ------------------------------------------------------------ planning
    def plan(self, state: np.ndarray) -> PushPlan:
        """The expert's phase and desired displacement in ``state`` (see the module docstring)."""
        s = np.asarray(state, dtype=np.float64)
        grip, block, goal = s[GRIPPER], s[BLOCK_XY], s[GOAL_XY]
        to_goal = goal[:2] - block[:2]
        distance = math.hypot(to_goal[0], to_goal[1])
        direction = to_goal / distance if distance > 1e-6 else np.array([1.0, 0.0])
        side = np.array([-direction[1], direction[0]])
        rel = grip[:2] - block[:2]
        along, lateral = float(rel @ direction), float(rel @ side)
        low_z = TABLE_HEIGHT + self.push_height
        high_z = TABLE_HEIGHT + self.travel_height
        push_xy = block[:2] - self.standoff * direction
        lined_up = abs(lateral) <= self.line_tolerance and along < -0.5 * self.standoff
        low = grip[2] <= TABLE_HEIGHT + 0.5 * BLOCK_HALF_SIZE
        if lined_up and low:
            # the gripper's place when the block sits on the goal, on the line through the block
            # sideways drift is corrected LATERAL_WEIGHT times faster than the push advances
            end = goal[:2] - self.contact * direction
            target = np.array([*(end + (LATERAL_WEIGHT - 1.0) * -lateral * side), low_z])
            return self._plan("push", grip, target)
        if math.hypot(*(grip[:2] - push_xy)) <= self.line_tolerance:
            return self._plan("descend", grip, np.array([*push_xy, low_z]))
        clear = _segment_clearance(grip[:2], push_xy, block[:2]) > self.standoff * 0.75
        if clear and low:
            return self._plan("approach", grip, np.array([*push_xy, low_z]))
        if grip[2] < TABLE_HEIGHT + 0.75 * self.travel_height:
            return self._plan("lift", grip, np.array([grip[0], grip[1], high_z]))
        return self._plan("approach", grip, np.array([*push_xy, high_z]))

    def _plan(self, phase: str, grip: np.ndarray, target: np.ndarray) -> PushPlan:
        increment = (target - grip) / DISPLACEMENT_PER_UNIT
        return PushPlan(phase, tuple(float(v) for v in increment), tuple(float(v) for v in target))

    # ------------------------------------------------------------ acting
    def command(self, plan: PushPlan) -> np.ndarray:
        """The control (3,) float32 the expert gives for ``plan``."""
        return clip_to_ball(self.gain * np.asarray(plan.increment))

    def act(self, state: np.ndarray) -> np.ndarray:
        """The expert's control (3,) float32 in the unit ball for one ``state`` vector."""
        state = np.asarray(state)
        if state.shape != (STATE_DIM,):
            raise ValueError(f"state must have shape ({STATE_DIM},), got {state.shape}")
        return self.command(self.plan(state))

    def act_batch(self, states: np.ndarray) -> np.ndarray:
        """Controls (N, 3) for N state vectors."""
        states = np.asarray(states)
        if states.ndim != 2 or states.shape[1] != STATE_DIM:
            raise ValueError(f"states must have shape (N, {STATE_DIM}), got {states.shape}")
        out = np.empty((len(states), 3), dtype=np.float32)
        for i, s in enumerate(states):
            out[i] = self.command(self.plan(s))
        return out

    def correct(self, demos: Demonstrations, rows: Any) -> np.ndarray:
        """The expert's controls at the given flat frame rows of ``demos`` (len(rows), 3).

        Reads only those rows of ``demos.observations["state"]`` (lazily for an HDF5 file).
        """
        if "state" not in demos.observations:
            raise DatasetError(
                "the FetchPush expert needs the 'state' observation; this dataset has "
                f"{sorted(demos.observations)}",
                path=demos.source,
            )
        states = demos.observations["state"]
        if states.shape[1:] != (STATE_DIM,):
            raise DatasetError(
                f"'state' has {states.shape[1:]} values per frame, the FetchPush state has "
                f"({STATE_DIM},); was this dataset recorded with demosift/FetchPush-v0?",
                path=demos.source,
                key="state",
            )
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        if rows.size == 0:
            return np.zeros((0, 3), dtype=np.float32)
        order = np.argsort(rows, kind="stable")
        values = np.empty((len(rows), STATE_DIM), dtype=np.float64)
        values[order] = np.asarray(states[rows[order]], dtype=np.float64)
        return self.act_batch(values)


def _segment_clearance(start: np.ndarray, end: np.ndarray, point: np.ndarray) -> float:
    """Smallest x-y distance from ``point`` to the segment ``start``-``end``."""
    seg = end - start
    length2 = float(seg @ seg)
    t = 0.0 if length2 == 0 else min(max(float((point - start) @ seg) / length2, 0.0), 1.0)
    return float(np.hypot(*(start + t * seg - point)))
