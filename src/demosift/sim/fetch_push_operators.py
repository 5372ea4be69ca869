"""Simulated human operators who teleoperate FetchPush with a 3-axis hand controller.

The same kinds of people and mistakes as part extraction's operators
(:mod:`demosift.sim.operators`), on another task, at another rate (25 Hz instead of 2.9 Hz) and
with another device, so that nothing in demosift is tuned to one simulator. Each operator wants
what the scripted expert (:class:`~demosift.sim.fetch_push_expert.FetchPushExpert`) wants and
gets it through a model of a person steering, plus occasional misaligned intentions. Every frame
records the demonstrated control ``u_H`` (what the robot received), the intended control ``u*``
(the expert's control at the true state) and a ground-truth ``mistake`` label.

Steering: a crossover-model operator (jitter)
---------------------------------------------
The controller commands the gripper's velocity, so its position is the integral of the command
(a ``K/s`` element), and McRuer's crossover model applies as in part extraction: a gain with an
effective time delay and a first-order neuromotor lag ``T_N`` (McRuer and Jex 1967). At every
40 ms step:

1. **Reaction delay.** The operator sees the scene as it was ``delay`` seconds ago (linear
   interpolation between the recorded steps; the steps are short next to a person's delay).
2. **Intent and gain.** They compute the expert's desired displacement from that stale view and
   command ``gain`` times the expert's command for it. The expert's own loop gain is a crossover
   frequency of 3.75 rad/s; ``gain`` scales it, so an operator's crossover frequency is
   ``3.75 * gain`` rad/s. With the delay and the lag, a gain above ~1.2 leaves little phase
   margin: the gripper overshoots each waypoint and oscillates about it (back-and-forth motion),
   and it lags behind after each phase switch.
3. **Remnant.** Observation noise multiplies each perceived displacement by ``1 + N(0, s_o)``
   per axis and motor noise adds ``N(0, s_m |c|)`` per axis to the command ``c`` (noise that
   scales with the signal; Levison, Baron and Kleinman 1969).
4. **Device.** The hand cannot deflect the controller past its travel (commands are clipped to
   the unit ball), the hand follows the command through the lag ``T_N`` (at 40 ms steps a 0.1 s
   lag keeps 67% of the previous command), and the driver zeroes deflections inside a small
   radial dead zone (:data:`DEAD_ZONE`) and rescales the rest.

Misaligned intentions (obstructive actions)
-------------------------------------------
Each episode, each of four error modes happens at most once, with a per-operator probability;
while one is active it replaces the operator's intent (and still goes through the steering
model). They are this task's versions of part extraction's four:

- ``overshoot_approach`` (a late switch, like ``overshoot_extension``): when the gripper reaches
  the push point behind the block, the operator keeps moving the same way by a few centimetres
  (over or into the block), then notices and the expert's intent brings it back.
- ``early_descend`` (an early switch, like ``early_sweep``): still a few centimetres short of the
  push point, the operator starts lowering the gripper while moving on (onto the block's edge),
  until the gripper is low or a few steps have passed.
- ``misdirected_push`` (a misjudged direction, like ``overshoot_rotation``'s misjudged angle):
  for a few steps of the push, the operator pushes at an angle of 20-40 degrees off the line to
  the goal (depth along the view is what a camera shows worst).
- ``backtrack`` (like part extraction's): the operator commits for a few steps to a move in a
  wrong horizontal direction, then undoes it by reversing the same moves.

Durations are in steps of 40 ms: a mistake of 6-15 steps lasts 0.24-0.6 s, one or two reaction
times.

Bad episodes (off by default)
-----------------------------
``p_wrong_goal`` (0 for every profile of :data:`PUSH_OPERATOR_PROFILES`, so their data do not
change) is the probability per episode that the operator **misreads the goal** and pushes the
block toward another place for the whole episode (:func:`with_wrong_goal`), as part
extraction's operators may misread which part to extract: a demonstration wrong from start to
end, the planted bad episode of the episode rule (:mod:`demosift.clean.episodes`). The operator
approaches, lines up behind and pushes the block toward a goal :data:`WRONG_GOAL_TURN_DEG` off
the true one, still through the steering model and still making the error modes; its frames are
labelled against the true goal like every other frame (``obstructive`` where they deviate), and
the episode's ``events`` record ``{"mode": "wrong_goal", "start": 0, "turn_deg": angle}``.

Labels
------
A frame's ``mistake`` is ``none`` when its demonstrated control is within
:data:`LABEL_TOLERANCE` (Euclidean, action units) of the intended one; otherwise ``obstructive``
when an error mode was active at that frame and ``jitter`` when the deviation came from the
steering model alone. :data:`LABEL_TOLERANCE` is part extraction's: a quarter of the controller's
travel.

Numbers
-------
The steering parameters of :data:`PUSH_OPERATOR_PROFILES` sit inside the ranges above. The
error-mode probabilities and sizes are set a priori, not measured (no paper reports them for
this task): the probabilities are part extraction's operators', taken mode by mode in the order
of :data:`ERROR_MODES` (from a practised operator to an erratic novice), the sizes are the task's
analogues of part extraction's. They were fixed before any cleaning method was run on these data
and are not to be adjusted on cleaning results. The steering parameters were checked only
against the demonstrations' own success (97% of 8 x 10 demonstrations of seed 0 reach the goal
within the time limit), never against a cleaning result.

At 25 Hz a person's delay and neuromotor lag make the demonstrated control trail the expert's
for a few frames after every change of the expert's direction (lift, approach, descend, push),
and the over-correcting operators oscillate about each waypoint: most ``jitter`` frames of this
task are such lags and oscillations, not the frame-to-frame shake a low-pass filter removes (at
part extraction's 0.35 s steps the same lag hides inside one step).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError
from demosift.sim.fetch_push import (
    ACTION_NAMES,
    BLOCK_HALF_SIZE,
    BLOCK_XY,
    DISPLACEMENT_PER_UNIT,
    ENV_ID,
    GOAL_REL_XY,
    GOAL_XY,
    GRIPPER,
    MAX_STEPS,
    STATE_NAMES,
    STEP_SECONDS,
    TABLE_HEIGHT,
    FetchPushEnv,
    PushState,
    initial_states,
)
from demosift.sim.fetch_push_expert import FetchPushExpert, clip_to_ball
from demosift.sim.teleop import (
    ErrorMode,
    Recording,
    SimulatedOperatorBase,
    SteeringProfile,
    assemble_demonstrations,
    check_simulation,
    radial_dead_zone,
    run_episode,
    simulate_operators,
)
from demosift.sim.teleop import with_wrong_goal as with_wrong_goal  # the module docstring's

LABEL_TOLERANCE = 0.25
"""Deviation (action units, Euclidean) above which a frame is labelled as a mistake: a quarter
of the controller's travel, as in part extraction."""
DEAD_ZONE = 0.03
"""Radial dead zone of the controller's driver, as a fraction of travel (chosen a priori)."""
ERROR_MODES = ("overshoot_approach", "early_descend", "misdirected_push", "backtrack")
HISTORY_SECONDS = 0.6
"""How much of the past the operator model keeps (longer than any delay it allows)."""


