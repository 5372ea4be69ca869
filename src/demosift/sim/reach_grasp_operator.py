"""The simulated expert teleoperator of the reach-to-grasp task, and its demonstrations.

The operator sees what the paper's operator saw on the camera view, the marker's ``(X, Y, W)``,
and steers the end effector with a joystick (x, y) and a slider (z):

- it reads where the object is relative to the gripper from the view (inverse pinhole projection),
  and commands a velocity proportional to that offset, descending faster the better the gripper is
  centred over the object;
- the joystick-to-arm mapping slows down as the gripper approaches the object (the paper: "the
  window size of the mapping ... is designed to change as it approaches the object"): the speed
  limit is proportional to the camera's height above the marker;
- a human's hand is smooth and slightly unsteady: the command follows the intended one through a
  first-order lag, plus a slowly varying (Ornstein-Uhlenbeck) tremor; each demonstration has its
  own gains (the operator's pace varies from one demonstration to the next);
- it closes the gripper once the object is centred between the fingers and the arm is still.

**Bad** demonstrations (the paper's figure 6): the operator "intentionally introduced extra motion
in the x, y, and z dimensions": extra velocity bumps (a Hann window in time, 15 to 35 steps,
0.5 to 0.9 cm per step at the peak), one mostly along each axis in random order plus up to two in
random directions, added on top of the expert's command. The operator keeps the object in view
(an extra motion stops early when the object nears the border of the image), makes all its extra
motions before it closes the gripper, and still grasps.

Like the paper's operator, who kept demonstrations that grasped the target, the simulation draws a
demonstration again when it does not meet the task's description (a good one must grasp within
90 to 150 steps, a bad one must grasp within the time limit); ``attempts`` in the episode meta
says how many draws it took.

Dataset: :func:`simulate_reach_grasp_demos` numbers the trajectories as the paper does (figures 7,
8, 12, 13): 1-9 good of behaviour 1, 10-18 good of behaviour 2, 19-21 bad of behaviour 1, 22-24 bad
of behaviour 2.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from demosift.data.demonstrations import Demonstrations
from demosift.sim.reach_grasp import (
    ACTION_NAMES,
    AREA_CENTER,
    AREA_HALF,
    FOCAL_PX,
    MARKER_DIAMETER,
    STATE_NAMES,
    ReachGraspEnv,
    in_view,
    relative_target,
)

GOOD_LENGTH = (90, 150)
PACE = {1: 0.036, 2: 0.018}
ENV_ID = "demosift/ReachGrasp-v0"


class ReachGraspOperator:
    """One simulated demonstration's operator (gains and tremor drawn per demonstration).

    Parameters
    ----------
    behaviour
        1 or 2 (behaviour 2 starts near the object, so the operator is more careful: lower gains).
    bad
        Add the extra x, y, z motions of a bad demonstration.
    rng
        Random generator for this demonstration's gains, tremor and extra motions.
    """

    def __init__(self, behaviour: int, bad: bool, rng: np.random.Generator) -> None:
        self.behaviour = behaviour
        self.bad = bad
        self.rng = rng
        pace = PACE[behaviour]
        self.gain = pace * rng.uniform(0.85, 1.15)
        self.speed_per_cm = 0.040 * rng.uniform(0.9, 1.1)
        self.lag = rng.uniform(0.2, 0.3)
        self.tremor = 0.012
        self.min_speed = 0.08
        self._command = np.zeros(3)
        self._noise = np.zeros(3)
        self._t = 0
        self._bumps: list[tuple[int, int, np.ndarray]] = []
        self._cut: set[int] = set()
        if bad:
            axes = list(rng.permutation(3))
            n_extra = int(rng.integers(0, 3))
            start = int(rng.integers(5, 15))
            for k in range(3 + n_extra):
                if k < 3:
                    direction = np.zeros(3)
                    direction[axes[k]] = rng.choice([-1.0, 1.0])
                    direction += rng.normal(0, 0.25, 3)
                else:
                    direction = rng.normal(size=3)
                direction /= np.linalg.norm(direction)
                duration = int(rng.integers(15, 36))
                peak = rng.uniform(0.5, 0.9)
                self._bumps.append((start, duration, peak * direction))
                start += duration + int(rng.integers(3, 20))

    def extra_motion(self, image_xyw: np.ndarray) -> np.ndarray:
        """The bad demonstration's extra velocity at this step (zero for a good one)."""
        out = np.zeros(3)
        for k, (start, duration, vec) in enumerate(self._bumps):
            if k in self._cut or not start <= self._t < start + duration:
                continue
            if not in_view(image_xyw, 0.1):  # the object nears the border: stop this motion
                self._cut.add(k)
                continue
            phase = (self._t - start + 0.5) / duration
            out += vec * np.sin(np.pi * phase) ** 2
        return out

    @property
    def extra_motion_pending(self) -> bool:
        """Whether some extra motion is still to come (the bad operator grasps only after all)."""
        return any(
            self._t < s + d and k not in self._cut for k, (s, d, _) in enumerate(self._bumps)
        )

    def act(self, state: np.ndarray) -> np.ndarray:
        """The joystick command (dx, dy, dz, grasp) for an observation ``state`` (6,)."""
        image = np.asarray(state[3:6], dtype=np.float64)
        error = relative_target(image)
        horizontal = float(np.hypot(error[0], error[1]))
        depth = FOCAL_PX * MARKER_DIAMETER / image[2]
        wanted = self.gain * error
        wanted[2] *= 1.0 / (1.0 + (horizontal / 3.0) ** 2)  # descend once roughly centred
        limit = float(np.clip(self.speed_per_cm * depth, 0.1, 0.9))
        speed = float(np.linalg.norm(wanted))
        if speed > limit:
            wanted *= limit / speed
        elif 1e-9 < speed < self.min_speed and np.linalg.norm(error) > 0.3:
            wanted *= self.min_speed / speed  # a hand moves at a minimum pace until it is there
        self._noise = 0.9 * self._noise + self.rng.normal(0, self.tremor, 3)
        self._command += self.lag * (wanted - self._command)
        command = self._command + self._noise * min(1.0, depth / 10.0)
        extra = self.extra_motion(image)
        command = command + extra
        self._t += 1
        close = (
            horizontal < 0.45
            and abs(error[2]) < 0.45
            and np.linalg.norm(self._command) < 0.12
            and not self.extra_motion_pending
        )
        action = np.empty(4)
        action[:3] = np.clip(command, -1.0, 1.0)
        action[3] = 1.0 if close else -1.0
        return action


