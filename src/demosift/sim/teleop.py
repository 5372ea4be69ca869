"""What every task's simulated operators share: the steering loop, the backtrack, the recording.

Each task models its own person (:mod:`demosift.sim.operators` for part extraction,
:mod:`demosift.sim.fetch_push_operators` for FetchPush): what they perceive, which mistakes they
make and when, and their device. This module holds what is the same for every task, so that a
change to the human model reaches both simulators at once:

- :class:`SteeringProfile`: the fields, checks and methods every operator profile starts with,
  and :func:`with_wrong_goal` (the same profiles misreading the goal in a share of episodes);
- :class:`ErrorMode` and :meth:`SimulatedOperatorBase.mode_step`: an active misaligned intention
  and its bookkeeping (a backtrack's wrong move, then the same moves undone in reverse order);
- :class:`SimulatedOperatorBase`: one step of the crossover-model operator (perceive late, plan,
  maybe start an error mode, remnant noise, gain, device gate, neuromotor lag, dead zone, label),
  and :func:`radial_dead_zone` (the device's dead zone, under the task's own norm);
- :func:`run_episode`, :func:`simulate_operators`, :func:`assemble_demonstrations`: one
  recorded demonstration, every operator over every start (seeded per episode, in chunks, on
  joblib workers) and the resulting :class:`~demosift.data.demonstrations.Demonstrations`.

The numerical details that differ between the tasks (``math.hypot`` against
``numpy.linalg.norm``, the round gate against the ball) stay hooks of each task's operator:
they round differently in the last bit, and the simulators' data are kept bit-identical to
what they were (hash tests in ``tests/sim``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any, ClassVar, TypeVar

import numpy as np

from demosift.data.demonstrations import Demonstrations
from demosift.data.labels import MISTAKE_JITTER, MISTAKE_LABELS, MISTAKE_NONE, MISTAKE_OBSTRUCTIVE
from demosift.errors import ConfigError

#: Episodes one simulation task records (one operator, consecutive starts).
CHUNK_EPISODES = 10

P = TypeVar("P", bound="SteeringProfile")


@dataclass(frozen=True)
class SteeringProfile:
    """What every task's operator profile starts with: who, and how they steer.

    A task's profile (a frozen dataclass too) adds its error modes' probabilities
    ``p_<mode>`` (their names in :attr:`error_modes`), their sizes, the device's ``dead_zone``
    and ``p_wrong_goal``; :meth:`__post_init__` checks those that every task has.

    Attributes
    ----------
    name, description
        Identifier (``op0``..) and a one-line portrait.
    gain
        Loop gain, in (0, 3) (the task says relative to what).
    delay
        Effective reaction delay in seconds.
    neuromotor_lag
        Time constant ``T_N`` of the hand's first-order lag, seconds.
    observation_noise, motor_noise
        Remnant noise standard deviations as fractions of the perceived error / the command.
    """

    name: str
    description: str
    gain: float
    delay: float
    neuromotor_lag: float
    observation_noise: float
    motor_noise: float

    error_modes: ClassVar[tuple[str, ...]] = ()
    """The task's error modes, each with a probability field ``p_<mode>``."""

    def __post_init__(self) -> None:
        if not 0 < self.gain < 3:
            raise ConfigError(f"{self.name}: gain must lie in (0, 3), got {self.gain}")
        for mode in self.error_modes:
            if not 0 <= self.mode_probability(mode) <= 1:
                raise ConfigError(f"{self.name}: p_{mode} must be a probability")
        if not 0 <= getattr(self, "dead_zone", 0.0) < 1:
            raise ConfigError(f"{self.name}: dead_zone must lie in [0, 1)")
        if not 0 <= getattr(self, "p_wrong_goal", 0.0) <= 1:
            raise ConfigError(f"{self.name}: p_wrong_goal must be a probability")

    def mode_probability(self, mode: str) -> float:
        """Probability per episode of error mode ``mode``."""
        return float(getattr(self, f"p_{mode}"))

    def to_dict(self) -> dict[str, Any]:
        """JSON-able fields (tuples as lists); ``p_wrong_goal`` only when it is on."""
        out = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}
        if not out.get("p_wrong_goal"):  # off: the datasets' metadata stay as they were
            out.pop("p_wrong_goal", None)
        return out


