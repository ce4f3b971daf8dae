"""Metrics on stored runs: what the claims (paper section V, III.A) and the comparisons measure.

A run is seen through :class:`StoredRun` (its frame of ``t`` and the signals of
:data:`repro.runs.store.SIGNALS`, its status and the time its trajectory's motion ends). Every
metric
is a plain function of a run and a time window, returns SI units (m, rad, s, Hz, 1/s) and never
simulates. Windows are absolute times ``[start, stop]`` in s (both ends included); the claims
file (:mod:`repro.analysis.claims`) places them relative to the motion's end.

Vibration is read from the rope sensors m1..m3 (eq. 8) as the paper's Fig. 7-9 show it. After
the motion (T1 and T2 both end where they began) the reading's mean over the window is its
settled level, so the residual vibration is the reading minus that mean.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from repro.runs.store import StoredRun

#: Window (s) of the moving RMS used as the vibration envelope: 32 samples at 64 Hz, more than
#: one period of the platform's lowest mode (2.5 Hz, ``repro plant``), so a sinusoid's moving RMS
#: is nearly flat at amplitude / sqrt(2).
ENVELOPE_WINDOW = 0.5


# ---------------------------------------------------------------------------------------------
# Windows and basic signal forms
# ---------------------------------------------------------------------------------------------

def window_mask(t: np.ndarray, start: float, stop: float) -> np.ndarray:
    """Samples with start <= t <= stop (s); a nanosecond of slack absorbs rounding of k Ts."""
    eps = 1e-9
    return (t >= start - eps) & (t <= stop + eps)


def start_value(run: StoredRun, column: str) -> float:
    """The value of ``column`` at t = 0. For a rope reading m1..m3 it is the noise-free reading
    of the platform's pose at t = 0 that the simulation stored with the run
    (``facts.start_readings``: eq. 6 at the true deflection, plus ``sensors.offset``), so that
    one noise sample does not shift the whole curve; else the first stored sample."""
    x = run.column(column)
    if not len(x):
        return math.nan
    start = run.metadata.get("facts", {}).get("start_readings")
    if column in ("m1", "m2", "m3") and start is not None:
        return float(start[int(column[1]) - 1])
    return float(x[0])


def relative_reading(run: StoredRun, column: str) -> np.ndarray:
    """A signal relative to its value at t = 0 (:func:`start_value`, same unit), as Fig. 7-9
    plot the sensors: the start is the closed loop's static equilibrium, so this is the change
    the motion causes."""
    x = run.column(column)
    return x - start_value(run, column) if len(x) else x


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else math.nan


#: The rope sensors the paper's Fig. 7-9 show, whose readings the vibration metric combines.
VIBRATION_SENSORS = ("m2", "m3")


def rms_about_mean(x: np.ndarray) -> float:
    """RMS of ``x`` about its mean (unit of ``x``; NaN if empty): the residual vibration of a
    signal about its settled level."""
    x = np.asarray(x, dtype=float)
    return _rms(x - x.mean()) if len(x) else math.nan


def residual_rms(run: StoredRun, column: str, start: float, stop: float) -> float:
    """RMS (unit of the column, m for m1..m3) of ``column`` about its mean over [start, stop] s:
    the residual vibration about the settled level after the motion (section V, Fig. 7-9)."""
    return rms_about_mean(run.column(column)[window_mask(run.t, start, stop)])


def residual_vibration(run: StoredRun, start: float, stop: float,
                       columns: tuple[str, ...] = VIBRATION_SENSORS) -> tuple[float, ...]:
    """The one vibration metric of the studies (m): the residual RMS of each of ``columns``
    over [start, stop] s (:func:`residual_rms`), combined in quadrature
    sqrt(mean(r_i^2)) with the readings' noise floor (:func:`reading_noise_rms`) removed in
    quadrature (clipped at 0). Returns (combined, r_1, r_2, ...)."""
    r = tuple(residual_rms(run, c, start, stop) for c in columns)
    floor = reading_noise_rms(run.config)
    combined = math.sqrt(max(sum(v * v for v in r) / len(r) - floor**2, 0.0))
    return (combined, *r)


def motion_vibration(run: StoredRun, cutoff: float = 1.0,
                     columns: tuple[str, ...] = VIBRATION_SENSORS) -> float:
    """Vibration during the motion (m): the RMS over [0, motion_time] of each of ``columns``
    high-passed at ``cutoff`` Hz (:func:`oscillation_rms`: the motion's quasi-static sag
    removed, the oscillation kept), combined in quadrature with the noise floor removed in
    quadrature (clipped at 0), as :func:`residual_vibration` combines its window's."""
    r = [oscillation_rms(run, c, 0.0, run.motion_time, cutoff) for c in columns]
    floor = reading_noise_rms(run.config)
    return math.sqrt(max(sum(v * v for v in r) / len(r) - floor**2, 0.0))


