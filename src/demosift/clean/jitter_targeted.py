"""Targeted jitter repair: find the frames whose controls carry energy above the task's own band,
filter only those, keep deliberate switches sharp, and refuse a repair that does harm.

The paper's jitter correction (:mod:`demosift.clean.jitter`) low-passes every trajectory at a
fixed 0.2 Hz. On our data that removes the task's own sharp switches too and costs success (see
``docs/results/chuck2017-*``). This method changes only what is measured to be jitter.

Steps
-----
1. **Task band** (:func:`task_band`): the spectrum of the dataset's *typical* episode -- the
   per-frequency median over episodes of each episode's periodogram (mean removed, Hann window,
   summed over the action dimensions after scaling each by :func:`action_scale`). The median
   over episodes is what most demonstrations share; jitter, present in a minority of frames and
   at varying frequencies, moves it little. The band edge ``f_task`` is the frequency below
   which ``band_quantile`` (default 0.9) of that spectrum's energy lies.
2. **Score** (``detector``, default ``"response"``). ``"band"`` (:func:`high_band_energy`, the
   first detector, used by the rollouts of ``docs/results/chuck2017-state-jitter-targeted``):
   each frame's normalised energy above the band, the
   squared residual of a zero-phase Butterworth low-pass at ``f_task`` (order ``order``),
   ``mean_j ((u - lowpass(u))_j / s_j) ** 2``, averaged over the frame and the next one (an
   excursion is the frame that leaves and the one that comes back). Higher = more jitter.
   ``detector="lead"`` (:func:`lead_deviation`) scores instead each frame's deviation from the
   control the operator gave ``reaction_delay`` seconds later: a person sees the scene late, so
   their later control is the better estimate of what they meant now, and a frame held too long
   (a late switch) or overshot shows as a large deviation. On the simulators' labels it finds
   jitter far better than the band score (``benchmarks/bench_jitter_detection.py``).
   ``detector="response"`` (:func:`response_deviation`, the default) is the lead score without
   a constant:
   each frame against the controls of the next *response time*, read from the data
   (:func:`response_time`, the integrated autocorrelation time of the control's increments: a
   person reaches a new intent through a run of same-direction increments as long as their
   lag), so a 25 Hz arm and a 2.9 Hz stick each get their own; and a deviation larger than a
   full deflection (a reversal: the end of a wrong move, a change of plan rather than
   steering error) is ranked down. A pure dead time leaves no trace in the controls alone: an
   operator whose delay is long beside their lag is looked at over too short a window. It
   ranks the simulators' jitter labels best of the three on both simulators (report seeds:
   AUROC 0.857 on part extraction, 0.849 on FetchPush, against the band score's 0.731 / 0.641;
   ``benchmarks/README.md``), which made it the default. Its repair has not been rolled out.
3. **Threshold from the scores** (:func:`null_threshold`): a frame is jittery when its score lies
   above the ``1 - p`` quantile (default ``p = 0.01``) of a Gamma distribution fitted to the
   lower half of the scores (their median and lower quartile), the null of a frame with no
   jitter (a sum of squared residuals is Gamma-like). Fixed before any labels were looked at;
   it means the same on any task. When most frames are jittery (FetchPush's operators: over
   half) the lower half is no null and this rule flags almost nothing; ``flag_rule="mixture"``
   (the ``"response"`` detector's default) first asks whether there is a jitter component at
   all (:func:`remnant_test`: do the controls carry a frame-to-frame remnant, or are they
   smooth between deliberate switches, as a scripted source's or filtered data are?) and, if
   there is, splits the deviations into two Gaussian components (:func:`mixture_threshold`)
   and flags the upper one, whatever its share. Without a remnant it flags nothing: the
   mixture alone (``flag_rule="split"``) always splits, and flagged 16-28% of jitter-free
   operators' frames (the frames before the task's own switches; dev data of both simulators)
   and 44-50% of data already low-passed by the paper's filter.
4. **Segments**: runs of jittery frames inside one episode (gaps of one frame bridged), each
   widened by one frame on each side (not for ``"response"``, whose score belongs to its own
   frame, where the band score averages a frame and the next); contract 3's structured array
   (``episode``, ``start``, ``stop``, ``score``), sorted by score descending, plus a per-frame
   ``segment`` index.
5. **Repair** (:func:`repair_segments`): inside each segment the controls are replaced by a
   zero-phase low-pass at ``repair_cutoff_hz`` (default: the band edge ``f_task``, so the task
   band passes and what lies above it is removed). **Deliberate switches** are found first
   (:func:`deliberate_switches`: the mean control over the next ``k`` frames differs from the
   mean over the previous ``k`` by more than ``switch_step`` scale units, ``k`` = half a
   period of the band edge, the shortest hold the task band can express); the filter never
   runs across one: each episode is cut at its switches and each piece filtered on its own
   (odd reflection at the cut), so a sharp change of direction stays sharp.
   Frames outside segments are untouched (bit for bit).
6. **Do no harm** (:func:`heldout_check`): before anything is returned changed, a held-out
   check compares two policies per fold of episodes -- one fitted on the original controls of
   the other folds, one on the repaired ones -- by their error on the held-out folds' frames
   that the repair did *not* touch (the same targets for both). A repair whose held-out error is
   higher than without it beyond its noise (a one-sided paired t-test over episodes at level
   ``check_alpha``, default 0.05) is refused: :meth:`TargetedJitterCorrection.clean` returns
   the data unchanged and says so (``report.info["check"]``), unless ``force=True``. The
   check's policy is a k-nearest-neighbour regressor on the standardised observations (a fast
   stand-in for the behaviour-cloning policy; pass any scikit-learn regressor as
   ``check_model``).

Glossary: ``f_task`` -> ``report.info["task_band_hz"]``; ``s`` -> :func:`action_scale`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.ndimage
import scipy.optimize
import scipy.stats

from demosift.clean.action_error import action_scale
from demosift.clean.base import SEGMENT_DTYPE, CleaningMethod, CleaningResult, Interval, IssueReport
from demosift.clean.jitter import (
    butterworth_sos,
    control_rate,
    filter_episodes,
    filtered_columns,
)
from demosift.data.demonstrations import Demonstrations, assign_folds
from demosift.errors import ConfigError, DatasetError, did_you_mean
from demosift.stats.null import fit_gamma_null, null_quantile

"""Contract 3 (COORDINATION.md): one row per segment, flat rows, ``stop`` exclusive."""

__all__ = [
    "TargetedJitterCorrection",
    "deliberate_switches",
    "heldout_check",
    "high_band_energy",
    "jitter_segments",
    "later_controls",
    "lead_deviation",
    "mixture_threshold",
    "null_threshold",
    "remnant_test",
    "repair_segments",
    "response_deviation",
    "response_time",
    "task_band",
]


DETECTORS = ("band", "lead", "response")
"""The per-frame jitter scores :class:`TargetedJitterCorrection` offers."""
FLAG_RULES = ("null", "mixture", "split")
"""How a score becomes a flag: :func:`null_threshold`; :func:`mixture_threshold` once
:func:`remnant_test` finds a jitter component (``"mixture"``); the mixture alone, which always
splits (``"split"``, the rule before the test was added)."""
STEADY_ROUGHNESS_CUT = 2**-0.5
""":func:`remnant_test`: the steady frames carry a remnant at and above this roughness."""
UPPER_ROUGHNESS_CUT = 2**0.5
""":func:`remnant_test`: the upper frames oscillate at and above this roughness."""
DEFAULT_FLAG_RULE = {"band": "null", "lead": "null", "response": "mixture"}
"""Each detector's flag rule when ``flag_rule`` is None."""


