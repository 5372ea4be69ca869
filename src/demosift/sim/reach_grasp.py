"""Reach-to-grasp with an eye-in-hand camera (Remy et al., sec. IV), as a gymnasium environment.

The arm's end effector is moved in Cartesian space, one (x, y, z) displacement per 100 ms step,
with the wrist orientation fixed, plus a grasp command; a camera on the gripper looks straight down
at a target object whose top carries a circular marker of known diameter. The observation is what
the paper's Cartesian networks read: the end-effector position and the marker's image coordinates
``(X, Y)`` and apparent width ``W`` (a pinhole projection, so ``W`` is inversely proportional to the
camera's height above the marker).

Geometry (centimetres, the arm's base frame: x forward, y left, z up; the arm sits on top of the
mobile base, so the floor is at ``z = -28`` and reaching down makes z negative, as in the paper's
figure 5):

- object area: 15 x 10 cm centred at ``(30, 0)`` on the floor (x in [22.5, 37.5], y in [-5, 5]);
- object: 4 cm tall, a 3 cm marker on its top; the grasp point is its centre, 2 cm above the floor;
- camera: 320 x 240 pixels, 54 degree diagonal field of view (focal length 392.5 px), 1 cm behind
  and 9 cm above the fingertips, looking down; image x grows to the robot's right (-y), image y
  grows towards the robot (-x);
- the end effector ("fingertip centre") stays in x [10, 50], y [-20, 20], z [-27.5, 5].

Outcomes: a grasp command (``action[3] > 0``) closes the gripper and ends the episode: success when
the grasp point lies within ``grasp_tolerance`` (1 cm) of the fingertips horizontally and the
fingertips are at most ``grasp_tolerance`` above it, anywhere down to the floor (the fingers
straddle the 4 cm object, so closing with the fingertips near the floor holds it too). Failure: a
missed grasp, the marker's centre leaving the image ("out_of_view"), or the time limit
(``max_steps`` = 300 steps = 30 s, truncation).

Behaviours: 1 starts high and far, from the arm's home pose above the object area (``HOME`` =
(31, 0, -2): the camera 33 cm above the floor over the area's centre), jittered by up to 1 cm per
axis; 2 starts near the object (6 to 9 cm above the grasp point, 1.5 to 4 cm to the side, in a
random direction). Starts are drawn until the object is inside the view with a margin (its centre
5 % of the image size away from the border for behaviour 1, 15 % for behaviour 2), since every
demonstration started with the object in view.

References
----------
Remy, Park & Howard, sec. IV (teleoperated manipulation system, task) and fig. 10 (the XY-W plane).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

IMAGE_WIDTH, IMAGE_HEIGHT = 320, 240
DIAGONAL_FOV_DEG = 54.0
FOCAL_PX = 0.5 * np.hypot(IMAGE_WIDTH, IMAGE_HEIGHT) / np.tan(np.radians(DIAGONAL_FOV_DEG / 2))
MARKER_DIAMETER = 3.0
FLOOR_Z = -28.0
OBJECT_HEIGHT = 4.0
GRASP_Z = FLOOR_Z + OBJECT_HEIGHT / 2
MARKER_Z = FLOOR_Z + OBJECT_HEIGHT
CAMERA_OFFSET = np.array([-1.0, 0.0, 9.0])
AREA_CENTER = np.array([30.0, 0.0])
AREA_HALF = np.array([7.5, 5.0])
EE_LOW = np.array([10.0, -20.0, FLOOR_Z + 0.5])
EE_HIGH = np.array([50.0, 20.0, 5.0])
HOME = np.array([31.0, 0.0, -2.0])
MAX_STEP_CM = 1.0
DT = 0.1
STATE_NAMES = ("ee_x", "ee_y", "ee_z", "image_x", "image_y", "image_w")
ACTION_NAMES = ("dx", "dy", "dz", "grasp")


def project(ee: np.ndarray, target_xy: np.ndarray) -> np.ndarray:
    """The marker's image ``(X, Y, W)`` in pixels for an end effector at ``ee`` (cm).

    Returns NaNs when the marker is at or behind the camera's plane.
    """
    cam = np.asarray(ee, dtype=np.float64) + CAMERA_OFFSET
    depth = cam[2] - MARKER_Z
    if depth <= 1e-6:
        return np.full(3, np.nan)
    dx = target_xy[0] - cam[0]
    dy = target_xy[1] - cam[1]
    u = IMAGE_WIDTH / 2 - FOCAL_PX * dy / depth
    v = IMAGE_HEIGHT / 2 - FOCAL_PX * dx / depth
    return np.array([u, v, FOCAL_PX * MARKER_DIAMETER / depth])


def in_view(image_xyw: np.ndarray, margin: float = 0.0) -> bool:
    """Whether the marker's centre lies inside the image (``margin``: share cut from each side)."""
    u, v, _ = image_xyw
    if not np.isfinite(u) or not np.isfinite(v):
        return False
    mu, mv = margin * IMAGE_WIDTH, margin * IMAGE_HEIGHT
    return bool(mu <= u < IMAGE_WIDTH - mu and mv <= v < IMAGE_HEIGHT - mv)


