"""Dataset and episode metadata as JSON: one encoding shared by every format."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from demosift.data.demonstrations import Demonstrations


def to_jsonable(value: Any, default: Callable[[Any], Any] | None = None) -> Any:
    """Convert numpy scalars and arrays (and bytes) inside ``value`` to plain JSON types.

    Dicts get string keys, tuples become lists, bytes are decoded (UTF-8, errors replaced).
    Any other object is returned as is, or as ``default(value)`` when ``default`` is given
    (``default=repr`` records objects and callables by their repr). The one JSON conversion of
    the package: metadata, provenance, reports, caches and results all go through it.
    """
    if isinstance(value, dict):
        return {str(k): to_jsonable(v, default) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v, default) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist(), default) if value.dtype.kind in "OSV" else value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, bytes):
        return value.decode(errors="replace")
    if default is not None and not (value is None or isinstance(value, (str, int, float, bool))):
        return default(value)
    return value


def dataset_meta_to_json(demos: Demonstrations, format_version: int) -> dict[str, Any]:
    """Everything but the frame arrays, as a JSON-able dict."""
    return to_jsonable(
        {
            "format_version": format_version,
            "control_hz": demos.control_hz,
            "action_low": demos.action_low,
            "action_high": demos.action_high,
            "action_names": demos.action_names,
            "provenance": demos.provenance,
            "filter_keys": demos.filter_keys,
            "attrs": demos.attrs,
            "episode_meta": demos.episode_meta,
        }
    )


def dataset_meta_from_json(meta: dict[str, Any]) -> dict[str, Any]:
    """Keyword arguments for :class:`Demonstrations` from :func:`dataset_meta_to_json`'s output."""
    return {
        "control_hz": meta.get("control_hz"),
        "action_low": meta.get("action_low"),
        "action_high": meta.get("action_high"),
        "action_names": meta.get("action_names"),
        "provenance": meta.get("provenance") or [],
        "filter_keys": meta.get("filter_keys") or {},
        "attrs": meta.get("attrs") or {},
        "episode_meta": meta.get("episode_meta"),
    }
