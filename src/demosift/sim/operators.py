"""Simulated human operators who teleoperate the part-extraction arm with an analog stick.

Each operator wants what the scripted expert (:mod:`demosift.sim.experts`) wants, and gets it
through a model of a person steering a thumbstick, plus occasional misaligned intentions. Every
frame records the demonstrated control ``u_H`` (what the robot received), the intended control
``u*`` (the expert's control at the true state: what the operator meant before any human error)
and a ground-truth ``mistake`` label.

Steering: a crossover-model operator (jitter)
---------------------------------------------
The stick commands pose deltas, so the arm's pose is the integral of the stick: a rate-control
(``K/s``) element. McRuer's crossover model says a person closing a loop around a ``K/s`` element
behaves like a gain with a time delay, ``Y_p = K_p exp(-tau s)``, followed by a neuromotor lag
``1 / (T_N s + 1)``, with crossover frequencies of a few rad/s, effective delays of 0.1-0.3 s and
``T_N`` near 0.1 s (McRuer and Jex, "A review of quasi-linear pilot models", IEEE Trans. Human
Factors in Electronics, 1967). In code, at every 0.35 s step:

1. **Reaction delay.** The operator sees the scene as it was ``delay`` seconds ago (their
   visuomotor delay plus the video latency): the state is interpolated between the recorded
   steps along the PD controller's critically damped step response (the arm moves early in each
   step and is nearly still by its end), so delays below ~0.2 s barely matter and a 0.45 s delay
   sees the previous step.
2. **Intent and gain.** They compute the expert's desired pose change from that stale view and
   push the stick by ``gain`` times it. ``gain = 1`` is dead-beat (the remaining error in one
   step); the crossover frequency is ``gain / 0.35 s``, so a person who keeps the 3-5 rad/s
   crossover they use on continuous tasks brings ``gain`` of 1.0-1.7 to this slowly sampled
   system and over-corrects, while a practised, "move and wait" operator settles below 1.
   Delay and gain together overshoot waypoints and oscillate around them (back-and-forth
   motion), keep pushing the old direction after a phase switch (oversteer), and bias the
   demonstrated control away from the intended one in a state-dependent way: the mean
   demonstrated action at a state is not the intended action.
3. **Remnant.** Observation noise multiplies each perceived error by ``1 + N(0, s_o)`` and motor
   noise adds ``N(0, s_m |c|)`` to the command ``c``: noise that scales with the signal, as in
   Levison, Baron and Kleinman's remnant model ("A model for human controller remnant", IEEE
   Trans. Man-Machine Systems, 1969), whose normalised observation and motor noise ratios are
   about 0.01 (-20 dB) and 0.003 (-25 dB). We use per-step standard deviations of 0.12-0.25
   (observation) and 0.06-0.18 (motor) of the signal, the order of ``sqrt(pi rho)`` for those
   ratios; turning a spectral ratio into a per-step deviation at 0.35 s is approximate.
4. **Stick.** The thumb cannot push past the stick's round gate (commands are clipped to the
   unit disc, so a full diagonal is 0.71 on each axis), the hand follows the command through the
   first-order neuromotor lag ``T_N`` (at 0.35 s sampling a 0.1-0.2 s lag blends in only
   3-17% of the previous command), and the software's radial dead zone zeroes deflections below
   8689/32767 = 0.265 of the travel and rescales the rest (Microsoft's recommended XInput
   right-thumbstick dead zone; the paper's operators used an Xbox 360 controller's right stick).

Misaligned intentions (obstructive actions, section V)
------------------------------------------------------
Each episode, each of four error modes happens at most once, with a per-operator probability;
while one is active it replaces the operator's intent (and still goes through the steering
model above):

- ``overshoot_extension``: at the moment the gripper reaches the seam's depth the operator keeps
  extending by a few centimetres (depth along the arm is what an overhead view shows worst), then
  notices and pulls back: the paper's "exaggerated motion, where extension or approach overshot
  the desired part".
- ``overshoot_rotation``: when the gripper is lined up with the seam the operator keeps rotating
  by several degrees, then comes back (figure 3: "the demonstrator moves left excessively").
- ``early_sweep``: the operator starts the sweep before the gripper is deep enough, sweeps a few
  steps (grazing or missing the part), realises it is not working and goes back to the approach
  ("starting a behavior too early ... forced to self-correct").
- ``backtrack``: the operator commits for a few steps to a move that would not succeed (rotating
  the wrong way, or pushing outward instead of sweeping), then backtracks by reversing it
  ("moved for some time in one direction, but decided to backtrack after finding that would not
  be likely to succeed").

Bad episodes (off by default)
-----------------------------
``p_wrong_goal`` (0 for every profile of :data:`OPERATOR_PROFILES`, so their data do not change)
is the probability per episode that the operator **misreads the goal**: for the whole episode
they demonstrate the task toward another part (a slot drawn uniformly from the other three),
aligning with, inserting beside and sweeping that part, still through the steering model and
still making the error modes above. Such a demonstration is wrong from start to end: its frames
are labelled against the true goal (slot 0) like every other frame, ``obstructive`` where they
deviate, and the episode's ``events`` record ``{"mode": "wrong_goal", "slot": k}``. It is the
planted bad episode the episode rule (:mod:`demosift.clean.episodes`) is measured on
(:func:`with_wrong_goal`).

Labels
------
A frame's ``mistake`` is ``none`` when its demonstrated control is within
:data:`LABEL_TOLERANCE` (Euclidean, action units) of the intended one; otherwise ``obstructive``
when an error mode was active at that frame and ``jitter`` when the deviation came from the
steering model alone. So every labelled frame is one whose control is wrong, and the label says
why.

Numbers
-------
The steering parameters of :data:`OPERATOR_PROFILES` sit inside the ranges above. The error-mode
probabilities and sizes are not measured quantities (the paper reports none); they are spread
from a practised operator to an erratic novice, fixed before any cleaning method was run on the
data and not adjusted since.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np

from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError
from demosift.sim.experts import PartExtractionExpert, clip_to_disc
from demosift.sim.part_extraction import (
    EXTENSION_PER_UNIT,
    MAX_STEPS,
    N_PARTS,
    PART_OFFSET,
    PD_NATURAL_FREQUENCY,
    ROTATION_PER_UNIT,
    STATE_NAMES,
    STEP_SECONDS,
    InitialState,
    PartExtractionEnv,
    initial_states,
)
from demosift.sim.teleop import (
    ErrorMode,
    Recording,
    SimulatedOperatorBase,
    SteeringProfile,
    assemble_demonstrations,
    check_simulation,
    radial_dead_zone,
    simulate_operators,
)
from demosift.sim.teleop import run_episode as run_episode  # re-exported: its old home
from demosift.sim.teleop import with_wrong_goal as with_wrong_goal  # the module docstring's

ENV_ID = "demosift/PartExtraction-v0"
XINPUT_RIGHT_DEAD_ZONE = 8689 / 32767
"""Microsoft's recommended XInput right-thumbstick dead zone, as a fraction of full travel."""
LABEL_TOLERANCE = 0.25
"""Deviation (action units, Euclidean) above which a frame is labelled as a mistake: a quarter of
the stick's travel, about the size of the dead zone the interface itself treats as unintended."""
ERROR_MODES = ("overshoot_extension", "overshoot_rotation", "early_sweep", "backtrack")


