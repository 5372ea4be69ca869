"""Names of categorical per-frame annotations and their integer codes.

Categorical annotations are stored as small integer codes (int8) so every format holds them
bit for bit; the names live here and in the dataset's ``attrs["label_names"]``.
"""

from __future__ import annotations

import numpy as np

MISTAKE_LABELS: tuple[str, ...] = ("none", "jitter", "obstructive")
"""Ground-truth ``mistake`` annotation written by the simulated operators (code = position)."""

MISTAKE_NONE, MISTAKE_JITTER, MISTAKE_OBSTRUCTIVE = 0, 1, 2


def encode_labels(names, vocabulary: tuple[str, ...]) -> np.ndarray:
    """Map label names to int8 codes, with a clear error for an unknown name."""
    index = {name: i for i, name in enumerate(vocabulary)}
    try:
        return np.array([index[n] for n in names], dtype=np.int8)
    except KeyError as exc:
        raise ValueError(f"unknown label {exc.args[0]!r}; expected one of {vocabulary}") from None


def decode_labels(codes: np.ndarray, vocabulary: tuple[str, ...]) -> np.ndarray:
    """Map int8 codes back to label names (an array of str)."""
    return np.asarray(vocabulary, dtype=object)[np.asarray(codes, dtype=np.int64)]