def highpass(x: np.ndarray, sample_rate: float, cutoff: float, order: int = 2) -> np.ndarray:
    """Zero-phase Butterworth high-pass (``cutoff`` Hz) of ``x`` sampled at ``sample_rate`` Hz:
    removes the quasi-static, pose-dependent sag so that only oscillation remains."""
    if len(x) < 3 * (order + 1) * 2:
        return x - np.mean(x) if len(x) else x
    from scipy import signal as sps  # imported here: it takes seconds, most commands skip it

    sos = sps.butter(order, cutoff, btype="highpass", fs=sample_rate, output="sos")
    return sps.sosfiltfilt(sos, x)


def sample_rate(run: StoredRun) -> float:
    """The run's sampling rate, Hz (64 Hz in the paper's set-up), from its time column."""
    t = run.t
    if len(t) < 2:
        return math.nan
    return float(1.0 / np.median(np.diff(t)))


def oscillation_rms(run: StoredRun, column: str, start: float, stop: float,
                    cutoff: float = 1.0) -> float:
    """RMS (unit of the column) over [start, stop] s of the column high-passed at ``cutoff`` Hz
    over the whole run (:func:`highpass`): the oscillation during a motion as well as after it.
    The default 1 Hz lies between the trajectories' content (below 1 Hz) and the platform's
    lowest mode (2.5 Hz), as the dampers' own high-pass (``damper.highpass_cutoff``)."""
    x = run.column(column)
    if not len(x):
        return math.nan
    y = highpass(x, sample_rate(run), cutoff)
    return _rms(y[window_mask(run.t, start, stop)])


def moving_rms(x: np.ndarray, samples: int) -> np.ndarray:
    """Centred moving RMS of ``x`` over ``samples`` samples; entry i covers
    x[i - samples//2 : i - samples//2 + samples] and is NaN where that is not inside ``x``."""
    n = len(x)
    out = np.full(n, np.nan)
    if samples < 1 or n < samples:
        return out
    c = np.concatenate([[0.0], np.cumsum(np.square(x))])
    sums = c[samples:] - c[:-samples]          # sums[j] covers x[j : j + samples]
    first = samples // 2
    out[first:first + len(sums)] = np.sqrt(np.maximum(sums, 0.0) / samples)
    return out


