"""Tests that kill the surviving mutants of ``repro/analysis/metrics.py`` (issue 35 item 2).

Each pins one behaviour the metrics' docstrings state and the closed-form tests in
``tests/test_metrics_analytic.py`` left loose: a window's ends to the nanosecond, the defaults
(cutoff, window, start), empty inputs (NaN without a numpy warning), the uniform grid the shape
metrics resample on, and the shape metrics themselves on worked examples whose numbers are
derived here (integer sample times, so the grid is the samples themselves and every extremum
is exact). The equivalent mutants left are listed in README.md ("Mutation testing").
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
import pytest

# The one place naming the metrics' implementation (re-point here if the package moves).
from repro.analysis import metrics as mt
from repro.runs.store import StoredRun

RATE = 64.0            # Hz, the paper's sampling rate
H = 1.0 / RATE         # s


def run_of(t: np.ndarray, motion_time: float | None = None, **cols) -> StoredRun:
    extra = {} if motion_time is None else {"motion_time": motion_time}
    return StoredRun.from_frame("x", pd.DataFrame({"t": t, **cols}), **extra)


def grid(duration: float) -> np.ndarray:
    return np.arange(int(round(duration * RATE)) + 1) * H


def butterworth_hp_gain(f: float, fc: float, fs: float = RATE) -> float:
    """|H| of the 2nd-order digital Butterworth high-pass (bilinear transform with
    pre-warping): (W/Wc)^2 / sqrt(1 + (W/Wc)^4), W = tan(pi f / fs)."""
    ratio = math.tan(math.pi * f / fs) / math.tan(math.pi * fc / fs)
    return ratio**2 / math.sqrt(1 + ratio**4)


def least_squares_slope(t: list[float], v: list[float]) -> float:
    """Slope of the least-squares line through (t, v): sum (t - mean t)(v - mean v) / sum
    (t - mean t)^2, written out (the decay rate's fit, independently of np.polyfit)."""
    tm, vm = sum(t) / len(t), sum(v) / len(v)
    return (sum((a - tm) * (b - vm) for a, b in zip(t, v, strict=True))
            / sum((a - tm) ** 2 for a in t))


# ---------------------------------------------------------------------------------------------
# Window ends to the nanosecond, defaults, empty inputs
# ---------------------------------------------------------------------------------------------

def test_a_sample_exactly_a_nanosecond_outside_a_window_is_inside():
    """The slack is closed: start - 1 ns and stop + 1 ns are in, as computed by the window's
    own arithmetic; 2 ns out is out. The envelope's start has the same closed slack."""
    start, stop = 1.0, 2.0
    t = np.array([start - 2e-9, start - 1e-9, 1.5, stop + 1e-9, stop + 2e-9])
    assert mt.window_mask(t, start, stop).tolist() == [False, True, True, True, False]
    ts = np.array([0.0, 1.0, 2.0, 3.0])
    run = run_of(ts, m2=np.array([5.0, 1.0, -1.0, 0.0]))
    times = mt.vibration_envelope(run, "m2", 1.0 + 1e-9, window=1.0)[0]
    assert (1.0 + 1e-9) - 1e-9 == 1.0 and times.tolist() == [1.0, 2.0, 3.0]


def test_empty_inputs_read_nan_without_a_numpy_warning():
    """'NaN if empty': an empty window, an empty run, a run shorter than the envelope's window
    read NaN (an empty high-pass is empty), and numpy warns of nothing (no mean of an empty
    slice, no all-NaN max, no concatenation of nothing)."""
    t = grid(1.0)
    run = run_of(t, m2=np.sin(t), theta_des2=t, theta2=0.5 * t, theta_des3=t, theta3=t)
    empty = run_of(np.zeros(0), m2=np.zeros(0), theta_des2=np.zeros(0), theta2=np.zeros(0),
                   theta_des3=np.zeros(0), theta3=np.zeros(0))
    short = run_of(grid(0.2), m2=np.sin(grid(0.2)))                # < one 0.5 s window
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert math.isnan(mt.residual_rms(run, "m2", 5.0, 6.0))
        assert math.isnan(mt.rms_about_mean(np.zeros(0)))
        assert math.isnan(mt.joint_error_rms(run, 2, 5.0, 6.0))
        assert len(mt.highpass(np.zeros(0), RATE, 1.0)) == 0
        assert len(mt.relative_reading(empty, "m2")) == 0
        assert math.isnan(mt.peak_envelope(short, "m2", 0.0))
        assert math.isnan(mt.joint_error_rms_over(empty))
        assert math.isnan(mt.dynamic_joint_error_rms(empty))


def test_the_joint_errors_default_to_the_whole_run_and_honour_a_window():
    """An error of 0.03 rad on joint 2 over the first second only (64 samples), 0 after it,
    over 4 s (257 samples): the defaults (start 0, stop inf) read sqrt(64 / 257) 0.03 on
    joint 2 alone and sqrt(64 / 514) 0.03 with joint 3's zero error; the window [1, 4] s
    reads 0. The dynamic error (minus its value at t = 0) is the same, less 0.03 everywhere:
    0.03 after the first second."""
    t = grid(4.0)
    err = np.where(t < 1.0, 0.03, 0.0)
    des = 0.4 * t
    run = run_of(t, theta_des2=des, theta2=des - err, theta_des3=des, theta3=des)
    n = len(t)
    assert n == 257 and int(np.sum(t < 1.0)) == 64
    assert mt.joint_error_rms_over(run, (2,)) == pytest.approx(0.03 * math.sqrt(64 / n),
                                                               rel=1e-12)
    assert mt.joint_error_rms_over(run) == pytest.approx(0.03 * math.sqrt(64 / (2 * n)),
                                                         rel=1e-12)
    assert mt.joint_error_rms_over(run, (2,), 1.0, 4.0) == 0.0
    assert mt.joint_error_rms_over(run, (2,), 0.0, 1.0 - H) == pytest.approx(0.03, rel=1e-12)
    assert mt.dynamic_joint_error_rms(run, (2,)) == pytest.approx(
        0.03 * math.sqrt((n - 64) / n), rel=1e-12)
    assert mt.dynamic_joint_error_rms(run, (2,), 1.0, 4.0) == pytest.approx(0.03, rel=1e-12)


def test_motion_vibration_reads_the_whole_motion_at_its_cutoff():
    """Worked example: a 10 Hz sine on m2 (no sensor noise), amplitude sqrt(2) 3 u over the
    motion's first second and sqrt(2) u over the next three, 0 after the 4 s motion: the RMS
    over [0, 4] s is sqrt((9 + 3) / 4) u = sqrt(3) u, and m3's zero halves the mean square:
    sqrt(3 / 2) u. At the default 1 Hz cutoff the filter passes 10 Hz (gain 0.99995, squared
    by the zero-phase filter); at a 10 Hz cutoff it halves it (|H|^2 = 1/2 at the cutoff)."""
    u = 1e-4
    t = np.arange(0.0, 6.0, 1 / 64)
    amp = np.where(t < 1.0, 3.0, np.where(t < 4.0, 1.0, 0.0)) * math.sqrt(2.0) * u
    run = StoredRun.from_frame("x", pd.DataFrame({"t": t, "m2": amp * np.sin(20 * math.pi * t),
                                                  "m3": np.zeros_like(t)}), motion_time=4.0)
    assert mt.motion_vibration(run) == pytest.approx(math.sqrt(1.5) * u, rel=5e-3)
    assert mt.motion_vibration(run, cutoff=10.0) == pytest.approx(0.5 * math.sqrt(1.5) * u,
                                                                  rel=5e-3)
    # the default cutoff is 1 Hz: at 2 Hz the squared gain is 0.9417 (its 2 Hz would be 1/2;
    # 1 % for the amplitude steps' transients)
    m2 = amp * np.sin(4 * math.pi * t)
    run = StoredRun.from_frame("x", pd.DataFrame({"t": t, "m2": m2, "m3": np.zeros_like(t)}),
                               motion_time=4.0)
    assert mt.motion_vibration(run) == mt.motion_vibration(run, cutoff=1.0)
    assert mt.motion_vibration(run) == pytest.approx(
        butterworth_hp_gain(2.0, 1.0) ** 2 * math.sqrt(1.5) * u, rel=1e-2)


def test_a_one_sample_envelope_window_is_the_deviation_itself():
    """A window shorter than 1.5 samples rounds to one sample: the envelope is |x - mean| with
    no undefined entry. Worked example at 1 Hz: x = [3, -5, 1, 0, 1] (mean 0); envelope
    [3, 5, 1, 0, 1]; it stays at or below 1 from t = 2 s; the peak is 5. The settling time and
    the peak read the window they are given, not the default's."""
    t = np.arange(5.0)
    run = run_of(t, m2=np.array([3.0, -5.0, 1.0, 0.0, 1.0]))
    times, env = mt.vibration_envelope(run, "m2", 0.0, window=1.2)
    assert env.tolist() == [3.0, 5.0, 1.0, 0.0, 1.0]
    assert mt.settling_time(run, "m2", 0.0, 1.0, window=1.2) == 2.0
    assert mt.peak_envelope(run, "m2", 0.0, window=1.2) == 5.0
    # the default 0.5 s window is half a sample at 1 Hz: also one sample
    assert mt.peak_envelope(run, "m2", 0.0) == 5.0
    # a 3 s window: entry i covers x[i - 1 .. i + 1], defined at t = 1, 2, 3 s:
    # sqrt(35 / 3), sqrt(26 / 3), sqrt(2 / 3); above 1 until t = 2 s, so settled from 3 s
    assert mt.peak_envelope(run, "m2", 0.0, window=3.0) == pytest.approx(math.sqrt(35 / 3),
                                                                         rel=1e-15)
    assert mt.settling_time(run, "m2", 0.0, 1.0, window=3.0) == 3.0


# ---------------------------------------------------------------------------------------------
# The uniform grid of the shape metrics
# ---------------------------------------------------------------------------------------------

def test_uniform_length_of_two_times_and_of_an_offset_start():
    """Two times are one spacing: 2 samples; a grid that starts at 5 s counts its span, not
    its end time."""
    assert mt.uniform_length(np.array([0.0, 0.1])) == 2
    assert mt.uniform_length(np.array([3.0, 3.5])) == 2
    assert mt.uniform_length(5.0 + np.arange(11) * 0.1) == 11
    assert mt.uniform_length(np.array([7.0, 9.0, 10.0, 8.0])) == 4


@pytest.mark.parametrize("t", [
    np.arange(11) * 0.1,
    5.0 + np.arange(200) / 64,
    np.array([0.3, 0.0, 0.2, 0.1, 0.42]),
    np.concatenate([np.arange(6) * 0.1, 0.8 + np.arange(5) * 0.1]),
])
def test_the_resampling_grid_has_uniform_length_samples_from_the_first_time(t):
    """uniform_length is the documented count of the grid the shape metrics resample on: the
    grid starts at the earliest time, steps by the median spacing and ends within half a step
    of the last; the values are those of x, interpolated."""
    g, x, dt = mt._uniform(t, 2.0 * t + 1.0)
    assert len(g) == mt.uniform_length(t)
    assert g[0] == t.min() and abs(g[-1] - t.max()) <= 0.5 * dt
    np.testing.assert_allclose(x, 2.0 * g + 1.0, rtol=1e-12)


# ---------------------------------------------------------------------------------------------
# Dominant frequency
# ---------------------------------------------------------------------------------------------

def dominant_frequency_by_dtft(t: np.ndarray, x: np.ndarray, fmin: float) -> float:
    """The docstring's recipe with the spectrum summed directly (no FFT): x on its own uniform
    grid (t uniform here), mean removed, Hann-windowed, its amplitude at the bins j / (M dt),
    M = 8 2^ceil(log2 N) (8x zero padding of the next power of two); the peaks (no neighbour
    larger, an end bin's mirror its other neighbour); the largest at or above fmin, and the
    parabola through it and its neighbours (none at the ends)."""
    n, dt = len(t), float(t[1] - t[0])
    y = (x - x.mean()) * np.hanning(n)
    m = 8 * 2 ** math.ceil(math.log2(n))
    j = np.arange(m // 2 + 1)
    spec = np.abs(np.exp(-2j * math.pi * np.outer(j, np.arange(n)) / m) @ y)
    last = len(spec) - 1
    peaks = [i for i in j if j[i] / (m * dt) >= fmin
             and spec[i] >= spec[abs(i - 1)] and spec[i] >= spec[last - abs(last - i - 1)]]
    k = max(peaks, key=lambda i: (spec[i], -i))
    if k in (0, last):
        return k / (m * dt)
    a, b, c = spec[k - 1], spec[k], spec[k + 1]
    return (k + 0.5 * (a - c) / (a - 2 * b + c)) / (m * dt)


@pytest.mark.parametrize("n, f", [(200, 5.3), (37, 7.1), (100, 2.9)])
def test_dominant_frequency_is_the_documented_spectrum_peak(n, f):
    """Short records (3 s or less at 64 Hz), where the padding and the parabola matter: the
    reading equals the recipe computed with a direct sum (to rounding), and the reading of a
    damped sine is near its frequency."""
    t = np.arange(n) / RATE
    x = np.exp(-0.3 * t) * np.sin(2 * math.pi * f * t + 0.7)
    got = mt.dominant_frequency(t, x)
    assert got == pytest.approx(dominant_frequency_by_dtft(t, x, 0.5), rel=1e-9)
    assert got == pytest.approx(f, rel=0.05)


@pytest.mark.parametrize("seed, fmin", [(2508, 0.5), (1709, 31.5)])
def test_peaks_next_to_the_spectrums_ends_are_refined_too(seed, fmin):
    """16 random samples at 64 Hz (128 bins, 0.5 Hz apart) whose largest peak at or above
    fmin is in bin 1 (0.5 Hz) or in the bin below Nyquist (31.5 Hz): the parabola through the
    bin and its neighbours refines it, as anywhere inside (the recipe by direct sum)."""
    t = np.arange(16) / RATE
    x = np.random.default_rng(seed).normal(size=16)
    got = mt.dominant_frequency(t, x, fmin=fmin)
    assert got == pytest.approx(dominant_frequency_by_dtft(t, x, fmin), rel=1e-9)
    assert abs(got - fmin) < 0.25 and got != fmin


def test_dominant_frequency_removes_the_mean_before_the_window():
    """Shift invariance: an offset 1000 times the amplitude on a 1.5 s record (whose Hann main
    lobe at 0 Hz reaches past fmin = 0.5 Hz) changes the reading by rounding only."""
    t = np.arange(96) / RATE
    x = np.sin(2 * math.pi * 3.3 * t)
    assert mt.dominant_frequency(t, x + 1000.0) == pytest.approx(mt.dominant_frequency(t, x),
                                                                 rel=1e-9)


@pytest.mark.parametrize("fmin", [0.3, 0.5, 1.7])
def test_a_flat_spectrum_reads_its_first_bin_at_or_above_fmin(fmin):
    """Ties on purpose: a constant has a zero spectrum, every bin ties, the first at or above
    fmin wins, and the flat parabola (a - 2b + c = 0) leaves it unshifted. 20 s at 64 Hz:
    1280 samples, 16384 bins (8 x 2048), 1/256 Hz apart."""
    t = np.arange(0, 20, 1 / 64)
    got = mt.dominant_frequency(t, np.full(len(t), 2.0), fmin=fmin)
    assert got == math.ceil(fmin * 256) / 256


def test_the_flank_of_a_slow_component_above_fmin_is_not_a_peak():
    """A 3 s record of a 0.3 Hz motion 30 times larger than a 2.5 Hz oscillation: the largest
    bins at or above fmin = 0.5 Hz lie on the flank of the 0.3 Hz peak, but the largest peak
    there is the oscillation's (the flank read 0.27 Hz, below fmin, before peaks were
    required). A 3.54 Hz sine has no peak at or above 32 Hz (its Nyquist bin is a trough of
    the window's leakage): NaN."""
    t = np.arange(0, 3, 1 / 64)
    x = 3.0 * np.sin(2 * math.pi * 0.3 * t) + 0.1 * np.sin(2 * math.pi * 2.5 * t)
    assert mt.dominant_frequency(t, x) == pytest.approx(2.5, rel=1e-3)
    t = np.arange(0, 20, 1 / 64)
    assert math.isnan(mt.dominant_frequency(t, np.sin(2 * math.pi * 3.54 * t), fmin=32.0))


def test_a_spectrum_peaking_at_zero_reads_zero():
    """A bowl (t - 0.5 s)^2 over 1 s, mean removed and Hann-windowed, has its largest bin at
    0 Hz; with fmin = 0 that bin is the reading, uninterpolated (it has no lower neighbour)."""
    t = np.arange(64) / RATE
    x = (t - 0.5) ** 2
    assert mt.dominant_frequency(t, x, fmin=0.0) == 0.0
    assert mt.dominant_frequency(t, x, fmin=0.5) > 0.0


# ---------------------------------------------------------------------------------------------
# Decay rate: worked examples at 1 Hz, extrema of exactly known size
# ---------------------------------------------------------------------------------------------

def test_eight_samples_with_three_extrema_read_a_rate():
    """The fewest samples (8) and extrema (3) that read a rate: x = [-3, 4, -2, 1, 0, 0, 0, 0]
    (mean 0) has extrema 4, 2, 1 at t = 1, 2, 3 s (the zeros' plateau runs into the end: no
    extremum), the last quarter is quiet, all three exceed 0.1 x 4: |x| halves every second,
    sigma = ln 2 1/s. Without the first sample: fewer than 8, NaN."""
    t = np.arange(8.0)
    x = np.array([-3.0, 4.0, -2.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    assert mt.decay_rate(t, x) == pytest.approx(math.log(2.0), rel=1e-12)
    assert math.isnan(mt.decay_rate(t[1:], x[1:]))
    # a floor above the third extremum (0.3 x 4 > 1): two peaks, NaN
    assert math.isnan(mt.decay_rate(t, x, floor=0.3))


# extrema 1, -1, 8, -4, 2, -1.5 at t = 1..6 s; x[0] = -4.5 makes the mean 0
DECAY = [-4.5, 1.0, -1.0, 8.0, -4.0, 2.0, -1.5]


def decaying_example(n: int, ripple: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """DECAY, zeros, and over the last quarter (n/4 samples, n a multiple of 8) a ripple of
    alternating +-ripple (mean 0, RMS ripple)."""
    x = np.zeros(n)
    x[:len(DECAY)] = DECAY
    q = 3 * n // 4
    x[q:] = ripple * np.where(np.arange(n - q) % 2 == 0, 1.0, -1.0)
    return np.arange(float(n)), x


def test_the_fit_starts_at_the_largest_extremum_and_ends_at_the_floor():
    """From the largest extremum (8 at t = 3 s) on, while at least floor x 8: floor 0.1 keeps
    8, 4, 2, 1.5 (t = 3..6 s: the least-squares slope of their logs); floor 0.25 makes the
    limit exactly 2, which is kept ('exceed' includes equality here, as the code's `<` break),
    so 8, 4, 2: sigma = ln 2 exactly; the smaller extrema before the largest never count."""
    t, x = decaying_example(32)
    assert mt.decay_rate(t, x, floor=0.1) == pytest.approx(
        -least_squares_slope([3, 4, 5, 6], [math.log(a) for a in (8, 4, 2, 1.5)]), rel=1e-12)
    assert mt.decay_rate(t, x, floor=0.25) == pytest.approx(math.log(2.0), rel=1e-12)
    # just above 2 the third goes: two peaks, NaN
    assert math.isnan(mt.decay_rate(t, x, floor=0.25 * (1 + 1e-12)))


def test_the_noise_limit_is_three_times_the_rms_of_the_last_quarter():
    """A ripple of +-0.6 over the last quarter (32 samples: t = 24..31 s) has RMS 0.6, so the
    limit is max(0.1 x 8, 3 x 0.6) = 1.8: 8, 4, 2 are kept, 1.5 is not, sigma = ln 2 (without
    the ripple 1.5 counts, and the ripple's own extrema, 0.6 < 1.8, never do). A ripple of
    +-0.7 (limit 2.1) leaves two peaks: NaN."""
    t, x = decaying_example(32, ripple=0.6)
    assert mt.decay_rate(t, x) == pytest.approx(math.log(2.0), rel=1e-12)
    t, x = decaying_example(32, ripple=0.7)
    assert math.isnan(mt.decay_rate(t, x))
    # the same ripple over a longer record's last quarter: the same limit
    t, x = decaying_example(64, ripple=0.6)
    assert mt.decay_rate(t, x) == pytest.approx(math.log(2.0), rel=1e-12)


@pytest.mark.parametrize("scale, stretch", [(1e-3, 1.0), (50.0, 0.25), (1.0, 4.0)])
def test_the_decay_rate_scales_with_time_not_amplitude(scale, stretch):
    """Properties: x -> c x leaves sigma; t -> s t divides it by s (damped sine, 8 s)."""
    t = np.arange(0, 8, 1 / 128)
    x = np.exp(-0.7 * t) * np.sin(2 * math.pi * 3.0 * t)
    base = mt.decay_rate(t, x)
    assert mt.decay_rate(stretch * t, scale * x) == pytest.approx(base / stretch, rel=1e-9)
