"""The metrics of ``repro.analysis.metrics`` against answers known in closed form.

The signals are sampled at 64 Hz; their sums over a window are geometric series, so the RMS of
a decaying sinusoid over a window, its mean, and its moving-RMS envelope at every sample are
computed here from those series (no numpy means, no cumulative sums), and the settling time
is then known to the sample. Windows are [start, stop] with both ends included (the metrics'
docstring), with a nanosecond of slack for rounded sample times.

(There is no overshoot metric in repro.analysis.metrics: the claims measure residual vibration,
settling, and tracking errors only.)
"""

from __future__ import annotations

import cmath
import math

import numpy as np
import pandas as pd
import pytest

# The one place naming the metrics' implementation (re-point here if the package moves).
from repro.analysis import metrics as mt
from repro.runs.store import StoredRun

RATE = 64.0
H = 1.0 / RATE


def run_of(t: np.ndarray, **cols) -> StoredRun:
    return StoredRun.from_frame("x", pd.DataFrame({"t": t, **cols}))


def grid(duration: float) -> np.ndarray:
    return np.arange(int(round(duration * RATE)) + 1) * H


# ---------------------------------------------------------------------------------------------
# Closed forms for x_k = A exp(-s k h) sin(w k h + phi) + c
# ---------------------------------------------------------------------------------------------

def geometric(z: complex, k0: int, k1: int) -> complex:
    """sum_{k=k0}^{k1} z^k."""
    n = k1 - k0 + 1
    if n <= 0:
        return 0j
    if abs(z - 1) < 1e-15:
        return complex(n)
    return z**k0 * (1 - z**n) / (1 - z)


def sum_x(a: float, s: float, w: float, phi: float, k0: int, k1: int) -> float:
    """sum of A e^{-s k h} sin(w k h + phi), k = k0..k1."""
    z = cmath.exp(complex(-s, w) * H)
    return a * (cmath.exp(1j * phi) * geometric(z, k0, k1)).imag


def sum_x2(a: float, s: float, w: float, phi: float, k0: int, k1: int) -> float:
    """sum of (A e^{-s k h} sin(w k h + phi))^2 = A^2/2 sum e^{-2skh} (1 - cos(2wkh + 2phi))."""
    r = math.exp(-2 * s * H)
    z = cmath.exp(complex(-2 * s, 2 * w) * H)
    return 0.5 * a * a * (geometric(r, k0, k1).real
                          - (cmath.exp(2j * phi) * geometric(z, k0, k1)).real)


A, SIGMA, F, PHI, OFFSET = 1e-3, 0.9, 2.5, 0.4, 0.02   # m, 1/s, Hz, rad, m
W = 2 * math.pi * F


def decaying(t: np.ndarray) -> np.ndarray:
    return OFFSET + A * np.exp(-SIGMA * t) * np.sin(W * t + PHI)


def rms_about_mean(k0: int, k1: int) -> float:
    n = k1 - k0 + 1
    m = sum_x(A, SIGMA, W, PHI, k0, k1) / n
    s2 = sum_x2(A, SIGMA, W, PHI, k0, k1)
    return math.sqrt(s2 / n - m * m)


# ---------------------------------------------------------------------------------------------
# Windows and residual RMS
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("k0, k1", [(64, 191), (160, 288), (0, 512), (300, 301), (3, 70)])
def test_residual_rms_of_a_decaying_sinusoid_over_a_window(k0, k1):
    t = grid(8.0)
    run = run_of(t, m2=decaying(t))
    got = mt.residual_rms(run, "m2", k0 * H, k1 * H)
    assert got == pytest.approx(rms_about_mean(k0, k1), rel=1e-9)


