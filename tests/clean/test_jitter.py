import numpy as np
import pytest
import scipy.signal

from demosift.clean import JitterCorrection
from demosift.clean.action_error import action_scale
from demosift.clean.jitter import (
    butterworth_sos,
    default_padlen,
    design_cutoff,
    filter_episodes,
    zero_phase_cutoff,
)
from demosift.data import Demonstrations
from demosift.data.synthetic import make_demos
from demosift.errors import ConfigError, DatasetError

FS = 1 / 0.35
ORDER, FC = 5, 0.2


def butterworth_formula(f, order=ORDER, fc=FC, fs=FS):
    """|H| of the digital Butterworth low-pass (the analogue formula through the bilinear map)."""
    ratio = np.tan(np.pi * f / fs) / np.tan(np.pi * fc / fs)
    return 1.0 / np.sqrt(1.0 + ratio ** (2 * order))


def sinusoid_gain(f, zero_phase, n=4000, **kw):
    """Amplitude and phase of the filtered sinusoid, fitted over the middle of a long episode."""
    t = np.arange(n) / FS
    x = np.sin(2 * np.pi * f * t)[:, None]
    sos = butterworth_sos(ORDER, FC, FS, **kw)
    y = filter_episodes(x, [n], sos, zero_phase=zero_phase)[:, 0]
    mid = slice(n // 4, 3 * n // 4)
    basis = np.stack([np.sin(2 * np.pi * f * t[mid]), np.cos(2 * np.pi * f * t[mid])], axis=1)
    (a, b), *_ = np.linalg.lstsq(basis, y[mid], rcond=None)
    return np.hypot(a, b), np.arctan2(b, a)


def test_designed_response_matches_butterworth_formula():
    sos = butterworth_sos(ORDER, FC, FS)
    freqs = np.linspace(0.0, FS / 2 * 0.98, 200)
    _, h = scipy.signal.sosfreqz(sos, worN=freqs, fs=FS)
    np.testing.assert_allclose(np.abs(h), butterworth_formula(freqs), atol=1e-9)
    _, h = scipy.signal.sosfreqz(sos, worN=[0.0, FC], fs=FS)
    assert np.abs(h[0]) == pytest.approx(1.0, abs=1e-12)  # DC gain 1
    assert 20 * np.log10(np.abs(h[1])) == pytest.approx(-3.0103, abs=1e-3)


def test_applied_response_single_pass_and_forward_backward():
    gain, _ = sinusoid_gain(FC, zero_phase=False)
    assert 20 * np.log10(gain) == pytest.approx(-3.0103, abs=0.02)
    gain, phase = sinusoid_gain(FC, zero_phase=True)
    assert 20 * np.log10(gain) == pytest.approx(-6.0206, abs=0.02)
    assert abs(phase) < 1e-3  # zero phase: not delayed
    gain, _ = sinusoid_gain(0.05, zero_phase=True)
    assert gain == pytest.approx(butterworth_formula(0.05) ** 2, abs=2e-3)
    gain, _ = sinusoid_gain(0.5, zero_phase=True)
    assert gain == pytest.approx(butterworth_formula(0.5) ** 2, abs=2e-3)


def test_zero_phase_3db_point_is_documented_value():
    f3 = zero_phase_cutoff(ORDER, FC, FS)
    assert f3 == pytest.approx(0.18360, abs=1e-4)
    gain, _ = sinusoid_gain(f3, zero_phase=True)
    assert 20 * np.log10(gain) == pytest.approx(-3.0103, abs=0.02)


def test_cutoff_meaning_zero_phase_puts_3db_at_cutoff():
    assert design_cutoff(ORDER, FC, FS, "zero_phase") > FC
    gain, _ = sinusoid_gain(FC, zero_phase=True, cutoff_meaning="zero_phase")
    assert 20 * np.log10(gain) == pytest.approx(-3.0103, abs=0.02)
    with pytest.raises(ConfigError, match="single_pass"):
        butterworth_sos(ORDER, FC, FS, cutoff_meaning="single")


@pytest.mark.parametrize("zero_phase", [True, False])
def test_batched_filter_equals_scipy_per_episode(zero_phase):
    rng = np.random.default_rng(1)
    lengths = np.array([*range(1, 42), 57, 130, 400, 3])
    x = rng.uniform(-1, 1, size=(lengths.sum(), 3))
    ends = np.cumsum(lengths)
    sos = butterworth_sos()
    out = filter_episodes(x, ends, sos, zero_phase=zero_phase)
    assert default_padlen(sos) == 18
    zi = scipy.signal.sosfilt_zi(sos)[:, :, None]
    for seg, got in zip(np.split(x, ends[:-1]), np.split(out, ends[:-1])):
        if len(seg) == 1:
            ref = seg
        elif zero_phase:
            ref = scipy.signal.sosfiltfilt(sos, seg, axis=0, padlen=min(18, len(seg) - 1))
        else:
            ref = scipy.signal.sosfilt(sos, seg, axis=0, zi=zi * seg[0][None, None, :])[0]
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("zero_phase", [True, False])
def test_constant_sequences_unchanged_at_every_length(zero_phase):
    lengths = np.arange(1, 30)
    values = np.linspace(-0.9, 0.7, len(lengths))
    x = np.repeat(np.stack([values, -values], axis=1), lengths, axis=0)
    out = filter_episodes(x, np.cumsum(lengths), butterworth_sos(), zero_phase=zero_phase)
    np.testing.assert_allclose(out, x, atol=1e-12)


def _demos(actions, lengths, **kw):
    actions = np.asarray(actions, dtype=np.float32)
    fields = dict(
        control_hz=FS,
        action_low=-np.ones(actions.shape[1]),
        action_high=np.ones(actions.shape[1]),
    )
    fields.update(kw)
    return Demonstrations(actions, np.cumsum(lengths), **fields)


def test_short_and_single_frame_episodes_work():
    rng = np.random.default_rng(2)
    lengths = [1, 2, 5, 18, 19, 60]
    demos = _demos(rng.uniform(-0.5, 0.5, (sum(lengths), 2)), lengths)
    result = JitterCorrection().clean(demos)
    new = result.demos.actions
    assert np.array_equal(new[0], demos.actions[0])  # the 1-frame episode passes unchanged
    assert not np.array_equal(new[1:], demos.actions[1:])
    assert result.report.summary["single_frame_episodes"] == 1
    assert result.report.summary["episodes_shorter_than_padding"] == 3  # lengths 2, 5, 18


def test_clean_keeps_originals_and_leaves_input_unchanged():
    demos = make_demos(6, 40, jitter_std=0.2, seed=3)
    before = demos.actions.copy()
    result = JitterCorrection().clean(demos)
    assert np.array_equal(demos.actions, before)
    assert "original_actions" not in demos.annotations
    assert np.array_equal(result.demos.annotations["original_actions"], before)
    assert result.demos.provenance[-1]["step"] == "jitter_correction"


def test_filter_removes_white_noise_around_a_slow_control():
    rng = np.random.default_rng(3)
    t = np.arange(300) / FS
    smooth = 0.5 * np.sin(2 * np.pi * 0.03 * t)
    noisy = smooth + rng.normal(0, 0.2, size=t.size)
    demos = _demos(np.stack([noisy, -noisy], axis=1), [100, 100, 100])
    result = JitterCorrection().clean(demos)
    target = np.stack([smooth, -smooth], axis=1)
    before = np.mean((demos.actions - target) ** 2)
    after = np.mean((result.demos.actions - target) ** 2)
    assert after < 0.25 * before  # about 1/7 of the white-noise power passes 0.2 Hz of 1.43


def test_report_control_change_is_the_documented_normalisation():
    demos = make_demos(5, 30, jitter_std=0.3, seed=4)
    result = JitterCorrection().clean(demos)
    report = result.report
    assert report.method == "jitter" and report.level == "frame"
    assert report.scores.shape == (demos.n_frames,)
    scale = action_scale(demos.actions, method="std")
    delta = result.demos.actions.astype(np.float64) - demos.actions
    expected = ((delta / scale) ** 2).mean(axis=1)
    np.testing.assert_allclose(report.scores, expected, rtol=1e-12)
    np.testing.assert_array_equal(report.is_issue, expected > 1e-6)
    assert report.info["response_3db_hz"] == pytest.approx(0.1836, abs=1e-4)
    assert JitterCorrection().score(demos).scores.tolist() == report.scores.tolist()


def test_filtered_controls_stay_in_bounds():
    # a bang-bang control: the filter rings past +-1 and must be clipped back
    lengths = [80]
    square = np.where((np.arange(80) // 10) % 2 == 0, 1.0, -1.0)
    demos = _demos(np.stack([square, 0.5 * square], axis=1), lengths)
    raw = filter_episodes(demos.actions, demos.episode_ends, butterworth_sos())
    assert np.abs(raw).max() > 1.0  # the unclipped filter overshoots
    result = JitterCorrection().clean(demos)
    assert np.all(result.demos.actions <= 1.0) and np.all(result.demos.actions >= -1.0)
    assert result.report.summary["frames_clipped"] > 0


def test_exclude_leaves_binary_channel_untouched():
    rng = np.random.default_rng(5)
    lengths = [30, 25]
    gripper = (rng.uniform(size=55) > 0.5).astype(np.float32)
    acts = np.stack([rng.uniform(-1, 1, 55), gripper], axis=1)
    demos = _demos(acts, lengths, action_names=["rotation", "gripper"])
    result = JitterCorrection(exclude=("gripper",)).clean(demos)
    assert np.array_equal(result.demos.actions[:, 1], gripper)
    assert not np.array_equal(result.demos.actions[:, 0], demos.actions[:, 0])
    assert result.report.info["excluded_dimensions"] == ["gripper"]
    with pytest.raises(ConfigError, match="Did you mean 'gripper'"):
        JitterCorrection(exclude=("griper",)).clean(demos)


def test_missing_rate_and_bad_parameters_give_clear_errors():
    demos = _demos(np.zeros((10, 2)), [10], control_hz=None)
    with pytest.raises(DatasetError, match="control_hz"):
        JitterCorrection().clean(demos)
    assert JitterCorrection(control_hz=FS).clean(demos).demos.n_frames == 10
    ok = _demos(np.zeros((10, 2)), [10])
    with pytest.raises(ConfigError, match="Nyquist"):
        JitterCorrection(cutoff_hz=2.0).clean(ok)
    with pytest.raises(ConfigError, match="zero-phase"):
        JitterCorrection(zero_phase=False, cutoff_meaning="zero_phase").clean(ok)
    with pytest.raises(ConfigError, match="order"):
        JitterCorrection(order=0).clean(ok)