def with_wrong_goal(profiles: Sequence[P], p_wrong_goal: float) -> tuple[P, ...]:
    """``profiles`` whose operators misread the goal in a share ``p_wrong_goal`` of episodes.

    Everything else about each person stays; what a misread goal is belongs to each task
    (:mod:`demosift.sim.operators`, :mod:`demosift.sim.fetch_push_operators`). Off (0) in every
    task's default profiles, so their data do not change.
    """
    return tuple(replace(p, p_wrong_goal=float(p_wrong_goal)) for p in profiles)


def radial_dead_zone(
    command: np.ndarray, dead_zone: float, norm: Callable[[np.ndarray], float]
) -> np.ndarray:
    """Radial scaled dead zone: zero inside ``dead_zone``, rescaled to [0, 1] outside.

    ``norm`` is the task's own (``math.hypot`` or ``numpy.linalg.norm``: they round
    differently in the last bit, and each task's data stay as they were).
    """
    c = np.asarray(command, dtype=np.float64)
    size = norm(c)
    if size <= dead_zone:
        return np.zeros_like(c)
    return c * (min((size - dead_zone) / (1.0 - dead_zone), 1.0) / size)


@dataclass
class ErrorMode:
    """An active misaligned intention.

    Attributes
    ----------
    kind, start
        The error mode's name and the step it started at.
    steps_left
        Steps it stays active (a backtrack: of its wrong move, then of the undoing).
    intent
        A fixed intent (a premature move, a backtrack's wrong move), in action units.
    target, direction, angle
        What the task's overshoot or misdirection heads for (a pose, a direction, an angle).
    replay
        A backtrack's intents so far, undone in reverse order.
    undoing
        A backtrack reversing its moves.
    """

    kind: str
    start: int
    steps_left: int
    intent: Any = None
    target: Any = None
    direction: float = 0.0
    angle: float = 0.0
    replay: list[Any] | None = None
    undoing: bool = False


