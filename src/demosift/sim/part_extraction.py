"""Planar part extraction (Chuck et al. 2017, sections III-IV) as a gymnasium environment.

A 2-DOF arm (base rotation and prismatic extension, a 2-finger gripper as the pusher) stands at
the near edge of a table on which four red convex parts lie in a touching cluster. The task is to
push one part at least 13 cm (centre to centre) away from every other part. Physics is pymunk,
seen from above: no gravity; the table's Coulomb friction acts on each part through a pivot
joint and a gear joint against the static body whose ``max_bias`` is 0 and whose ``max_force``
is the friction force (torque), the standard top-down friction idiom of pymunk.

Workspace frame and units
-------------------------
Metres and radians. The base pivot is the origin, x points to the right, y away from the robot
(the far side of the table is the top of the image). The arm's rotation ``theta`` is measured
counter-clockwise from +y (``theta > 0`` points the arm to the left); its extension ``r`` is the
distance from the pivot to the centre point between the two fingertips ("the gripper").

Control (section III)
---------------------
``action = (rotation, extension)`` in ``[-1, 1]^2`` is a pose delta, 1.0 = 1.5 degrees of base
rotation (counter-clockwise) and 1 cm of extension. The new target pose is the measured pose plus
the delta, clipped to the joint limits; a PD controller (torque on the base, force along the arm,
both saturated) tracks it over :data:`SUBSTEPS` physics substeps. One step lasts 0.35 s; an
episode lasts at most 100 steps and terminates when a part is extracted.

Observation
-----------
``state`` (float32, :data:`STATE_NAMES`): gripper x/y, theta, r, their velocities, then for each
part slot its x, y, cos and sin of its angle. Slots follow a canonical spatial order fixed at
reset: 0 = the near-right part (the one the expert and the operators extract, figure 3's
bottom-right part), 1 = near-left, 2 = far-right, 3 = far-left ("near" = the two parts
closest to the base pivot, "right" = smaller theta). ``image``: an overhead RGB view
(:mod:`demosift.sim.rendering`).

Glossary (paper -> code): ``x`` -> ``observation["image"]``, ``u`` -> ``action``, the 13 cm
criterion -> :data:`SUCCESS_DISTANCE`, ``T_i <= 100`` -> ``max_steps``.

References
----------
Chuck et al., "Statistical Data Cleaning for Deep Learning of Automation Tasks from
Demonstrations", CASE 2017, sections III (controls, initial states) and IV (task, success).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import gymnasium as gym
import numpy as np
import pymunk
from gymnasium import spaces

from demosift.errors import ConfigError
from demosift.sim.rendering import VIEW, draw_scene, render_scene
from demosift.sim.starts import check_split, draw_split, resolve_initial_state

# ---------------------------------------------------------------- task constants
STEP_SECONDS = 0.35
"""Duration of one control step (section III)."""
SUBSTEPS = 20
"""Physics substeps per control step (17.5 ms each, about pymunk's customary 60 Hz; 35 substeps
of 10 ms gave the same expert success and tracking error at 40% lower speed)."""
MAX_STEPS = 100
ROTATION_PER_UNIT = math.radians(1.5)
"""Base rotation of a unit action (radians)."""
EXTENSION_PER_UNIT = 0.01
"""Extension of a unit action (metres)."""
SUCCESS_DISTANCE = 0.13
"""A part is extracted when its centre is this far (metres) from its nearest other part."""
INCH = 0.0254

# ---------------------------------------------------------------- arm geometry (metres)
THETA_LIMITS = (math.radians(-90.0), math.radians(90.0))
R_LIMITS = (0.10, 0.55)
HOME_POSE = (0.0, 0.10)
"""(theta, r) of the arm at reset: pointing straight ahead, fully retracted."""
GRIPPER_HALF_WIDTH = 0.035
"""Half the width across the two fingers' outer faces."""
LINK_HALF_WIDTH = 0.02
FINGER_LENGTH = 0.045

# slider-local frame: origin at the gripper point between the fingertips, +y along the arm
_LINK = ((-LINK_HALF_WIDTH, -0.60), (LINK_HALF_WIDTH, -0.60), (LINK_HALF_WIDTH, -0.05),
         (-LINK_HALF_WIDTH, -0.05))  # fmt: skip
