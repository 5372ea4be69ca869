"""Policy files: weights and a JSON config in one torch file, loadable without pickle.

Layout of a ``.pt`` file (a dict saved with ``torch.save``; only tensors, strings and ints, so
``torch.load(path, weights_only=True)`` reads it and no class is ever unpickled)::

    {"format": "demosift-policy", "format_version": 1,
     "config": "<JSON: the policy's config, e.g. kind, obs_key, sizes, action box>",
     "metadata": "<JSON: training record, dataset source, ...>",
     "state_dict": {name: tensor, ...}}
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from demosift.data.atomic import atomic_file
from demosift.data.metadata import to_jsonable
from demosift.errors import ConfigError, FormatError
from demosift.policies.base import Policy
from demosift.policies.factory import policy_class

POLICY_FORMAT = "demosift-policy"
POLICY_FORMAT_VERSION = 1


def save_policy(
    policy: Policy, path: str | Path, *, metadata: Mapping[str, Any] | None = None
) -> Path:
    """Write ``policy``'s weights and config to ``path`` atomically.

    Parameters
    ----------
    policy
        The policy to save.
    path
        Target file (``.pt`` by convention).
    metadata
        JSON-able extras kept beside the config (training record, dataset path...).
    """
    path = Path(path)
    payload = {
        "format": POLICY_FORMAT,
        "format_version": POLICY_FORMAT_VERSION,
        "config": json.dumps(to_jsonable(policy.config)),
        "metadata": json.dumps(to_jsonable(dict(metadata or {}))),
        "state_dict": {k: v.detach().cpu().clone() for k, v in policy.state_dict().items()},
    }
    with atomic_file(path) as tmp:
        torch.save(payload, tmp)
    return path


def read_policy_file(path: str | Path) -> dict[str, Any]:
    """The raw contents of a policy file: ``config`` and ``metadata`` decoded from JSON."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no policy file at {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for foreign or corrupt files
        raise FormatError(
            f"not a readable demosift policy file ({type(exc).__name__}: {exc})".splitlines()[0],
            path=path,
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != POLICY_FORMAT:
        raise FormatError("not a demosift policy file (no 'demosift-policy' header)", path=path)
    version = payload.get("format_version")
    if version != POLICY_FORMAT_VERSION:
        raise FormatError(
            f"policy format_version {version} is not supported (expected "
            f"{POLICY_FORMAT_VERSION}); re-save it with a matching demosift",
            path=path,
        )
    try:
        config = json.loads(payload["config"])
        metadata = json.loads(payload.get("metadata") or "{}")
    except (KeyError, TypeError, json.JSONDecodeError) as exc:
        raise FormatError(f"policy config is not valid JSON ({exc})", path=path) from None
    return {"config": config, "metadata": metadata, "state_dict": payload.get("state_dict", {})}


def load_policy(path: str | Path) -> Policy:
    """Rebuild a policy saved by :func:`save_policy` (its training metadata: ``.metadata``)."""
    contents = read_policy_file(path)
    config = contents["config"]
    try:
        cls = policy_class(config.get("kind", "?"))
        policy = cls.from_config(config)
    except ConfigError as exc:
        raise FormatError(f"policy config cannot be used: {exc}", path=path) from None
    try:
        policy.load_state_dict(contents["state_dict"], strict=True)
    except RuntimeError as exc:
        raise FormatError(
            f"weights do not match the config: {str(exc).splitlines()[0]}", path=path
        ) from None
    policy.eval()
    policy.metadata = contents["metadata"]
    return policy
