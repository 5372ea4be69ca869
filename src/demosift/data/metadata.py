"""Dataset and episode metadata as JSON: one encoding shared by every format.

:func:`dataset_meta_from_json` is the one decoder every reader uses; it checks each field's JSON
type (and numbers' ranges) before anything is built from it, so a file with ``control_hz`` as a
string or bounds as text is refused with one :class:`~demosift.errors.FormatError` line naming
the file and the key.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from demosift.errors import FormatError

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


def is_number(value: Any) -> bool:
    """A JSON number (int or float, not bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def is_integer(value: Any) -> bool:
    """A JSON integer (not bool; an integral float is not an integer either)."""
    return isinstance(value, int) and not isinstance(value, bool)


def check_rate(value: Any, *, path: object, key: str) -> float:
    """A frame rate: a finite number > 0 (returned as float)."""
    if not is_number(value) or not math.isfinite(value) or value <= 0:
        raise FormatError(
            f"{key} is {value!r}; it must be a finite number of frames per second > 0",
            path=path,
            key=key,
        )
    return float(value)


def _numbers(value: Any, key: str, path: object) -> list[float]:
    if not isinstance(value, list) or not all(is_number(v) for v in value):
        raise FormatError(
            f"{key} is {_short(value)}; it must be a list of numbers, one per action dimension",
            path=path,
            key=key,
        )
    if any(math.isnan(v) for v in value):
        raise FormatError(
            f"{key} contains NaN; a bound must be a number or ±inf", path=path, key=key
        )
    return [float(v) for v in value]


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def dataset_meta_from_json(meta: Any, *, path: object | None = None) -> dict[str, Any]:
    """Keyword arguments for :class:`Demonstrations` from :func:`dataset_meta_to_json`'s output.

    Every field is checked for its JSON type first; a wrong one raises
    :class:`~demosift.errors.FormatError` naming ``path`` and the field.
    """
    if not isinstance(meta, dict):
        raise FormatError(
            f"the dataset metadata is {_short(meta)}; expected a JSON object", path=path
        )
    out: dict[str, Any] = {}
    hz = meta.get("control_hz")
    out["control_hz"] = None if hz is None else check_rate(hz, path=path, key="control_hz")
    for key in ("action_low", "action_high"):
        value = meta.get(key)
        out[key] = None if value is None else _numbers(value, key, path)
    names = meta.get("action_names")
    if names is not None and not (
        isinstance(names, list) and all(isinstance(n, str) for n in names)
    ):
        raise FormatError(
            f"action_names is {_short(names)}; it must be a list of strings",
            path=path,
            key="action_names",
        )
    out["action_names"] = names
    provenance = meta.get("provenance")
    if provenance is None:
        provenance = []
    if not isinstance(provenance, list) or not all(isinstance(p, dict) for p in provenance):
        raise FormatError(
            f"provenance is {_short(provenance)}; it must be a list of objects (one per step)",
            path=path,
            key="provenance",
        )
    out["provenance"] = provenance
    filter_keys = meta.get("filter_keys")
    if filter_keys is None:
        filter_keys = {}
    if not isinstance(filter_keys, dict) or not all(
        isinstance(v, list) and all(is_integer(i) and i >= 0 for i in v)
        for v in filter_keys.values()
    ):
        raise FormatError(
            f"filter_keys is {_short(filter_keys)}; it must map names to lists of episode "
            "positions (integers >= 0)",
            path=path,
            key="filter_keys",
        )
    out["filter_keys"] = filter_keys
    attrs = meta.get("attrs")
    if attrs is None:
        attrs = {}
    if not isinstance(attrs, dict):
        raise FormatError(
            f"attrs is {_short(attrs)}; it must be a JSON object", path=path, key="attrs"
        )
    out["attrs"] = attrs
    episode_meta = meta.get("episode_meta")
    if episode_meta is not None and not (
        isinstance(episode_meta, list) and all(isinstance(m, dict) for m in episode_meta)
    ):
        raise FormatError(
            f"episode_meta is {_short(episode_meta)}; it must be a list of objects, one per "
            "episode",
            path=path,
            key="episode_meta",
        )
    out["episode_meta"] = episode_meta
    return out