def relative_target(image_xyw: np.ndarray) -> np.ndarray:
    """Grasp point minus end effector (cm) as recovered from ``(X, Y, W)`` (inverse projection)."""
    u, v, w = image_xyw
    depth = FOCAL_PX * MARKER_DIAMETER / w
    dx = (IMAGE_HEIGHT / 2 - v) * depth / FOCAL_PX
    dy = (IMAGE_WIDTH / 2 - u) * depth / FOCAL_PX
    cam_to_marker = np.array([dx, dy, -depth])
    return cam_to_marker + CAMERA_OFFSET + np.array([0.0, 0.0, GRASP_Z - MARKER_Z])


def sample_target(rng: np.random.Generator) -> np.ndarray:
    """A target uniformly in the 15 x 10 cm object area."""
    return AREA_CENTER + rng.uniform(-AREA_HALF, AREA_HALF)


def sample_start(behaviour: int, target_xy: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """An end-effector start for a behaviour, with the object well inside the view."""
    if behaviour not in (1, 2):
        raise ValueError(f"behaviour must be 1 or 2, got {behaviour}")
    for _ in range(10_000):
        if behaviour == 1:
            ee = HOME + rng.uniform(-1.0, 1.0, 3)
            margin = 0.05
        else:
            height = rng.uniform(6.0, 9.0) + (GRASP_Z - FLOOR_Z)
            dist = rng.uniform(1.5, 4.0)
            angle = rng.uniform(0, 2 * np.pi)
            ee = np.array(
                [
                    target_xy[0] + dist * np.cos(angle),
                    target_xy[1] + dist * np.sin(angle),
                    FLOOR_Z + height,
                ]
            )
            margin = 0.15
        if (
            np.all(ee >= EE_LOW)
            and np.all(ee <= EE_HIGH)
            and in_view(project(ee, target_xy), margin)
        ):
            return ee
    raise RuntimeError("could not draw a start with the object in view")  # pragma: no cover


class ReachGraspEnv(gym.Env):
    """Reach down and grasp an object seen by an eye-in-hand camera (``demosift/ReachGrasp-v0``).

    Parameters
    ----------
    behaviour
        1 (start high and far) or 2 (start near the object); see the module docstring.
    max_steps
        Time limit in 100 ms steps (truncation).
    grasp_tolerance
        How far (cm, horizontally and vertically) the grasp point may be from the fingertips for
        a closing gripper to hold the object.
    render_mode
        ``"rgb_array"`` renders the camera's 240 x 320 view; None renders nothing.

    Observation: ``{"state": float32 (6,)}`` = end effector (x, y, z) in cm, marker image
    (X, Y, W) in pixels. Action: ``Box(-1, 1, (4,))`` = (dx, dy, dz) in units of 1 cm per step,
    and the grasp command (``> 0`` closes). Reward 1 on a successful grasp, else 0.
    ``reset(seed=..., options={"target": (x, y), "start": (x, y, z)})`` fixes the target and
    the start (else drawn: target uniform in the object area, start from the behaviour).
    ``info``: ``success``, ``outcome`` (``"running"``, ``"grasped"``, ``"missed"``,
    ``"out_of_view"``, ``"timeout"``), ``target``, ``ee``, ``steps``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        behaviour: int = 1,
        max_steps: int = 300,
        grasp_tolerance: float = 1.0,
        render_mode: str | None = None,
    ) -> None:
        if behaviour not in (1, 2):
            raise ValueError(f"behaviour must be 1 or 2, got {behaviour}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.behaviour = behaviour
        self.max_steps = int(max_steps)
        self.grasp_tolerance = float(grasp_tolerance)
        self.render_mode = render_mode
        high = np.array([100, 100, 100, 1e4, 1e4, 1e4], dtype=np.float32)
        self.observation_space = spaces.Dict(
            {"state": spaces.Box(-high, high, shape=(6,), dtype=np.float32)}
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self._ee = np.zeros(3)
        self._target = AREA_CENTER.copy()
        self._steps = 0
        self._image = np.zeros(3)

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        options = dict(options or {})
        if options.get("target") is not None:
            self._target = np.asarray(options["target"], dtype=np.float64).reshape(2)
        else:
            self._target = sample_target(self.np_random)
        if options.get("start") is not None:
            self._ee = np.clip(np.asarray(options["start"], dtype=np.float64), EE_LOW, EE_HIGH)
        else:
            self._ee = sample_start(self.behaviour, self._target, self.np_random)
        self._steps = 0
        self._image = project(self._ee, self._target)
        return self._observation(), self._info("running")

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        act = np.clip(np.asarray(action, dtype=np.float64).reshape(4), -1.0, 1.0)
        self._steps += 1
        if act[3] > 0:
            rel = np.r_[self._target, GRASP_Z] - self._ee
            ok = bool(np.hypot(rel[0], rel[1]) <= self.grasp_tolerance)
            # the fingers straddle the object: they hold it from grasp_tolerance above the
            # grasp point down to the floor (their tips may touch the floor beside it)
            ok = ok and -self.grasp_tolerance <= rel[2] <= GRASP_Z - FLOOR_Z
            outcome = "grasped" if ok else "missed"
            return self._observation(), float(ok), True, False, self._info(outcome)
        self._ee = np.clip(self._ee + act[:3] * MAX_STEP_CM, EE_LOW, EE_HIGH)
        self._image = project(self._ee, self._target)
        if not in_view(self._image):
            return self._observation(), 0.0, True, False, self._info("out_of_view")
        if self._steps >= self.max_steps:
            return self._observation(), 0.0, False, True, self._info("timeout")
        return self._observation(), 0.0, False, False, self._info("running")

    def render(self) -> np.ndarray | None:
        """The eye-in-hand camera's view (240 x 320 x 3 uint8) in ``rgb_array`` mode."""
        if self.render_mode != "rgb_array":
            return None
        return render_camera(self._ee, self._target)

    # ------------------------------------------------------------------ helpers
    def _observation(self) -> dict[str, np.ndarray]:
        image = np.nan_to_num(self._image, nan=-1.0)
        return {"state": np.r_[self._ee, image].astype(np.float32)}

    def _info(self, outcome: str) -> dict[str, Any]:
        return {
            "success": outcome == "grasped",
            "outcome": outcome,
            "target": self._target.copy(),
            "ee": self._ee.copy(),
            "steps": self._steps,
        }


def render_camera(ee: np.ndarray, target_xy: np.ndarray) -> np.ndarray:
    """Draw the camera's view: a grey floor, the object area's outline, the red marker."""
    img = np.full((IMAGE_HEIGHT, IMAGE_WIDTH, 3), 150, dtype=np.uint8)
    cam = np.asarray(ee, dtype=np.float64) + CAMERA_OFFSET
    floor_depth = cam[2] - FLOOR_Z
    vv, uu = np.mgrid[0:IMAGE_HEIGHT, 0:IMAGE_WIDTH]
    # floor coordinates of each pixel, to draw the object area's border
    fx = cam[0] + (IMAGE_HEIGHT / 2 - vv) * floor_depth / FOCAL_PX
    fy = cam[1] + (IMAGE_WIDTH / 2 - uu) * floor_depth / FOCAL_PX
    inside = np.all(
        [np.abs(fx - AREA_CENTER[0]) <= AREA_HALF[0], np.abs(fy - AREA_CENTER[1]) <= AREA_HALF[1]],
        axis=0,
    )
    img[inside] = (175, 175, 170)
    u, v, w = project(ee, target_xy)
    if np.isfinite(w):
        disk = (uu - u) ** 2 + (vv - v) ** 2 <= (w / 2) ** 2
        img[disk] = (200, 30, 30)
    return img