def vibration_envelope(run: StoredRun, column: str, start: float,
                       window: float = ENVELOPE_WINDOW) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and moving RMS (unit of the column) of ``column`` about its mean over
    [start, end of the run], from ``start`` on: the decaying amplitude of the residual vibration.
    Entries whose window does not fit in [start, end] are NaN."""
    t = run.t
    mask = t >= start - 1e-9
    x = run.column(column)[mask]
    if not len(x):
        return t[mask], x
    samples = max(1, int(round(window * sample_rate(run))))
    return t[mask], moving_rms(x - x.mean(), samples)


def settling_time(run: StoredRun, column: str, start: float, band: float,
                  window: float = ENVELOPE_WINDOW) -> float:
    """Time (s, after ``start``) from which the vibration envelope (:func:`vibration_envelope`)
    stays at or below ``band`` (unit of the column) to the end of the run: 0 if it never exceeds
    the band, ``inf`` if it still exceeds it at the last defined point (not settled in the run).
    """
    t, env = vibration_envelope(run, column, start, window)
    defined = ~np.isnan(env)
    if not np.any(defined):
        return math.nan
    t, env = t[defined], env[defined]
    above = np.flatnonzero(env > band)
    if not len(above):
        return 0.0
    if above[-1] == len(env) - 1:
        return math.inf
    return float(t[above[-1] + 1] - start)


def peak_envelope(run: StoredRun, column: str, start: float,
                  window: float = ENVELOPE_WINDOW) -> float:
    """Largest value of the vibration envelope from ``start`` on (unit of the column)."""
    env = vibration_envelope(run, column, start, window)[1]
    return float(np.nanmax(env)) if np.any(~np.isnan(env)) else math.nan


def reading_noise_rms(config: Mapping[str, Any]) -> float:
    """Std (m) of one rope-sensor position reading's error for a run's config: the Gaussian
    noise ``sensors.position_noise_std`` and the A/D's uniform quantisation error LSB^2/12
    (:func:`repro.model.sensors.effective_noise_std`); 0 if the config has no sensor parameters."""
    from repro.model.sensors import Adc, effective_noise_std

    sensors = config.get("params", {}).get("sensors", {})
    if not sensors:
        return 0.0
    adc = Adc(int(sensors.get("adc_bits", 0)), float(sensors.get("position_full_scale", 1.0)))
    return effective_noise_std(float(sensors.get("position_noise_std", 0.0)), adc)


# ---------------------------------------------------------------------------------------------
# Tracking
# ---------------------------------------------------------------------------------------------

def joint_error_rms(run: StoredRun, joint: int, start: float, stop: float) -> float:
    """RMS (rad) over [start, stop] s of the tracking error E = theta_des - theta of joint
    ``joint`` (1..6), eq. 2."""
    mask = window_mask(run.t, start, stop)
    err = run.column(f"theta_des{joint}") - run.column(f"theta{joint}")
    return _rms(err[mask])


def joint_error_rms_over(run: StoredRun, joints: tuple[int, ...] = (2, 3),
                         start: float = 0.0, stop: float = math.inf) -> float:
    """RMS (rad) over [start, stop] s and ``joints`` (1..6) together of the tracking error
    E = theta_des - theta (the sweep's and the frontier's joint-2/3 error over the run)."""
    mask = window_mask(run.t, start, stop)
    parts = [(run.column(f"theta_des{j}") - run.column(f"theta{j}"))[mask] for j in joints]
    parts = [p for p in parts if len(p)]
    return _rms(np.concatenate(parts)) if parts else math.nan


def dynamic_joint_error_rms(run: StoredRun, joints: tuple[int, ...] = (2, 3),
                            start: float = 0.0, stop: float = math.inf) -> float:
    """RMS (rad) over [start, stop] s and ``joints`` (1..6) of the dynamic tracking error: E
    minus its value at t = 0, the static offset of the controller's model mismatch at the start
    pose, which a damper leaves as it is (issue 13)."""
    mask = window_mask(run.t, start, stop)
    parts = []
    for j in joints:
        err = run.column(f"theta_des{j}") - run.column(f"theta{j}")
        if len(err):
            parts.append((err - err[0])[mask])
    return _rms(np.concatenate(parts)) if parts else math.nan


def endpoint_xz(run: StoredRun) -> tuple[np.ndarray, np.ndarray]:
    """The true end point's (x, z) in the world frame (m), shifted by its offset from the desired
    one at t = 0: the static sag under the arm's weight (about 2 cm with the reference
    parameters) is there before the motion starts, and the paper's sensors, zeroed at the start,
    do not see it (section V, Fig. 10)."""
    x, z = run.column("x_ee"), run.column("z_ee")
    if not len(x):
        return x, z
    xd, zd = run.column("x_ee_des"), run.column("z_ee_des")
    return x - (x[0] - xd[0]), z - (z[0] - zd[0])


def endpoint_error(run: StoredRun) -> np.ndarray:
    """Distance (m) in the X-Z plane between the desired end point and the true one shifted as
    in :func:`endpoint_xz`, per sample."""
    x, z = endpoint_xz(run)
    if not len(x):
        return x
    return np.hypot(x - run.column("x_ee_des"), z - run.column("z_ee_des"))


def endpoint_error_rms(run: StoredRun, start: float, stop: float) -> float:
    """RMS (m) of :func:`endpoint_error` over [start, stop] s (section V, Fig. 10: end-point
    tracking)."""
    return _rms(endpoint_error(run)[window_mask(run.t, start, stop)])


# ---------------------------------------------------------------------------------------------
# Shape of an oscillation (used to compare with digitized curves, repro.compare)
# ---------------------------------------------------------------------------------------------

def uniform_length(t: np.ndarray) -> int:
    """How many samples the uniform grid of :func:`dominant_frequency` and :func:`decay_rate`
    has for times ``t`` (their span over their median spacing, plus one): what their memory
    grows with (0 for fewer than 2 distinct times)."""
    t = np.sort(np.asarray(t, float))
    if len(t) < 2:
        return 0
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        return 0
    return int(math.floor((t[-1] - t[0]) / dt + 0.5)) + 1


def _uniform(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(t, x) resampled on a uniform grid at the median spacing; returns the spacing too."""
    order = np.argsort(t)
    t, x = np.asarray(t, float)[order], np.asarray(x, float)[order]
    dt = float(np.median(np.diff(t)))
    grid = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    return grid, np.interp(grid, t, x), dt