def demo_target(rng: np.random.Generator) -> np.ndarray:
    """A demonstration's target: 5 to 7 cm from the area's centre, inside the area (paper, IV-B)."""
    while True:
        r, a = rng.uniform(5.0, 7.0), rng.uniform(0, 2 * np.pi)
        xy = AREA_CENTER + r * np.array([np.cos(a), np.sin(a)])
        if np.all(np.abs(xy - AREA_CENTER) <= AREA_HALF):
            return xy


def record_demonstration(
    behaviour: int, bad: bool, rng: np.random.Generator, *, max_steps: int = 300
) -> dict[str, Any]:
    """Run the operator once; returns states (T, 6), actions (T, 4), outcome and geometry."""
    env = ReachGraspEnv(behaviour=behaviour, max_steps=max_steps)
    target = demo_target(rng)
    obs, info = env.reset(seed=int(rng.integers(2**31)), options={"target": target})
    start = info["ee"]
    operator = ReachGraspOperator(behaviour, bad, rng)
    states, actions = [], []
    while True:
        action = operator.act(obs["state"])
        states.append(obs["state"])
        actions.append(action.astype(np.float32))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    return {
        "states": np.asarray(states, dtype=np.float32),
        "actions": np.asarray(actions, dtype=np.float32),
        "outcome": info["outcome"],
        "success": bool(info["success"]),
        "target": target,
        "start": start,
    }


def simulate_reach_grasp_demos(
    n_good: int = 9,
    n_bad: int = 3,
    behaviours: tuple[int, ...] = (1, 2),
    *,
    seed: int = 0,
    max_attempts: int = 200,
    progress: Callable[[int, int], None] | None = None,
) -> Demonstrations:
    """The expert's demonstrations: ``n_good`` good and ``n_bad`` bad per behaviour.

    Parameters
    ----------
    n_good, n_bad
        Demonstrations per behaviour (the paper: 9 and 3).
    behaviours
        Which behaviours (1, 2).
    seed
        Seeds everything; the same seed gives the same dataset.
    max_attempts
        Draws allowed per demonstration before giving up with an error.
    progress
        Called as ``progress(done, total)`` after each demonstration.

    Returns
    -------
    Demonstrations
        Ordered as the paper numbers them (all good ones by behaviour, then the bad ones by
        behaviour). ``observations["state"]`` (T x 6: ee x, y, z in cm; marker X, Y, W in px),
        actions (T x 4: dx, dy, dz in cm per step, grasp), 10 Hz. Episode meta: ``behaviour``,
        ``label`` (``"good"``/``"bad"``), ``trajectory`` (the paper's number, from 1),
        ``target`` and ``start`` (cm), ``attempts``, ``success``, ``operator`` ``"expert"``.
        Annotation ``bad`` (bool per frame, the episode's label) for plots and scoring.
    """
    rng = np.random.default_rng(seed)
    plan = [(b, False) for b in behaviours for _ in range(n_good)]
    plan += [(b, True) for b in behaviours for _ in range(n_bad)]
    states, actions, metas, bad_rows = [], [], [], []
    for number, (behaviour, bad) in enumerate(plan, start=1):
        attempt = 0
        while attempt < max_attempts:
            attempt += 1
            demo = record_demonstration(behaviour, bad, rng)
            length = len(demo["actions"])
            if demo["success"] and (bad or GOOD_LENGTH[0] <= length <= GOOD_LENGTH[1]):
                break
        else:
            raise RuntimeError(
                f"no acceptable demonstration of behaviour {behaviour} in {max_attempts} draws"
            )
        states.append(demo["states"])
        actions.append(demo["actions"])
        bad_rows.append(np.full(length, bad))
        metas.append(
            {
                "operator": "expert",
                "index": number - 1,
                "success": True,
                "source": "sim",
                "behaviour": behaviour,
                "label": "bad" if bad else "good",
                "trajectory": number,
                "target": demo["target"].tolist(),
                "start": demo["start"].tolist(),
                "attempts": attempt,
            }
        )
        if progress is not None:
            progress(number, len(plan))
    return Demonstrations(
        actions=np.concatenate(actions),
        episode_ends=np.cumsum([len(a) for a in actions]),
        observations={"state": np.concatenate(states)},
        annotations={"bad": np.concatenate(bad_rows)},
        episode_meta=metas,
        control_hz=10.0,
        action_low=-np.ones(4),
        action_high=np.ones(4),
        action_names=list(ACTION_NAMES),
        attrs={
            "env_id": ENV_ID,
            "state_names": list(STATE_NAMES),
            "units": {"ee": "cm", "image": "px", "actions": "cm per 100 ms step; grasp > 0"},
            "generator": "simulate_reach_grasp_demos",
            "seed": seed,
        },
    )
