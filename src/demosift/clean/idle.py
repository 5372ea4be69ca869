"""Idle starts and ends: frames before an operator starts moving and after they stop.

Teleoperated episodes often begin with the operator not yet moving (DROID's first frames) and end
with them letting go: the recorded controls are zero, or tiny, and the gripper does not change.
A policy trained on those frames learns to stand still. :class:`IdleTrim` removes the leading
and the trailing run of such frames of every episode, the two ends separately, never the whole
episode, and reports how many frames it took from each end.

A frame is idle when every non-gripper action dimension ``j`` satisfies ``|u_j| <= tol_j`` and
every gripper dimension equals (within ``tol_j``) its value on the episode's first frame (for the
start) or last frame (for the end). The tolerance is either given (``tolerance=``, in action
units) or derived from the data: ``relative_tolerance`` (default 1%) of each dimension's spread
across the dataset, its 1st-99th percentile range; it is a stated fraction of the motion the
data shows, not a value fitted to a dataset. Gripper dimensions are those named ``*grip*`` in
``action_names``, or given as ``gripper=``.

This suits velocity or delta controls (zero means "do not move"). For absolute position
controls, "idle" means "the same target as before": pass ``controls="absolute"`` and the test
is applied to the change ``u_t - u_{t-1}`` instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from demosift.clean.base import CleaningMethod, CleaningResult, Interval, IssueReport, Options
from demosift.config import Config, option
from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError, did_you_mean

SIDES = ("both", "start", "end")


def idle_tolerance(
    actions: np.ndarray, relative_tolerance: float, tolerance: Any = None
) -> np.ndarray:
    """Per-dimension idle tolerance: ``tolerance`` if given, else a share of the 1-99% range."""
    dims = actions.shape[1]
    if tolerance is not None:
        tol = np.broadcast_to(np.asarray(tolerance, dtype=np.float64), (dims,)).copy()
        if np.any(tol < 0) or not np.all(np.isfinite(tol)):
            raise ConfigError(f"tolerance must be finite and >= 0, got {tolerance!r}")
        return tol
    low, high = np.percentile(actions.astype(np.float64), [1, 99], axis=0)
    return relative_tolerance * (high - low)


def idle_ends(
    actions: np.ndarray,
    episode_ends: np.ndarray,
    tolerance: np.ndarray,
    gripper: Sequence[int] = (),
    *,
    controls: Literal["delta", "absolute"] = "delta",
) -> tuple[np.ndarray, np.ndarray]:
    """Length of the idle run at the start and at the end of every episode.

    Parameters
    ----------
    actions
        N x d controls, episodes end to end.
    episode_ends
        E exclusive end rows.
    tolerance
        d per-dimension tolerances (action units).
    gripper
        Gripper dimensions: idle while unchanged, whatever their value.
    controls
        ``"delta"`` (zero = no motion) or ``"absolute"`` (no change = no motion).

    Returns
    -------
    (start, end): two E int64 arrays; ``start + end <= length - 1``, so at least one frame of
    every episode is left (the start's run wins where both would cover the episode).
    """
    actions = np.asarray(actions, dtype=np.float64)
    grip = np.zeros(actions.shape[1], dtype=bool)
    grip[list(gripper)] = True
    starts = np.concatenate([[0], episode_ends[:-1]]).astype(np.int64)
    n_ep = len(episode_ends)
    lead, trail = np.zeros(n_ep, np.int64), np.zeros(n_ep, np.int64)
    for e, (s, t) in enumerate(zip(starts, episode_ends)):
        ep = actions[s:t]
        motion = ep if controls == "delta" else np.diff(ep, axis=0, prepend=ep[:1])

        def still(reference: np.ndarray, ep: np.ndarray = ep, motion: np.ndarray = motion):
            quiet = np.abs(motion[:, ~grip]) <= tolerance[~grip]
            held = np.abs(ep[:, grip] - reference[grip]) <= tolerance[grip]
            return np.concatenate([quiet, held], axis=1).all(axis=1)

        at_start = still(ep[0])
        at_end = still(ep[-1])
        length = len(ep)
        first_moving = np.flatnonzero(~at_start)
        lead[e] = first_moving[0] if first_moving.size else length - 1
        last_moving = np.flatnonzero(~at_end)
        trail[e] = length - 1 - last_moving[-1] if last_moving.size else length - 1
        trail[e] = min(trail[e], length - 1 - lead[e])
    return lead, trail


class IdleTrim(CleaningMethod):
    """Remove the idle frames at the start and/or end of every episode (see module doc).

    Parameters
    ----------
    side
        ``"both"`` (default), ``"start"`` or ``"end"``.
    relative_tolerance
        Tolerance as a share of each action dimension's 1-99% range (default 0.01).
    tolerance
        Absolute tolerance in action units (scalar or one per dimension); overrides
        ``relative_tolerance``.
    gripper
        Gripper dimensions (indices or names); default the dimensions named ``*grip*``.
    controls
        ``"delta"`` (velocity or delta controls, default) or ``"absolute"`` (position targets).
    """

    name = "idle_trim"
    _parameter_constraints = {
        "side": [Options("both", "start", "end")],
        "relative_tolerance": [Interval(float, 0, 1, closed="left")],
        "tolerance": [Interval(float, 0, None), list, tuple, np.ndarray, None],
        "gripper": [list, tuple, None],
        "controls": [Options("delta", "absolute")],
    }

    def __init__(
        self,
        side: str = "both",
        relative_tolerance: float = 0.01,
        tolerance: Any = None,
        gripper: Sequence[int | str] | None = None,
        controls: Literal["delta", "absolute"] = "delta",
    ) -> None:
        self.side = side
        self.relative_tolerance = relative_tolerance
        self.tolerance = tolerance
        self.gripper = gripper
        self.controls = controls

    def _gripper(self, demos: Demonstrations) -> list[int]:
        if self.gripper is None:
            return [j for j, n in enumerate(demos.action_names) if "grip" in n.lower()]
        dims = []
        for g in self.gripper:
            if isinstance(g, str):
                if g not in demos.action_names:
                    raise ConfigError(
                        f"gripper dimension {g!r} is not an action name ({demos.action_names})"
                    )
                dims.append(demos.action_names.index(g))
            else:
                dims.append(int(g))
        return dims

    def score(self, demos: Demonstrations) -> IssueReport:
        """Mark the idle start and end frames (``is_issue``); nothing is removed."""
        if self.side not in SIDES:
            raise ConfigError(f"side must be one of {SIDES}, got {self.side!r}")
        if self.controls not in ("delta", "absolute"):
            raise ConfigError(f"controls must be 'delta' or 'absolute', got {self.controls!r}")
        if not 0 <= self.relative_tolerance < 1:
            raise ConfigError(
                f"relative_tolerance must lie in [0, 1), got {self.relative_tolerance}"
            )
        actions = demos.actions
        tol = idle_tolerance(actions, self.relative_tolerance, self.tolerance)
        gripper = self._gripper(demos)
        lead, trail = idle_ends(actions, demos.episode_ends, tol, gripper, controls=self.controls)
        if self.side == "end":
            lead = np.zeros_like(lead)
        if self.side == "start":
            trail = np.zeros_like(trail)
        frame = demos.frame_in_episode
        length = demos.episode_lengths[demos.episode_index]
        at_start = frame < lead[demos.episode_index]
        at_end = frame >= length - trail[demos.episode_index]
        flagged = at_start | at_end
        lengths = demos.episode_lengths
        entirely = (lead + trail) == lengths - 1
        summary = {
            "frames": demos.n_frames,
            "frames_trimmed": int(flagged.sum()),
            "frames_trimmed_at_start": int(lead.sum()),
            "frames_trimmed_at_end": int(trail.sum()),
            "episodes_trimmed_at_start": int((lead > 0).sum()),
            "episodes_trimmed_at_end": int((trail > 0).sum()),
            "episodes_left_one_frame": int(np.count_nonzero(entirely & (lengths > 1))),
        }
        info = {
            "side": self.side,
            "controls": self.controls,
            "tolerance": tol.tolist(),
            "tolerance_rule": (
                "given"
                if self.tolerance is not None
                else f"{self.relative_tolerance:g} x each dimension's 1-99% range"
            ),
            "gripper_dimensions": [demos.action_names[j] for j in gripper],
            "trimmed_start": lead.tolist(),
            "trimmed_end": trail.tolist(),
        }
        return IssueReport(
            method=self.name,
            level="frame",
            scores=flagged.astype(np.float64),
            is_issue=flagged,
            info=info,
            arrays={"idle_start": at_start, "idle_end": at_end},
            summary=summary,
        )

    def clean(self, demos: Demonstrations) -> CleaningResult:
        """Remove the idle start and end frames (every episode keeps at least one frame)."""
        report = self.score(demos)
        out = demos
        if report.n_issues:
            out = demos.keep_frames(~report.is_issue, reason="idle start and end frames trimmed")
        return CleaningResult(out, [report])


@dataclass(frozen=True)
class IdleConfig(Config):
    """``clean --trim-idle``: which ends, and how still a frame must be to count as idle."""

    side: str = field(
        default="both",
        metadata=option("--idle-side", help="Trim idle frames at the start, end or both."),
    )
    tolerance: float | None = field(
        default=None,
        metadata=option(
            "--idle-tolerance",
            help="Idle when every action is within this of zero (action units; default "
            "--idle-relative-tolerance of each dimension's 1-99% range).",
        ),
    )
    relative_tolerance: float = field(
        default=0.01,
        metadata=option(
            "--idle-relative-tolerance",
            help="Without --idle-tolerance: idle when every action is within this fraction of "
            "its dimension's 1-99% range of zero (default 0.01).",
            needs=("!--idle-tolerance",),
        ),
    )
    controls: str = field(
        default="delta",
        metadata=option(
            "--idle-controls",
            help="delta (velocity or delta actions: idle = zero) or absolute (position "
            "targets: idle = unchanged).",
        ),
    )

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise ConfigError(
                f"--idle-side must be one of {', '.join(SIDES)}, got {self.side!r}."
                + did_you_mean(str(self.side), SIDES)
            )
        if self.controls not in ("delta", "absolute"):
            raise ConfigError(f"--idle-controls must be delta or absolute, got {self.controls!r}")
        if self.tolerance is not None and not self.tolerance >= 0:
            raise ConfigError(f"--idle-tolerance must be >= 0, got {self.tolerance}")
        if not 0 <= self.relative_tolerance < 1:
            raise ConfigError(
                f"--idle-relative-tolerance must lie in [0, 1), got {self.relative_tolerance}"
            )

    def method(self, **changes: Any) -> IdleTrim:
        """An :class:`IdleTrim` with these settings."""
        params: dict[str, Any] = dict(
            side=self.side,
            tolerance=self.tolerance,
            relative_tolerance=self.relative_tolerance,
            controls=self.controls,  # type: ignore[arg-type]
        )
        params.update(changes)
        return IdleTrim(**params)
