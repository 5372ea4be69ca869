"""A digest of a simulated dataset, for the tests that keep the simulators' data bit-identical."""

from __future__ import annotations

import hashlib
import json

import numpy as np


def dataset_digest(demos) -> str:
    """SHA-256 of the actions, episode ends, ``state``, every annotation, metadata and attrs."""
    h = hashlib.sha256()
    arrays = [demos.actions, demos.episode_ends, demos.observations["state"]]
    arrays += [demos.annotations[k] for k in sorted(demos.annotations)]
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(json.dumps(demos.episode_meta, sort_keys=True, default=str).encode())
    h.update(json.dumps(demos.attrs, sort_keys=True, default=str).encode())
    return h.hexdigest()
