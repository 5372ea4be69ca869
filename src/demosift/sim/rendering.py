"""Off-screen overhead rendering of the planar part-extraction scene with Pillow.

No window, no OpenGL: the scene is a handful of convex polygons, drawn with
:class:`PIL.ImageDraw.ImageDraw` into an RGB buffer and returned as a ``uint8`` array. Small images
are drawn at ``supersample`` times their size and box-filtered down, which anti-aliases edges
(parts are only ~8 pixels across at 64 x 64).

The camera looks straight down at the table. Its square view (:data:`VIEW`) is given in workspace
metres; the image's top edge is the far side of the table, the robot sits at the bottom centre.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from PIL import Image, ImageDraw

TABLE_RGB = (222, 214, 196)
ROBOT_RGB = (70, 74, 82)
ARM_RGB = (96, 100, 110)
FINGER_RGB = (40, 42, 48)
PART_RGB = (196, 32, 36)
PART_EDGE_RGB = (120, 14, 18)


@dataclass(frozen=True)
class View:
    """A square, axis-aligned camera view of the table, in workspace metres.

    Attributes
    ----------
    x_min, y_min
        Lower-left corner of the view (metres; x to the right, y away from the robot).
    extent
        Side length of the square view (metres).
    """

    x_min: float = -0.28
    y_min: float = 0.0
    extent: float = 0.56

    def to_pixels(self, xy: np.ndarray, size: int) -> np.ndarray:
        """Map workspace points (..., 2) in metres to pixel coordinates (..., 2), y down."""
        xy = np.asarray(xy, dtype=np.float64)
        scale = size / self.extent
        px = (xy[..., 0] - self.x_min) * scale
        py = (self.y_min + self.extent - xy[..., 1]) * scale
        return np.stack([px, py], axis=-1)


VIEW = View()
"""The camera view every observation uses."""


def render_scene(
    size: int,
    arm_polygons: Sequence[np.ndarray],
    part_polygons: Sequence[np.ndarray],
    *,
    robot_polygon: np.ndarray | None = None,
    view: View = VIEW,
    supersample: int | None = None,
) -> np.ndarray:
    """Draw one overhead frame and return it as a ``size x size x 3`` uint8 array.

    Parameters
    ----------
    size
        Output side length in pixels.
    arm_polygons
        World-frame vertices (k x 2 arrays or sequences of pairs, metres) of the arm: the
        link first, then palm and fingers (drawn darker).
    part_polygons
        World-frame vertex arrays of the parts.
    robot_polygon
        The robot's base housing, drawn first (optional).
    view
        Camera view in workspace metres.
    supersample
        Draw at this multiple of ``size`` and box-filter down; default 2 below 128 pixels,
        else 1.
    """
    image = draw_scene(
        size,
        arm_polygons,
        part_polygons,
        robot_polygon=robot_polygon,
        view=view,
        supersample=supersample,
    )
    return np.asarray(image, dtype=np.uint8)


def draw_scene(
    size: int,
    arm_polygons: Sequence[np.ndarray],
    part_polygons: Sequence[np.ndarray],
    *,
    robot_polygon: np.ndarray | None = None,
    view: View = VIEW,
    supersample: int | None = None,
) -> Image.Image:
    """Like :func:`render_scene` but return the :class:`PIL.Image.Image` (for annotation)."""
    if supersample is None:
        supersample = 2 if size < 128 else 1
    canvas = size * supersample
    image = Image.new("RGB", (canvas, canvas), TABLE_RGB)
    draw = ImageDraw.Draw(image)
    outline = canvas >= 160

    scale = canvas / view.extent
    left, top = view.x_min, view.y_min + view.extent

    def poly(vertices, fill: tuple[int, int, int], edge=None) -> None:
        # plain Python on a dozen vertices is several times faster than numpy here
        pts = [((x - left) * scale, (top - y) * scale) for x, y in vertices]
        draw.polygon(pts, fill=fill, outline=edge if outline else None)

    if robot_polygon is not None:
        poly(robot_polygon, ROBOT_RGB)
    for vertices in part_polygons:
        poly(vertices, PART_RGB, PART_EDGE_RGB)
    for i, vertices in enumerate(arm_polygons):
        poly(vertices, ARM_RGB if i == 0 else FINGER_RGB)
    if supersample > 1:
        image = image.reduce(supersample)
    return image


# ---------------------------------------------------------------- episodes (figure 3 style)
LABEL_RGB = {"none": (20, 20, 20), "jitter": (235, 140, 0), "obstructive": (30, 90, 235)}
"""Path colours per mistake label (the paper circles inconsistent stretches in blue)."""
_OTHER_RGB = (150, 0, 160)


def draw_episode_frame(
    background: Image.Image,
    path_xy: np.ndarray,
    labels: Sequence[str],
    *,
    upto: int | None = None,
    view: View = VIEW,
    title: str = "",
) -> Image.Image:
    """Overlay the gripper's path on ``background``, each segment coloured by its frame's label.

    Parameters
    ----------
    background
        The scene (any size; the path is scaled to it).
    path_xy
        T x 2 gripper positions in workspace metres.
    labels
        T label names (``none``, ``jitter``, ``obstructive`` or others, drawn purple).
    upto
        Draw the path up to this frame (inclusive) and mark the gripper there; None = all.
    title
        Text written in the top-left corner.
    """
    image = background.copy()
    size = image.size[0]
    draw = ImageDraw.Draw(image)
    pts = view.to_pixels(np.asarray(path_xy, dtype=np.float64), size)
    last = len(pts) - 1 if upto is None else int(upto)
    width = max(1, size // 160)
    for t in range(min(last, len(pts) - 1)):
        colour = LABEL_RGB.get(labels[t], _OTHER_RGB)
        draw.line([tuple(pts[t]), tuple(pts[t + 1])], fill=colour, width=width + 1)
    dot = max(1, size // 120)
    for t in range(last + 1):
        colour = LABEL_RGB.get(labels[t], _OTHER_RGB)
        x, y = pts[t]
        draw.ellipse([x - dot, y - dot, x + dot, y + dot], fill=colour)
    if upto is not None:
        x, y = pts[last]
        ring = 3 * dot
        draw.ellipse([x - ring, y - ring, x + ring, y + ring], outline=(255, 255, 255), width=2)
    if title:
        draw.rectangle([0, 0, size, 14], fill=(255, 255, 255))
        draw.text((3, 1), title, fill=(0, 0, 0))
    legend_y = size - 14
    x = 3
    for name, colour in LABEL_RGB.items():
        draw.rectangle([x, legend_y + 3, x + 8, legend_y + 11], fill=colour)
        draw.text((x + 11, legend_y), name, fill=(255, 255, 255))
        x += 14 + 7 * len(name)
    return image