@dataclass(frozen=True)
class OperatorProfile(SteeringProfile):
    """One simulated person: steering parameters and error-mode rates.

    Attributes
    ----------
    name, description
        Identifier (``op0``..) and a one-line portrait.
    gain
        Loop gain relative to dead-beat (crossover frequency = gain / 0.35 s).
    delay
        Effective reaction delay in seconds (visuomotor delay plus video latency).
    neuromotor_lag
        Time constant ``T_N`` of the hand's first-order lag, seconds.
    observation_noise, motor_noise
        Remnant noise standard deviations as fractions of the perceived error / the command.
    dead_zone
        Radial stick dead zone as a fraction of travel (the interface's, same for everyone).
    p_overshoot_extension, p_overshoot_rotation, p_early_sweep, p_backtrack
        Probability per episode of each error mode.
    overshoot_extension_cm, overshoot_rotation_deg
        Range (uniform) of the overshoot beyond the intended depth / angle.
    early_sweep_cm
        Range of the remaining depth (cm) at which a premature sweep starts.
    early_sweep_steps, backtrack_steps
        Range (inclusive integers) of steps spent on the premature sweep / the wrong move.
    p_wrong_goal
        Probability per episode that the whole episode is demonstrated toward the wrong part
        (a bad episode; default 0: see the module docstring).
    """

    # name, description, gain, delay, neuromotor_lag, observation_noise, motor_noise: the
    # fields of SteeringProfile, first and in that order
    p_overshoot_extension: float
    p_overshoot_rotation: float
    p_early_sweep: float
    p_backtrack: float
    dead_zone: float = XINPUT_RIGHT_DEAD_ZONE
    overshoot_extension_cm: tuple[float, float] = (3.0, 7.0)
    overshoot_rotation_deg: tuple[float, float] = (6.0, 15.0)
    early_sweep_cm: tuple[float, float] = (2.0, 6.0)
    early_sweep_steps: tuple[int, int] = (2, 5)
    backtrack_steps: tuple[int, int] = (3, 6)
    p_wrong_goal: float = 0.0

    error_modes = ERROR_MODES

    def __post_init__(self) -> None:
        super().__post_init__()  # gain, the error modes' probabilities, dead zone, wrong goal
        if not 0 <= self.delay < 2 * STEP_SECONDS:
            raise ConfigError(f"{self.name}: delay must lie in [0, 0.7) s, got {self.delay}")


