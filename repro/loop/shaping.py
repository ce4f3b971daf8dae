"""Input shapers: shape the motion so it does not excite the platform's modes (issue 26 item 2).

A shaper is a train of impulses (times t_i >= 0, amplitudes A_i summing to 1); the shaped
reference is the designed one convolved with it, theta_s(t) = sum_i A_i theta(t - t_i) (and so
its rates and accelerations), so it starts and ends where the designed one does and lasts the
shaper's duration t_n longer (counted in the move time: ``motion_time``). On a mode of natural
angular frequency w and damping ratio zeta, the residual vibration left by the impulse train
against that of a single unit impulse is (Singer & Seering, ASME JDSMC 112, 1990, eq. 2)

    V(w, zeta) = exp(-zeta w t_n) |sum_i A_i exp(zeta w t_i) exp(j w_d t_i)|,
    w_d = w sqrt(1 - zeta^2)

(:func:`residual`), the shaper's sensitivity curve when taken against w at a fixed design.

- ZV (zero vibration): two impulses half a damped period apart, A = [1, K] / (1 + K),
  K = exp(-zeta pi / sqrt(1 - zeta^2)); V = 0 at the design frequency.
- ZVD (zero vibration and derivative): three impulses over one damped period,
  A = [1, 2K, K^2] / (1 + K)^2; V and dV/dw vanish at the design: wider notch, twice as long.
- EI (extra insensitive, Singhose, Seering & Singer, ASME J. Mech. Des. 1994): three impulses
  over about one period, V = ``tolerance`` (e.g. 5 %) at the design frequency, a local maximum
  there, and zero at two frequencies either side, so V <= tolerance over the whole band between
  them. Closed form for zeta = 0 (A = [(1+V)/4, (1-V)/2, (1+V)/4], t = [0, T/2, T]); for a
  damped mode the four unknowns (A_1, A_3, t_2, t_3) are solved from those four conditions
  (:func:`ei`), started from the closed form with Klipper's damping correction.
- Multi-mode: the convolution of one ZV shaper per mode (Singer & Seering 1990; e.g. Kumar &
  Singh, Automatica 2010): the impulses at all sums of times, the products of amplitudes; it
  nulls every design mode, and its duration is the sum of the half periods.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from repro.model.signals import Reference

#: The shapers by ``trajectories.shaper``.
SHAPERS = ("none", "zv", "zvd", "ei", "multi")


@dataclass(frozen=True)
class Shaper:
    """An impulse train: ``times`` (s, ascending, the first 0) and ``amplitudes`` (sum 1)."""

    name: str
    times: np.ndarray
    amplitudes: np.ndarray

    @property
    def duration(self) -> float:
        """s: how much longer the shaped motion lasts."""
        return float(self.times[-1])


def _k(zeta: float) -> float:
    return math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))


def _damped_period(frequency: float, zeta: float) -> float:
    if not frequency > 0.0 or not 0.0 <= zeta < 1.0:
        raise ValueError(f"shaper: need a frequency > 0 and a damping ratio in [0, 1), got "
                         f"{frequency!r} Hz, {zeta!r}")
    return 1.0 / (frequency * math.sqrt(1.0 - zeta * zeta))


def zv(frequency: float, zeta: float = 0.0) -> Shaper:
    """ZV shaper for a mode of natural frequency ``frequency`` (Hz) and damping ratio ``zeta``."""
    td = _damped_period(frequency, zeta)
    k = _k(zeta)
    return Shaper("zv", np.array([0.0, 0.5 * td]), np.array([1.0, k]) / (1.0 + k))


def zvd(frequency: float, zeta: float = 0.0) -> Shaper:
    """ZVD shaper (one damped period long)."""
    td = _damped_period(frequency, zeta)
    k = _k(zeta)
    return Shaper("zvd", np.array([0.0, 0.5 * td, td]),
                  np.array([1.0, 2.0 * k, k * k]) / (1.0 + k) ** 2)


def residual(shaper: Shaper, frequency: np.ndarray | float, zeta: float = 0.0) -> np.ndarray:
    """V (Singer & Seering 1990): residual vibration amplitude of the shaped impulse on a mode of
    natural frequency ``frequency`` (Hz; an array for a sensitivity curve) and damping ``zeta``,
    relative to the unshaped impulse's."""
    w = 2.0 * math.pi * np.asarray(frequency, dtype=float)[..., None]
    wd = w * math.sqrt(1.0 - zeta * zeta)
    t, a = shaper.times, shaper.amplitudes
    s = np.sum(a * np.exp(zeta * w * (t - t[-1])) * np.exp(1j * wd * t), axis=-1)
    return np.abs(s)


