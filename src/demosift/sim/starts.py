"""Initial states, as every simulated task draws them and as every environment's reset takes them.

A task describes one start with a small frozen dataclass (``InitialState`` for part extraction,
``PushState`` for FetchPush) that has ``index``, ``split``, ``to_dict`` and ``from_dict``, and a
``sample(rng, index=, split=)`` function drawing one from the task's distribution. This module
draws the fixed, seeded train and test sets from such a function and resolves the
``options["initial_state"]`` of a ``reset`` (a state, its dict, a training-set index, or None
for a fresh draw) the same way for every task.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from demosift.errors import ConfigError

#: Stream of each split within a seed: train and test never share a state.
SPLIT_STREAMS = {"train": 0, "test": 1}


def draw_split(
    sample: Callable[..., Any],
    split: str,
    seed: int,
    n_states: int,
    task_stream: Sequence[int] = (),
) -> tuple[Any, ...]:
    """``n_states`` states of ``split`` drawn by ``sample`` from one seeded stream.

    The stream is ``SeedSequence([seed, *task_stream, split's stream])``: ``task_stream`` keeps
    one task's draws apart from another's.
    """
    seq = np.random.SeedSequence([int(seed), *task_stream, SPLIT_STREAMS[split]])
    rng = np.random.default_rng(seq)
    return tuple(sample(rng, index=i, split=split) for i in range(n_states))


def check_split(split: str) -> None:
    """Raise a :class:`~demosift.errors.ConfigError` unless ``split`` is ``train`` or ``test``."""
    if split not in SPLIT_STREAMS:
        raise ConfigError(f"split must be 'train' or 'test', got {split!r}")


def resolve_initial_state(
    choice: Any,
    state_type: type,
    sample: Callable[[np.random.Generator], Any],
    rng: np.random.Generator,
    training: Callable[[], Sequence[Any]],
) -> Any:
    """The start a ``reset(options={"initial_state": choice})`` asks for.

    Parameters
    ----------
    choice
        None (draw one with ``sample(rng)``), a ``state_type``, its ``to_dict()`` or an index
        into the training set.
    state_type
        The task's start class.
    sample, rng
        The task's draw and the environment's generator (``np_random``).
    training
        Returns the training set (called only for an index).
    """
    if choice is None:
        return sample(rng)
    if isinstance(choice, state_type):
        return choice
    if isinstance(choice, (int, np.integer)):
        train = training()
        if not 0 <= int(choice) < len(train):
            raise ConfigError(
                f"initial_state index {choice} outside the {len(train)} training states"
            )
        return train[int(choice)]
    if isinstance(choice, dict):
        return state_type.from_dict(choice)
    name = state_type.__name__
    article = "an" if name[0] in "AEIOU" else "a"
    raise ConfigError(
        f"options['initial_state'] must be {article} {name}, its dict or a training-set "
        f"index, got {type(choice).__name__}"
    )