_PALM = ((-GRIPPER_HALF_WIDTH, -0.058), (GRIPPER_HALF_WIDTH, -0.058),
         (GRIPPER_HALF_WIDTH, -0.038), (-GRIPPER_HALF_WIDTH, -0.038))  # fmt: skip
_FINGER_R = ((0.025, -0.045), (GRIPPER_HALF_WIDTH, -0.045), (GRIPPER_HALF_WIDTH, 0.0),
             (0.025, 0.0))  # fmt: skip
_FINGER_L = tuple((-x, y) for x, y in _FINGER_R)
ARM_SHAPES = (_LINK, _PALM, _FINGER_R, _FINGER_L)
"""Arm polygons in the slider frame: link, palm, right finger, left finger."""
ROBOT_HOUSING = ((-0.40, -0.10), (0.40, -0.10), (0.40, 0.03), (-0.40, 0.03))
"""The base housing in the workspace frame (parts collide with it; the arm passes over it)."""

# ---------------------------------------------------------------- parts
# Four fixed irregular convex polygons, about 10 cm (4") across like the paper's MDF parts
# (vertices in metres about each part's centroid; drawn once from a seeded generator and frozen).
_PART_VERTICES = (
    ((0.0478, 0.0224), (-0.0531, 0.0218), (-0.0521, -0.0031), (0.0141, -0.0357), (0.044, -0.0111)),
    ((0.0097, 0.0486), (-0.0502, 0.0007), (-0.0361, -0.0339), (0.0028, -0.044), (0.0417, -0.0098),
     (0.0419, 0.0281)),
    ((-0.0481, 0.0147), (-0.0323, -0.0415), (0.0383, -0.0365), (0.0446, -0.0043), (0.0227, 0.048),
     (-0.0055, 0.0451)),
    ((-0.0508, -0.0193), (-0.0219, -0.0457), (0.0283, -0.0386), (0.0484, -0.0088), (0.0376, 0.0374),
     (-0.0202, 0.0488), (-0.0366, 0.0198)),
)  # fmt: skip
N_PARTS = 4
PART_HEIGHT = 3 * INCH
MDF_DENSITY = 750.0
"""kg/m^3, medium-density fibreboard."""
TABLE_FRICTION = 0.3
"""Coulomb friction coefficient of MDF sliding on the table."""
PART_FRICTION = 0.35
"""Contact friction coefficient part-part (pymunk combines coefficients by multiplication)."""
ARM_FRICTION = 1.0
"""Arm-side coefficient; arm-part contacts get ``ARM_FRICTION * PART_FRICTION``."""
GRAVITY = 9.81

# ---------------------------------------------------------------- controller
PD_NATURAL_FREQUENCY = 30.0
"""rad/s; critically damped PD, settling in about 0.15 s, well inside a 0.35 s step."""
MAX_FORCE = 25.0
"""N, saturation of the extension actuator."""
MAX_TORQUE = 8.0
"""N m, saturation of the base actuator."""
ARM_MASS = 1.5
TURRET_MOMENT = 0.02

# ---------------------------------------------------------------- initial states (section III)
CLUSTER_MEAN = (0.0, 0.32)
"""Mean cluster centre (metres). Section III says "centred 3 inches in front of the robot"
without a reference point, and a cluster centred 3" from any part of this arm would overlap
it. We keep the paper's spread instead: the mean lies on the arm's centre line with the
nominal cluster's near edge 12 cm (4.7") ahead of the retracted gripper, so that redrawing
the few clusters that would overlap the gripper or leave the arm's reach truncates the
Gaussian little (see :func:`sample_initial_state`)."""
CLUSTER_VARIANCE = 20e-4
"""Variance of the cluster translation per axis, m^2 (20 cm^2)."""
CLUSTER_ROTATION = math.radians(15.0)
N_TRAIN, N_TEST = 60, 30

STATE_NAMES: tuple[str, ...] = (
    "gripper_x",
    "gripper_y",
    "theta",
    "extension",
    "theta_velocity",
    "extension_velocity",
    *(f"part{i}_{q}" for i in range(N_PARTS) for q in ("x", "y", "cos", "sin")),
)
"""Names of the ``state`` observation's entries (metres, radians, per second)."""
STATE_DIM = len(STATE_NAMES)
PART_OFFSET = 6
"""Index in ``state`` where the part slots begin (4 numbers per slot)."""