def test_window_edges_are_included_with_a_nanosecond_of_slack():
    t = grid(2.0)
    x = np.arange(len(t), dtype=float) ** 2 * 1e-6
    run = run_of(t, m2=x)
    k = 40
    # two samples: the RMS about their mean is half their difference
    two = mt.residual_rms(run, "m2", k * H, (k + 1) * H)
    assert two == pytest.approx((x[k + 1] - x[k]) / 2, rel=1e-12)
    # times a rounding error away from a sample still include it ...
    assert mt.residual_rms(run, "m2", k * H + 5e-10, (k + 1) * H - 5e-10) == two
    # ... but not more than a nanosecond away: the window is then one sample
    assert mt.residual_rms(run, "m2", k * H + 2e-9, (k + 1) * H) == 0.0
    assert mt.residual_rms(run, "m2", k * H, (k + 1) * H - 2e-9) == 0.0
    # three samples, both ends included
    three = x[k:k + 3]
    expected = math.sqrt(np.sum((three - three.sum() / 3) ** 2) / 3)
    assert mt.residual_rms(run, "m2", k * H, (k + 2) * H) == pytest.approx(expected, rel=1e-12)
    mask = mt.window_mask(t, k * H, (k + 2) * H)
    assert np.flatnonzero(mask).tolist() == [k, k + 1, k + 2]
    # an empty window has no RMS
    assert math.isnan(mt.residual_rms(run, "m2", 1.5 * H + 10, 20.0))
    assert math.isnan(mt.joint_error_rms(
        run_of(t, theta_des2=x, theta2=x), 2, 5.0, 6.0))


# ---------------------------------------------------------------------------------------------
# The envelope and the settling time, to the sample
# ---------------------------------------------------------------------------------------------

WINDOW = 32            # samples of the moving RMS (ENVELOPE_WINDOW = 0.5 s at 64 Hz)