def _starts(ends: np.ndarray) -> np.ndarray:
    return np.concatenate([[0], ends[:-1]]).astype(np.int64)


# ------------------------------------------------------------------------------ detection
def task_band(
    actions: Any,
    episode_ends: Any,
    fs: float,
    *,
    scale: Any = None,
    band_quantile: float = 0.9,
    nfft: int = 256,
) -> tuple[float, np.ndarray, np.ndarray]:
    """The band edge of the typical episode's control spectrum.

    Parameters
    ----------
    actions, episode_ends
        N x d controls and the episodes' exclusive end rows.
    fs
        Control rate in Hz.
    scale
        Per-dimension scale (default: each dimension's standard deviation).
    band_quantile
        Share of the typical spectrum's energy that lies below the band edge.
    nfft
        FFT length (episodes are zero-padded to it; a longer episode raises it to the next
        power of two).

    Returns
    -------
    f_task
        The band edge in Hz (at least one frequency bin above 0).
    freqs, spectrum
        The typical (median) spectrum the edge was read from.
    """
    x = np.asarray(actions, dtype=np.float64)
    ends = np.asarray(episode_ends, dtype=np.int64)
    starts = _starts(ends)
    s = x.std(axis=0) if scale is None else np.asarray(scale, dtype=np.float64)
    s = np.where(s > 0, s, 1.0)
    if not 0 < band_quantile < 1:
        raise ConfigError(f"band_quantile must lie in (0, 1), got {band_quantile}")
    if x.ndim != 2 or len(ends) == 0:
        raise DatasetError(f"need N x d controls in at least one episode, got shape {x.shape}")
    lengths = ends - starts
    use = np.flatnonzero(lengths >= 4)
    if use.size == 0:
        raise DatasetError("no episode has 4 frames or more: no spectrum to read a band from")
    longest = int(lengths[use].max())
    n = max(int(nfft), 1 << max(longest - 1, 1).bit_length())
    # every episode at once: scaled, mean removed, its own Hann window, zero-padded to n
    # (scipy.signal.periodogram's density per episode, computed in one FFT call)
    t = np.arange(longest)[None, :]
    length = lengths[use][:, None]
    valid = t < length
    rows = np.where(valid, starts[use][:, None] + t, 0)
    seg = x[rows] / s * valid[..., None]  # (E, longest, d)
    seg = seg - seg.sum(axis=1, keepdims=True) / length[..., None]
    window = np.where(valid, 0.5 - 0.5 * np.cos(2 * np.pi * t / length), 0.0)  # periodic Hann
    spec = np.abs(np.fft.rfft(seg * valid[..., None] * window[..., None], n=n, axis=1)) ** 2
    spec = spec.sum(axis=2) / (fs * (window**2).sum(axis=1, keepdims=True))
    spec[:, 1 : (n + 1) // 2] *= 2  # one-sided: every bin but DC (and Nyquist for even n)
    freqs = np.fft.rfftfreq(n, 1 / fs)
    spectra = spec
    spectrum = np.median(np.asarray(spectra), axis=0)
    total = spectrum.sum()
    if total <= 0:  # constant controls: no band to speak of; take the lowest bin
        return float(freqs[1]), freqs, spectrum
    cum = np.cumsum(spectrum) / total
    k = int(np.searchsorted(cum, band_quantile))
    k = min(max(k, 1), len(freqs) - 2)  # strictly inside (0, Nyquist)
    return float(freqs[k]), freqs, spectrum


def high_band_energy(
    actions: Any, episode_ends: Any, fs: float, f_task: float, scale: Any, *, order: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame normalised energy above ``f_task``, averaged over the frame and the next.

    Returns ``(score, residual)``: the N scores and the N x d high-band residual
    ``u - lowpass(u)``.
    """
    x = np.asarray(actions, dtype=np.float64)
    ends = np.asarray(episode_ends, dtype=np.int64)
    sos = butterworth_sos(order, f_task, fs)
    residual = x - filter_episodes(x, ends, sos)
    s = np.asarray(scale, dtype=np.float64)
    energy = ((residual / np.where(s > 0, s, 1.0)) ** 2).mean(axis=1)
    following = np.empty_like(energy)
    following[:-1] = energy[1:]
    last = ends - 1
    following[last] = energy[last]  # an episode's last frame has no next frame: its own
    return 0.5 * (energy + following), residual


def lead_deviation(
    actions: Any, episode_ends: Any, fs: float, delay_s: float, scale: Any
) -> np.ndarray:
    """Per-frame normalised deviation from the control given ``delay_s`` seconds later.

    ``u_hat(t) = u(t + delay_s * fs)``, linearly interpolated between frames and held at the
    episode's last frame; the score is ``mean_j ((u(t) - u_hat(t))_j / s_j) ** 2`` (the band
    score's units, so the same Gamma null threshold applies). An operator with a reaction delay
    of about ``delay_s`` gives at ``t + delay_s`` the control meant at ``t``: a large score marks
    a frame whose control the operator was about to change (held too long, overshot, or noise).

    Parameters
    ----------
    actions, episode_ends
        N x d controls and the episodes' exclusive end rows.
    fs
        Control rate in Hz.
    delay_s
        The operator's effective reaction delay in seconds.
    scale
        Per-dimension scale ``s``.
    """
    x = np.asarray(actions, dtype=np.float64)
    if not delay_s > 0:
        raise ConfigError(f"reaction_delay must be positive, got {delay_s}")
    later = later_controls(x, episode_ends, float(delay_s) * float(fs))
    s = np.asarray(scale, dtype=np.float64)
    return (((x - later) / np.where(s > 0, s, 1.0)) ** 2).mean(axis=1)


def later_controls(actions: Any, episode_ends: Any, lead_frames: float) -> np.ndarray:
    """Each frame's control ``lead_frames`` frames later in its episode.

    Linearly interpolated between frames (``lead_frames`` may be fractional) and held at the
    episode's last frame; N x d float64.
    """
    x = np.asarray(actions, dtype=np.float64)
    ends = np.asarray(episode_ends, dtype=np.int64)
    starts = _starts(ends)
    whole, frac = int(np.floor(lead_frames)), float(lead_frames - np.floor(lead_frames))
    rows = np.arange(len(x))
    last = np.repeat(ends - 1, ends - starts)
    at = np.minimum(rows + whole, last)
    after = np.minimum(rows + whole + 1, last)
    return (1.0 - frac) * x[at] + frac * x[after]


def response_time(actions: Any, episode_ends: Any, scale: Any, *, max_lag: int = 64) -> float:
    """The operator's response time in frames, read from the data: the integrated
    autocorrelation time of the control's frame-to-frame increments.

    A person follows a change of intent late and through a lag, so one change of intent becomes
    a run of increments in the same direction; the run's length is the time the control needs
    to reach what was meant. Its estimate is ``tau = 1 + 2 sum_k rho_k`` over the initial
    positive sequence of the increments' autocorrelation ``rho_k`` (summed up to the first lag
    with ``rho_k <= 0``, at most ``max_lag``; Geyer's initial positive sequence estimator of
    an integrated autocorrelation time). White increments (a control that jumps to each new
    intent within one frame) give ``tau = 1``.

    Parameters
    ----------
    actions, episode_ends
        N x d controls and the episodes' exclusive end rows.
    scale
        Per-dimension scale (the increments are divided by it before the dot products).
    max_lag
        Longest lag summed, in frames.

    Returns
    -------
    float
        ``tau`` in frames (>= 1).
    """
    x = np.asarray(actions, dtype=np.float64)
    ends = np.asarray(episode_ends, dtype=np.int64)
    s = np.asarray(scale, dtype=np.float64)
    episode = np.repeat(np.arange(len(ends)), ends - _starts(ends))
    du = np.diff(x / np.where(s > 0, s, 1.0), axis=0)
    du_episode = episode[1:]
    inside = du_episode == episode[:-1]  # increments that do not cross an episode boundary
    du, du_episode = du[inside], du_episode[inside]
    if len(du) < 2:
        return 1.0
    du = du - du.mean(axis=0)
    total = float((du * du).sum())
    if not total > 0:
        return 1.0
    tau = 1.0
    for k in range(1, min(int(max_lag), len(du) - 1) + 1):
        same = du_episode[:-k] == du_episode[k:]
        rho = float((du[:-k][same] * du[k:][same]).sum()) / total
        if rho <= 0:
            break
        tau += 2.0 * rho
    return tau


REVERSAL_QUANTILE = 0.95
"""Quantile of the controls' own size that stands for a full deflection
(:func:`response_deviation`)."""


def response_deviation(
    actions: Any, episode_ends: Any, response_frames: float, scale: Any
) -> tuple[np.ndarray, float]:
    """Per-frame deviation from the controls of the next response time, reversals ranked down.

    The operator reaches what they meant at ``t`` somewhere within one response time ``T``
    (``response_frames``, :func:`response_time`): a pure dead time leaves no trace in the
    controls, so where inside is not known, and the deviation averages over the window,
    ``r^2 = mean_L mean_j ((u(t) - u(t + L))_j / s_j) ** 2`` over ``ceil(T) + 1`` leads
    ``L`` evenly spaced from 1 frame to ``T`` (:func:`later_controls`: interpolated, held at
    the episode's end). A deviation larger than a full deflection ``c`` (the
    :data:`REVERSAL_QUANTILE` quantile of the controls' own size ``sqrt(mean_j (u_j / s_j) **
    2)``) turns the control round rather than correcting it: a change of plan (the end of a
    wrong move, a backtrack), not steering error, so it scores as ``2c - r`` (0 for an exact
    full reversal). The score is the square of that (the lead score's units).

    Returns ``(score, c)``.
    """
    x = np.asarray(actions, dtype=np.float64)
    s = np.asarray(scale, dtype=np.float64)
    s = np.where(s > 0, s, 1.0)
    span = max(float(response_frames), 1.0)
    leads = np.linspace(1.0, span, int(np.ceil(span)) + 1)
    squared = np.zeros(len(x))
    for lead in leads:
        squared += (((x - later_controls(x, episode_ends, lead)) / s) ** 2).mean(axis=1)
    r = np.sqrt(squared / len(leads))
    size = np.sqrt(((x / s) ** 2).mean(axis=1))
    c = float(np.quantile(size, REVERSAL_QUANTILE)) if len(size) else 0.0
    if not c > 0:
        return r**2, c
    return np.where(r <= c, r, np.maximum(2.0 * c - r, 0.0)) ** 2, c


def null_threshold(scores: Any, p: float = 0.01) -> dict[str, float]:
    """The ``1 - p`` quantile of the Gamma null fitted to the lower half of the scores.

    The fit is :func:`demosift.stats.null.fit_gamma_null` (shared with the low-confidence
    threshold): the upper half, where the issues lie, does not move it. A degenerate null (median
    0) falls back to the empirical ``1 - p`` quantile.
    """
    v = np.asarray(scores, dtype=np.float64)
    v = v[np.isfinite(v)]
    if not 0 < p < 1:
        raise ConfigError(f"p must lie in (0, 1), got {p}")
    if v.size < 8:
        raise DatasetError(f"{v.size} scores are too few to fit a null distribution")
    null = fit_gamma_null(v)
    if null["scale"] <= 0:
        return {"threshold": float(np.quantile(v, 1 - p)), "shape": float("nan"), "scale": 0.0}
    value = null_quantile(null, p)
    return {"threshold": value, "shape": null["shape"], "scale": null["scale"], "p": float(p)}


def remnant_test(
    actions: Any,
    episode_ends: Any,
    scale: Any,
    upper: Any,
    *,
    steady_cut: float = STEADY_ROUGHNESS_CUT,
    upper_cut: float = UPPER_ROUGHNESS_CUT,
) -> dict[str, Any]:
    """Whether the controls carry a jitter component at all, or only the task's own switches.

    Each frame's *roughness* compares its second difference with its steps,
    ``|u(t+1) - 2 u(t) + u(t-1)|`` against ``(|u(t+1) - u(t)| + |u(t) - u(t-1)|) / 2``
    (Euclidean norms of the scaled controls, frames with both neighbours in their episode);
    a group's roughness ``r`` is the ratio of their medians. For Gaussian increments of lag-one
    correlation ``rho``, ``r ~ sqrt(2 (1 - rho))``: a smooth trend (each increment nearly the one
    before) gives ``r -> 0``, independent increments ``r = sqrt(2)``, white noise on the control
    ``sqrt(3)`` (1.70 measured on 20,000 frames), a back-and-forth alternation 2. Jitter is there
    when

    - the *steady* frames (those the mixture split leaves below its threshold) carry a remnant,
      ``r >= steady_cut`` (default ``1/sqrt(2)``, ``rho <= 3/4``): a person's observation and
      motor noise is on every frame, while a scripted source, the expert or data already
      low-passed change smoothly between their switches; or
    - the *upper* frames (``upper``: those the split would flag) oscillate, ``r >= upper_cut``
      (default ``sqrt(2)``, ``rho <= 0``): bursts of shake in otherwise smooth data. A deliberate
      change of direction moves one way, its increments positively correlated.

    Otherwise the response score's upper tail is the frames before the task's own switches, and
    :func:`mixture_threshold` would split them all the same. Medians, so a few large increments
    (the switches) do not move either statistic.

    **Held controls.** Teleoperation logged faster than the device updates repeats each control
    for a few frames (a zero-order hold). The roughness is measured on the sequence of
    *updates*: a frame whose control equals the frame's before it (exactly, in its episode) is
    not an update and is left out, and an update is "upper" when any frame of its hold is.
    Measured on the frames themselves, a hold makes the ratio an artefact of its length (a
    smooth trend held for 2 or 3 frames gave 2.0, "jitter"; held noise for 4 frames or more
    gave 0 / 0, "smooth"). Controls that never change give no evidence: ``evidence`` is
    ``"none"``, both roughnesses NaN and ``remnant`` False (nothing to repair).

    Measured on the simulators' dev data (``benchmarks/bench_jitter_detection.py``): steady
    frames of their jitter-free operators (the expert's own controls) 0.18-0.23, of the same
    and the operators' data after the paper's 0.2 Hz / 2 Hz filter 0.24-0.43, of every simulated
    human operator 0.97-1.57; upper frames of the jitter-free operators 0.43-0.86, of a planted
    burst (``tests/clean/test_jitter_targeted.py``) 1.97. The cuts are the anchors above, chosen
    in those gaps on dev data before the detection numbers were taken. An operator whose jitter
    is lag alone, with no remnant and no oscillation, is not seen (none is simulated).

    Parameters
    ----------
    actions, episode_ends
        N x d controls and the episodes' exclusive end rows.
    scale
        Per-dimension scale (the controls are divided by it).
    upper
        N booleans: the frames the mixture split would flag.
    steady_cut, upper_cut
        Roughness at and above which the steady frames carry a remnant / the upper frames
        oscillate.

    Returns
    -------
    dict
        ``steady_roughness``, ``upper_roughness`` (0 when no update is upper), their cuts,
        ``remnant`` (bool: jitter is there), ``held_frames`` (frames repeating the control
        before them, left out), ``evidence`` (``"updates"``, or ``"none"`` when no update has
        an update on both sides) and ``test``.
    """
    x = np.asarray(actions, dtype=np.float64)
    s = np.asarray(scale, dtype=np.float64)
    x = x / np.where(s > 0, s, 1.0)
    ends = np.asarray(episode_ends, dtype=np.int64)
    episode = np.repeat(np.arange(len(ends)), ends - _starts(ends))
    if not _inside(episode).any():
        raise DatasetError("no episode has 3 frames or more: no roughness to measure")
    # the updates: a frame repeating the control before it (a zero-order hold) is none
    held = np.zeros(len(x), dtype=bool)
    held[1:] = (episode[1:] == episode[:-1]) & np.all(x[1:] == x[:-1], axis=1)
    first = np.flatnonzero(~held)  # each update's first frame; its hold runs to the next
    x, episode = x[first], episode[first]
    flag = np.logical_or.reduceat(np.asarray(upper, dtype=bool), first)
    inside = _inside(episode)
    result: dict[str, Any] = {
        "steady_cut": float(steady_cut),
        "upper_cut": float(upper_cut),
        "held_frames": int(held.sum()),
        "test": "median |second difference| / median |step| of the steady and the upper "
        "updates (held frames left out)",
    }
    if not inside.any():  # the controls (nearly) never change: nothing to measure
        nan = float("nan")
        return {**result, "steady_roughness": nan, "upper_roughness": nan, "remnant": False,
                "evidence": "none"}  # fmt: skip
    n = len(x)
    step = np.linalg.norm(np.diff(x, axis=0), axis=1)
    steps = np.zeros(n)
    second = np.zeros(n)
    steps[1:-1] = 0.5 * (step[1:] + step[:-1])
    second[1:-1] = np.linalg.norm(x[2:] - 2.0 * x[1:-1] + x[:-2], axis=1)

    def roughness(rows: np.ndarray) -> float:
        if not rows.any():
            return 0.0
        # successive updates differ, so their typical step is positive
        return float(np.median(second[rows])) / float(np.median(steps[rows]))

    steady, high = roughness(inside & ~flag), roughness(inside & flag)
    return {
        **result,
        "steady_roughness": steady,
        "upper_roughness": high,
        "remnant": bool(steady >= steady_cut or high >= upper_cut),
        "evidence": "updates",
    }


def _inside(episode: np.ndarray) -> np.ndarray:
    """Rows whose neighbours on both sides belong to their episode."""
    inside = np.zeros(len(episode), dtype=bool)
    inside[1:-1] = (episode[2:] == episode[1:-1]) & (episode[:-2] == episode[1:-1])
    return inside


def mixture_threshold(scores: Any, seed: int = 0) -> dict[str, float]:
    """The split of a two-component Gaussian mixture fitted to the square roots of the scores.

    For data where jitter is common -- more than half the frames, as on FetchPush -- the lower
    half of the scores is no null (:func:`null_threshold` then lies above nearly every frame).
    The deviations ``sqrt(score)`` of steady and of jittery frames form two groups whatever
    their shares; the threshold is the smallest score above the lower component's mean whose
    posterior belongs to the upper component (``scikit-learn``'s ``GaussianMixture``, seeded).
    It always splits: on data without jitter it still flags the upper group (compare the
    ``null`` rule, which flags about ``p`` there).

    Returns ``threshold``, the components' ``means`` / ``sds`` (in deviation units), ``weight``
    (the upper component's share) and ``rule``.
    """
    from sklearn.mixture import GaussianMixture

    v = np.asarray(scores, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size < 8:
        raise DatasetError(f"{v.size} scores are too few to fit a mixture")
    dev = np.sqrt(np.maximum(v, 0.0))
    if not np.ptp(dev) > 0:  # every frame alike: nothing to split
        return {"threshold": float("inf"), "rule": "mixture"}
    gm = GaussianMixture(2, random_state=int(seed)).fit(dev[:, None])
    means = gm.means_[:, 0]
    low, high = int(np.argmin(means)), int(np.argmax(means))
    upper = (gm.predict_proba(dev[:, None])[:, high] > 0.5) & (dev > means[low])
    if upper.any():
        below = dev[dev < dev[upper].min()]  # score > threshold flags exactly the upper group
        threshold = float(below.max() ** 2) if below.size else 0.0
    else:
        threshold = float("inf")
    sds = np.sqrt(gm.covariances_.reshape(-1))
    return {
        "threshold": threshold,
        "means": [float(means[low]), float(means[high])],
        "sds": [float(sds[low]), float(sds[high])],
        "weight": float(gm.weights_[high]),
        "rule": "mixture",
    }


def jitter_segments(
    flagged: Any, scores: Any, episode_ends: Any, *, bridge: int = 1, widen: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Runs of flagged frames inside episodes as contract-3 segments.

    Gaps of at most ``bridge`` frames between flagged frames are bridged, then every run is
    widened by ``widen`` frames on both sides, never past its episode (runs that then touch
    merge). Returns ``(segments, segment_of_frame)``.
    """
    flag = np.asarray(flagged, dtype=bool)
    score = np.asarray(scores, dtype=np.float64)
    ends = np.asarray(episode_ends, dtype=np.int64)
    starts = _starts(ends)
    n = len(flag)
    episode = np.repeat(np.arange(len(ends)), ends - starts)

    def shifted(a: np.ndarray, k: int) -> np.ndarray:
        """``a`` moved by ``k`` rows inside each episode (False where that leaves it)."""
        out = np.zeros(n, dtype=bool)
        if k > 0:
            out[k:] = a[:-k] & (episode[k:] == episode[:-k])
        elif k < 0:
            out[:k] = a[-k:] & (episode[:k] == episode[-k:])
        else:
            out[:] = a
        return out

    filled = flag.copy()
    for gap in range(1, int(bridge) + 1):  # a gap of ``gap`` frames between two flags
        for lead in range(gap):
            filled |= shifted(flag, lead + 1) & shifted(flag, -(gap - lead))
    grown = filled.copy()
    for k in range(1, int(widen) + 1):
        grown |= shifted(filled, k) | shifted(filled, -k)
    first = grown & ~shifted(grown, 1)  # a run starts where the row before is not in it
    last = grown & ~shifted(grown, -1)
    run_start, run_stop = np.flatnonzero(first), np.flatnonzero(last) + 1
    segs = np.zeros(len(run_start), dtype=SEGMENT_DTYPE)
    segs["episode"] = episode[run_start]
    segs["start"], segs["stop"] = run_start, run_stop
    if len(segs):
        # each sum runs to the next run's start; rows outside runs weigh 0
        sums = np.add.reduceat(np.where(grown, score, 0.0), run_start)
        segs["score"] = sums / (run_stop - run_start)
    segs = segs[np.argsort(-segs["score"], kind="stable")]
    of_frame = np.full(n, -1, dtype=np.int64)
    if len(segs):
        lengths = segs["stop"] - segs["start"]
        rows = np.repeat(segs["start"], lengths) + (
            np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)
        )
        of_frame[rows] = np.repeat(np.arange(len(segs)), lengths)
    return segs, of_frame


# ------------------------------------------------------------------------------ repair
def deliberate_switches(actions: Any, episode_ends: Any, scale: Any, window: int, step: float):
    """Rows ``t`` where a deliberate switch happens between ``t - 1`` and ``t``.

    A switch: the mean control over ``[t, t + window)`` differs from the mean over
    ``[t - window, t)`` by more than ``step`` (Euclidean, in scale units), and that difference
    is the largest within ``window`` rows on either side (one row per switch).
    """
    scale = np.asarray(scale, dtype=np.float64)
    x = np.asarray(actions, dtype=np.float64) / np.where(scale > 0, scale, 1.0)
    ends = np.asarray(episode_ends, dtype=np.int64)
    starts = _starts(ends)
    w = int(window)
    n = len(x)
    out = np.zeros(n, dtype=bool)
    if n == 0 or w < 1:
        return out
    c = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    episode = np.repeat(np.arange(len(ends)), ends - starts)
    t = np.arange(n)
    ok = (t - starts[episode] >= w) & (ends[episode] - t >= w)  # both windows in the episode
    jump = np.full(n, -np.inf)
    tt = t[ok]
    after = (c[tt + w] - c[tt]) / w
    before = (c[tt] - c[tt - w]) / w
    jump[ok] = np.linalg.norm(after - before, axis=1)
    # the largest within +-w: the window never leaves the episode, since valid rows are w away
    local = scipy.ndimage.maximum_filter1d(jump, 2 * w + 1, mode="constant", cval=-np.inf)
    out[ok] = (jump[ok] > step) & (jump[ok] >= local[ok])
    return out


def repair_segments(
    actions: Any,
    episode_ends: Any,
    segments: np.ndarray,
    sos: np.ndarray,
    switches: Any,
) -> np.ndarray:
    """Low-pass the segments' frames, never across a switch; other frames copied unchanged.

    Each episode containing a segment is cut at its switches; each piece is filtered on its own
    (zero-phase, odd reflection at its ends: :func:`filter_episodes`), and only the segments'
    rows take the filtered values.
    """
    x = np.asarray(actions, dtype=np.float64)
    out = x.copy()
    if len(segments) == 0:
        return out
    ends = np.asarray(episode_ends, dtype=np.int64)
    cuts = np.zeros(len(x) + 1, dtype=bool)
    cuts[ends] = True
    cuts[np.flatnonzero(np.asarray(switches, dtype=bool))] = True
    cuts[0] = False
    piece_ends = np.flatnonzero(cuts)
    filtered = filter_episodes(x, piece_ends, sos)
    rows = np.concatenate([np.arange(s["start"], s["stop"]) for s in segments])
    out[rows] = filtered[rows]
    return out


# ------------------------------------------------------------------------------ do no harm
def _check_features(demos: Demonstrations, obs_key: str | None) -> np.ndarray:
    keys = [obs_key] if obs_key else [k for k in demos.observations]
    vector = [k for k in keys if demos.observations[k].ndim <= 2]
    if not keys:  # no observations at all: a policy of the time step within the episode
        x = demos.frame_in_episode.astype(np.float64)[:, None]
    elif vector:
        key = vector[0]
        x = np.asarray(demos.frames(key), dtype=np.float64).reshape(demos.n_frames, -1)
    else:
        from demosift.clean.coherence import downsample_images

        key = keys[0]
        x = downsample_images(demos.observations[key], 8).astype(np.float64)
    sd = x.std(axis=0)
    return (x - x.mean(axis=0)) / np.where(sd > 0, sd, 1.0)


def heldout_check(
    demos: Demonstrations,
    repaired: np.ndarray,
    touched: np.ndarray,
    scale: np.ndarray,
    *,
    n_folds: int = 5,
    seed: int = 0,
    model: Any = None,
    obs_key: str | None = None,
    alpha: float = 0.05,
) -> dict[str, Any]:
    """Held-out error on untouched frames of policies fitted with and without the repair.

    Per fold of episodes, two clones of ``model`` (default: 10-nearest-neighbour regression on
    the standardised observations, or the time step when there are none) are fitted on the
    other folds' frames, one with the original
    controls and one with ``repaired``; both predict the fold's frames outside ``touched``,
    scored against their (unchanged) controls by ``mean_j ((pred - u)_j / s_j) ** 2``. The
    per-episode mean differences (with - without) give the verdict: ``harmful`` when a
    one-sided paired t-test over the episodes rejects "the repair is no worse" at level
    ``alpha`` (the mean difference lies above zero beyond its noise; episodes are the independent
    units, the frames inside one are not). A repair whose difference is within its noise is
    ``neutral`` and passes; a significantly lower error is ``helps``.

    ``alpha`` (default 0.05, the conventional level) was fixed before any rollout was run with
    this rule: a neutral repair is then refused about ``alpha`` of the time, where the earlier
    rule (refuse at any positive mean) refused it about half the time.
    """
    from sklearn.base import clone
    from sklearn.neighbors import KNeighborsRegressor

    if demos.n_episodes < 2:
        return {"verdict": "skipped", "why": "fewer than 2 episodes: nothing to hold out"}
    est = KNeighborsRegressor(n_neighbors=10) if model is None else model
    x = _check_features(demos, obs_key)
    original = np.asarray(demos.actions, dtype=np.float64)
    repaired = np.asarray(repaired, dtype=np.float64)
    k = min(int(n_folds), demos.n_episodes)
    folds = assign_folds(demos.n_episodes, k, np.random.default_rng(seed))
    fold_of_frame = np.repeat(folds, demos.episode_lengths)
    episode = np.repeat(np.arange(demos.n_episodes), demos.episode_lengths)
    s = np.where(scale > 0, scale, 1.0)
    err_without = np.full(demos.n_frames, np.nan)
    err_with = np.full(demos.n_frames, np.nan)
    for f in range(k):
        train = fold_of_frame != f
        test = (fold_of_frame == f) & ~touched
        if not test.any() or not train.any():
            continue
        for targets, err in ((original, err_without), (repaired, err_with)):
            fitted = clone(est).fit(x[train], targets[train])
            pred = np.asarray(fitted.predict(x[test]), dtype=np.float64).reshape(-1, s.size)
            err[test] = (((pred - original[test]) / s) ** 2).mean(axis=1)
    scored = np.isfinite(err_with)
    per_ep_with = np.bincount(episode[scored], err_with[scored], demos.n_episodes)
    per_ep_without = np.bincount(episode[scored], err_without[scored], demos.n_episodes)
    counts = np.bincount(episode[scored], minlength=demos.n_episodes)
    ok = counts > 0
    diff = (per_ep_with[ok] - per_ep_without[ok]) / counts[ok]
    mean_diff = float(diff.mean()) if diff.size else 0.0
    se = float(diff.std(ddof=1) / np.sqrt(diff.size)) if diff.size > 1 else 0.0
    p_worse, p_better = _one_sided_p(diff)
    if p_worse < alpha:
        verdict = "harmful"
    elif p_better < alpha:
        verdict = "helps"
    else:
        verdict = "neutral"
    return {
        "verdict": verdict,
        "test": "one-sided paired t-test over episodes",
        "alpha": float(alpha),
        "p_worse": p_worse,
        "p_better": p_better,
        "error_without": float(np.nanmean(err_without)),
        "error_with": float(np.nanmean(err_with)),
        "mean_episode_difference": mean_diff,
        "difference_se": se,
        "episodes": int(ok.sum()),
        "frames": int(scored.sum()),
        "folds": k,
        "model": type(est).__name__,
    }


def _one_sided_p(diff: np.ndarray) -> tuple[float, float]:
    """One-sided t-test p-values of ``mean(diff) > 0`` and ``mean(diff) < 0``.

    Fewer than two differences, or differences without spread, give no evidence either way
    (p = 1) unless every difference has the same nonzero sign and value (then p = 0 that way).
    """
    if diff.size < 2:
        return 1.0, 1.0
    if not np.ptp(diff) > 0:
        value = float(diff[0])
        return (0.0 if value > 0 else 1.0), (0.0 if value < 0 else 1.0)
    worse = scipy.stats.ttest_1samp(diff, 0.0, alternative="greater").pvalue
    better = scipy.stats.ttest_1samp(diff, 0.0, alternative="less").pvalue
    return float(worse), float(better)


# ------------------------------------------------------------------------------ the method
class TargetedJitterCorrection(CleaningMethod):
    """Detect jitter above the task's own band and repair only those frames (see the module).

    Parameters
    ----------
    control_hz
        Control rate in Hz when the dataset declares none (or to override it).
    band_quantile
        Share of the typical episode's spectral energy inside the task band (default 0.9).
    detector
        ``"response"`` (default): deviation from the controls of the next response time, the
        response time read from the data (:func:`response_time`), reversals ranked down
        (:func:`response_deviation`); ``"band"``: energy above the task band
        (:func:`high_band_energy`); ``"lead"``: deviation from the control given
        ``reaction_delay`` seconds later (:func:`lead_deviation`).
    reaction_delay
        The operators' effective reaction delay in seconds for ``detector="lead"`` (default 0.3 s,
        a human visuomotor delay; see :func:`lead_deviation`).
    flag_rule
        ``"null"`` (:func:`null_threshold`), ``"mixture"`` (:func:`remnant_test`, then
        :func:`mixture_threshold` when the controls carry a remnant; nothing flagged when they
        do not) or ``"split"`` (the mixture without the test: always splits); None (default):
        the detector's own (:data:`DEFAULT_FLAG_RULE`: ``"mixture"`` for ``"response"``, whose
        scores are large on most frames of jitter-heavy data).
    order
        Butterworth order of the detection and repair low-pass filters.
    null_p
        Null exceedance probability of the detection threshold (default 0.01).
    repair_cutoff_hz
        Cutoff of the repair filter; default the task band's edge (chosen from the data).
    switch_step
        Size (scale units) of a change of mean control that counts as a deliberate switch.
    exclude
        Action dimensions neither scored nor repaired (e.g. a binary gripper command).
    check
        Run the held-out do-no-harm check before returning repaired data (default True).
    force
        Return the repair even when the check finds it harmful.
    check_alpha
        Level of the check's one-sided paired test (default 0.05): the repair is refused only
        when it is worse on held-out frames beyond its noise.
    check_folds, check_model, obs_key
        Folds, scikit-learn regressor and observation key of the check.
    seed
        Seeds the check's fold assignment.
    """

    name = "jitter_targeted"
    _parameter_constraints = {
        "control_hz": [Interval(float, 0, None, closed="neither"), None],
        "band_quantile": [Interval(float, 0, 1, closed="neither")],
        "detector": [str],
        "reaction_delay": [Interval(float, 0, None, closed="neither")],
        "flag_rule": [str, None],
        "order": [Interval(int, 1, None)],
        "null_p": [Interval(float, 0, 1, closed="neither")],
        "repair_cutoff_hz": [Interval(float, 0, None, closed="neither"), None],
        "switch_step": [Interval(float, 0, None, closed="neither")],
        "exclude": [tuple, list, str],
        "check": ["boolean"],
        "force": ["boolean"],
        "check_folds": [Interval(int, 2, None)],
        "check_alpha": [Interval(float, 0, 1, closed="neither")],
        "obs_key": [str, None],
        "seed": [Interval(int, None, None)],
    }

    def __init__(
        self,
        control_hz: float | None = None,
        band_quantile: float = 0.9,
        detector: str = "response",
        reaction_delay: float = 0.3,
        flag_rule: str | None = None,
        order: int = 4,
        null_p: float = 0.01,
        repair_cutoff_hz: float | None = None,
        switch_step: float = 1.0,
        exclude: tuple[str, ...] | list[str] = (),
        check: bool = True,
        force: bool = False,
        check_folds: int = 5,
        check_alpha: float = 0.05,
        check_model: Any = None,
        obs_key: str | None = None,
        seed: int = 0,
    ) -> None:
        self.control_hz = control_hz
        self.band_quantile = band_quantile
        self.detector = detector
        self.reaction_delay = reaction_delay
        self.flag_rule = flag_rule
        self.order = order
        self.null_p = null_p
        self.repair_cutoff_hz = repair_cutoff_hz
        self.switch_step = switch_step
        self.exclude = exclude
        self.check = check
        self.force = force
        self.check_folds = check_folds
        self.check_alpha = check_alpha
        self.check_model = check_model
        self.obs_key = obs_key
        self.seed = seed

    def _fs(self, demos: Demonstrations) -> float:
        return control_rate(
            demos,
            self.control_hz,
            "the spectrum needs; pass --control-hz HZ (TargetedJitterCorrection(control_hz=...))",
        )

    def _columns(self, demos: Demonstrations) -> np.ndarray:
        return filtered_columns(demos, self.exclude)

    def _detect(self, demos: Demonstrations) -> tuple[IssueReport, dict[str, Any]]:
        fs = self._fs(demos)
        cols = self._columns(demos)
        if cols.size == 0:
            raise ConfigError("every action dimension is excluded: nothing to score")
        x = np.asarray(demos.actions, dtype=np.float64)[:, cols]
        scale_all = action_scale(
            demos.actions, method="std", low=demos.action_low, high=demos.action_high
        )
        scale = scale_all[cols]
        ends = demos.episode_ends
        f_task, freqs, spectrum = task_band(
            x, ends, fs, scale=scale, band_quantile=self.band_quantile
        )
        if self.detector not in DETECTORS:
            raise ConfigError(
                f"detector must be one of {', '.join(DETECTORS)}, got {self.detector!r}."
                + did_you_mean(str(self.detector), DETECTORS)
            )
        rule = DEFAULT_FLAG_RULE[self.detector] if self.flag_rule is None else self.flag_rule
        if rule not in FLAG_RULES:
            raise ConfigError(
                f"flag_rule must be one of {', '.join(FLAG_RULES)} or None, got {rule!r}."
                + did_you_mean(str(rule), FLAG_RULES)
            )
        delay_s, extra, score_scale = float(self.reaction_delay), {}, scale
        if self.detector == "lead":
            score = lead_deviation(x, ends, fs, self.reaction_delay, scale)
        elif self.detector == "response":
            travel = action_scale(
                x,
                method="box",
                low=_bound(demos.action_low, cols),
                high=_bound(demos.action_high, cols),
            )
            tau = response_time(x, ends, travel)
            delay_s = tau / fs
            score, full = response_deviation(x, ends, tau, travel)
            score_scale = travel
            extra = {"response_time_frames": tau, "full_deflection": full}
        else:
            score, _ = high_band_energy(x, ends, fs, f_task, scale, order=self.order)
        if rule == "null":
            null = null_threshold(score, self.null_p)
        else:
            null = mixture_threshold(score, self.seed)
            null["rule"] = rule
        if rule == "mixture":
            # decide first whether there is a jitter component at all: without a remnant the
            # mixture's upper group is the task's own switches, and nothing is flagged
            remnant = remnant_test(x, ends, score_scale, score > null["threshold"])
            null["remnant"] = remnant
            if not remnant["remnant"]:
                null["split_threshold"] = null["threshold"]
                null["threshold"] = float("inf")
        flagged = score > null["threshold"]
        # the band score averages a frame and the next (an excursion leaves and comes back), so
        # its runs widen by a frame; a response deviation belongs to its own frame
        widen = 0 if self.detector == "response" else 1
        segments, of_frame = jitter_segments(flagged, score, ends, widen=widen)
        in_segment = of_frame >= 0
        info = {
            "control_hz": fs,
            "task_band_hz": f_task,
            "band_quantile": float(self.band_quantile),
            "order": int(self.order),
            "threshold": null["threshold"],
            "null": null,
            "scored_dimensions": [demos.action_names[j] for j in cols],
            "detector": self.detector,
            "reaction_delay_s": delay_s,
            "flag_rule": rule,
            "score": _SCORE_MEANING[self.detector].format(delay=delay_s),
            **extra,
        }
        report = _report(
            self.name,
            score,
            in_segment,
            segments,
            info,
            arrays={"segment": of_frame, "above_threshold": flagged},
            summary={
                "frames": demos.n_frames,
                "frames_above_threshold": int(flagged.sum()),
                "frames_in_segments": int(in_segment.sum()),
                "segments": int(len(segments)),
                "task_band_hz": f_task,
            },
        )
        return report, {"cols": cols, "scale": scale, "scale_all": scale_all, "fs": fs}

    def score(self, demos: Demonstrations) -> IssueReport:
        """Per-frame jitter scores and segments; nothing repaired."""
        return self._detect(demos)[0]

    def repair(self, demos: Demonstrations, report: IssueReport, state: dict[str, Any]):
        """The repaired N x d controls (float64) and the switch rows (no check)."""
        fs, cols, scale = state["fs"], state["cols"], state["scale"]
        f_task = report.info["task_band_hz"]
        cutoff = f_task if self.repair_cutoff_hz is None else float(self.repair_cutoff_hz)
        sos = butterworth_sos(self.order, cutoff, fs, cutoff_meaning="zero_phase")
        x = np.asarray(demos.actions, dtype=np.float64)
        window = max(2, int(round(fs / (2 * f_task))))
        switches = deliberate_switches(
            x[:, cols], demos.episode_ends, scale, window, self.switch_step
        )
        out = x.copy()
        out[:, cols] = repair_segments(
            x[:, cols], demos.episode_ends, _segments_of(report), sos, switches
        )
        if demos.action_low is not None or demos.action_high is not None:
            d = demos.action_dim
            low = np.full(d, -np.inf) if demos.action_low is None else demos.action_low
            high = np.full(d, np.inf) if demos.action_high is None else demos.action_high
            out[:, cols] = np.clip(out[:, cols], np.asarray(low)[cols], np.asarray(high)[cols])
        report.info.update(repair_cutoff_hz=cutoff, switch_window=window)
        return out, switches

    def clean(self, demos: Demonstrations) -> CleaningResult:
        """Detect, repair the segments, check the repair on held-out frames, return the result.

        A repair the check finds harmful is refused (the data come back unchanged, the report
        says why) unless ``force``.
        """
        report, state = self._detect(demos)
        repaired, switches = self.repair(demos, report, state)
        touched = report.is_issue
        report.arrays["switch"] = switches
        check = {"verdict": "not_run"}
        if self.check and touched.any():
            check = heldout_check(
                demos,
                repaired,
                touched,
                state["scale_all"],
                n_folds=self.check_folds,
                alpha=self.check_alpha,
                seed=self.seed,
                model=self.check_model,
                obs_key=self.obs_key,
            )
        refused = check.get("verdict") == "harmful" and not self.force
        check["refused"] = bool(refused)
        check["forced"] = bool(self.force and check.get("verdict") == "harmful")
        report.info["check"] = check
        report.summary["repair_refused"] = bool(refused)
        if refused or not touched.any():
            return CleaningResult(demos, [report])
        new = repaired.astype(np.float32)
        changed = np.any(new != np.asarray(demos.actions, dtype=np.float32), axis=1)
        report.summary["frames_changed"] = int(changed.sum())
        step = {
            "step": "jitter_targeted",
            "task_band_hz": report.info["task_band_hz"],
            "repair_cutoff_hz": report.info["repair_cutoff_hz"],
            "segments": int(len(_segments_of(report))),
            "frames_changed": int(changed.sum()),
            "check": {k: v for k, v in check.items() if k != "model"},
        }
        return CleaningResult(demos.with_actions(new, step=step), [report])


_SCORE_MEANING = {
    "band": "normalised energy above the task band (residual of a zero-phase low-pass at the "
    "band edge), mean of the frame and the next",
    "lead": "normalised deviation from the control {delay:g} s later",
    "response": "mean squared deviation (fraction of the travel) from the controls of the next "
    "response time ({delay:.3g} s, from the data); deviations beyond a full deflection ranked "
    "down",
}


def _bound(bound: Any, cols: np.ndarray) -> np.ndarray | None:
    """The declared action bound's ``cols`` entries, or None."""
    return None if bound is None else np.asarray(bound, dtype=np.float64).reshape(-1)[cols]


def _segments_of(report: IssueReport) -> np.ndarray:
    segs = getattr(report, "segments", None)
    return np.zeros(0, SEGMENT_DTYPE) if segs is None else segs


def _report(method, scores, is_issue, segments, info, arrays, summary) -> IssueReport:
    """A frame-level IssueReport carrying its ``segments`` (contract 3)."""
    return IssueReport(
        method=method,
        level="frame",
        scores=scores,
        is_issue=is_issue,
        info=info,
        arrays=arrays,
        summary=summary,
        segments=segments,
    )