def _centred(vertices) -> np.ndarray:
    v = np.asarray(vertices, dtype=np.float64)
    x, y = v[:, 0], v[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    area = cross.sum() / 2
    cx = ((x + x1) * cross).sum() / (6 * area)
    cy = ((y + y1) * cross).sum() / (6 * area)
    return v - (cx, cy)


PART_SHAPES: tuple[np.ndarray, ...] = tuple(_centred(v) for v in _PART_VERTICES)
"""The four parts' vertices (metres) about their centroids, counter-clockwise."""
_PART_VERTEX_LISTS = tuple([tuple(map(float, v)) for v in shape] for shape in PART_SHAPES)
PART_RADIUS = float(np.mean([np.linalg.norm(v, axis=1).mean() for v in PART_SHAPES]))
"""Mean centroid-to-vertex distance of the parts (metres), the expert's nominal part radius."""


# ---------------------------------------------------------------- pure helpers
def arm_forward(theta: float) -> tuple[float, float]:
    """Unit vector along the arm at base rotation ``theta``."""
    return -math.sin(theta), math.cos(theta)


def gripper_position(theta: float, r: float) -> tuple[float, float]:
    """Workspace position of the gripper point for arm pose ``(theta, r)``."""
    fx, fy = arm_forward(theta)
    return r * fx, r * fy


def transform(vertices: np.ndarray, x: float, y: float, angle: float) -> np.ndarray:
    """Rotate local vertices by ``angle`` and translate them to ``(x, y)``."""
    c, s = math.cos(angle), math.sin(angle)
    v = np.asarray(vertices, dtype=np.float64)
    return np.stack([x + c * v[:, 0] - s * v[:, 1], y + s * v[:, 0] + c * v[:, 1]], axis=1)


def _place(vertices, x: float, y: float, angle: float) -> list[tuple[float, float]]:
    """:func:`transform` in plain Python, for the renderer's few vertices."""
    c, s = math.cos(angle), math.sin(angle)
    return [(x + c * vx - s * vy, y + s * vx + c * vy) for vx, vy in vertices]


def arm_polygons(theta: float, r: float) -> list[np.ndarray]:
    """The arm's polygons (link, palm, fingers) in the workspace frame at pose ``(theta, r)``."""
    return [np.asarray(p) for p in _arm_vertices(theta, r)]


def _arm_vertices(theta: float, r: float) -> list[list[tuple[float, float]]]:
    gx, gy = gripper_position(theta, r)
    return [_place(s, gx, gy, theta) for s in ARM_SHAPES]


def nearest_neighbour_distances(centres: np.ndarray) -> np.ndarray:
    """For each part centre (n x 2), the distance to the nearest other centre."""
    c = np.asarray(centres, dtype=np.float64)
    d = np.sqrt(((c[:, None, :] - c[None, :, :]) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


def is_extracted(centres: np.ndarray, distance: float = SUCCESS_DISTANCE) -> bool:
    """Section IV's success test: some part's centre is >= ``distance`` from all others."""
    return bool(nearest_neighbour_distances(centres).max() >= distance)


def canonical_slots(centres: np.ndarray) -> list[int]:
    """Order part indices as near-right, near-left, far-right, far-left (see module docstring)."""
    c = np.asarray(centres, dtype=np.float64)
    radius = np.hypot(c[:, 0], c[:, 1])
    theta = np.arctan2(-c[:, 0], c[:, 1])
    by_radius = np.argsort(radius, kind="stable")
    near, far = by_radius[:2], by_radius[2:]
    order = []
    for row in (near, far):
        order.extend(int(i) for i in row[np.argsort(theta[row], kind="stable")])
    return order


def draw_state(state: np.ndarray, slot_order: list[int], size: int):
    """Draw the scene a ``state`` vector describes as a :class:`PIL.Image.Image` of ``size``.

    ``slot_order`` names the part identity in each state slot (``InitialState.slot_order``,
    stored in episode metadata as ``initial_state["slot_order"]``), which fixes each part's shape.
    """
    s = np.asarray(state, dtype=np.float64)
    parts = []
    for k, identity in enumerate(slot_order):
        x, y, c, sn = s[PART_OFFSET + 4 * k : PART_OFFSET + 4 * k + 4]
        parts.append(transform(PART_SHAPES[identity], x, y, math.atan2(sn, c)))
    return draw_scene(
        size, arm_polygons(s[2], s[3]), parts, robot_polygon=np.asarray(ROBOT_HOUSING)
    )


# ---------------------------------------------------------------- initial states
@dataclass(frozen=True)
class InitialState:
    """Where the parts lie at the start of an episode (the arm always starts at HOME_POSE).

    Attributes
    ----------
    part_poses
        One ``(x, y, angle)`` per part identity 0..3 (metres, radians, workspace frame).
    cluster_xy, cluster_angle
        The drawn cluster translation and rotation (for reference).
    index
        Position in its split (-1 for a state not from a fixed split).
    split
        ``"train"``, ``"test"`` or ``"random"``.
    """

    part_poses: tuple[tuple[float, float, float], ...]
    cluster_xy: tuple[float, float] = (0.0, 0.0)
    cluster_angle: float = 0.0
    index: int = -1
    split: str = "random"

    def __post_init__(self) -> None:
        if len(self.part_poses) != N_PARTS or any(len(p) != 3 for p in self.part_poses):
            raise ConfigError(
                f"part_poses needs {N_PARTS} (x, y, angle) triples, got {self.part_poses!r}"
            )

    @property
    def centres(self) -> np.ndarray:
        return np.array([p[:2] for p in self.part_poses], dtype=np.float64)

    @property
    def slot_order(self) -> list[int]:
        """Part identities in state-slot order (near-right, near-left, far-right, far-left)."""
        return canonical_slots(self.centres)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description (stored as episode metadata ``initial_state``)."""
        return {
            "part_poses": [[float(v) for v in p] for p in self.part_poses],
            "cluster_xy": [float(v) for v in self.cluster_xy],
            "cluster_angle": float(self.cluster_angle),
            "index": int(self.index),
            "split": self.split,
            "slot_order": self.slot_order,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> InitialState:
        """Inverse of :meth:`to_dict` (extra keys such as ``slot_order`` are ignored)."""
        return cls(
            part_poses=tuple(tuple(float(v) for v in p) for p in data["part_poses"]),
            cluster_xy=tuple(float(v) for v in data.get("cluster_xy", (0.0, 0.0))),
            cluster_angle=float(data.get("cluster_angle", 0.0)),
            index=int(data.get("index", -1)),
            split=str(data.get("split", "random")),
        )


def _part_body(identity: int) -> tuple[pymunk.Body, pymunk.Poly]:
    body = pymunk.Body()
    shape = pymunk.Poly(body, [tuple(v) for v in PART_SHAPES[identity]], radius=0.0)
    shape.density = MDF_DENSITY * PART_HEIGHT
    shape.friction = PART_FRICTION
    shape.elasticity = 0.0
    return body, shape


def _gather(rng: np.random.Generator) -> np.ndarray:
    """Lay the four parts in a random 2 x 2 arrangement and slide them together until touching.

    Returns (4, 3) poses ``(x, y, angle)`` per part identity about the cluster's centroid. The
    parts are placed in a 2 x 2 grid in random order, each at a random angle and with a few
    millimetres of random offset, then pushed toward the centre in a separate frictionless
    pymunk space with heavy damping (like a person pressing the group together), so they end up
    touching without overlap.
    """
    space = pymunk.Space()
    space.damping = 0.02
    space.collision_slop = 5e-4
    order = rng.permutation(N_PARTS)
    spacing = 0.115
    grid = [(-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)]
    bodies = []
    for slot, identity in enumerate(order):
        body, shape = _part_body(int(identity))
        gx, gy = grid[slot]
        body.position = (
            gx * spacing + rng.uniform(-0.01, 0.01),
            gy * spacing + rng.uniform(-0.01, 0.01),
        )
        body.angle = rng.uniform(-math.pi, math.pi)
        space.add(body, shape)
        bodies.append((int(identity), body))
    for _ in range(300):
        for _, body in bodies:
            px, py = body.position
            norm = math.hypot(px, py) or 1.0
            body.force = (-2.0 * px / norm, -2.0 * py / norm)
        space.step(0.005)
    poses = np.zeros((N_PARTS, 3))
    for identity, body in bodies:
        poses[identity] = (body.position.x, body.position.y, body.angle)
    poses[:, :2] -= poses[:, :2].mean(axis=0)
    return poses


def sample_initial_state(
    rng: np.random.Generator, *, index: int = -1, split: str = "random"
) -> InitialState:
    """Draw an initial state from section III's distribution.

    The cluster's translation is Gaussian about :data:`CLUSTER_MEAN` with variance 20 cm^2 per
    axis; its rotation is uniform in [-15, 15] degrees; the parts' order and relative
    arrangement are random (:func:`_gather`). Draws where a part would overlap the retracted
    gripper, or lie beyond the arm's reach or the camera's view, are redrawn: 0.9% of draws
    (measured over 3,000), leaving the per-axis variances at 0.95 and 0.99 of 20 cm^2.
    """
    while True:
        centre = rng.normal(CLUSTER_MEAN, math.sqrt(CLUSTER_VARIANCE))
        angle = rng.uniform(-CLUSTER_ROTATION, CLUSTER_ROTATION)
        local = _gather(rng)
        c, s = math.cos(angle), math.sin(angle)
        poses = np.empty_like(local)
        poses[:, 0] = centre[0] + c * local[:, 0] - s * local[:, 1]
        poses[:, 1] = centre[1] + s * local[:, 0] + c * local[:, 1]
        poses[:, 2] = (local[:, 2] + angle + math.pi) % (2 * math.pi) - math.pi
        if _admissible(poses):
            return InitialState(
                part_poses=tuple(tuple(float(v) for v in p) for p in poses),
                cluster_xy=(float(centre[0]), float(centre[1])),
                cluster_angle=float(angle),
                index=index,
                split=split,
            )


def _admissible(poses: np.ndarray) -> bool:
    home = arm_polygons(*HOME_POSE)
    gripper_front = max(float(p[:, 1].max()) for p in home)
    for identity, (x, y, a) in enumerate(poses):
        verts = transform(PART_SHAPES[identity], x, y, a)
        if verts[:, 1].min() < gripper_front + 0.005:
            return False
        if np.hypot(verts[:, 0], verts[:, 1]).max() > R_LIMITS[1]:
            return False
        lo, hi = VIEW.x_min + 0.05, VIEW.x_min + VIEW.extent - 0.05
        if verts[:, 0].min() < lo or verts[:, 0].max() > hi:
            return False
    return True


@lru_cache(maxsize=16)
def _initial_states(split: str, seed: int) -> tuple[InitialState, ...]:
    return draw_split(sample_initial_state, split, seed, {"train": N_TRAIN, "test": N_TEST}[split])


def initial_states(split: str = "train", seed: int = 0) -> list[InitialState]:
    """The fixed, seeded initial states of section IV: 60 for ``"train"``, 30 for ``"test"``.

    Train and test come from independent random streams of the same seed, so they never share
    a state. The same ``(split, seed)`` always gives the same list.
    """
    check_split(split)
    return list(_initial_states(split, int(seed)))


# ---------------------------------------------------------------- the environment
class PartExtractionEnv(gym.Env):
    """Planar part extraction with a 2-DOF arm (gymnasium id ``demosift/PartExtraction-v0``).

    Parameters
    ----------
    image_size
        Side of the square ``image`` observation in pixels (the paper used 250).
    obs_mode
        ``"both"``, ``"state"`` or ``"image"``: which observation keys to return.
    render_mode
        ``"rgb_array"`` (default) or None; :meth:`render` returns the overhead view.
    max_steps
        Truncate after this many steps (section III: 100).

    Notes
    -----
    ``reset(seed=..., options={"initial_state": s})`` starts from ``s``, an
    :class:`InitialState` or an index into ``initial_states("train")``; without it a fresh state
    is drawn from the distribution with the environment's seeded generator. ``info`` carries
    ``success`` (bool), ``separation`` (largest nearest-neighbour distance, metres) and
    ``slot_order`` (part identities per state slot). The reward is 1.0 on the step that extracts
    a part and 0 otherwise.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1 / STEP_SECONDS))}

    def __init__(
        self,
        image_size: int = 64,
        obs_mode: str = "both",
        render_mode: str | None = "rgb_array",
        max_steps: int = MAX_STEPS,
    ) -> None:
        if obs_mode not in ("both", "state", "image"):
            raise ConfigError(f"obs_mode must be 'both', 'state' or 'image', got {obs_mode!r}")
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        if int(image_size) < 8:
            raise ConfigError(f"image_size must be at least 8 pixels, got {image_size}")
        if int(max_steps) < 1:
            raise ConfigError(f"max_steps must be positive, got {max_steps}")
        self.image_size = int(image_size)
        self.obs_mode = obs_mode
        self.render_mode = render_mode
        self.max_steps = int(max_steps)
        obs: dict[str, spaces.Space] = {}
        if obs_mode in ("both", "state"):
            obs["state"] = spaces.Box(-np.inf, np.inf, (STATE_DIM,), np.float32)
        if obs_mode in ("both", "image"):
            obs["image"] = spaces.Box(0, 255, (self.image_size, self.image_size, 3), np.uint8)
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._space: pymunk.Space | None = None
        self._initial_state: InitialState | None = None
        self._steps = 0

    # ------------------------------------------------------------ construction
    def _build(self, initial: InitialState) -> None:
        space = pymunk.Space()
        space.iterations = 20
        space.collision_slop = 5e-4
        static = space.static_body
        arm_filter = pymunk.ShapeFilter(group=1)
        housing = pymunk.Poly(static, ROBOT_HOUSING)
        housing.filter = arm_filter
        housing.friction = PART_FRICTION
        space.add(housing)

        turret = pymunk.Body(1.0, TURRET_MOMENT)
        turret.position = (0.0, 0.0)
        turret.angle = HOME_POSE[0]
        slider = pymunk.Body()
        gx, gy = gripper_position(*HOME_POSE)
        slider.position = (gx, gy)
        slider.angle = HOME_POSE[0]
        arm_shapes = []
        area = sum(abs(_polygon_area(np.asarray(s))) for s in ARM_SHAPES)
        for vertices in ARM_SHAPES:
            shape = pymunk.Poly(slider, vertices, radius=0.001)
            shape.density = ARM_MASS / area
            shape.friction = ARM_FRICTION
            shape.elasticity = 0.0
            shape.filter = arm_filter
            arm_shapes.append(shape)
        space.add(turret, slider, *arm_shapes)
        pivot = pymunk.PivotJoint(static, turret, (0.0, 0.0), (0.0, 0.0))
        groove = pymunk.GrooveJoint(turret, slider, (0.0, R_LIMITS[0]), (0.0, R_LIMITS[1]), (0, 0))
        gear = pymunk.GearJoint(turret, slider, 0.0, 1.0)
        limit = pymunk.RotaryLimitJoint(static, turret, *THETA_LIMITS)
        space.add(pivot, groove, gear, limit)

        parts = []
        for identity, (x, y, a) in enumerate(initial.part_poses):
            body, shape = _part_body(identity)
            body.position = (x, y)
            body.angle = a
            space.add(body, shape)
            normal = TABLE_FRICTION * body.mass * GRAVITY
            slide = pymunk.PivotJoint(static, body, (0.0, 0.0), (0.0, 0.0))
            slide.max_bias = 0.0
            slide.max_force = normal
            spin = pymunk.GearJoint(static, body, 0.0, 1.0)
            spin.max_bias = 0.0
            # uniform pressure over a disc of the part's mean radius: (2/3) mu N R
            spin.max_force = (
                normal * (2.0 / 3.0) * float(np.linalg.norm(PART_SHAPES[identity], axis=1).mean())
            )
            space.add(slide, spin)
            parts.append((body, shape))

        self._space = space
        self._turret = turret
        self._slider = slider
        self._parts = parts
        self._slots = initial.slot_order
        self._target = HOME_POSE

    # ------------------------------------------------------------ measurements
    def arm_pose(self) -> tuple[float, float, float, float]:
        """``(theta, r, theta_velocity, r_velocity)`` of the arm now."""
        theta = self._turret.angle
        fx, fy = arm_forward(theta)
        px, py = self._slider.position  # the slider's origin is the gripper point
        r = px * fx + py * fy
        vx, vy = self._slider.velocity_at_local_point((0.0, 0.0))
        return theta, r, self._turret.angular_velocity, vx * fx + vy * fy

    def part_poses(self) -> np.ndarray:
        """(4, 3) ``(x, y, angle)`` per part identity."""
        return np.array([(b.position.x, b.position.y, b.angle) for b, _ in self._parts])

    def _state(self) -> np.ndarray:
        theta, r, w, v = self.arm_pose()
        gx, gy = gripper_position(theta, r)
        out = np.empty(STATE_DIM, dtype=np.float32)
        out[:6] = (gx, gy, theta, r, w, v)
        for k, identity in enumerate(self._slots):
            body = self._parts[identity][0]
            a = body.angle
            j = PART_OFFSET + 4 * k
            out[j : j + 4] = (body.position.x, body.position.y, math.cos(a), math.sin(a))
        return out

    def _separation(self) -> float:
        centres = np.array([(b.position.x, b.position.y) for b, _ in self._parts])
        return float(nearest_neighbour_distances(centres).max())

    def _image(self) -> np.ndarray:
        theta = self._turret.angle
        fx, fy = arm_forward(theta)
        px, py = self._slider.position
        parts = []
        for (body, _), vertices in zip(self._parts, _PART_VERTEX_LISTS):
            x, y = body.position
            parts.append(_place(vertices, x, y, body.angle))
        return render_scene(
            self.image_size,
            _arm_vertices(theta, px * fx + py * fy),
            parts,
            robot_polygon=ROBOT_HOUSING,
        )

    def _observation(self) -> dict[str, np.ndarray]:
        obs: dict[str, np.ndarray] = {}
        if self.obs_mode in ("both", "state"):
            obs["state"] = self._state()
        if self.obs_mode in ("both", "image"):
            obs["image"] = self._image()
        return obs

    # ------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        initial = resolve_initial_state(
            (options or {}).get("initial_state"),
            InitialState,
            sample_initial_state,
            self.np_random,
            lambda: initial_states("train"),
        )
        self._initial_state = initial
        self._build(initial)
        self._steps = 0
        separation = self._separation()
        info = {
            "success": separation >= SUCCESS_DISTANCE,
            "separation": separation,
            "slot_order": list(self._slots),
        }
        return self._observation(), info

    @property
    def initial_state(self) -> InitialState | None:
        """The state the current episode started from."""
        return self._initial_state

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._space is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be 2 finite numbers, got {action!r}")
        a = np.clip(a, -1.0, 1.0)
        theta, r, _, _ = self.arm_pose()
        target_theta = min(max(theta + a[0] * ROTATION_PER_UNIT, THETA_LIMITS[0]), THETA_LIMITS[1])
        target_r = min(max(r + a[1] * EXTENSION_PER_UNIT, R_LIMITS[0]), R_LIMITS[1])
        self._target = (target_theta, target_r)
        self._track(target_theta, target_r)
        self._steps += 1
        separation = self._separation()
        success = separation >= SUCCESS_DISTANCE
        truncated = (not success) and self._steps >= self.max_steps
        info = {"success": success, "separation": separation, "slot_order": list(self._slots)}
        return self._observation(), float(success), success, truncated, info

    def _track(self, target_theta: float, target_r: float) -> None:
        """PD pose control for one step: torque about the base, force along the arm.

        The loop reads the bodies' raw attributes (this is the simulator's hot path): the arm's
        extension and its rate come from the slider's origin, the gripper point.
        """
        dt = STEP_SECONDS / SUBSTEPS
        wn = PD_NATURAL_FREQUENCY
        kp, kd = wn * wn, 2.0 * wn
        turret, slider, space = self._turret, self._slider, self._space
        mass = slider.mass
        base_inertia = TURRET_MOMENT + slider.moment
        cx, cy = slider.center_of_gravity
        sin, cos = math.sin, math.cos
        for _ in range(SUBSTEPS):
            theta = turret.angle
            fx, fy = -sin(theta), cos(theta)
            px, py = slider.position
            ca, sa = cos(slider.angle), sin(slider.angle)
            gx, gy = px + ca * cx - sa * cy, py + sa * cx + ca * cy  # centre of gravity
            vx, vy = slider.velocity  # of the centre of gravity
            spin = slider.angular_velocity
            v = (vx - spin * (py - gy)) * fx + (vy + spin * (px - gx)) * fy
            r = px * fx + py * fy
            inertia = base_inertia + mass * (gx * gx + gy * gy)
            torque = inertia * (kp * (target_theta - theta) - kd * turret.angular_velocity)
            turret.torque = min(max(torque, -MAX_TORQUE), MAX_TORQUE)
            force = mass * (kp * (target_r - r) - kd * v)
            force = min(max(force, -MAX_FORCE), MAX_FORCE)
            slider.force = (force * fx, force * fy)  # applied at the centre of gravity
            space.step(dt)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        if self._space is None:
            raise RuntimeError("call reset() before render()")
        return self._image()

    def close(self) -> None:
        self._space = None


def _polygon_area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return float((x * np.roll(y, -1) - np.roll(x, -1) * y).sum() / 2)