OPERATOR_PROFILES: tuple[OperatorProfile, ...] = (
    OperatorProfile(
        "op0", "practised and cautious: moves, waits, looks (low gain, short delay, steady hand)",
        gain=0.8, delay=0.25, neuromotor_lag=0.10, observation_noise=0.12, motor_noise=0.06,
        p_overshoot_extension=0.10, p_overshoot_rotation=0.10, p_early_sweep=0.05,
        p_backtrack=0.05,
    ),
    OperatorProfile(
        "op1", "practised and brisk: near dead-beat gain, quick reactions",
        gain=1.1, delay=0.25, neuromotor_lag=0.10, observation_noise=0.14, motor_noise=0.08,
        p_overshoot_extension=0.15, p_overshoot_rotation=0.10, p_early_sweep=0.10,
        p_backtrack=0.10,
    ),
    OperatorProfile(
        "op2", "average: a little over-correcting, typical remnant",
        gain=1.2, delay=0.30, neuromotor_lag=0.12, observation_noise=0.18, motor_noise=0.10,
        p_overshoot_extension=0.25, p_overshoot_rotation=0.20, p_early_sweep=0.15,
        p_backtrack=0.15,
    ),
    OperatorProfile(
        "op3", "average with slow reactions: dead-beat gain but a long delay",
        gain=1.0, delay=0.40, neuromotor_lag=0.15, observation_noise=0.18, motor_noise=0.10,
        p_overshoot_extension=0.25, p_overshoot_rotation=0.20, p_early_sweep=0.20,
        p_backtrack=0.15,
    ),
    OperatorProfile(
        "op4", "over-corrector: high gain from continuous-control habits",
        gain=1.5, delay=0.30, neuromotor_lag=0.10, observation_noise=0.18, motor_noise=0.12,
        p_overshoot_extension=0.30, p_overshoot_rotation=0.30, p_early_sweep=0.20,
        p_backtrack=0.20,
    ),
    OperatorProfile(
        "op5", "hesitant novice: low gain, long delay, unsure plan",
        gain=0.9, delay=0.45, neuromotor_lag=0.18, observation_noise=0.22, motor_noise=0.12,
        p_overshoot_extension=0.35, p_overshoot_rotation=0.30, p_early_sweep=0.30,
        p_backtrack=0.25,
    ),
    OperatorProfile(
        "op6", "aggressive novice: high gain and long delay, overshoots and oscillates",
        gain=1.6, delay=0.40, neuromotor_lag=0.12, observation_noise=0.22, motor_noise=0.15,
        p_overshoot_extension=0.40, p_overshoot_rotation=0.35, p_early_sweep=0.30,
        p_backtrack=0.30,
    ),
    OperatorProfile(
        "op7", "erratic novice: everything at once, noisiest hand",
        gain=1.4, delay=0.45, neuromotor_lag=0.15, observation_noise=0.25, motor_noise=0.18,
        p_overshoot_extension=0.50, p_overshoot_rotation=0.40, p_early_sweep=0.40,
        p_backtrack=0.35,
    ),
)  # fmt: skip
"""The eight operator profiles, from most to least skilled (roughly)."""


def wrong_goal_state(state: np.ndarray, slot: int) -> np.ndarray:
    """``state`` with part ``slot`` and part 0 swapped: the scene as a person misreading the
    goal plans it (the expert always extracts slot 0).
    """
    out = np.array(state, dtype=np.float64, copy=True)
    a, b = PART_OFFSET, PART_OFFSET + 4 * int(slot)
    out[a : a + 4], out[b : b + 4] = state[b : b + 4], state[a : a + 4]
    return out