def envelope_closed_form(k_start: int, k_end: int) -> dict[int, float]:
    """The moving RMS about the mean of [k_start, k_end] (entry i covers samples
    i - 16 .. i + 15), for every i whose window fits, from the geometric sums."""
    n = k_end - k_start + 1
    mu = sum_x(A, SIGMA, W, PHI, k_start, k_end) / n
    out = {}
    for i in range(k_start + WINDOW // 2, k_end - WINDOW // 2 + 2):
        j0, j1 = i - WINDOW // 2, i - WINDOW // 2 + WINDOW - 1
        if j1 > k_end:
            break
        s1 = sum_x(A, SIGMA, W, PHI, j0, j1)
        s2 = sum_x2(A, SIGMA, W, PHI, j0, j1)
        out[i] = math.sqrt(max(s2 - 2 * mu * s1 + WINDOW * mu * mu, 0.0) / WINDOW)
    return out


@pytest.mark.parametrize("start_k, band", [(0, 1e-4), (64, 2e-4), (128, 5e-5), (37, 3e-4)])
def test_settling_time_of_a_decaying_sinusoid_to_the_sample(start_k, band):
    t = grid(8.0)
    run = run_of(t, m2=decaying(t))
    env = envelope_closed_form(start_k, len(t) - 1)
    above = [i for i, e in env.items() if e > band]
    assert above and above[-1] < max(env), "the envelope settles inside the run"
    settle = above[-1] + 1
    # not a rounding question: the envelope is clearly off the band at both samples
    assert env[above[-1]] > band * (1 + 1e-6) and env[settle] < band * (1 - 1e-6)
    got = mt.settling_time(run, "m2", start_k * H, band)
    assert got == pytest.approx((settle - start_k) * H, abs=1e-12)
    # and the envelope itself, sample by sample
    times, values = mt.vibration_envelope(run, "m2", start_k * H)
    for i, e in env.items():
        assert values[i - start_k] == pytest.approx(e, rel=1e-9), i
    assert np.isnan(values[:WINDOW // 2]).all()
    assert mt.peak_envelope(run, "m2", start_k * H) == pytest.approx(max(env.values()),
                                                                     rel=1e-9)


def test_settling_time_limits():
    t = grid(8.0)
    run = run_of(t, m2=decaying(t))
    assert mt.settling_time(run, "m2", 0.0, 1.0) == 0.0          # never above the band
    assert mt.settling_time(run, "m2", 0.0, 1e-9) == math.inf    # above at the last point
    short = run_of(t[:20], m2=decaying(t[:20]))
    assert math.isnan(mt.settling_time(short, "m2", 0.0, 1e-4))  # no full envelope window


# ---------------------------------------------------------------------------------------------
# Oscillation RMS after the high-pass
# ---------------------------------------------------------------------------------------------

def butterworth_hp_gain(f: float, fc: float, fs: float = RATE) -> float:
    """|H| of the 2nd-order digital Butterworth high-pass (bilinear transform with
    pre-warping): (W/Wc)^2 / sqrt(1 + (W/Wc)^4), W = tan(pi f / fs)."""
    ratio = math.tan(math.pi * f / fs) / math.tan(math.pi * fc / fs)
    return ratio**2 / math.sqrt(1 + ratio**4)


@pytest.mark.parametrize("f, cutoff", [(3.0, 1.0), (1.0, 1.0), (0.5, 1.0), (2.5, 2.0)])
def test_oscillation_rms_of_a_sinusoid_is_scaled_by_the_filter_twice(f, cutoff):
    """Zero-phase filtering applies |H| twice; over whole periods far from the run's ends the
    RMS of A sin is A |H|^2 / sqrt(2)."""
    t = grid(60.0)
    run = run_of(t, m2=0.01 + A * np.sin(2 * math.pi * f * t))
    periods = 10 / f                           # a window of 10 whole periods mid-run
    got = mt.oscillation_rms(run, "m2", 25.0, 25.0 + periods - H, cutoff)
    expected = A * butterworth_hp_gain(f, cutoff) ** 2 / math.sqrt(2)
    assert got == pytest.approx(expected, rel=2e-3)


def test_oscillation_rms_removes_a_slow_sag_and_keeps_a_fast_oscillation():
    t = grid(60.0)
    slow = 5e-3 * np.sin(2 * math.pi * 0.1 * t)
    fast = A * np.sin(2 * math.pi * 4.0 * t)
    run = run_of(t, m2=slow + fast)
    got = mt.oscillation_rms(run, "m2", 20.0, 30.0 - H)
    g_fast, g_slow = butterworth_hp_gain(4.0, 1.0) ** 2, butterworth_hp_gain(0.1, 1.0) ** 2
    expected = math.sqrt((A * g_fast) ** 2 + (5e-3 * g_slow) ** 2) / math.sqrt(2)
    assert got == pytest.approx(expected, rel=3e-3)


# ---------------------------------------------------------------------------------------------
# Tracking errors
# ---------------------------------------------------------------------------------------------

def test_joint_error_rms_over_whole_periods():
    t = grid(4.0)
    err = 0.02 * np.sin(2 * math.pi * 2.0 * t + 0.3)     # 32 samples per period
    des = 0.5 * np.sin(2 * math.pi * 0.25 * t)
    run = run_of(t, theta_des3=des, theta3=des - err)
    assert mt.joint_error_rms(run, 3, 1.0, 3.0 - H) == pytest.approx(0.02 / math.sqrt(2),
                                                                     rel=1e-12)
    # the sign of the error does not matter, the joint does
    flipped = run_of(t, theta_des3=des, theta3=des + err)
    assert mt.joint_error_rms(flipped, 3, 1.0, 3.0 - H) == pytest.approx(0.02 / math.sqrt(2),
                                                                         rel=1e-12)
    with pytest.raises(KeyError):
        mt.joint_error_rms(run, 2, 1.0, 3.0)


def test_endpoint_error_rms_of_a_circular_deviation():
    """dx = a sin(w t), dz = b (cos(w t) - 1): zero at t = 0 where the static offset is
    taken; |e|^2 = a^2 sin^2 + b^2 (cos - 1)^2 averages to a^2/2 + 3 b^2/2 over whole
    periods."""
    t = grid(4.0)
    w = 2 * math.pi * 2.0
    a, b = 2e-3, 1e-3
    xd, zd = 0.45 + 0.1 * np.cos(0.5 * t), 1.0 + 0.1 * np.sin(0.5 * t)
    run = run_of(t, x_ee_des=xd, z_ee_des=zd,
                 x_ee=xd + 0.004 + a * np.sin(w * t),          # + a static offset
                 z_ee=zd - 0.021 + b * (np.cos(w * t) - 1))
    err = mt.endpoint_error(run)
    assert err[0] == pytest.approx(0.0, abs=1e-15)
    assert mt.endpoint_error_rms(run, 0.0, 4.0 - H) == pytest.approx(
        math.sqrt(a * a / 2 + 1.5 * b * b), rel=1e-12)
    x, z = mt.endpoint_xz(run)
    np.testing.assert_allclose(x - xd, a * np.sin(w * t), atol=1e-15)
    np.testing.assert_allclose(z - zd, b * (np.cos(w * t) - 1), atol=1e-15)


# ---------------------------------------------------------------------------------------------
# Reading runs, and the defaults where a run says little
# ---------------------------------------------------------------------------------------------

def test_a_bare_frame_and_a_stored_run_are_read_with_documented_defaults():
    t = grid(1.0)
    frame = pd.DataFrame({"t": t, "m2": np.sin(t)})
    bare = StoredRun.from_frame("lbl", frame)
    assert (bare.label, bare.status, bare.reason, bare.motion_time) == ("lbl", "ok", "", 0.0)
    assert math.isnan(bare.duration) and dict(bare.config) == {"run": {
        "label": "lbl", "motion_time": 0.0, "duration": bare.config["run"]["duration"]}}
    assert bare.end_time == t[-1] and bare.stop_note == ""
    tagged = StoredRun.from_frame("a", frame, status="unstable", reason="beyond",
                                  motion_time=0.5, duration=2.0)
    assert (tagged.label, tagged.status, tagged.reason, tagged.motion_time,
            tagged.duration) == ("a", "unstable", "beyond", 0.5, 2.0)
    assert tagged.stop_note == f"unstable at t = {t[-1]:.2f} s"
    # a stored run with little metadata: the defaults, and the config's label first
    s = StoredRun(None, {}, frame)
    assert (s.label, s.status, s.reason, s.motion_time) == ("", "ok", "", 0.0)
    assert math.isnan(s.duration)
    meta = {"label": "m", "status": "failed", "reason": "boom",
            "config": {"run": {"label": "run-label", "motion_time": 1.25, "duration": 3.0}}}
    s = StoredRun(None, meta, frame)
    assert (s.label, s.status, s.reason, s.motion_time, s.duration) == (
        "run-label", "failed", "boom", 1.25, 3.0)
    assert s.stop_note == "failed: boom"
    meta["config"]["run"].pop("label")
    assert StoredRun(None, meta, frame).label == "m"
    with pytest.raises(KeyError, match="no column"):
        bare.column("m9")
    empty = StoredRun.from_frame("e", frame.iloc[:0])
    assert math.isnan(empty.end_time) and math.isnan(mt.sample_rate(empty))


def test_reading_noise_of_noise_and_quantisation():
    """Gaussian std and the uniform quantisation error of one LSB = 2 full scale / 2^bits:
    variance LSB^2 / 12; an ideal converter (0 bits) adds nothing."""
    def cfg(**s):
        return {"params": {"sensors": s}}

    assert mt.reading_noise_rms(cfg(position_noise_std=3e-5)) == pytest.approx(3e-5)
    lsb = 2 * 0.05 / 2**12
    assert mt.reading_noise_rms(cfg(adc_bits=12, position_full_scale=0.05)) == pytest.approx(
        lsb / math.sqrt(12))
    assert mt.reading_noise_rms(cfg(adc_bits=12, position_full_scale=0.05,
                                    position_noise_std=3e-5)) == pytest.approx(
        math.hypot(3e-5, lsb / math.sqrt(12)))
    assert mt.reading_noise_rms(cfg(adc_bits=10)) == pytest.approx(2 / 2**10 / math.sqrt(12))
    assert mt.reading_noise_rms({"params": {}}) == 0.0


def test_highpass_of_a_short_signal_removes_only_the_mean():
    x = np.linspace(0.0, 1.0, 17) ** 2
    np.testing.assert_allclose(mt.highpass(x, RATE, 1.0), x - x.mean(), atol=0)
    long = np.linspace(0.0, 1.0, 18) ** 2      # 3 (order + 1) 2 samples: filtered
    assert not np.allclose(mt.highpass(long, RATE, 1.0), long - long.mean())
    assert len(mt.highpass(np.zeros(0), RATE, 1.0)) == 0


def test_an_envelope_exactly_at_the_band_has_settled():
    """"Stays at or below the band": an alternating +-A signal (A a power of two, so its
    32-sample moving RMS is exactly A) is settled from the start for a band of A, and never
    for a band a hair below."""
    t = grid(3.0)
    amp = 2.0 ** -10
    x = amp * np.where(np.arange(len(t)) % 2 == 0, 1.0, -1.0)
    run = run_of(t[:-1], m2=x[:-1])            # an even count: the mean is exactly 0
    env = mt.vibration_envelope(run, "m2", 0.0)[1]
    assert np.nanmax(env) == amp and np.nanmin(env) == amp
    assert mt.settling_time(run, "m2", 0.0, amp) == 0.0
    assert mt.settling_time(run, "m2", 0.0, amp * (1 - 1e-12)) == math.inf
    assert mt.peak_envelope(run, "m2", 0.0) == amp


def test_moving_rms_and_sample_rate_at_their_limits():
    x = np.array([3.0, -4.0, 0.0, 12.0])
    np.testing.assert_array_equal(mt.moving_rms(x, 1), np.abs(x))       # one sample: |x|
    one = mt.moving_rms(x, 4)                                            # exactly one window
    assert np.isnan(one[[0, 1, 3]]).all() and one[2] == pytest.approx(math.sqrt(169 / 4))
    assert np.isnan(mt.moving_rms(x, 5)).all() and np.isnan(mt.moving_rms(x, 0)).all()
    two = run_of(np.array([0.0, 0.25]), m2=np.array([1.0, 2.0]))
    assert mt.sample_rate(two) == 4.0
    assert math.isnan(mt.sample_rate(run_of(np.array([0.0]), m2=np.array([1.0]))))
    short = run_of(grid(0.3), m2=np.ones(len(grid(0.3))))               # < one envelope window
    assert math.isnan(mt.peak_envelope(short, "m2", 0.0))
    ints = run_of(np.array([0.0, 1.0]), m2=np.array([1, 2]))
    assert ints.column("m2").dtype == np.float64


def test_the_noise_floor_is_removed_as_a_variance():
    """Worked example (u = 2^-13 m, every number exact in binary): m2 and m3 alternate +-7 u
    and +-u (RMS about the mean exactly 7 u and u over an even count), the readings' noise std
    is 3 u (``sensors.position_noise_std``, an ideal converter): the residual vibration is
    sqrt((49 + 1) / 2 - 9) u = 4 u, the noise's variance (not its std) removed. At a floor of
    5 u the difference is exactly 0; above it the vibration is clipped at 0 (never NaN)."""
    u = 2.0 ** -13
    t = grid(2.0)[:-1]                                     # 128 samples: an even count
    sign = np.where(np.arange(len(t)) % 2 == 0, 1.0, -1.0)

    def run(noise_std: float) -> StoredRun:
        frame = pd.DataFrame({"t": t, "m2": 7 * u * sign, "m3": -u * sign})   # mean 0
        config = {"params": {"sensors": {"position_noise_std": noise_std, "adc_bits": 0}}}
        return StoredRun.from_frame("x", frame, motion_time=0.0, config=config)

    combined, r2, r3 = mt.residual_vibration(run(3 * u), 0.0, math.inf)
    assert (r2, r3) == (7 * u, u)
    assert combined == 4 * u
    assert mt.residual_vibration(run(5 * u), 0.0, math.inf)[0] == 0.0
    assert mt.residual_vibration(run(6 * u), 0.0, math.inf)[0] == 0.0
    # a property: no noise, nothing removed (the quadrature mean of the sensors' RMS)
    assert mt.residual_vibration(run(0.0), 0.0, math.inf)[0] == 5 * u


def test_the_excitation_reads_its_residual_in_units_of_the_noise_floor():
    """The same worked example through the excitation study's reading: the noise-included RMS
    is 5 u, the floor 3 u (a ratio of 5/3), the noise-removed residual 4 u."""
    from repro.studies.excitation import vibration_to_noise

    u = 2.0 ** -13
    t = grid(2.0)[:-1]
    sign = np.where(np.arange(len(t)) % 2 == 0, 1.0, -1.0)
    frame = pd.DataFrame({"t": t, "m2": 7 * u * sign, "m3": -u * sign})
    config = {"params": {"sensors": {"position_noise_std": 3 * u, "adc_bits": 0}}}
    v = vibration_to_noise(StoredRun.from_frame("x", frame, motion_time=0.0, config=config),
                           window=10.0)
    assert (v["noise_m"], v["residual_raw_m"], v["residual_m"]) == (3 * u, 5 * u, 4 * u)
    assert v["residual_to_noise"] == 5 / 3


# ---------------------------------------------------------------------------------------------
# The shape of an oscillation: frequency, decay rate and the uniform grid they resample on


def test_uniform_length_counts_the_grid_of_the_median_spacing():
    """Span over the median spacing, plus one; 0 for fewer than 2 distinct times; order and
    one odd gap do not change it."""
    assert mt.uniform_length(np.arange(11) * 0.1) == 11
    assert mt.uniform_length(np.array([0.3, 0.0, 0.2, 0.1])) == 4
    # one gap of 3 spacings in 10: the median spacing stays 0.1, the span 1.2 s
    t = np.concatenate([np.arange(6) * 0.1, 0.8 + np.arange(5) * 0.1])
    assert mt.uniform_length(t) == 13
    assert mt.uniform_length(np.array([1.0])) == 0
    assert mt.uniform_length(np.array([2.0, 2.0, 2.0])) == 0
    assert mt.uniform_length(np.array([0.0, 0.1, 0.25])) == 3  # 0.25 / 0.125 + 1


@pytest.mark.parametrize("f", [1.3, 2.28, 3.54, 7.0])
def test_dominant_frequency_of_a_sine_and_its_floor(f):
    """A 20 s sine at f Hz (64 Hz samples) reads f within 0.2 % (Hann window, 8x zero padding,
    parabolic peak); a larger slow component below fmin is ignored; too few samples: NaN."""
    t = np.arange(0, 20, 1 / 64)
    x = np.sin(2 * np.pi * f * t)
    assert mt.dominant_frequency(t, x) == pytest.approx(f, rel=2e-3)
    slow = 5.0 * np.sin(2 * np.pi * 0.2 * t)
    assert mt.dominant_frequency(t, x + slow) == pytest.approx(f, rel=2e-3)
    assert mt.dominant_frequency(t, x + slow, fmin=0.1) == pytest.approx(0.2, rel=2e-2)
    # unevenly sampled: resampled first, the same reading
    keep = np.ones(len(t), bool)
    keep[5::7] = False
    assert mt.dominant_frequency(t[keep], x[keep]) == pytest.approx(f, rel=3e-3)
    assert math.isnan(mt.dominant_frequency(t[:7], x[:7]))
    assert math.isnan(mt.dominant_frequency(t, x, fmin=100.0))  # above Nyquist: no peak


@pytest.mark.parametrize("sigma", [0.2, 0.8, 2.0])
def test_decay_rate_of_a_damped_sine(sigma):
    """exp(-sigma t) sin(2 pi 2.5 t) over 10 s reads sigma within 2 %; its tail of noise-free
    zeros never adds peaks; a constant or too short signal: NaN."""
    t = np.arange(0, 10, 1 / 256)
    x = np.exp(-sigma * t) * np.sin(2 * np.pi * 2.5 * t)
    assert mt.decay_rate(t, x) == pytest.approx(sigma, rel=2e-2)
    # a lower floor keeps more peaks of the same exponential: the same rate
    assert mt.decay_rate(t, x, floor=0.05) == pytest.approx(sigma, rel=2e-2)
    assert math.isnan(mt.decay_rate(t, np.ones_like(t)))
    assert math.isnan(mt.decay_rate(t[:7], x[:7]))


def test_decay_rate_stops_at_the_floor_and_the_noise():
    """Peaks below the floor (a fraction of the largest) end the fit: a decay to 30 % and then
    a constant small ripple reads the decay's rate, not the ripple's zero."""
    t = np.arange(0, 12, 1 / 256)
    sigma = 0.5
    env = np.where(t < 6, np.exp(-sigma * t), np.exp(-sigma * 6) * 0.2)
    x = env * np.sin(2 * np.pi * 2.0 * t)
    assert mt.decay_rate(t, x, floor=0.1) == pytest.approx(sigma, rel=3e-2)
    # with a floor above the ripple but below the decay's last peaks: the same
    assert mt.decay_rate(t, x, floor=0.2) == pytest.approx(sigma, rel=3e-2)


@pytest.mark.parametrize("f", [1.3, 2.2813, 3.54, 7.0])
def test_dominant_frequency_interpolates_between_its_bins(f):
    """The parabolic refinement puts a sine between the zero-padded bins (64/16384 Hz apart
    for 20 s at 64 Hz) to within 1e-5 Hz, also on an offset (the mean is removed first); a
    Nyquist tone's peak in the spectrum's last bin (fmin at Nyquist) is that bin,
    uninterpolated; 8 samples are enough for a reading."""
    t = np.arange(0, 20, 1 / 64)
    x = np.sin(2 * np.pi * f * t)
    assert abs(mt.dominant_frequency(t, x) - f) < 1e-5
    assert abs(mt.dominant_frequency(t, x + 3.0) - f) < 1e-5
    nyquist = np.cos(np.pi * RATE * t)          # (-1)^k: a tone at 32 Hz
    assert mt.dominant_frequency(t, x + nyquist, fmin=32.0) == 32.0
    assert math.isfinite(mt.dominant_frequency(t[:8], x[:8]))


def test_vibration_during_the_motion_removes_the_floor_and_ignores_after_it():
    """Worked example: 10 Hz sines of RMS 7 u and u on m2 and m3 over the motion's 4 s (a 1 Hz
    high-pass passes them, gain 0.99995), three times larger after it (its filter's leak
    across the step is 0.2 %): with a noise std of 3 u
    the vibration during the motion is sqrt((49 + 1) / 2 - 9) u = 4 u; with none 5 u; with
    6 u clipped at 0."""
    u = 2.0 ** -13
    t = np.arange(0.0, 6.0, 1 / 64)
    big = np.where(t < 4.0, 1.0, 3.0)
    s = np.sqrt(2.0) * np.sin(2 * np.pi * 10.0 * t)

    def run(noise_std: float) -> StoredRun:
        frame = pd.DataFrame({"t": t, "m2": 7 * u * big * s,
                              "m3": u * big * np.sqrt(2.0) * np.cos(2 * np.pi * 10.0 * t)})
        config = {"params": {"sensors": {"position_noise_std": noise_std, "adc_bits": 0}}}
        return StoredRun.from_frame("x", frame, motion_time=4.0, config=config)

    assert mt.motion_vibration(run(3 * u)) == pytest.approx(4 * u, rel=5e-3)
    assert mt.motion_vibration(run(0.0)) == pytest.approx(5 * u, rel=5e-3)
    assert mt.motion_vibration(run(6 * u)) == 0.0
