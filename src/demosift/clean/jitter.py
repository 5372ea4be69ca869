"""Jitter correction (Chuck et al. 2017, VI-B, Algorithm 2): low-pass filter every trajectory.

Each episode's control sequence is filtered, per action dimension, by a Butterworth low-pass
filter (order 5, cutoff 0.2 Hz, DC gain 1 in the paper), sampled at the dataset's ``control_hz``
(the paper: one control every 0.35 s, 2.857 Hz). The filtered controls replace the demonstrated
ones (kept as the ``original_actions`` annotation); the report gives every frame's normalised
control change, the curve of the paper's figure 5.

Glossary: ``L_t`` (a trajectory's control sequence) -> one episode's rows of ``actions``;
``NL_t`` (the filtered sequence) -> the corrected actions; ``n`` -> ``order``; ``omega_c`` ->
``cutoff_hz``; ``G_0`` (DC gain) = 1.

What ``cutoff_hz`` means
------------------------
By default (``cutoff_meaning="single_pass"``, the paper's meaning) ``cutoff_hz`` is the -3 dB
point of the designed filter, ``|H(f_c)| = 1/sqrt(2)``: the Butterworth magnitude is
``|H(f)| = 1 / sqrt(1 + (tan(pi f / fs) / tan(pi f_c / fs)) ** (2 n))`` (the analogue formula
of the paper through the bilinear transform scipy uses). Zero-phase filtering runs the filter
forwards and backwards, so the applied response is ``|H(f)| ** 2``: gain 1 at DC, -6 dB at
``cutoff_hz``, and its -3 dB point lies lower, at
``f_3 = fs / pi * arctan(tan(pi f_c / fs) * (sqrt(2) - 1) ** (1 / (2 n)))`` -- 0.1836 Hz for the
paper's order 5, 0.2 Hz, 1/0.35 Hz (see :func:`zero_phase_cutoff`). With
``cutoff_meaning="zero_phase"`` the filter is designed instead so that the forward-backward
response is -3 dB at ``cutoff_hz`` (a single pass is then -1.5 dB there). Causal filtering
(``zero_phase=False``) applies one pass, so its -3 dB point is ``cutoff_hz``.

Edge treatment
--------------
Zero-phase filtering (as :func:`scipy.signal.sosfiltfilt`) extends each episode at both ends by
odd reflection about its end values, ``padlen = min(3 * ntaps, T - 1)`` samples (``ntaps`` as
scipy counts it: 18 samples of padding for order 5), and starts each pass in the steady state of
its first value (:func:`scipy.signal.sosfilt_zi`). Episodes longer than scipy's default padding
get exactly scipy's default; shorter ones (scipy itself refuses ``T <= 18``) are padded with all
the length they have, ``T - 1``. The result equals
``sosfiltfilt(sos, x, padlen=min(3 * ntaps, T - 1))`` for every episode. A 1-frame episode is
returned unchanged; a constant episode stays constant (to float rounding). Causal filtering
starts in the steady state of the first control (``sosfilt_zi(sos) * x[0]``), so it too leaves
constants unchanged instead of rising from zero.

All episodes are filtered together: they are bucketed by length and each bucket runs as one
batched :func:`scipy.signal.sosfilt` call per pass (see ``benchmarks/bench_jitter.py``).

Control change (figure 5)
-------------------------
``control_change[i] = mean_j ((u_new[i, j] - u_old[i, j]) / s_j) ** 2`` over all ``d`` action
dimensions (excluded ones contribute 0), with the scale ``s`` of
:func:`demosift.clean.action_error.action_scale` -- the same normalisation as the low-confidence
cross-validation error, so figures 4 and 5 share one axis.

References
----------
Chuck et al., "Statistical Data Cleaning for Deep Learning of Automation Tasks from
Demonstrations", CASE 2017, section VI-B and Algorithm 2.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import scipy.signal

from demosift.clean.action_error import action_scale, normalised_squared_error
from demosift.clean.base import CleaningMethod, CleaningResult, Interval, IssueReport, Options
from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError, DatasetError, did_you_mean

CutoffMeaning = Literal["single_pass", "zero_phase"]
CHANGE_TOLERANCE = 1e-6
"""Frames whose normalised control change exceeds this count as changed (``is_issue``)."""


# ------------------------------------------------------------------------------ filter design
def _check_design(order: int, cutoff_hz: float, fs: float) -> None:
    if int(order) != order or order < 1:
        raise ConfigError(f"order must be a positive integer, got {order!r}")
    if not np.isfinite(fs) or fs <= 0:
        raise ConfigError(f"the sampling rate must be a positive number of Hz, got {fs!r}")
    if not 0 < cutoff_hz < fs / 2:
        raise ConfigError(
            "cutoff_hz must lie strictly between 0 and the Nyquist frequency "
            f"fs/2 = {fs / 2:.4g} Hz "
            f"(control rate {fs:.4g} Hz), got {cutoff_hz!r}"
        )


def zero_phase_cutoff(order: int, cutoff_hz: float, fs: float) -> float:
    """The -3 dB frequency of the zero-phase (forward-backward) Butterworth response.

    For a filter whose single pass is -3 dB at ``cutoff_hz``:
    ``f_3 = fs / pi * arctan(tan(pi f_c / fs) * (sqrt(2) - 1) ** (1 / (2 n)))``.
    """
    _check_design(order, cutoff_hz, fs)
    warped = np.tan(np.pi * cutoff_hz / fs) * (np.sqrt(2.0) - 1.0) ** (1.0 / (2 * order))
    return float(fs / np.pi * np.arctan(warped))


def design_cutoff(
    order: int, cutoff_hz: float, fs: float, cutoff_meaning: CutoffMeaning = "single_pass"
) -> float:
    """The single-pass -3 dB frequency to design for, given what ``cutoff_hz`` means.

    ``"single_pass"`` returns ``cutoff_hz``; ``"zero_phase"`` returns the frequency whose
    forward-backward response is -3 dB at ``cutoff_hz`` (the inverse of
    :func:`zero_phase_cutoff`).
    """
    _check_design(order, cutoff_hz, fs)
    if cutoff_meaning == "single_pass":
        return float(cutoff_hz)
    if cutoff_meaning == "zero_phase":
        warped = np.tan(np.pi * cutoff_hz / fs) / (np.sqrt(2.0) - 1.0) ** (1.0 / (2 * order))
        design = float(fs / np.pi * np.arctan(warped))
        if design >= fs / 2:
            raise ConfigError(
                f"cutoff_hz {cutoff_hz} is too close to Nyquist for a zero-phase design"
            )
        return design
    raise ConfigError(
        f"cutoff_meaning must be 'single_pass' or 'zero_phase', got {cutoff_meaning!r}"
        + did_you_mean(str(cutoff_meaning), ("single_pass", "zero_phase"))
    )


def butterworth_sos(
    order: int = 5,
    cutoff_hz: float = 0.2,
    fs: float = 1 / 0.35,
    *,
    cutoff_meaning: CutoffMeaning = "single_pass",
) -> np.ndarray:
    """Second-order sections of a digital Butterworth low-pass filter (DC gain 1).

    Parameters
    ----------
    order
        Filter order ``n`` (paper: 5).
    cutoff_hz
        Cutoff frequency in Hz (paper: 0.2); see the module docstring for its meaning.
    fs
        Sampling rate in Hz: the dataset's control rate (paper: 1 / 0.35 s).
    cutoff_meaning
        ``"single_pass"`` (default): one pass is -3 dB at ``cutoff_hz``; ``"zero_phase"``: the
        forward-backward response is -3 dB at ``cutoff_hz``.

    Returns
    -------
    numpy.ndarray
        ``(ceil(order / 2), 6)`` array for :func:`scipy.signal.sosfilt`.
    """
    wn = design_cutoff(order, cutoff_hz, fs, cutoff_meaning)
    return scipy.signal.butter(int(order), wn, btype="low", fs=fs, output="sos")


def default_padlen(sos: np.ndarray) -> int:
    """The default ``sosfiltfilt`` padding, ``3 * ntaps`` (18 for a 5th-order filter)."""
    sos = np.asarray(sos)
    ntaps = 2 * len(sos) + 1
    ntaps -= min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
    return 3 * ntaps


# ------------------------------------------------------------------------------ batched filtering
def _buckets(lengths: np.ndarray) -> list[np.ndarray]:
    """Group episode positions so each group's longest is at most about twice its shortest.

    This keeps the padded batch small when lengths vary a lot.
    """
    order = np.argsort(lengths, kind="stable")
    groups: list[np.ndarray] = []
    start = 0
    for i in range(1, len(order) + 1):
        if i == len(order) or lengths[order[i]] > 2 * lengths[order[start]] + 32:
            groups.append(order[start:i])
            start = i
    return groups


def _filter_bucket(
    x: np.ndarray,
    starts: np.ndarray,
    lengths: np.ndarray,
    sos: np.ndarray,
    zero_phase: bool,
    padmax: int,
) -> np.ndarray:
    """Filter the episodes (start rows, lengths) of the flat ``x`` (N x c).

    Returns an (E, Lmax, c) array whose row ``i`` holds episode ``i``'s output in its first
    ``lengths[i]`` entries.
    """
    zi = scipy.signal.sosfilt_zi(sos)  # (n_sections, 2)
    s = starts[:, None]
    length = lengths[:, None]
    if zero_phase:
        pad = np.minimum(padmax, lengths - 1)[:, None]
    else:
        pad = np.zeros_like(length)
    ext_len = length + 2 * pad
    k = np.arange(int(ext_len.max()))[None, :]
    rel = np.minimum(k, ext_len - 1) - pad  # position within the episode; < 0 or >= T in pads
    left, right = rel < 0, rel >= length
    src = np.where(left, -rel, np.where(right, 2 * (length - 1) - rel, rel))
    values = x[s + src]  # (E, M, c): the odd extension, clamped after its end
    first = x[starts][:, None, :]
    last = x[starts + lengths - 1][:, None, :]
    values = np.where(left[..., None], 2 * first - values, values)
    values = np.where(right[..., None], 2 * last - values, values)
    signal = np.ascontiguousarray(values.transpose(0, 2, 1))  # (E, c, M)

    def run(seq: np.ndarray) -> np.ndarray:
        init = zi[:, None, None, :] * seq[None, :, :, :1]
        return scipy.signal.sosfilt(sos, seq, axis=-1, zi=init)[0]

    y = run(signal)
    if zero_phase:
        back = np.clip(ext_len - 1 - k, 0, None)[:, None, :]
        y = run(np.take_along_axis(y, back, axis=-1))  # the reversed valid part, then filtered
        out_idx = (ext_len - 1 - pad) - k[:, : int(lengths.max())]
    else:
        out_idx = np.broadcast_to(k[:, : int(lengths.max())], (len(starts), int(lengths.max())))
    out_idx = np.clip(out_idx, 0, None)[:, None, :]
    return np.take_along_axis(y, out_idx, axis=-1).transpose(0, 2, 1)


def filter_episodes(
    actions: Any,
    episode_ends: Any,
    sos: np.ndarray,
    *,
    zero_phase: bool = True,
    columns: Any = None,
) -> np.ndarray:
    """Filter every episode of flat per-frame controls independently (float64 result).

    Parameters
    ----------
    actions
        N x d controls of all episodes end to end.
    episode_ends
        E exclusive end rows (the last is N).
    sos
        Second-order sections (:func:`butterworth_sos`).
    zero_phase
        Forward-backward filtering with the module's edge treatment (default); else one causal
        pass starting in the steady state of the first control.
    columns
        Indices of the dimensions to filter (default all); the others are copied unchanged.

    Returns
    -------
    numpy.ndarray
        N x d float64 filtered controls. 1-frame episodes are copied unchanged.
    """
    x = np.asarray(actions, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"actions must be N x d, got shape {x.shape}")
    ends = np.asarray(episode_ends, dtype=np.int64).reshape(-1)
    starts = np.concatenate([[0], ends[:-1]]).astype(np.int64)
    lengths = ends - starts
    cols = np.arange(x.shape[1]) if columns is None else np.asarray(columns, dtype=np.int64)
    out = x.copy()
    if cols.size == 0 or x.shape[0] == 0:
        return out
    sub = np.ascontiguousarray(x[:, cols])
    padmax = default_padlen(sos)
    todo = np.flatnonzero(lengths > 1)
    result = sub.copy()
    for group in _buckets(lengths[todo]):
        eps = todo[group]
        filtered = _filter_bucket(sub, starts[eps], lengths[eps], sos, zero_phase, padmax)
        t = np.arange(filtered.shape[1])[None, :]
        valid = t < lengths[eps][:, None]
        rows = (starts[eps][:, None] + t)[valid]
        result[rows] = filtered[valid]
    out[:, cols] = result
    return out


# ------------------------------------------------------------------------------ the method


def control_rate(demos: Demonstrations, control_hz: float | None, needed_for: str) -> float:
    """The rate a method was given, else the dataset's; an error naming ``--control-hz`` if neither.

    ``needed_for`` ends the message: what needs the rate and how to pass it.
    """
    fs = control_hz if control_hz is not None else demos.control_hz
    if fs is None:
        raise DatasetError(
            f"the dataset declares no control rate, which {needed_for}", path=demos.source
        )
    return float(fs)


def filtered_columns(demos: Demonstrations, exclude: str | Sequence[str]) -> np.ndarray:
    """The action columns a filter touches: all but the ``exclude`` names (checked against data)."""
    names = [exclude] if isinstance(exclude, str) else list(exclude)
    for name in names:
        if name not in demos.action_names:
            raise ConfigError(
                f"exclude names action dimension {name!r}, but the dataset's are "
                f"{demos.action_names}." + did_you_mean(name, demos.action_names)
            )
    return np.array([j for j, n in enumerate(demos.action_names) if n not in names], dtype=np.int64)


class JitterCorrection(CleaningMethod):
    """Low-pass filter each trajectory's controls (Chuck et al. 2017, Algorithm 2).

    Parameters
    ----------
    order
        Butterworth filter order (paper: 5).
    cutoff_hz
        Cutoff in Hz (paper: 0.2); by default the single-pass -3 dB point (see the module
        docstring: the zero-phase result is -6 dB there and -3 dB at 0.1836 Hz for the defaults).
    zero_phase
        Forward-backward filtering (default) so controls are not delayed relative to their
        states; ``False`` filters causally (one pass, delayed).
    exclude
        Names of action dimensions left unfiltered (binary channels such as a gripper command).
    cutoff_meaning
        ``"single_pass"`` (default) or ``"zero_phase"`` (the forward-backward response is -3 dB
        at ``cutoff_hz``); only meaningful with ``zero_phase=True``.
    control_hz
        Sampling rate to use when the dataset declares none (or to override it).
    normalisation
        Scale of the reported control change: ``"std"`` (default) or ``"box"``; see
        :func:`demosift.clean.action_error.action_scale`.

    Notes
    -----
    Filtered controls are clipped into the dataset's action bounds where it declares them. The
    report's ``is_issue`` marks the frames whose normalised change exceeds ``1e-6``.
    """

    name = "jitter"
    _parameter_constraints = {
        "order": [Interval(int, 1, None)],
        "cutoff_hz": [Interval(float, 0, None, closed="neither")],
        "zero_phase": ["boolean"],
        "exclude": [tuple, list, str],
        "cutoff_meaning": [Options("single_pass", "zero_phase")],
        "control_hz": [Interval(float, 0, None, closed="neither"), None],
        "normalisation": [Options("std", "box")],
    }

    def __init__(
        self,
        order: int = 5,
        cutoff_hz: float = 0.2,
        zero_phase: bool = True,
        exclude: tuple[str, ...] | list[str] = (),
        *,
        cutoff_meaning: CutoffMeaning = "single_pass",
        control_hz: float | None = None,
        normalisation: str = "std",
    ) -> None:
        self.order = order
        self.cutoff_hz = cutoff_hz
        self.zero_phase = zero_phase
        self.exclude = exclude
        self.cutoff_meaning = cutoff_meaning
        self.control_hz = control_hz
        self.normalisation = normalisation

    # --------------------------------------------------------------- helpers
    def _fs(self, demos: Demonstrations) -> float:
        return control_rate(
            demos,
            self.control_hz,
            "the filter needs; pass --control-hz HZ on the command line, or "
            "JitterCorrection(control_hz=...) in Python (the paper's rate is 1/0.35 Hz)",
        )

    def _columns(self, demos: Demonstrations) -> np.ndarray:
        return filtered_columns(demos, self.exclude)

    def _sos(self, fs: float) -> np.ndarray:
        if not self.zero_phase and self.cutoff_meaning != "single_pass":
            raise ConfigError(
                "cutoff_meaning='zero_phase' applies to zero-phase filtering only; "
                "use zero_phase=True or cutoff_meaning='single_pass'"
            )
        return butterworth_sos(self.order, self.cutoff_hz, fs, cutoff_meaning=self.cutoff_meaning)

    def _run(self, demos: Demonstrations) -> tuple[np.ndarray, IssueReport]:
        fs = self._fs(demos)
        sos = self._sos(fs)
        columns = self._columns(demos)
        filtered = filter_episodes(
            demos.actions, demos.episode_ends, sos, zero_phase=self.zero_phase, columns=columns
        )
        # only filtered columns are clipped: excluded ones stay as they are
        filtered, clipped = demos.clip_to_bounds(filtered, columns)
        new_actions = filtered.astype(np.float32)
        scale = action_scale(
            demos.actions,
            method=self.normalisation,
            low=demos.action_low,
            high=demos.action_high,
        )
        change = normalised_squared_error(new_actions, demos.actions, scale)
        design = design_cutoff(self.order, self.cutoff_hz, fs, self.cutoff_meaning)
        if self.zero_phase:
            response_3db = zero_phase_cutoff(self.order, design, fs)
        else:
            response_3db = design
        padmax = default_padlen(sos)
        lengths = demos.episode_lengths
        info = {
            "order": int(self.order),
            "cutoff_hz": float(self.cutoff_hz),
            "cutoff_meaning": self.cutoff_meaning,
            "design_cutoff_hz": design,
            "response_3db_hz": response_3db,
            "zero_phase": bool(self.zero_phase),
            "control_hz": fs,
            "edge": (
                f"odd reflection, padlen = min({padmax}, T - 1), steady-state start"
                if self.zero_phase
                else "causal, steady-state start at the first control"
            ),
            "filtered_dimensions": [demos.action_names[j] for j in columns],
            "excluded_dimensions": [
                n for j, n in enumerate(demos.action_names) if j not in set(columns.tolist())
            ],
            "normalisation": self.normalisation,
            "scale": scale.tolist(),
            "score": "mean over action dimensions of the squared control change / scale^2",
        }
        is_issue = change > CHANGE_TOLERANCE
        summary = {
            "frames": demos.n_frames,
            "frames_changed": int(is_issue.sum()),
            "frames_clipped": int(clipped.sum()),
            "mean_change": float(change.mean()) if change.size else 0.0,
            "median_change": float(np.median(change)) if change.size else 0.0,
            "share_change_above_0.5": float((change > 0.5).mean()) if change.size else 0.0,
            "episodes_shorter_than_padding": int(((lengths > 1) & (lengths <= padmax)).sum()),
            "single_frame_episodes": int((lengths == 1).sum()),
        }
        report = IssueReport(
            method=self.name,
            level="frame",
            scores=change,
            is_issue=is_issue,
            info=info,
            arrays={
                "control_change": change,
                "delta": (new_actions.astype(np.float64) - demos.actions).astype(np.float32),
            },
            summary=summary,
        )
        return new_actions, report

    # --------------------------------------------------------------- public face
    def score(self, demos: Demonstrations) -> IssueReport:
        """The per-frame normalised control change the filter would make (nothing changed)."""
        return self._run(demos)[1]

    def clean(self, demos: Demonstrations) -> CleaningResult:
        """Return ``demos`` with filtered controls (originals kept) and the report."""
        new_actions, report = self._run(demos)
        step = {"step": "jitter_correction", **{k: report.info[k] for k in _STEP_KEYS}}
        return CleaningResult(demos.with_actions(new_actions, step=step), [report])


_STEP_KEYS = (
    "order",
    "cutoff_hz",
    "cutoff_meaning",
    "zero_phase",
    "control_hz",
    "excluded_dimensions",
)
