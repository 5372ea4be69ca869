"""The face every task's scripted expert shares: per-frame answers from the ``state`` vector.

A task's expert (:class:`~demosift.sim.experts.PartExtractionExpert`,
:class:`~demosift.sim.fetch_push_expert.FetchPushExpert`) implements ``plan(state)`` and
``command(plan)``; :class:`ScriptedExpert` gives it :meth:`~ScriptedExpert.act`,
:meth:`~ScriptedExpert.act_batch` and :meth:`~ScriptedExpert.correct` (the cleaning module's
``Expert`` protocol), with the same checks and messages for every task.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from demosift.errors import DatasetError

if TYPE_CHECKING:
    from demosift.data.demonstrations import Demonstrations


class ScriptedExpert:
    """An oracle that answers for any frame from its state alone (no memory).

    Subclasses set :attr:`task` (its name in messages), :attr:`env_id`, :attr:`state_dim` and
    :attr:`action_dim`, and implement ``plan(state)`` and ``command(plan)``.
    """

    task = "scripted"
    env_id = ""
    state_dim = 0
    action_dim = 0

    def plan(self, state: np.ndarray) -> Any:
        """What the expert would do in ``state``."""
        raise NotImplementedError

    def command(self, plan: Any) -> np.ndarray:
        """The control (``action_dim``,) float32 the expert gives for ``plan``."""
        raise NotImplementedError

    def act(self, state: np.ndarray) -> np.ndarray:
        """The expert's control for one ``state`` vector."""
        state = np.asarray(state)
        if state.shape != (self.state_dim,):
            raise ValueError(f"state must have shape ({self.state_dim},), got {state.shape}")
        return self.command(self.plan(state))

    def act_batch(self, states: np.ndarray) -> np.ndarray:
        """Controls (N, ``action_dim``) for N state vectors."""
        states = np.asarray(states)
        if states.ndim != 2 or states.shape[1] != self.state_dim:
            raise ValueError(f"states must have shape (N, {self.state_dim}), got {states.shape}")
        out = np.empty((len(states), self.action_dim), dtype=np.float32)
        for i, s in enumerate(states):
            out[i] = self.command(self.plan(s))
        return out

    def correct(self, demos: Demonstrations, rows: Any) -> np.ndarray:
        """The expert's controls at the given flat frame rows of ``demos`` (len(rows), dim).

        Reads only those rows of ``demos.observations["state"]`` (lazily for an HDF5 file).
        """
        if "state" not in demos.observations:
            raise DatasetError(
                f"the {self.task} expert needs the 'state' observation; this dataset has "
                f"{sorted(demos.observations)}",
                path=demos.source,
            )
        states = demos.observations["state"]
        if states.shape[1:] != (self.state_dim,):
            raise DatasetError(
                f"'state' has {states.shape[1:]} values per frame, the {self.task} state "
                f"has ({self.state_dim},); was this dataset recorded with {self.env_id}?",
                path=demos.source,
                key="state",
            )
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        if rows.size == 0:
            return np.zeros((0, self.action_dim), dtype=np.float32)
        order = np.argsort(rows, kind="stable")
        values = np.empty((len(rows), self.state_dim), dtype=np.float64)
        values[order] = np.asarray(states[rows[order]], dtype=np.float64)
        return self.act_batch(values)