@dataclass(frozen=True)
class PushOperatorProfile(SteeringProfile):
    """One simulated person: steering parameters and error-mode rates.

    Attributes
    ----------
    name, description
        Identifier (``op0``..) and a one-line portrait.
    gain
        Loop gain relative to the expert's (crossover frequency = 3.75 rad/s x gain).
    delay
        Effective reaction delay in seconds.
    neuromotor_lag
        Time constant ``T_N`` of the hand's first-order lag, seconds.
    observation_noise, motor_noise
        Remnant noise standard deviations as fractions of the perceived displacement / the
        command.
    p_overshoot_approach, p_early_descend, p_misdirected_push, p_backtrack
        Probability per episode of each error mode.
    overshoot_cm
        Range (uniform) of the overshoot past the push point.
    early_descend_cm
        Range of the remaining distance to the push point at which an early descent starts.
    misdirection_deg
        Range of the misdirected push's angle off the goal line.
    mistake_steps
        Range (inclusive integers) of steps of an early descent, a misdirected push and a
        backtrack's wrong move.
    p_wrong_goal
        Probability per episode that the operator misreads the goal and pushes the block toward
        another place for the whole episode (a bad episode; default 0, see
        :func:`with_wrong_goal`).
    """

    # name, description, gain, delay, neuromotor_lag, observation_noise, motor_noise: the
    # fields of SteeringProfile, first and in that order
    p_overshoot_approach: float
    p_early_descend: float
    p_misdirected_push: float
    p_backtrack: float
    dead_zone: float = DEAD_ZONE
    overshoot_cm: tuple[float, float] = (3.0, 7.0)
    early_descend_cm: tuple[float, float] = (3.0, 8.0)
    misdirection_deg: tuple[float, float] = (20.0, 40.0)
    mistake_steps: tuple[int, int] = (6, 15)
    p_wrong_goal: float = 0.0

    error_modes = ERROR_MODES

    def __post_init__(self) -> None:
        super().__post_init__()  # gain, the error modes' probabilities, dead zone, wrong goal
        if not 0 <= self.delay < HISTORY_SECONDS - 2 * STEP_SECONDS:
            raise ConfigError(f"{self.name}: delay must lie in [0, 0.5) s, got {self.delay}")
        if not self.neuromotor_lag > 0:
            raise ConfigError(f"{self.name}: neuromotor_lag must be positive")
        lo, hi = self.mistake_steps
        if not 1 <= lo <= hi:
            raise ConfigError(f"{self.name}: mistake_steps must be 1 <= low <= high")