class SimulatedOperatorBase:
    """A crossover-model person steering a task; :meth:`reset` per episode, :meth:`act` per step.

    Subclasses set :attr:`error_modes` and :attr:`n_axes` and implement the task's hooks:
    ``_reset_task`` (per-episode draws, after the error modes'), ``_draw_wrong_goal``,
    ``_misread``, ``_intended``, ``_perceived``, ``_follow``, ``_maybe_start_mode``,
    ``_mode_intent``, ``_norm`` (of a command, also the dead zone's), ``_gate`` (the device's
    travel) and ``_deviation`` (of the demonstrated from the intended control).

    Parameters
    ----------
    profile
        The person's parameters (``gain``, ``neuromotor_lag``, noise levels, error rates).
    expert
        Whose intent they follow (an object with ``plan(state)``).
    step_seconds
        The task's control period.
    history_length
        How many past states the operator keeps (more than its longest delay needs).
    label_tolerance
        Deviation above which a frame is labelled a mistake.
    loop_gain
        The command per unit of intent (the profile's gain times the expert's own, if any).
    """

    error_modes: tuple[str, ...] = ()
    n_axes = 2

    def __init__(
        self,
        profile: Any,
        expert: Any,
        *,
        step_seconds: float,
        history_length: int,
        label_tolerance: float,
        loop_gain: float,
    ) -> None:
        self.profile = profile
        self.expert = expert
        self._lag = math.exp(-step_seconds / profile.neuromotor_lag)
        self._history_length = int(history_length)
        self._label_tolerance = float(label_tolerance)
        self._loop_gain = loop_gain
        self.events: list[dict[str, Any]] = []

    def reset(self, state: np.ndarray, rng: np.random.Generator) -> None:
        """Start an episode from ``state``; ``rng`` drives every random choice in it."""
        p = self.profile
        self._rng = rng
        self._history = [np.asarray(state, dtype=np.float64)]
        self._command = np.zeros(self.n_axes)
        self._t = 0
        self._mode: ErrorMode | None = None
        self._pending = [m for m in self.error_modes if rng.random() < p.mode_probability(m)]
        self._last_phase: str | None = None
        self._reset_task(state, rng)
        self.events = []
        self._wrong_goal: Any = None
        if p.p_wrong_goal > 0 and rng.random() < p.p_wrong_goal:  # no draw when off
            self._wrong_goal, detail = self._draw_wrong_goal(state, rng)
            self.events.append({"mode": "wrong_goal", "start": 0, **detail})

    # ------------------------------------------------------------ error modes
    def mode_step(self, intent: Any) -> np.ndarray | None:
        """Count one step of the active mode; its intent as an array, or None when it ended.

        ``intent`` is the mode's intent at this step (None: the mode has reached its aim).
        A backtrack turns to undoing its moves when its wrong move's steps run out.
        """
        m = self._mode
        assert m is not None
        m.steps_left -= 1
        if m.kind == "backtrack" and not m.undoing and m.steps_left <= 0:
            m.undoing = True
            m.steps_left = len(m.replay) + 1
        if intent is None or m.steps_left < 0:
            self.events[-1]["end"] = self._t
            self._mode = None
            return None
        return np.asarray(intent, dtype=np.float64)

    def backtrack_intent(self) -> Any:
        """A backtrack's intent: the wrong move, then the same moves undone in reverse order."""
        m = self._mode
        assert m is not None and m.replay is not None
        if not m.undoing:
            m.replay.append(m.intent)
            return m.intent
        if m.replay:
            return -np.asarray(m.replay.pop(), dtype=np.float64)
        return None

    def start_mode(self, mode: ErrorMode) -> None:
        """Make ``mode`` the active one and record its start."""
        self._pending.remove(mode.kind)
        self._mode = mode
        self.events.append({"mode": mode.kind, "start": self._t})

    # ------------------------------------------------------------ acting
    def act(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """One step: ``(demonstrated control, intended control, mistake code)``.

        ``state`` is the true current state; the operator sees a delayed version of it.
        """
        state = np.asarray(state, dtype=np.float64)
        if self._t > 0:
            self._history.append(state)
            if len(self._history) > self._history_length:
                self._history.pop(0)
        p, rng = self.profile, self._rng
        intended = self._intended(state)
        perceived = self._perceived()
        if self._wrong_goal is not None:  # the whole episode heads for the misread goal
            perceived = self._misread(perceived)
        plan = self.expert.plan(perceived)
        self._follow(plan)
        if self._mode is None and self._pending:
            self._maybe_start_mode(plan, perceived)
        self._last_phase = plan.phase
        mode_intent = self._mode_intent(plan, perceived)
        in_mode = mode_intent is not None
        error = np.asarray(plan.increment if mode_intent is None else mode_intent, dtype=float)
        error = error * (1.0 + p.observation_noise * rng.standard_normal(self.n_axes))
        command = self._loop_gain * error
        noise = p.motor_noise * self._norm(command) * rng.standard_normal(self.n_axes)
        command = command + noise
        gated = self._gate(command).astype(np.float64)
        self._command = self._lag * self._command + (1.0 - self._lag) * gated
        demonstrated = radial_dead_zone(self._command, p.dead_zone, self._norm)
        demonstrated = demonstrated.astype(np.float32)
        self._t += 1
        if self._deviation(demonstrated - intended) <= self._label_tolerance:
            label = MISTAKE_NONE
        else:
            wrong = in_mode or self._wrong_goal is not None
            label = MISTAKE_OBSTRUCTIVE if wrong else MISTAKE_JITTER
        return demonstrated, intended, label

    # ------------------------------------------------------------ hooks
    def _reset_task(self, state: np.ndarray, rng: np.random.Generator) -> None:
        raise NotImplementedError

    def _draw_wrong_goal(self, state: np.ndarray, rng: np.random.Generator) -> tuple[Any, dict]:
        raise NotImplementedError

    def _misread(self, perceived: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _intended(self, state: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _perceived(self) -> np.ndarray:
        raise NotImplementedError

    def _states_around(self, whole_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """``(older, newer)``: the recorded states ``whole_steps + 1`` and ``whole_steps``
        steps ago (the first state when the history is shorter), for :meth:`_perceived`.
        """
        h = self._history
        return h[max(len(h) - 2 - whole_steps, 0)], h[max(len(h) - 1 - whole_steps, 0)]

    def _follow(self, plan: Any) -> None:
        """Task bookkeeping of the plan the operator follows this step (default: none)."""

    def _maybe_start_mode(self, plan: Any, perceived: np.ndarray) -> None:
        raise NotImplementedError

    def _mode_intent(self, plan: Any, perceived: np.ndarray) -> np.ndarray | None:
        raise NotImplementedError

    def _norm(self, command: np.ndarray) -> float:
        raise NotImplementedError

    def _gate(self, command: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _deviation(self, difference: np.ndarray) -> float:
        raise NotImplementedError


# ---------------------------------------------------------------- datasets
def run_episode(
    env: Any,
    operator: Any,
    initial_state: Any,
    rng: np.random.Generator,
    *,
    images: bool = True,
) -> dict[str, Any]:
    """Let ``operator`` demonstrate once from ``initial_state``; returns per-frame arrays.

    Frames are ``(observation before the step, control)`` pairs; the episode ends on the step
    that succeeds or after ``env.max_steps`` steps. ``images``: record ``obs["image"]`` too.
    """
    obs, info = env.reset(options={"initial_state": initial_state})
    operator.reset(obs["state"], rng)
    states, frames, actions, intended, labels = [], [], [], [], []
    success = False
    for _ in range(env.max_steps):
        u, u_star, label = operator.act(obs["state"])
        states.append(obs["state"])
        if images:
            frames.append(obs["image"])
        actions.append(u)
        intended.append(u_star)
        labels.append(label)
        obs, _, terminated, truncated, info = env.step(u)
        if terminated or truncated:
            success = bool(info["success"])
            break
    out: dict[str, Any] = {
        "state": np.asarray(states, dtype=np.float32),
        "actions": np.asarray(actions, dtype=np.float32),
        "intended_actions": np.asarray(intended, dtype=np.float32),
        "mistake": np.asarray(labels, dtype=np.int8),
        "success": success,
        "events": list(operator.events),
    }
    if images:
        out["image"] = np.asarray(frames, dtype=np.uint8)
    return out


@dataclass(frozen=True)
class Recording:
    """How one task records its demonstrations (picklable: it travels to joblib workers).

    Attributes
    ----------
    make_env
        Builds the task's environment (a class or a ``functools.partial`` of one).
    make_operator
        Builds an operator from a profile.
    stream
        Entries of the episode seed between ``seed`` and ``(operator, episode)``: the episode
        on start ``i`` by operator ``k`` draws from ``SeedSequence([seed, *stream, k, i])``.
    images
        Record the ``image`` observation.
    """

    make_env: Callable[[], Any]
    make_operator: Callable[[Any], Any]
    stream: tuple[int, ...] = ()
    images: bool = False

    def episode_seed(self, seed: int, operator: int, episode: int) -> np.random.SeedSequence:
        """The seed of the episode on start ``episode`` by operator ``operator``."""
        return np.random.SeedSequence([int(seed), *self.stream, int(operator), int(episode)])


def record_chunk(
    recording: Recording,
    profile: Any,
    operator_index: int,
    states: Sequence[tuple[int, Any]],
    seed: int,
) -> list[dict[str, Any]]:
    """Episodes of one operator; ``states`` are (position in the state list, state) pairs."""
    env = recording.make_env()
    operator = recording.make_operator(profile)
    out = []
    try:
        for position, s in states:
            rng = np.random.default_rng(recording.episode_seed(seed, operator_index, position))
            episode = run_episode(env, operator, s, rng, images=recording.images)
            episode["index"] = s.index if s.index >= 0 else position
            episode["initial_state"] = s.to_dict()
            out.append(episode)
    finally:
        env.close()
    return out


def simulate_operators(
    recording: Recording,
    profiles: Sequence[Any],
    n_operators: int,
    states: Sequence[Any],
    seed: int,
    progress: Callable[[int, int], None] | None = None,
    n_jobs: int = 1,
) -> list[tuple[int, dict[str, Any]]]:
    """Every one of the first ``n_operators`` profiles demonstrates every start in ``states``.

    Returns ``(operator index, episode)`` pairs ordered by operator, then start. The data do
    not depend on ``n_jobs`` (each episode has its own seed, :meth:`Recording.episode_seed`);
    with ``n_jobs=1`` the episodes run one at a time in this process (a finer progress bar),
    else in tasks of :data:`CHUNK_EPISODES` consecutive starts of one operator on joblib workers.
    """
    numbered = list(enumerate(states))
    chunk = CHUNK_EPISODES
    tasks = [
        (profiles[k], k, numbered[i : i + chunk])
        for k in range(n_operators)
        for i in range(0, len(numbered), chunk)
    ]
    total = n_operators * len(numbered)
    results: list[list[dict[str, Any]]] = []
    done = 0
    if n_jobs == 1:
        for profile, k, part in tasks:
            episodes = []
            for s in part:  # one episode at a time, for a finer progress bar
                episodes.extend(record_chunk(recording, profile, k, [s], seed))
                done += 1
                if progress is not None:
                    progress(done, total)
            results.append(episodes)
    else:
        from joblib import Parallel, delayed

        runner = Parallel(n_jobs=n_jobs, return_as="generator")
        jobs = (
            delayed(record_chunk)(recording, profile, k, part, seed) for profile, k, part in tasks
        )
        for episodes in runner(jobs):
            results.append(episodes)
            done += len(episodes)
            if progress is not None:
                progress(done, total)
    return [(task[1], ep) for task, eps in zip(tasks, results) for ep in eps]


def check_simulation(
    profiles: Sequence[Any],
    n_operators: int,
    n_episodes: int,
    states: Sequence[Any] | None,
    training_states: Callable[[], Sequence[Any]],
    noun: str,
) -> list[Any]:
    """The starts to simulate (``states``, else the first ``n_episodes`` training ones).

    ``noun`` names a start in the messages (``"initial state"``, ``"start"``).
    """
    if not 1 <= n_operators <= len(profiles):
        raise ConfigError(f"n_operators must lie in [1, {len(profiles)}], got {n_operators}")
    if states is None:
        train = training_states()
        if not 1 <= n_episodes <= len(train):
            raise ConfigError(
                f"n_episodes must lie in [1, {len(train)}] (the training {noun}s), got {n_episodes}"
            )
        states = train[:n_episodes]
    states = list(states)
    if not states:
        raise ConfigError(f"states is empty: give at least one {noun}")
    return states


def assemble_demonstrations(
    episodes: list[tuple[int, dict[str, Any]]],
    profiles: Sequence[Any],
    *,
    observation_keys: Sequence[str],
    control_hz: float,
    action_names: Sequence[str],
    task_attrs: dict[str, Any],
    generator: str,
    seed: int,
    label_tolerance: float,
    max_steps: int,
) -> Demonstrations:
    """The simulated episodes (:func:`simulate_operators`) as one dataset.

    Observations ``observation_keys`` (``state`` and, if recorded, ``image``); annotations
    ``mistake``, ``gripper_xy`` (the state's first two values) and ``intended_actions``; episode
    metadata ``operator``, ``index``, ``success``, ``source`` (``"sim"``), ``initial_state`` and
    ``events``; ``attrs``: ``task_attrs`` (``env_id``, ``state_names``, ...), the label names,
    ``generator`` (the function that made it), ``seed``, ``label_tolerance``, ``max_steps`` and
    ``operators`` (the profiles that demonstrated).
    """
    lengths = np.array([len(ep["actions"]) for _, ep in episodes], dtype=np.int64)
    state = np.concatenate([ep["state"] for _, ep in episodes])
    observations = {
        key: state if key == "state" else np.concatenate([ep[key] for _, ep in episodes])
        for key in observation_keys
    }
    meta = [
        {
            "operator": profiles[k].name,
            "index": int(ep["index"]),
            "success": bool(ep["success"]),
            "source": "sim",
            "initial_state": ep["initial_state"],
            "events": ep["events"],
        }
        for k, ep in episodes
    ]
    used = sorted({k for k, _ in episodes})
    dim = len(action_names)
    return Demonstrations(
        actions=np.concatenate([ep["actions"] for _, ep in episodes]),
        episode_ends=np.cumsum(lengths),
        observations=observations,
        annotations={
            "mistake": np.concatenate([ep["mistake"] for _, ep in episodes]),
            "gripper_xy": state[:, :2].copy(),
            "intended_actions": np.concatenate([ep["intended_actions"] for _, ep in episodes]),
        },
        episode_meta=meta,
        control_hz=control_hz,
        action_low=-np.ones(dim),
        action_high=np.ones(dim),
        action_names=list(action_names),
        attrs={
            **task_attrs,
            "label_names": {"mistake": list(MISTAKE_LABELS)},
            "generator": generator,
            "seed": int(seed),
            "label_tolerance": label_tolerance,
            "max_steps": int(max_steps),
            "operators": {profiles[k].name: profiles[k].to_dict() for k in used},
        },
    )