def apply_dead_zone(stick: np.ndarray, dead_zone: float) -> np.ndarray:
    """Radial scaled dead zone of the stick (``math.hypot``): zero inside ``dead_zone``,
    rescaled to [0, 1] outside (:func:`demosift.sim.teleop.radial_dead_zone`).
    """
    return radial_dead_zone(stick, dead_zone, _stick_norm)


def _stick_norm(stick: np.ndarray) -> float:
    return math.hypot(*stick)


def step_response(elapsed: float, natural_frequency: float = PD_NATURAL_FREQUENCY) -> float:
    """Fraction of a commanded pose change completed ``elapsed`` seconds into a step."""
    x = natural_frequency * max(elapsed, 0.0)
    return 1.0 - (1.0 + x) * math.exp(-x)


_Mode = ErrorMode  # the active error mode (its fields in demosift.sim.teleop)


class SimulatedOperator(SimulatedOperatorBase):
    """One operator steering the arm; call :meth:`reset` per episode, then :meth:`act` per step.

    Parameters
    ----------
    profile
        The person's parameters.
    expert
        Whose intent they follow (default :class:`PartExtractionExpert`).
    """

    error_modes = ERROR_MODES
    n_axes = 2

    def __init__(self, profile: OperatorProfile, expert: PartExtractionExpert | None = None):
        super().__init__(
            profile,
            expert or PartExtractionExpert(),
            step_seconds=STEP_SECONDS,
            history_length=4,
            label_tolerance=LABEL_TOLERANCE,
            loop_gain=profile.gain,
        )

    def _reset_task(self, state: np.ndarray, rng: np.random.Generator) -> None:
        p = self.profile
        self._early_at = rng.uniform(*p.early_sweep_cm) * 0.01
        self._backtrack_at = int(rng.integers(4, 40))
        self._align_direction = 1.0

    def _draw_wrong_goal(self, state: np.ndarray, rng: np.random.Generator) -> tuple[int, dict]:
        slot = int(rng.integers(1, N_PARTS))
        return slot, {"slot": slot}

    def _misread(self, perceived: np.ndarray) -> np.ndarray:
        return wrong_goal_state(perceived, self._wrong_goal)

    def _intended(self, state: np.ndarray) -> np.ndarray:
        return clip_to_disc(self.expert.plan(state).increment)

    # ------------------------------------------------------------ perception
    def _perceived(self) -> np.ndarray:
        delay = self.profile.delay
        whole = int(delay // STEP_SECONDS)
        frac = delay - whole * STEP_SECONDS
        older, newer = self._states_around(whole)
        if frac == 0.0:
            return newer
        w = step_response(STEP_SECONDS - frac)
        return older + w * (newer - older)

    def _follow(self, plan) -> None:
        if plan.phase == "align" and plan.increment[0] != 0:
            self._align_direction = math.copysign(1.0, plan.increment[0])

    # ------------------------------------------------------------ error modes
    def _maybe_start_mode(self, plan, perceived: np.ndarray) -> None:
        p, rng = self.profile, self._rng
        theta, r = float(perceived[2]), float(perceived[3])
        previous = self._last_phase
        for kind in list(self._pending):
            mode = None
            if kind == "overshoot_extension" and plan.phase == "sweep" and previous == "insert":
                # the gripper just reached the seam's depth: keep extending
                extra = rng.uniform(*p.overshoot_extension_cm) * 0.01
                mode = _Mode(kind, self._t, 12, target=r + extra)
            elif kind == "overshoot_rotation" and plan.phase == "insert" and previous == "align":
                # just lined up with the seam: keep rotating the way it was going
                direction = self._align_direction
                extra = math.radians(rng.uniform(*p.overshoot_rotation_deg))
                mode = _Mode(
                    kind, self._t, 12, target=theta + direction * extra, direction=direction
                )
            elif kind == "early_sweep" and plan.phase == "insert":
                if 0 < plan.target_r - r <= self._early_at:
                    n = int(rng.integers(p.early_sweep_steps[0], p.early_sweep_steps[1] + 1))
                    mode = _Mode(kind, self._t, n, intent=(-1.0, 0.0))
            elif kind == "backtrack" and self._t >= self._backtrack_at:
                if plan.phase in ("insert", "sweep"):
                    n = int(rng.integers(p.backtrack_steps[0], p.backtrack_steps[1] + 1))
                    if plan.phase == "sweep":
                        wrong = (0.0, 1.0)  # push outward instead of sweeping
                    else:
                        wrong = (-1.0, 0.0) if rng.random() < 0.5 else (1.0, 0.0)
                    mode = _Mode(kind, self._t, n, intent=wrong, replay=[])
            if mode is not None:
                self.start_mode(mode)
                return

    def _mode_intent(self, plan, perceived: np.ndarray) -> np.ndarray | None:
        """The misaligned intent (pose change in action units) of the active mode, if any."""
        m = self._mode
        if m is None:
            return None
        theta, r = float(perceived[2]), float(perceived[3])
        intent: tuple[float, float] | None
        if m.kind == "overshoot_extension":
            remaining = (m.target - r) / EXTENSION_PER_UNIT
            intent = None if remaining <= 0.3 else (0.0, remaining)
        elif m.kind == "overshoot_rotation":
            remaining = (m.target - theta) / ROTATION_PER_UNIT
            intent = None if remaining * m.direction <= 0.3 else (remaining, 0.0)
        elif m.kind == "early_sweep":
            intent = m.intent
        else:
            intent = self.backtrack_intent()
        return self.mode_step(intent)

    # ------------------------------------------------------------ the stick
    def _norm(self, command: np.ndarray) -> float:
        return _stick_norm(command)

    def _gate(self, command: np.ndarray) -> np.ndarray:
        return clip_to_disc(command)

    def _deviation(self, difference: np.ndarray) -> float:
        return float(np.hypot(*difference))


# ---------------------------------------------------------------- datasets
def simulate_demonstrations(
    n_operators: int = 8,
    n_episodes: int = 60,
    image_size: int = 64,
    seed: int = 0,
    obs_mode: str = "both",
    progress: Callable[[int, int], None] | None = None,
    n_jobs: int = 1,
    *,
    profiles: Sequence[OperatorProfile] | None = None,
    states: Sequence[InitialState] | None = None,
) -> Demonstrations:
    """Simulate the paper's data collection: every operator demonstrates the same states.

    Parameters
    ----------
    n_operators
        How many of :data:`OPERATOR_PROFILES` (or of ``profiles``) demonstrate, in order.
    n_episodes
        Episodes per operator: the first ``n_episodes`` training initial states (at most 60).
    image_size
        Side of the ``image`` observation.
    seed
        Seeds the operators' randomness (the episode on the ``i``-th initial state by operator
        ``k`` draws from ``SeedSequence([seed, k, i])``, so the data do not depend on
        ``n_jobs``, and the first episodes do not change when ``n_episodes`` grows). The initial
        states are the fixed training set (``initial_states("train", 0)``) unless ``states``
        is given.
    obs_mode
        ``"both"``, ``"state"`` or ``"image"``: which observations to store.
    progress
        Called as ``progress(episodes_done, episodes_total)`` as work completes.
    n_jobs
        Worker processes (joblib); 1 runs in this process.
    profiles
        Operator profiles to use instead of :data:`OPERATOR_PROFILES`.
    states
        Initial states to use instead of the training set (``n_episodes`` is then ignored).

    Returns
    -------
    Demonstrations
        Episodes ordered by operator, then initial state, with annotations ``mistake`` (int8,
        :data:`demosift.data.labels.MISTAKE_LABELS`), ``gripper_xy`` (N x 2 metres) and
        ``intended_actions`` (N x 2), and episode metadata ``operator``, ``index``, ``success``,
        ``source`` (``"sim"``), ``initial_state`` and ``events`` (the error modes that occurred,
        with their start and end steps).
    """
    profiles = tuple(OPERATOR_PROFILES if profiles is None else profiles)
    if obs_mode not in ("both", "state", "image"):
        raise ConfigError(f"obs_mode must be 'both', 'state' or 'image', got {obs_mode!r}")
    states = check_simulation(
        profiles, n_operators, n_episodes, states, lambda: initial_states("train"), "initial state"
    )
    images = obs_mode in ("both", "image")
    recording = Recording(
        make_env=partial(
            PartExtractionEnv, image_size=image_size, obs_mode="both" if images else "state"
        ),
        make_operator=SimulatedOperator,
        images=images,
    )
    episodes = simulate_operators(recording, profiles, n_operators, states, seed, progress, n_jobs)
    keys = [k for k in ("state", "image") if obs_mode in ("both", k)]
    return assemble_demonstrations(
        episodes,
        profiles,
        observation_keys=keys,
        control_hz=1.0 / STEP_SECONDS,
        action_names=["rotation", "extension"],
        task_attrs={
            "env_id": ENV_ID,
            "image_size": int(image_size),
            "state_names": list(STATE_NAMES),
        },
        generator="demosift.sim.operators.simulate_demonstrations",
        seed=seed,
        label_tolerance=LABEL_TOLERANCE,
        max_steps=MAX_STEPS,
    )