PUSH_OPERATOR_PROFILES: tuple[PushOperatorProfile, ...] = (
    PushOperatorProfile(
        "op0", "practised and cautious: low gain, short delay, steady hand",
        gain=0.8, delay=0.12, neuromotor_lag=0.10, observation_noise=0.12, motor_noise=0.06,
        p_overshoot_approach=0.10, p_early_descend=0.10, p_misdirected_push=0.05,
        p_backtrack=0.05,
    ),
    PushOperatorProfile(
        "op1", "practised and brisk: the expert's gain, quick reactions",
        gain=1.0, delay=0.12, neuromotor_lag=0.10, observation_noise=0.14, motor_noise=0.08,
        p_overshoot_approach=0.15, p_early_descend=0.10, p_misdirected_push=0.10,
        p_backtrack=0.10,
    ),
    PushOperatorProfile(
        "op2", "average: a little over-correcting, typical remnant",
        gain=1.1, delay=0.16, neuromotor_lag=0.12, observation_noise=0.18, motor_noise=0.10,
        p_overshoot_approach=0.25, p_early_descend=0.20, p_misdirected_push=0.15,
        p_backtrack=0.15,
    ),
    PushOperatorProfile(
        "op3", "average with slow reactions: the expert's gain but a long delay",
        gain=1.0, delay=0.22, neuromotor_lag=0.15, observation_noise=0.18, motor_noise=0.10,
        p_overshoot_approach=0.25, p_early_descend=0.20, p_misdirected_push=0.20,
        p_backtrack=0.15,
    ),
    PushOperatorProfile(
        "op4", "over-corrector: high gain from fast-paced habits",
        gain=1.3, delay=0.16, neuromotor_lag=0.10, observation_noise=0.18, motor_noise=0.12,
        p_overshoot_approach=0.30, p_early_descend=0.30, p_misdirected_push=0.20,
        p_backtrack=0.20,
    ),
    PushOperatorProfile(
        "op5", "hesitant novice: low gain, long delay, unsure plan",
        gain=0.8, delay=0.25, neuromotor_lag=0.18, observation_noise=0.22, motor_noise=0.12,
        p_overshoot_approach=0.35, p_early_descend=0.30, p_misdirected_push=0.30,
        p_backtrack=0.25,
    ),
    PushOperatorProfile(
        "op6", "aggressive novice: high gain and a long delay, overshoots and oscillates",
        gain=1.4, delay=0.22, neuromotor_lag=0.12, observation_noise=0.22, motor_noise=0.15,
        p_overshoot_approach=0.40, p_early_descend=0.35, p_misdirected_push=0.30,
        p_backtrack=0.30,
    ),
    PushOperatorProfile(
        "op7", "erratic novice: everything at once, noisiest hand",
        gain=1.2, delay=0.25, neuromotor_lag=0.15, observation_noise=0.25, motor_noise=0.18,
        p_overshoot_approach=0.50, p_early_descend=0.40, p_misdirected_push=0.40,
        p_backtrack=0.35,
    ),
)  # fmt: skip
"""The eight operator profiles, from most to least skilled (roughly). The error-mode
probabilities are part extraction's operators' (``overshoot_extension`` -> ``overshoot_approach``,
``overshoot_rotation`` -> ``early_descend``, ``early_sweep`` -> ``misdirected_push``,
``backtrack`` -> ``backtrack``), set a priori."""


