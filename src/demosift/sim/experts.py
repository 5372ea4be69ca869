"""The scripted expert of the part-extraction task: an oracle that works from the state alone.

The expert always extracts the part in state slot 0, the near-right part, which it sweeps to
the right, away from the group (the paper's operators were told to move the part toward the
upper right of the workspace; its figure 3 moves the bottom-right part to the right). Its
plan, recomputed from the state at every step (no memory, so it can act on any frame of
anybody's demonstration):

1. **align**: with the gripper short of the parts it would hit, rotate until the gripper's right
   finger lines up just left of the target (in the seam between the target and its left
   neighbour); extend up to that safe radius meanwhile;
2. **insert**: extend into the seam to the target's depth (plus :attr:`push_depth`), keeping
   the lateral line-up;
3. **sweep**: rotate clockwise at full speed, pushing the target with the right finger and the
   link, tracking its radius, until the environment reports the extraction;
4. **retract**: when the gripper is among the parts but out of line (after a disturbance or a
   human's mistake), pull back to the safe radius first.

Each plan gives a desired pose change in action units (1 = 1.5 degrees / 1 cm), which may be
larger than one step; :meth:`PartExtractionExpert.act` clips it to the unit disc (the gate of the
analog stick the operators use, so the expert's controls are ones a person could give).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from demosift.sim.part_extraction import (
    EXTENSION_PER_UNIT,
    GRIPPER_HALF_WIDTH,
    N_PARTS,
    PART_OFFSET,
    PART_RADIUS,
    R_LIMITS,
    ROTATION_PER_UNIT,
    STATE_DIM,
)
from demosift.sim.scripted import ScriptedExpert

PHASES = ("align", "insert", "sweep", "retract")
SWEEP_SPEED = 3.0
"""Magnitude of the sweep's desired rotation in action units (>1 means "as fast as possible")."""


@dataclass(frozen=True)
class Plan:
    """What the expert would do in a state.

    Attributes
    ----------
    phase
        One of :data:`PHASES`.
    increment
        Desired (rotation, extension) pose change in action units, before the stick gate.
    target_theta, target_r
        The pose the current phase heads for (for the sweep, the radius it tracks and the
        current angle).
    """

    phase: str
    increment: tuple[float, float]
    target_theta: float
    target_r: float


def clip_to_disc(increment: Sequence[float]) -> np.ndarray:
    """Scale a 2-vector into the unit disc, keeping its direction (the stick's round gate)."""
    a = np.asarray(increment, dtype=np.float64)
    norm = math.hypot(a[0], a[1])
    return (a / norm if norm > 1.0 else a).astype(np.float32)


class PartExtractionExpert(ScriptedExpert):
    """Scripted oracle for ``demosift/PartExtraction-v0``, acting from the ``state`` vector.

    Parameters
    ----------
    push_depth
        How far beyond the target's centre (radially, metres) the gripper point goes before
        sweeping: pushing at or just past the centre of mass translates the part instead of
        spinning it.
    lateral_clearance
        Gap (metres) between the right finger and the target's nominal circle when lining up.
    part_radius
        Nominal part radius (metres) the geometry uses; the state does not say which of the
        four shapes is in which slot.

    Notes
    -----
    Satisfies the cleaning module's ``Expert`` protocol through :meth:`correct`.
    """

    task = "part-extraction"
    env_id = "demosift/PartExtraction-v0"
    state_dim = STATE_DIM
    action_dim = 2

    def __init__(
        self,
        push_depth: float = 0.015,
        lateral_clearance: float = 0.0,
        part_radius: float = PART_RADIUS,
    ) -> None:
        self.push_depth = push_depth
        self.lateral_clearance = lateral_clearance
        self.part_radius = part_radius

    def get_params(self) -> dict[str, Any]:
        return {
            "push_depth": self.push_depth,
            "lateral_clearance": self.lateral_clearance,
            "part_radius": self.part_radius,
        }

    # ------------------------------------------------------------ planning
    def plan(self, state: np.ndarray) -> Plan:
        """The expert's phase and desired pose change in ``state`` (see the module docstring)."""
        s = state
        theta, r = float(s[2]), float(s[3])
        parts = [
            (float(s[PART_OFFSET + 4 * k]), float(s[PART_OFFSET + 4 * k + 1]))
            for k in range(N_PARTS)
        ]
        xt, yt = parts[0]
        rho_t = math.hypot(xt, yt)
        alpha_t = math.atan2(-xt, yt)
        lateral = self.part_radius + GRIPPER_HALF_WIDTH + self.lateral_clearance
        theta_e = alpha_t + math.asin(min(lateral / max(rho_t, 1e-6), 0.99))
        # the target's position in the arm's frame: along the arm and to its right
        fx, fy = -math.sin(theta), math.cos(theta)
        along_t = xt * fx + yt * fy
        lat_t = xt * fy - yt * fx  # = p . (cos theta, sin theta)
        lat_err = lat_t - lateral
        r_goal = min(max(along_t + self.push_depth, R_LIMITS[0]), R_LIMITS[1])
        r_safe = self._safe_radius(parts, theta, theta_e)
        inserted = r > r_safe + 0.005

        def units(d_theta: float, d_r: float) -> tuple[float, float]:
            return d_theta / ROTATION_PER_UNIT, d_r / EXTENSION_PER_UNIT

        if inserted:
            if -0.03 <= lat_err <= 0.04 and r >= r_goal - 0.015:
                # full speed: an increment well past one step, so that any operator's gain
                # saturates the stick in this direction as the expert does
                d_r = units(0.0, r_goal - r)[1]
                return Plan(
                    "sweep",
                    (-SWEEP_SPEED, SWEEP_SPEED * d_r),
                    theta - ROTATION_PER_UNIT,
                    r_goal,
                )
            if -0.025 <= lat_err <= 0.03:
                return Plan("insert", units(theta_e - theta, r_goal - r), theta_e, r_goal)
            return Plan("retract", units(0.0, r_safe - r), theta, r_safe)
        if abs(lat_err) <= 0.01:
            return Plan("insert", units(theta_e - theta, r_goal - r), theta_e, r_goal)
        return Plan("align", units(theta_e - theta, r_safe - r), theta_e, r_safe)

    def _safe_radius(self, parts: list[tuple[float, float]], theta: float, theta_e: float) -> float:
        """Largest gripper radius at which rotating from ``theta`` to ``theta_e`` hits no part."""
        lo, hi = min(theta, theta_e), max(theta, theta_e)
        reach = self.part_radius * 1.15 + GRIPPER_HALF_WIDTH
        safe = R_LIMITS[1]
        for x, y in parts:
            rho = math.hypot(x, y)
            alpha = math.atan2(-x, y)
            half = math.asin(min(reach / max(rho, 1e-6), 1.0))
            if alpha + half >= lo and alpha - half <= hi:
                safe = min(safe, rho - self.part_radius * 1.15 - 0.01)
        return max(safe, R_LIMITS[0])

    # ------------------------------------------------------------ acting
    def command(self, plan: Plan) -> np.ndarray:
        """The control (2,) float32 the expert gives for ``plan``: its increment in the disc."""
        return clip_to_disc(plan.increment)