def ei(frequency: float, zeta: float = 0.0, tolerance: float = 0.05) -> Shaper:
    """EI shaper: V = ``tolerance`` at ``frequency`` (Hz), a local maximum there, and V = 0 at one
    frequency below and one above (see the module docstring). Raises ``ValueError`` if the
    conditions cannot be met (``tolerance`` outside (0, 0.3] or a solver failure)."""
    from scipy.optimize import fsolve

    if not 0.0 < tolerance <= 0.3:
        raise ValueError(f"EI shaper: tolerance must be in (0, 0.3], got {tolerance!r}")
    td = _damped_period(frequency, zeta)
    k = _k(zeta)
    v = tolerance
    a0 = np.array([0.25 * (1 + v), 0.5 * (1 - v) * k, 0.25 * (1 + v) * k * k])
    a0 = a0 / a0.sum()  # Klipper's damped EI (klippy/extras/shaper_defs.py), the start
    if zeta == 0.0:
        return Shaper("ei", np.array([0.0, 0.5 * td, td]), a0)
    w0 = 2.0 * math.pi * frequency
    # the undamped EI's zeros: cos(w T / 2) = -(1 - V) / (1 + V)
    x = math.acos(-(1 - v) / (1 + v))
    wl, wh = w0 * x / math.pi, w0 * (2 * math.pi - x) / math.pi

    def complex_sum(p: np.ndarray, w: float) -> complex:
        a1, a3, t2, t3 = p[:4]
        a = np.array([a1, 1.0 - a1 - a3, a3])
        t = np.array([0.0, t2, t3])
        wd = w * math.sqrt(1.0 - zeta * zeta)
        return complex(np.sum(a * np.exp(zeta * w * (t - t3)) * np.exp(1j * wd * t)))

    def equations(p: np.ndarray) -> list[float]:
        lo, hi = complex_sum(p, p[4]), complex_sum(p, p[5])
        h = 1e-4 * w0
        dv = (abs(complex_sum(p, w0 + h)) - abs(complex_sum(p, w0 - h))) / (2 * h)
        return [abs(complex_sum(p, w0)) - v, dv * w0, lo.real, lo.imag, hi.real, hi.imag]

    start = np.array([a0[0], a0[2], 0.5 * td, td, wl, wh])
    sol, info, ok, msg = fsolve(equations, start, full_output=True, xtol=1e-13)
    miss = float(np.max(np.abs(equations(sol))))   # fsolve can converge off a root
    if ok != 1 or miss > 1e-9:
        raise ValueError(f"EI shaper at {frequency:g} Hz, zeta {zeta:g}: its conditions met "
                         f"to {miss:.1e} only (need 1e-9; the solver: {msg.strip()})")
    a1, a3, t2, t3 = sol[:4]
    amps = np.array([a1, 1.0 - a1 - a3, a3])
    if not (np.all(amps > 0) and 0 < t2 < t3):
        raise ValueError(f"EI shaper at {frequency:g} Hz, zeta {zeta:g}: no positive solution")
    return Shaper("ei", np.array([0.0, t2, t3]), amps)


def ei_band(shaper: Shaper, frequency: float, zeta: float = 0.0) -> tuple[float, float]:
    """The EI shaper's band (Hz): its zeros of V next to the design ``frequency``, below and
    above (found on a fine grid and refined by bisection on V's minimum)."""
    from scipy.optimize import minimize_scalar

    out = []
    for lo, hi in ((0.5 * frequency, frequency), (frequency, 1.5 * frequency)):
        grid = np.linspace(lo, hi, 2001)
        i = int(np.argmin(residual(shaper, grid, zeta)))
        a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        r = minimize_scalar(lambda f: float(residual(shaper, f, zeta)), bounds=(a, b),
                            method="bounded", options={"xatol": 1e-12})
        out.append(float(r.x))
    return out[0], out[1]


