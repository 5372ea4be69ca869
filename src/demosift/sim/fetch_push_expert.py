"""The scripted expert of ``demosift/FetchPush-v0``: an oracle that works from the state alone.

The expert pushes the block along the straight line from the block to the goal. Its plan,
recomputed from the ``state`` vector at every step (no memory, so it answers for any frame of
anybody's demonstration):

1. **lift**: when the gripper is low and the straight way to the push point would cross the
   block, rise toward the travel height, starting toward the push point as the fingers clear
   the block's top;
2. **approach**: move to the push point, :attr:`FetchPushExpert.standoff` behind the block on
   the goal line, at the travel height while the straight way crosses the block, descending
   toward the block's height once it does not;
3. **descend**: the last centimetres of that way, down to the push point;
4. **push**: with the gripper low and lined up behind the block, move it to where it will be
   when the block sits on the goal, correcting sideways drift on the way.

Each phase heads for a waypoint, blended linearly into the next over a few millimetres; the
expert's control is a proportional command toward it,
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
from typing import Any

import numpy as np

from demosift.sim.fetch_push import (
    BLOCK_HALF_SIZE,
    BLOCK_XY,
    DISPLACEMENT_PER_UNIT,
    GOAL_XY,
    GRIPPER,
    STATE_DIM,
    TABLE_HEIGHT,
)
from demosift.sim.scripted import ScriptedExpert

PHASES = ("lift", "approach", "descend", "push")
BLEND = 0.005
"""Width (metres) of the linear blends between phases."""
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


class FetchPushExpert(ScriptedExpert):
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

    task = "FetchPush"
    env_id = "demosift/FetchPush-v0"
    state_dim = STATE_DIM
    action_dim = 3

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
        """The expert's phase and desired displacement in ``state`` (see the module docstring).

        The waypoint is a continuous function of the state: each switch between phases is a
        linear blend over a few millimetres (:data:`BLEND`), so a policy that imitates the
        expert has no step in its targets to smear across a boundary into a state the expert
        never visits.
        """
        s = np.asarray(state, dtype=np.float64)
        grip, block, goal = s[GRIPPER], s[BLOCK_XY], s[GOAL_XY]
        to_goal = goal - block
        distance = math.hypot(to_goal[0], to_goal[1])
        direction = to_goal / distance if distance > 1e-6 else np.array([1.0, 0.0])
        side = np.array([-direction[1], direction[0]])
        rel = grip[:2] - block
        along, lateral = float(rel @ direction), float(rel @ side)
        low_z = TABLE_HEIGHT + self.push_height
        high_z = TABLE_HEIGHT + self.travel_height
        push_xy = block - self.standoff * direction
        remaining = math.hypot(*(grip[:2] - push_xy))

        # the push: from behind the block to where the gripper is when the block sits on the
        # goal, sideways drift corrected LATERAL_WEIGHT times faster than the push advances
        end = goal - self.contact * direction
        push_target = np.array([*(end + (LATERAL_WEIGHT - 1.0) * -lateral * side), low_z])
        lined = _ramp(2 * self.line_tolerance - abs(lateral), self.line_tolerance)
        behind = _ramp(-0.5 * self.standoff - along, BLEND)
        low = _ramp(TABLE_HEIGHT + 0.5 * BLOCK_HALF_SIZE - grip[2], BLEND)
        w_push = lined * behind * low

        # the way to the push point: low where the straight way passes clear of the block, at
        # the travel height where it would cross it; rising first when low and blocked
        clearance = _segment_clearance(grip[:2], push_xy, block)
        # within two tolerances of the push point the gripper goes down whatever the way's
        # clearance (it is then beside the block, not over it)
        near = _ramp(2 * self.line_tolerance - remaining, self.line_tolerance)
        blocked = _ramp(0.8 * self.standoff + BLEND - clearance, 2 * BLEND) * (1.0 - near)
        height = (grip[2] - TABLE_HEIGHT) / self.travel_height
        # xy moves toward the push point as the fingers clear the block's top (or at once when
        # the way is clear)
        w_xy = 1.0 - blocked * (1.0 - _ramp(height - 0.5, 0.25))
        way_target = np.array(
            [*(grip[:2] + w_xy * (push_xy - grip[:2])), low_z + blocked * (high_z - low_z)]
        )
        target = w_push * push_target + (1.0 - w_push) * way_target
        if w_push >= 0.5:
            phase = "push"
        elif blocked >= 0.5:
            phase = "lift" if height < 0.75 else "approach"
        else:
            phase = "descend" if remaining <= self.line_tolerance else "approach"
        return self._plan(phase, grip, target)

    def _plan(self, phase: str, grip: np.ndarray, target: np.ndarray) -> PushPlan:
        increment = (target - grip) / DISPLACEMENT_PER_UNIT
        return PushPlan(phase, tuple(float(v) for v in increment), tuple(float(v) for v in target))

    # ------------------------------------------------------------ acting
    def command(self, plan: PushPlan) -> np.ndarray:
        """The control (3,) float32 the expert gives for ``plan``."""
        return clip_to_ball(self.gain * np.asarray(plan.increment))


def _ramp(x: float, width: float) -> float:
    """0 for ``x <= 0``, 1 for ``x >= width``, linear between."""
    return min(max(x / width, 0.0), 1.0)


def _segment_clearance(start: np.ndarray, end: np.ndarray, point: np.ndarray) -> float:
    """Smallest x-y distance from ``point`` to the segment ``start``-``end``."""
    seg = end - start
    length2 = float(seg @ seg)
    t = 0.0 if length2 == 0 else min(max(float((point - start) @ seg) / length2, 0.0), 1.0)
    return float(np.hypot(*(start + t * seg - point)))