def dominant_frequency(t: np.ndarray, x: np.ndarray, fmin: float = 0.5) -> float:
    """Frequency (Hz) of the largest peak at or above ``fmin`` Hz of the Hann-windowed
    amplitude spectrum of x (mean removed; zero-padded to 8 times the next power of two of its
    length), refined by parabolic interpolation; x may be unevenly sampled (it is resampled on
    a uniform grid first). A peak is a bin at least as large as its two neighbours (ties: the
    lowest bin). NaN for fewer than 8 samples or no peak. ``fmin`` keeps the motion's own slow
    content (below 1 Hz) out, its peak and the flank of that peak above ``fmin`` both."""
    if len(t) < 8:
        return math.nan
    grid, y, dt = _uniform(t, x)
    y = (y - y.mean()) * np.hanning(len(y))
    nfft = 8 * int(2 ** math.ceil(math.log2(len(y))))   # zero padding: finer bins
    spec = np.abs(np.fft.rfft(y, nfft))
    freqs = np.fft.rfftfreq(nfft, dt)
    # peaks: bins at least as large as both neighbours (the spectrum is even about 0 Hz and
    # about the Nyquist frequency, so an end bin's other neighbour is its mirror); the largest
    # bin at or above fmin may instead lie on the flank of a slow component's peak below it
    left = np.concatenate([spec[1:2], spec[:-1]])
    right = np.concatenate([spec[1:], spec[-2:-1]])
    valid = np.flatnonzero((freqs >= fmin) & (spec >= left) & (spec >= right))
    if not len(valid):
        return math.nan
    k = int(valid[np.argmax(spec[valid])])
    if 0 < k < len(spec) - 1:
        a, b, c = spec[k - 1], spec[k], spec[k + 1]
        den = a - 2 * b + c
        shift = 0.5 * (a - c) / den if den != 0 else 0.0
        return float((k + shift) * (freqs[1] - freqs[0]))
    return float(freqs[k])


def decay_rate(t: np.ndarray, x: np.ndarray, floor: float = 0.1) -> float:
    """Exponential decay rate sigma (1/s) of an oscillation, |x - mean| peaks ~ exp(-sigma t):
    minus the slope of a least-squares line through log(peak) against the peak's time, over the
    consecutive peaks from the largest one on that exceed both ``floor`` times it and three
    times the RMS of the signal's last quarter (where a decayed oscillation leaves only noise;
    later peaks are noise). A damping ratio is sigma / (2 pi f). NaN with fewer than 3 such
    peaks."""
    if len(t) < 8:
        return math.nan
    grid, y, _ = _uniform(t, x)
    y = y - y.mean()
    from scipy import signal as sps

    idx = np.concatenate([sps.find_peaks(y)[0], sps.find_peaks(-y)[0]])
    idx.sort()
    if len(idx) < 3:
        return math.nan
    amp = np.abs(y[idx])
    top = int(np.argmax(amp))
    tail = y[3 * len(y) // 4:]
    limit = max(floor * amp[top], 3.0 * float(np.sqrt(np.mean(tail**2))))
    keep = [top]
    for k in range(top + 1, len(idx)):
        if amp[k] < limit:
            break
        keep.append(k)
    if len(keep) < 3:
        return math.nan
    slope = np.polyfit(grid[idx[keep]], np.log(amp[keep]), 1)[0]
    return float(-slope)