def convolve(*shapers: Shaper, name: str = "multi") -> Shaper:
    """The convolution of impulse trains: every sum of times, every product of amplitudes
    (impulses at the same time merged)."""
    times, amps = np.zeros(1), np.ones(1)
    for s in shapers:
        times = (times[:, None] + s.times[None, :]).ravel()
        amps = (amps[:, None] * s.amplitudes[None, :]).ravel()
    order = np.argsort(times, kind="stable")
    times, amps = times[order], amps[order]
    keep_t, keep_a = [times[0]], [amps[0]]
    for t, a in zip(times[1:], amps[1:], strict=True):
        if abs(t - keep_t[-1]) < 1e-12:
            keep_a[-1] += a
        else:
            keep_t.append(t)
            keep_a.append(a)
    return Shaper(name, np.array(keep_t), np.array(keep_a))


def multi_mode(frequencies: np.ndarray, zetas: np.ndarray) -> Shaper:
    """One ZV shaper per mode, convolved."""
    return convolve(*(zv(float(f), float(z)) for f, z in zip(frequencies, zetas, strict=True)))


def design_shaper(kind: str, frequencies: np.ndarray, zetas: np.ndarray,
                  tolerance: float = 0.05) -> Shaper | None:
    """The shaper ``kind`` (:data:`SHAPERS`) for the modes ``frequencies`` (Hz) with damping
    ratios ``zetas``: ZV, ZVD and EI on the first mode, multi on all; None for "none"."""
    if kind == "none":
        return None
    f, z = float(frequencies[0]), float(zetas[0])
    if kind == "zv":
        return zv(f, z)
    if kind == "zvd":
        return zvd(f, z)
    if kind == "ei":
        return ei(f, z, tolerance)
    if kind == "multi":
        return multi_mode(np.asarray(frequencies, dtype=float), np.asarray(zetas, dtype=float))
    raise ValueError(f"unknown shaper {kind!r} (known: {', '.join(SHAPERS)})")


# ---------------------------------------------------------------------------------------------
# A shaped trajectory
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ShapedTrajectory:
    """``base`` (a trajectory that starts at rest at t = 0 and holds before it) convolved with
    ``shaper``: sum_i A_i base(max(t - t_i, 0)) for theta, its rate and acceleration. It lasts
    ``base.motion_time + shaper.duration``."""

    base: object
    shaper: Shaper
    _samples: object = field(init=False, repr=False, compare=False, default=None)

    def __call__(self, t: float) -> Reference:
        theta = np.zeros(6)
        rate = np.zeros(6)
        accel = np.zeros(6)
        for ti, ai in zip(self.shaper.times, self.shaper.amplitudes, strict=True):
            r = self.base(max(t - float(ti), 0.0))  # type: ignore[operator]
            theta = theta + ai * r.theta
            rate = rate + ai * r.theta_dot
            accel = accel + ai * r.theta_ddot
        return Reference(theta, rate, accel)

    def samples(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        times = np.atleast_1d(np.asarray(times, dtype=float))
        theta = np.zeros((len(times), 6))
        rate = np.zeros_like(theta)
        accel = np.zeros_like(theta)
        for ti, ai in zip(self.shaper.times, self.shaper.amplitudes, strict=True):
            q, qd, qdd = _sample(self.base, np.maximum(times - ti, 0.0))
            theta += ai * q
            rate += ai * qd
            accel += ai * qdd
        return theta, rate, accel

    @property
    def motion_time(self) -> float:
        """s: the designed motion's end plus the shaper's duration."""
        return float(self.base.motion_time) + self.shaper.duration  # type: ignore[attr-defined]


def _sample(trajectory: object, times: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                            np.ndarray]:
    """theta, theta_dot, theta_ddot (N, 6) of a trajectory at ``times`` (s): vectorised where
    it has ``samples`` (as :func:`repro.loop.trajectories.sample` does; repeated here so that
    the trajectories, which shape their motions with this module, are imported by it, not the
    other way round)."""
    if hasattr(trajectory, "samples"):
        return trajectory.samples(times)  # type: ignore[attr-defined]
    refs = [trajectory(float(t)) for t in times]  # type: ignore[operator]
    return (np.array([r.theta for r in refs]), np.array([r.theta_dot for r in refs]),
            np.array([r.theta_ddot for r in refs]))