WRONG_GOAL_TURN_DEG = (90.0, 270.0)
"""A misread goal: the true goal turned about the block by an angle uniform in this range (at
least a quarter turn off the true push direction, at the same push distance)."""


def wrong_goal_state(state: np.ndarray, goal_xy: np.ndarray) -> np.ndarray:
    """``state`` with the goal at ``goal_xy``: the scene as the misreading person plans it."""
    out = np.array(state, dtype=np.float64, copy=True)
    out[GOAL_XY] = goal_xy
    out[GOAL_REL_XY] = np.asarray(goal_xy) - out[BLOCK_XY]
    return out


def apply_dead_zone(command: np.ndarray, dead_zone: float) -> np.ndarray:
    """Radial scaled dead zone of the controller (``numpy.linalg.norm``): zero inside
    ``dead_zone``, rescaled to [0, 1] outside (:func:`demosift.sim.teleop.radial_dead_zone`).
    """
    return radial_dead_zone(command, dead_zone, _controller_norm)


def _controller_norm(command: np.ndarray) -> float:
    return float(np.linalg.norm(command))


_Mode = ErrorMode  # the active error mode (its fields in demosift.sim.teleop)


def _rotate_xy(v: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    out = np.array(v, dtype=np.float64)
    out[0], out[1] = c * v[0] - s * v[1], s * v[0] + c * v[1]
    return out


class PushOperator(SimulatedOperatorBase):
    """One operator teleoperating FetchPush; :meth:`reset` per episode, :meth:`act` per step.

    Parameters
    ----------
    profile
        The person's parameters.
    expert
        Whose intent they follow (default :class:`FetchPushExpert`).
    """

    error_modes = ERROR_MODES
    n_axes = 3

    def __init__(self, profile: PushOperatorProfile, expert: FetchPushExpert | None = None):
        expert = expert or FetchPushExpert()
        super().__init__(
            profile,
            expert,
            step_seconds=STEP_SECONDS,
            history_length=int(math.ceil(HISTORY_SECONDS / STEP_SECONDS)) + 1,
            label_tolerance=LABEL_TOLERANCE,
            loop_gain=profile.gain * expert.gain,
        )

    def _reset_task(self, state: np.ndarray, rng: np.random.Generator) -> None:
        p = self.profile
        self._early_at = rng.uniform(*p.early_descend_cm) * 0.01
        self._misdirect_after = int(rng.integers(0, 10))
        self._push_steps = 0
        self._backtrack_at = int(rng.integers(10, 60))
        self._approach_direction = np.zeros(2)

    def _draw_wrong_goal(
        self, state: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, dict]:
        turn = math.radians(rng.uniform(*WRONG_GOAL_TURN_DEG))
        s = np.asarray(state, dtype=np.float64)
        goal = s[BLOCK_XY] + _rotate_xy(s[GOAL_XY] - s[BLOCK_XY], turn)
        return goal, {"turn_deg": math.degrees(turn)}

    def _misread(self, perceived: np.ndarray) -> np.ndarray:
        return wrong_goal_state(perceived, self._wrong_goal)

    def _intended(self, state: np.ndarray) -> np.ndarray:
        return self.expert.act(state)

    # ------------------------------------------------------------ perception
    def _perceived(self) -> np.ndarray:
        """The state as it was ``delay`` seconds ago (linear interpolation between steps)."""
        lag_steps = self.profile.delay / STEP_SECONDS
        whole = int(lag_steps)
        frac = lag_steps - whole
        older, newer = self._states_around(whole)
        return newer + frac * (older - newer)

    def _follow(self, plan) -> None:
        if plan.phase == "approach":
            heading = np.asarray(plan.increment[:2], dtype=np.float64)
            norm = math.hypot(*heading)
            if norm > 0:
                self._approach_direction = heading / norm
        if plan.phase == "push":
            self._push_steps += 1

    def _steps(self) -> int:
        lo, hi = self.profile.mistake_steps
        return int(self._rng.integers(lo, hi + 1))

    # ------------------------------------------------------------ error modes
    def _maybe_start_mode(self, plan, perceived: np.ndarray) -> None:
        p, rng = self.profile, self._rng
        grip = perceived[GRIPPER]
        previous = self._last_phase
        for kind in list(self._pending):
            mode = None
            if kind == "overshoot_approach" and previous == "approach" and plan.phase == "descend":
                # just over the push point: keep going the way the approach went
                direction = self._approach_direction
                if np.hypot(*direction) > 0:
                    extra = rng.uniform(*p.overshoot_cm) * 0.01
                    target = np.asarray(plan.waypoint[:2]) + extra * direction
                    mode = _Mode(kind, self._t, 40, target=target)
            elif kind == "early_descend" and plan.phase == "approach":
                high = grip[2] > TABLE_HEIGHT + 0.75 * self.expert.travel_height
                remaining = math.hypot(*(np.asarray(plan.waypoint[:2]) - grip[:2]))
                if high and remaining <= self._early_at:
                    mode = _Mode(kind, self._t, self._steps())
            elif kind == "misdirected_push" and plan.phase == "push":
                if self._push_steps >= self._misdirect_after:
                    angle = math.radians(rng.uniform(*p.misdirection_deg))
                    angle *= 1.0 if rng.random() < 0.5 else -1.0
                    mode = _Mode(kind, self._t, self._steps(), angle=angle)
            elif kind == "backtrack" and self._t >= self._backtrack_at:
                if plan.phase in ("approach", "push"):
                    heading = np.asarray(plan.increment[:2], dtype=np.float64)
                    heading_angle = math.atan2(heading[1], heading[0])
                    # a wrong horizontal direction: at least 90 degrees off the intended one
                    wrong = heading_angle + math.pi + rng.uniform(-0.5, 0.5) * math.pi
                    size = 0.6 / self.expert.gain  # a brisk move: 0.6 of the travel
                    intent = np.array([size * math.cos(wrong), size * math.sin(wrong), 0.0])
                    mode = _Mode(kind, self._t, self._steps(), intent=intent, replay=[])
            if mode is not None:
                self.start_mode(mode)
                return

    def _mode_intent(self, plan, perceived: np.ndarray) -> np.ndarray | None:
        """The misaligned intent (increment in action units) of the active mode, if any."""
        m = self._mode
        if m is None:
            return None
        grip = perceived[GRIPPER]
        intent: np.ndarray | None
        if m.kind == "overshoot_approach":
            remaining = (m.target - grip[:2]) / DISPLACEMENT_PER_UNIT
            intent = None if math.hypot(*remaining) <= 0.3 else np.array([*remaining, 0.0])
        elif m.kind == "early_descend":
            low_z = TABLE_HEIGHT + self.expert.push_height
            if grip[2] <= TABLE_HEIGHT + 0.5 * BLOCK_HALF_SIZE:
                intent = None
            else:
                waypoint = np.array([*plan.waypoint[:2], low_z])
                intent = (waypoint - grip) / DISPLACEMENT_PER_UNIT
        elif m.kind == "misdirected_push":
            intent = _rotate_xy(np.asarray(plan.increment, dtype=np.float64), m.angle)
        else:
            intent = self.backtrack_intent()
        return self.mode_step(intent)

    # ------------------------------------------------------------ the controller
    def _norm(self, command: np.ndarray) -> float:
        return _controller_norm(command)

    def _gate(self, command: np.ndarray) -> np.ndarray:
        return clip_to_ball(command)

    def _deviation(self, difference: np.ndarray) -> float:
        return float(np.linalg.norm(difference))


# ---------------------------------------------------------------- datasets
def run_push_episode(
    env: FetchPushEnv, operator: PushOperator, initial_state: PushState, rng: np.random.Generator
) -> dict[str, Any]:
    """Let ``operator`` demonstrate once from ``initial_state``; returns per-frame arrays.

    Frames are ``(observation before the step, control)`` pairs; the episode ends on the step
    that brings the block to the goal or after ``env.max_steps`` steps.
    """
    return run_episode(env, operator, initial_state, rng, images=False)


PUSH_STREAM = (7,)
"""Tags the FetchPush task's episode seeds, so its operators never share a stream with part
extraction's: ``SeedSequence([seed, 7, operator, episode])``."""


def simulate_push_demonstrations(
    n_operators: int = 8,
    n_episodes: int = 60,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    n_jobs: int = 1,
    *,
    profiles: Sequence[PushOperatorProfile] | None = None,
    states: Sequence[PushState] | None = None,
    max_steps: int = MAX_STEPS,
) -> Demonstrations:
    """Simulate the protocol's data collection on FetchPush: every operator, the same starts.

    Parameters
    ----------
    n_operators
        How many of :data:`PUSH_OPERATOR_PROFILES` (or of ``profiles``) demonstrate, in order.
    n_episodes
        Episodes per operator: the first ``n_episodes`` training starts (at most 60).
    seed
        Seeds the operators' randomness (the episode on the ``i``-th start by operator ``k``
        draws from ``SeedSequence([seed, 7, k, i])``, so the data do not depend on ``n_jobs``,
        and the first episodes do not change when ``n_episodes`` grows). The starts are the
        fixed training set (``initial_states("train", 0)``) unless ``states`` is given.
    progress
        Called as ``progress(episodes_done, episodes_total)`` as work completes.
    n_jobs
        Worker processes (joblib); 1 runs in this process.
    profiles
        Operator profiles to use instead of :data:`PUSH_OPERATOR_PROFILES`.
    states
        Starts to use instead of the training set (``n_episodes`` is then ignored).
    max_steps
        Time limit of a demonstration in steps.

    Returns
    -------
    Demonstrations
        Episodes ordered by operator, then start, with observation ``state``, annotations
        ``mistake`` (int8, :data:`demosift.data.labels.MISTAKE_LABELS`), ``gripper_xy`` (N x 2
        metres) and ``intended_actions`` (N x 3), and episode metadata ``operator``, ``index``,
        ``success``, ``source`` (``"sim"``), ``initial_state`` and ``events`` (the error modes
        that occurred, with their start and end steps).
    """
    profiles = tuple(PUSH_OPERATOR_PROFILES if profiles is None else profiles)
    states = check_simulation(
        profiles, n_operators, n_episodes, states, lambda: initial_states("train"), "start"
    )
    recording = Recording(
        make_env=partial(FetchPushEnv, max_steps=max_steps),
        make_operator=PushOperator,
        stream=PUSH_STREAM,
    )
    episodes = simulate_operators(recording, profiles, n_operators, states, seed, progress, n_jobs)
    return assemble_demonstrations(
        episodes,
        profiles,
        observation_keys=["state"],
        control_hz=1.0 / STEP_SECONDS,
        action_names=ACTION_NAMES,
        task_attrs={"env_id": ENV_ID, "state_names": list(STATE_NAMES)},
        generator="demosift.sim.fetch_push_operators.simulate_push_demonstrations",
        seed=seed,
        label_tolerance=LABEL_TOLERANCE,
        max_steps=max_steps,
    )
