"""PNG pictures for the review page: a frame's image, a plot of its state, an episode's path.

Drawn with Pillow rather than matplotlib because the page asks for one picture per frame it
shows, while the expert waits: a Pillow path or bar plot takes about a millisecond, a matplotlib
figure tens of milliseconds. Every function returns PNG bytes and reads only the rows it draws.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np
from PIL import Image, ImageDraw, ImageFont

PATH_COLOUR = (20, 20, 20)
FLAGGED_COLOUR = (31, 119, 180)  # the paper's figure 3 circles inconsistent states in blue
MARK_COLOUR = (214, 39, 40)
START_COLOUR = (44, 160, 44)
GRID_COLOUR = (225, 225, 225)
SEGMENT_COLOUR = (253, 190, 110)  # a segment's stretch of the path, drawn wide beneath it


def _png(image: Image.Image) -> bytes:
    buffer = io.BytesIO()
    image.save(buffer, format="PNG", compress_level=1)
    return buffer.getvalue()


def _font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow built without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def image_png(pixels: np.ndarray) -> bytes:
    """Encode one frame's image (H x W, H x W x 1, x 3 or x 4; uint8, or float in [0, 1])."""
    arr = np.asarray(pixels)
    if arr.dtype != np.uint8:
        arr = np.clip(np.nan_to_num(arr.astype(np.float64)), 0.0, 1.0)
        arr = (arr * 255 + 0.5).astype(np.uint8)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim == 3 and arr.shape[0] in (1, 3, 4) and arr.shape[2] not in (1, 3, 4):
        arr = np.moveaxis(arr, 0, -1)  # channels-first (C x H x W) images
    return _png(Image.fromarray(np.ascontiguousarray(arr)))


def state_png(
    state: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    names: Sequence[str],
    *,
    size: int = 256,
) -> bytes:
    """A bar plot of one state vector, each dimension scaled to its range over the dataset.

    Parameters
    ----------
    state
        k values.
    low, high
        k per-dimension minima and maxima over the dataset (the bar's extent).
    names
        k labels.
    size
        Width and height in pixels.
    """
    state = np.asarray(state, dtype=np.float64).reshape(-1)
    k = len(state)
    img = Image.new("RGB", (size, size), "white")
    draw = ImageDraw.Draw(img)
    font = _font(max(9, min(14, size // 20)))
    label_w = size // 4
    top, bottom = 8, size - 8
    row_h = (bottom - top) / max(k, 1)
    span = np.where(high > low, high - low, 1.0)
    for i in range(k):
        y0 = top + i * row_h
        y1 = y0 + row_h * 0.8
        frac = float(np.clip((state[i] - low[i]) / span[i], 0.0, 1.0))
        x0 = label_w
        x1 = size - 8
        draw.rectangle([x0, y0, x1, y1], outline=GRID_COLOUR, fill=(248, 248, 248))
        zero = float(np.clip((0.0 - low[i]) / span[i], 0.0, 1.0)) if low[i] < 0 < high[i] else 0.0
        xa, xb = sorted((x0 + zero * (x1 - x0), x0 + frac * (x1 - x0)))
        draw.rectangle([xa, y0, max(xb, xa + 1), y1], fill=FLAGGED_COLOUR)
        label = str(names[i]) if i < len(names) else f"s{i}"
        draw.text((4, y0), label[:10], fill=PATH_COLOUR, font=font)
    return _png(img)


def path_png(
    xy: np.ndarray,
    *,
    flagged: np.ndarray | None = None,
    mark: int | None = None,
    segments: np.ndarray | None = None,
    size: int = 320,
    supersample: int = 2,
) -> bytes:
    """Draw an episode's path (like Chuck et al.'s figure 3): flagged frames circled, one marked.

    Parameters
    ----------
    xy
        T x 2 positions (gripper x, y; y drawn upwards), equal scale on both axes.
    flagged
        T booleans: frames circled in blue (the low-confidence states).
    mark
        The frame under review, drawn as a red dot; None draws none.
    segments
        T booleans: frames inside a segment, their stretch of the path drawn wide in orange.
    size
        Width and height in pixels.
    supersample
        Draw this many times larger, then shrink: smooth lines without a vector renderer.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    s = size * supersample
    img = Image.new("RGB", (s, s), "white")
    draw = ImageDraw.Draw(img)
    finite = np.isfinite(xy).all(axis=1)
    if finite.any():
        lo, hi = xy[finite].min(axis=0), xy[finite].max(axis=0)
        centre, extent = (lo + hi) / 2, max(float((hi - lo).max()), 1e-9)
        margin = 0.08 * s
        scale = (s - 2 * margin) / extent
        px = (xy[:, 0] - centre[0]) * scale + s / 2
        py = s / 2 - (xy[:, 1] - centre[1]) * scale
        points = [(float(a), float(b)) for a, b, ok in zip(px, py, finite) if ok]
        if segments is not None:
            inside = np.asarray(segments, dtype=bool) & finite
            edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(np.int8), [0]])))
            for start, stop in zip(edges[::2], edges[1::2]):
                stretch = [(float(px[t]), float(py[t])) for t in range(start, stop)]
                if len(stretch) == 1:
                    stretch = stretch * 2
                w = 9 * supersample
                draw.line(stretch, fill=SEGMENT_COLOUR, width=w, joint="curve")
                for cx, cy in (stretch[0], stretch[-1]):
                    draw.ellipse(
                        [cx - w / 2, cy - w / 2, cx + w / 2, cy + w / 2], fill=SEGMENT_COLOUR
                    )
        if len(points) > 1:
            draw.line(points, fill=PATH_COLOUR, width=2 * supersample, joint="curve")
        r = 3 * supersample
        x0, y0 = points[0]
        draw.ellipse([x0 - r, y0 - r, x0 + r, y0 + r], fill=START_COLOUR)
        if flagged is not None:
            ring = 7 * supersample
            for t in np.flatnonzero(np.asarray(flagged, dtype=bool) & finite):
                cx, cy = float(px[t]), float(py[t])
                draw.ellipse(
                    [cx - ring, cy - ring, cx + ring, cy + ring],
                    outline=FLAGGED_COLOUR,
                    width=supersample * 2,
                )
        if mark is not None and 0 <= mark < len(xy) and finite[mark]:
            cx, cy = float(px[mark]), float(py[mark])
            rm = 5 * supersample
            draw.ellipse([cx - rm, cy - rm, cx + rm, cy + rm], fill=MARK_COLOUR, outline="white")
    if supersample > 1:
        img = img.reduce(supersample)  # box-filter average: the cheap way to smooth edges
    return _png(img)
