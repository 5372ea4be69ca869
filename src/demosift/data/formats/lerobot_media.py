"""Images of LeRobot datasets: PNG bytes in parquet, decoded lazily (video: lerobot_video).

LeRobot stores an ``image`` feature as a parquet struct ``{bytes: binary, path: string}``
holding one PNG per frame, and a ``video`` feature as mp4 files under ``videos/`` indexed by
timestamp. :class:`EncodedFrames` keeps the compressed PNGs in memory and decodes only the rows
asked for, so a :class:`~demosift.data.frames.ConcatFrames` over it behaves like an image array.
Video features live in :mod:`demosift.data.formats.lerobot_video`.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from demosift.errors import DatasetError, FormatError


def encode_png(image: np.ndarray) -> bytes:
    """One H x W x 3 uint8 frame as PNG bytes (lossless)."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buffer, format="PNG", compress_level=1)
    return buffer.getvalue()


def decode_image(data: bytes) -> np.ndarray:
    """PNG (or any format Pillow reads) bytes to an H x W x C uint8 array."""
    from PIL import Image

    with Image.open(io.BytesIO(data)) as img:
        return np.asarray(img.convert("RGB") if img.mode not in ("RGB", "L") else img)


class EncodedFrames:
    """N encoded images (PNG bytes) presented as an N x H x W x C uint8 array, decoded on demand.

    Parameters
    ----------
    images
        One entry per frame: the image bytes, or None with a file path in ``paths``.
    shape
        Per-frame shape (H, W, C) from ``meta/info.json``.
    paths, root
        Fallback image files (relative to ``root``) for entries without bytes.
    labels
        Per-frame ``(episode name, frame)`` for error messages; ``path`` and ``key`` likewise.
    """

    def __init__(
        self,
        images: Sequence[bytes | None],
        shape: Sequence[int],
        *,
        paths: Sequence[str | None] | None = None,
        root: Path | None = None,
        labels: Sequence[tuple[str, int]] | None = None,
        path: Path | None = None,
        key: str | None = None,
    ) -> None:
        self._images = list(images)
        self._paths = list(paths) if paths is not None else [None] * len(self._images)
        self._root = root
        self._labels = labels
        self._path = path
        self._key = key
        self.shape = (len(self._images), *(int(s) for s in shape))
        self.dtype = np.dtype(np.uint8)

    def __len__(self) -> int:
        return self.shape[0]

    def _decode(self, row: int) -> np.ndarray:
        data = self._images[row]
        episode, frame = self._labels[row] if self._labels is not None else (None, row)
        try:
            if data is None:
                rel = self._paths[row]
                if rel is None or self._root is None:
                    raise DatasetError("image has neither bytes nor a path")
                data = (self._root / rel).read_bytes()
            image = decode_image(data)
        except DatasetError as exc:
            raise DatasetError(
                exc.message, path=self._path, episode=episode, frame=frame, key=self._key
            ) from None
        except Exception as exc:  # PIL raises many kinds for corrupt data
            raise FormatError(
                f"cannot decode image ({exc}); the file may be corrupt",
                path=self._path,
                episode=episode,
                frame=frame,
                key=self._key,
            ) from None
        if image.ndim == 2:
            image = image[..., None]
        if image.shape != self.shape[1:]:
            raise DatasetError(
                f"image has shape {image.shape} but meta/info.json declares {self.shape[1:]}",
                path=self._path,
                episode=episode,
                frame=frame,
                key=self._key,
            )
        return image

    def __getitem__(self, index: Any) -> np.ndarray:
        if isinstance(index, (int, np.integer)):
            return self._decode(int(index))
        rows = np.arange(len(self))[index] if isinstance(index, slice) else np.asarray(index)
        out = np.empty((len(rows), *self.shape[1:]), dtype=np.uint8)
        for i, row in enumerate(rows):
            out[i] = self._decode(int(row))
        return out

    def take(self, rows: np.ndarray) -> EncodedFrames:
        """The given rows, still encoded."""
        rows = np.asarray(rows, dtype=np.int64)
        return EncodedFrames(
            [self._images[r] for r in rows],
            self.shape[1:],
            paths=[self._paths[r] for r in rows],
            root=self._root,
            labels=None if self._labels is None else [self._labels[r] for r in rows],
            path=self._path,
            key=self._key,
        )

    def encoded(self, row: int) -> bytes | None:
        """The stored bytes of one frame (None when the image lives in a file)."""
        return self._images[row]
