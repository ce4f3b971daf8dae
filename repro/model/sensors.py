"""The three rope (string-potentiometer) sensors and deflection estimation (paper section IV.A,
eq. 4-12).

Geometry. Sensor i sits at the point (S_xi, 0, S_zi) of platform frame {3} (eq. 4). Its world
position is eq. 6; the platform frame is built so that this is exact::

    0S_i = R_y(-alpha) R_x(-beta) (-S_zi, S_xi, 0) + (0, 0, gamma)

so at rest sensor i is at world (x0, y0) = (-S_zi, S_xi) (eq. 7). The rope sensors hang vertically
from the fixed table and read the z component of 0S_i (eq. 6 exact, eq. 8 linearised).

Order. Deflections are ``delta = [gamma, alpha, beta]`` (m, rad, rad) everywhere, as in eq. 1;
only :func:`design_matrix` keeps eq. 9/10's column order ``[alpha, beta, gamma]``.

Read-out model (what :class:`RopeSensors` simulates, once per 64 Hz sample):

* position ``m_i = ADC(z_i(delta) + offset_i + n_i)``, n_i white Gaussian of std
  ``sensors.position_noise_std``. The readings are zeroed at the calibration pose delta = 0, which
  removes each string pot's mounting offset; ``sensors.offset`` is what remains after zeroing.
* ADC: bipolar, ``adc_bits`` over +-full scale, rounding to the nearest code (zero reads zero,
  quantisation error uniform in +-LSB/2) and clipping at the ends of the range, as a real card
  saturates. ``adc_bits = 0`` is an ideal converter.
* velocity (the paper: "each sensor provides position and velocity information"), selected by
  ``sensors.velocity_source``: ``measured`` = the transducer's own velocity output,
  ``ADC(dz_i/dt + noise)`` on its own range and noise; ``differentiated`` = backward difference
  of the quantised position readings followed by a first-order low-pass (cut-off
  ``sensors.velocity_filter_cutoff``), both discretised at the sample rate.

Estimators (``sensors.estimator``): ``exact`` = eq. 12 (arcsin; needs the paper's layout form
S_x1 = S_z2 = S_z3 = S_x3 = 0), ``newton`` = the exact inverse of eq. 6 for any layout (Newton
from the linear estimate), ``linear`` = the inverse of A (eq. 9), ``true`` = bypass the sensors.
Rates: the exact estimators invert the reading Jacobian at the estimated pose,
``delta_dot = J(delta)^-1 m_dot`` (eq. 6 differentiated); ``linear`` uses ``A^-1 m_dot``.

Bad layouts and unreachable readings raise :class:`LayoutError` / :class:`EstimationError`
(both ``ValueError``), with a one-line message; no estimator returns NaN.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from repro.model.memo import Memo
from repro.model.params import Params, ParamsError, Sensors

#: Names of the deflection components, in the code's order (eq. 1).
DELTA_NAMES = ("gamma", "alpha", "beta")
#: Units of the deflection components.
DELTA_UNITS = ("m", "rad", "rad")
#: Estimators selectable in ``sensors.estimator``.
ESTIMATORS = ("exact", "newton", "linear", "true")

# Numerical tolerances (not physical parameters).
_ZERO_TOL = 1e-12        # m: a coordinate this small counts as zero for eq. 12's layout form
_COLLINEAR_TOL = 1e-9    # triangle area / longest side^2 below this: the sensors are collinear
_MAX_COND = 1e12         # cond(A) above this: A is numerically singular
_NEWTON_TOL = 1e-13      # relative step size at which Newton has converged
_NEWTON_MAX_ITER = 30
_NOISE_BLOCK = 64        # noise rows drawn from the generator at a time (not a parameter:
#                          the readings are the same for any block size)


class SensorError(ValueError):
    """Sensing failed: a bad layout or readings no platform pose can produce (one-line message)."""


class LayoutError(SensorError, ParamsError):
    """The sensor layout cannot be used (collinear sensors, singular A, wrong form for eq. 12).

    Also a :class:`~repro.model.params.ParamsError`, because a layout is normally a parameter value
    (``sensors.sx``, ``sensors.sz``), so the CLI reports it as bad input.
    """


class EstimationError(SensorError):
    """The readings cannot be inverted (arcsin argument out of range, Newton not converging)."""


def _fmt(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in np.asarray(v, dtype=float).ravel()) + "]"


@dataclass(frozen=True)
class Layout:
    """Positions of the three sensors in platform frame {3} (eq. 4), m.

    ``sx[i]``, ``sz[i]`` are S_x(i+1), S_z(i+1). Construction only checks shapes and finiteness;
    :meth:`check` rejects layouts from which the deflections cannot be recovered.
    """

    sx: np.ndarray
    sz: np.ndarray

    def __post_init__(self) -> None:
        for name in ("sx", "sz"):
            try:
                arr = np.array(getattr(self, name), dtype=float)
            except (TypeError, ValueError):
                raise LayoutError(f"sensors.{name}: expected 3 numbers") from None
            if arr.shape != (3,):
                raise LayoutError(f"sensors.{name}: expected 3 numbers, got shape {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise LayoutError(f"sensors.{name}: must be finite, got {_fmt(arr)}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def from_config(cls, config: Sensors) -> Layout:
        """The layout of a ``sensors`` parameter group."""
        return cls(config.sx, config.sz)

    @classmethod
    def paper(cls, sz1: float, sx2: float) -> Layout:
        """The paper's optimal form S_x1 = S_z2 = S_z3 = S_x3 = 0 (section IV.A), m."""
        return cls([0.0, sx2, 0.0], [sz1, 0.0, 0.0])

    def scaled(self, factor: float) -> Layout:
        """The same layout with lengths multiplied by ``factor`` (e.g. 1000: m -> mm)."""
        return Layout(self.sx * factor, self.sz * factor)

    def is_paper_form(self) -> bool:
        """True if S_x1 = S_z2 = S_z3 = S_x3 = 0 and S_z1, S_x2 != 0 (eq. 11-12 apply)."""
        zeros = np.abs([self.sx[0], self.sz[1], self.sz[2], self.sx[2]])
        return bool(np.all(zeros <= _ZERO_TOL) and abs(self.sz[0]) > _ZERO_TOL
                    and abs(self.sx[1]) > _ZERO_TOL)

    def rest_positions(self) -> np.ndarray:
        """World (x0, y0) of each sensor with the platform at rest, shape (3, 2), m (eq. 7)."""
        return np.column_stack([-self.sz, self.sx])

    def check(self) -> None:
        """Raise :class:`LayoutError` unless the three sensors determine gamma, alpha, beta."""
        if self.__dict__.get("_valid"):  # the layout is immutable: check it once
            return
        p = np.column_stack([self.sz, self.sx])
        sides = [np.sum((p[i] - p[j]) ** 2) for i, j in ((0, 1), (1, 2), (0, 2))]
        longest = max(sides)
        # det A = twice the signed area of the sensors' triangle (eq. 10): collinear <=> singular.
        area = 0.5 * abs(np.linalg.det(design_matrix(self)))
        if longest == 0.0 or area <= _COLLINEAR_TOL * longest:
            raise LayoutError(f"sensors.sx, sensors.sz: the three sensors are collinear "
                              f"(sx = {_fmt(self.sx)} m, sz = {_fmt(self.sz)} m), so A of eq. 10 "
                              f"is singular and the deflections cannot be recovered")
        cond = condition_number(self)
        if cond > _MAX_COND:
            raise LayoutError(f"sensors.sx, sensors.sz: A of eq. 10 is numerically singular "
                              f"(cond = {cond:.3g}) for sx = {_fmt(self.sx)} m, "
                              f"sz = {_fmt(self.sz)} m")
        object.__setattr__(self, "_valid", True)


# ---------------------------------------------------------------------------------------------
# Readings (eq. 6-8) and the matrix A (eq. 10)


def _split(delta: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    d = np.asarray(delta, dtype=float)
    if d.shape[-1:] != (3,):
        raise SensorError(f"deflections must have a last axis of length 3 [gamma, alpha, beta], "
                          f"got shape {d.shape}")
    return d[..., 0:1], d[..., 1:2], d[..., 2:3]


def sensor_positions(layout: Layout, delta: Any) -> np.ndarray:
    """World position of each sensor point, eq. 6, shape (..., 3 sensors, 3 xyz), m.

    ``delta`` = [gamma, alpha, beta] (m, rad, rad), any leading shape.
    """
    g, a, b = _split(delta)
    sx, sz = layout.sx, layout.sz
    x = np.sin(a) * np.sin(b) * sx - np.cos(a) * sz
    y = np.cos(b) * sx + np.zeros_like(a)  # broadcast to the leading shape
    z = -np.cos(a) * np.sin(b) * sx - np.sin(a) * sz + g
    return np.stack([x, y, z], axis=-1)


def exact_readings(layout: Layout, delta: Any) -> np.ndarray:
    """Noise-free readings m_i = z of eq. 6, shape (..., 3), m."""
    g, a, b = _split(delta)
    return -np.cos(a) * np.sin(b) * layout.sx - np.sin(a) * layout.sz + g


def linear_readings(layout: Layout, delta: Any) -> np.ndarray:
    """Small-deflection readings of eq. 8, m_i = -S_zi alpha - S_xi beta + gamma, m."""
    g, a, b = _split(delta)
    return -layout.sz * a - layout.sx * b + g


def readings_jacobian(layout: Layout, delta: Any) -> np.ndarray:
    """dm/d delta of eq. 6, shape (..., 3 readings, 3 [gamma, alpha, beta]) (1, m/rad, m/rad).

    At delta = 0 it equals A of eq. 10 with its columns reordered to [gamma, alpha, beta].
    """
    g, a, b = _split(delta)
    sx, sz = layout.sx, layout.sz
    ca = np.cos(a)
    jac = np.empty(a.shape[:-1] + (3, 3))
    jac[..., 0] = 1.0
    jac[..., 1] = np.sin(a) * np.sin(b) * sx - ca * sz
    jac[..., 2] = -ca * np.cos(b) * sx
    return jac


def exact_reading_rates(layout: Layout, delta: Any, delta_dot: Any) -> np.ndarray:
    """Noise-free dm/dt = J(delta) delta_dot (eq. 6 differentiated), shape (..., 3), m/s."""
    jac = readings_jacobian(layout, delta)
    return np.einsum("...ij,...j->...i", jac, np.asarray(delta_dot, dtype=float))


def design_matrix(layout: Layout) -> np.ndarray:
    """A of eq. 10 (columns in eq. 9's order [alpha, beta, gamma]): rows [-S_zi, -S_xi, 1]."""
    return np.column_stack([-layout.sz, -layout.sx, np.ones(3)])


def condition_number(layout: Layout, length_scale: float = 1.0, angle_scale: float = 1.0) -> float:
    """2-norm condition number of A (eq. 10); ``inf`` for a singular A.

    ``length_scale`` is the length unit's size in m^-1 (1: m, 1000: mm) and ``angle_scale`` the
    angle unit's size in rad^-1 (1: rad, 180/pi: deg): cond(A) depends on both (section IV.A).
    """
    a = design_matrix(layout.scaled(length_scale))
    # A in other units: lengths scale the S entries, angle units scale alpha and beta's columns.
    a[:, :2] /= angle_scale
    s = np.linalg.svd(a, compute_uv=False)
    return float(s[0] / s[2]) if s[2] > 0.0 else math.inf


def _reorder(x_abg: np.ndarray) -> np.ndarray:
    """[alpha, beta, gamma] (eq. 9) -> [gamma, alpha, beta]."""
    return x_abg[..., [2, 0, 1]]


# ---------------------------------------------------------------------------------------------
# Estimators


def _readings(m: Any, name: str = "readings") -> np.ndarray:
    arr = np.asarray(m, dtype=float)
    if arr.shape[-1:] != (3,):
        raise SensorError(f"{name} must have a last axis of length 3, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise EstimationError(f"{name} are not finite: {_fmt(arr.reshape(-1)[:6])}")
    return arr


def estimate_linear(layout: Layout, m: Any) -> np.ndarray:
    """delta = [gamma, alpha, beta] from readings m by the inverse of A (eq. 9), any layout."""
    layout.check()
    inv = np.linalg.inv(design_matrix(layout))
    return _reorder(_readings(m) @ inv.T)


def rates_linear(layout: Layout, m_dot: Any) -> np.ndarray:
    """delta_dot from reading rates by A^-1 (eq. 9 differentiated), m/s, rad/s, rad/s."""
    return estimate_linear(layout, _readings(m_dot, "reading rates"))


def _check_arcsin(arg: np.ndarray, what: str) -> None:
    bad = ~(np.abs(arg) <= 1.0)
    if np.any(bad):
        worst = float(np.asarray(arg)[bad].flat[0])
        raise EstimationError(f"eq. 12: the arcsin argument {what} = {worst:.6g} is outside "
                              f"[-1, 1]; no platform pose gives these readings")


def estimate_eq12(layout: Layout, m: Any) -> np.ndarray:
    """delta from readings by eq. 12 (exact for eq. 6), for the paper's layout form only.

    gamma = m3, alpha = asin((m3 - m1)/S_z1), beta = asin((gamma - m2)/(S_x2 cos alpha)).
    """
    if not layout.is_paper_form():
        raise LayoutError(f"sensors.sx, sensors.sz: eq. 12 needs the paper's layout form "
                          f"Sx1 = Sz2 = Sz3 = Sx3 = 0 with Sz1, Sx2 != 0, got sx = "
                          f"{_fmt(layout.sx)} m, sz = {_fmt(layout.sz)} m (use the 'newton' "
                          f"or 'linear' estimator)")
    m = _readings(m)
    return np.stack(_eq12(m[..., 0], m[..., 1], m[..., 2], layout.sz[0], layout.sx[1],
                          _checked_arcsin, np.cos), axis=-1)


def _checked_arcsin(arg: np.ndarray, what: str) -> np.ndarray:
    _check_arcsin(arg, what)
    return np.arcsin(arg)


def _eq12(m1: Any, m2: Any, m3: Any, sz1: float, sx2: float,
          asin: Callable[[Any, str], Any], cos: Callable[[Any], Any]) -> tuple[Any, Any, Any]:
    """Eq. 12, the one implementation, on arrays (``asin`` = :func:`_checked_arcsin`,
    ``cos`` = ``np.cos``) or on one sample's floats (:func:`_asin1`, ``math.cos``):
    gamma = m3, alpha = asin((m3 - m1)/S_z1), beta = asin((gamma - m2)/(S_x2 cos alpha)).
    ``asin`` raises :class:`EstimationError` outside [-1, 1]."""
    gamma = m3
    alpha = asin((m3 - m1) / sz1, "(m3 - m1)/Sz1")
    cos_a = cos(alpha)
    zero = cos_a == 0.0  # a bool for one sample's floats: np.any on it costs ~15 us a sample
    if zero if isinstance(zero, bool) else np.any(zero):
        raise EstimationError("eq. 12: alpha = +-90 deg, beta is undetermined")
    return gamma, alpha, asin((gamma - m2) / (sx2 * cos_a), "(gamma - m2)/(Sx2 cos alpha)")


def estimate_newton(layout: Layout, m: Any) -> np.ndarray:
    """delta from readings by solving eq. 6 exactly (Newton from the eq. 9 estimate), any layout.

    Keeps the principal branch |alpha|, |beta| < 90 deg, the branch eq. 12's arcsin returns.
    """
    m = _readings(m)
    x = estimate_linear(layout, m)
    for _ in range(_NEWTON_MAX_ITER):
        r = exact_readings(layout, x) - m
        try:
            dx = np.linalg.solve(readings_jacobian(layout, x), r[..., None])[..., 0]
        except np.linalg.LinAlgError:
            raise EstimationError("exact estimate: the reading Jacobian of eq. 6 is singular at "
                                  "the current pose (tilt of 90 deg?)") from None
        x = x - dx
        if not np.all(np.isfinite(x)) or np.any(np.abs(x[..., 1:]) >= math.pi / 2):
            break
        if np.all(np.abs(dx) <= _NEWTON_TOL * (1.0 + np.abs(x))):
            return x
    raise EstimationError("exact estimate: no platform pose with |alpha|, |beta| < 90 deg "
                          "reproduces these readings (Newton on eq. 6 did not converge)")


def rates_exact(layout: Layout, delta: Any, m_dot: Any) -> np.ndarray:
    """delta_dot = J(delta)^-1 m_dot at the estimated pose (eq. 6 differentiated)."""
    layout.check()
    m_dot = _readings(m_dot, "reading rates")
    try:
        return np.linalg.solve(readings_jacobian(layout, delta), m_dot[..., None])[..., 0]
    except np.linalg.LinAlgError:
        raise EstimationError("rate estimate: the reading Jacobian of eq. 6 is singular at the "
                              "estimated pose") from None


def estimate(layout: Layout, m: Any, m_dot: Any, method: str) -> tuple[np.ndarray, np.ndarray]:
    """(delta, delta_dot) from position and rate readings by ``method`` (exact/newton/linear)."""
    if method == "linear":
        return estimate_linear(layout, m), rates_linear(layout, m_dot)
    if method == "exact":
        delta = estimate_eq12(layout, m)
    elif method == "newton":
        delta = estimate_newton(layout, m)
    else:
        raise SensorError(f"unknown estimator {method!r} (known: exact, newton, linear)")
    return delta, rates_exact(layout, delta, m_dot)


# ---------------------------------------------------------------------------------------------
# Noise and A/D conversion


@dataclass(frozen=True)
class Adc:
    """Bipolar A/D channel: ``bits`` over +-``full_scale``; ``bits = 0`` is ideal."""

    bits: int
    full_scale: float

    @property
    def step(self) -> float:
        """One LSB in the channel's unit (0 for an ideal converter)."""
        return 0.0 if self.bits == 0 else 2.0 * self.full_scale / 2**self.bits

    def at_full_scale(self, readings: np.ndarray) -> np.ndarray:
        """Which converted ``readings`` sit on the lowest or highest code (-full_scale or
        full_scale - LSB): clipped, or indistinguishable from clipped. All False if ideal."""
        r = np.asarray(readings, dtype=float)
        if self.bits == 0:
            return np.zeros(r.shape, dtype=bool)
        half_lsb = 0.5 * self.step
        return (r <= -self.full_scale + half_lsb) | (r >= self.full_scale - self.step - half_lsb)

    def convert(self, x: np.ndarray) -> np.ndarray:
        """Round to the nearest code and clip to the range [-full_scale, full_scale - LSB]."""
        if self.bits == 0:
            return np.asarray(x, dtype=float)
        half = 2 ** (self.bits - 1)
        code = np.clip(np.round(np.asarray(x) / self.step), -half, half - 1)
        return code * self.step


def corrupt(x: np.ndarray, rng: np.random.Generator, noise_std: float, adc: Adc,
            offset: Any = 0.0) -> np.ndarray:
    """``adc(x + offset + noise_std * N(0, 1))``; always draws one normal per element."""
    x = np.asarray(x, dtype=float)
    # Draw even when noise_std = 0 so that the generator's stream does not depend on it.
    noise = rng.standard_normal(x.shape)
    return adc.convert(x + offset + noise_std * noise)


def effective_noise_std(noise_std: float, adc: Adc) -> float:
    """Std of one reading's error: Gaussian noise plus uniform quantisation error LSB^2/12."""
    return math.sqrt(noise_std**2 + adc.step**2 / 12.0)


# ---------------------------------------------------------------------------------------------
# The sampled sensor system used by the closed loop


@dataclass(frozen=True)
class Readings:
    """One sample: rope readings ``m`` (m) and rates ``m_dot`` (m/s), sensors 1-3.

    ``delta`` and ``delta_dot`` are the true deflections they were read from, kept for logging
    and for the ``true`` estimator; controllers must not use them otherwise.
    """

    m: np.ndarray
    m_dot: np.ndarray
    delta: np.ndarray
    delta_dot: np.ndarray


# Single-sample kernels on plain floats: numpy's per-call overhead on 3-vectors would dominate
# a closed loop that must run much faster than real time. They compute the same equations as
# the vectorised functions above (the tests compare them). The 64 Hz loop runs their compiled
# twins (repro.model.sensor_kernel, the same numbers) where the configuration has one; these
# serve the other configurations and raise the errors with their messages.


def _z1(sx: tuple[float, ...], sz: tuple[float, ...], g: float, a: float,
        b: float) -> list[float]:
    ca_sb, sa = math.cos(a) * math.sin(b), math.sin(a)
    return [g - ca_sb * sx[i] - sa * sz[i] for i in range(3)]


def _jac1(sx: tuple[float, ...], sz: tuple[float, ...], a: float,
          b: float) -> list[list[float]]:
    ca, sa, sb, cb = math.cos(a), math.sin(a), math.sin(b), math.cos(b)
    return [[1.0, sa * sb * sx[i] - ca * sz[i], -ca * cb * sx[i]] for i in range(3)]


def _solve1(j: list[list[float]], r: list[float], what: str) -> list[float]:
    """Solve the 3x3 system j x = r (Cramer's rule)."""
    (a, b, c), (d, e, f), (g, h, k) = j
    co = (e * k - f * h, f * g - d * k, d * h - e * g)
    det = a * co[0] + b * co[1] + c * co[2]
    if det == 0.0 or not math.isfinite(det):
        raise EstimationError(f"{what}: the reading Jacobian of eq. 6 is singular at the "
                              f"estimated pose")
    r0, r1, r2 = r
    x0 = r0 * co[0] + r1 * (c * h - b * k) + r2 * (b * f - c * e)
    x1 = r0 * co[1] + r1 * (a * k - c * g) + r2 * (c * d - a * f)
    x2 = r0 * co[2] + r1 * (b * g - a * h) + r2 * (a * e - b * d)
    return [x0 / det, x1 / det, x2 / det]


def _asin1(arg: float, what: str) -> float:
    if not abs(arg) <= 1.0:
        raise EstimationError(f"eq. 12: the arcsin argument {what} = {arg:.6g} is outside "
                              f"[-1, 1]; no platform pose gives these readings")
    return math.asin(arg)


def _map(f: Callable[[float], float], v: np.ndarray) -> np.ndarray:
    """``f`` (a ``math`` function) on every element: the loop's libm results, which numpy's
    own vectorised transcendental functions need not reproduce to the last bit."""
    return np.fromiter(map(f, v.tolist()), dtype=float, count=len(v))


def _asin_many(arg: np.ndarray, what: str) -> np.ndarray:
    """:func:`_asin1` on an array (same check, same ``math.asin``)."""
    bad = ~(np.abs(arg) <= 1.0)
    if np.any(bad):
        _asin1(float(arg[np.flatnonzero(bad)[0]]), what)
    return _map(math.asin, arg)


def _convert_many(x: np.ndarray, adc: Adc) -> np.ndarray:
    """:meth:`RopeSensors._convert` on (N, 3) readings (round half to even, then clip), to
    the bit: + 0.0 makes a code of zero +0.0, as Python's int 0 is (rint gives -0.0 for
    -0.3, and -0.0 times the LSB stays -0.0)."""
    if adc.bits == 0:
        return x
    half = 2 ** (adc.bits - 1)
    return (np.clip(np.rint(x / adc.step), -half, half - 1) + 0.0) * adc.step


def _solve_many(a_: np.ndarray, b_: np.ndarray, sx: tuple[float, ...], sz: tuple[float, ...],
                r: np.ndarray) -> np.ndarray:
    """:func:`_solve1` of :func:`_jac1` at each row's (alpha, beta) for rates ``r`` (N, 3),
    with the same operations in the same order."""
    ca, sa, sb, cb = _map(math.cos, a_), _map(math.sin, a_), _map(math.sin, b_), _map(math.cos, b_)
    rows = [(1.0, sa * sb * sx[i] - ca * sz[i], -ca * cb * sx[i]) for i in range(3)]
    (a, b, c), (d, e, f), (g, h, k) = rows
    co = (e * k - f * h, f * g - d * k, d * h - e * g)
    det = a * co[0] + b * co[1] + c * co[2]
    if np.any((det == 0.0) | ~np.isfinite(det)):
        raise EstimationError("rate estimate: the reading Jacobian of eq. 6 is singular at the "
                              "estimated pose")
    r0, r1, r2 = r[:, 0], r[:, 1], r[:, 2]
    x0 = r0 * co[0] + r1 * (c * h - b * k) + r2 * (b * f - c * e)
    x1 = r0 * co[1] + r1 * (a * k - c * g) + r2 * (c * d - a * f)
    x2 = r0 * co[2] + r1 * (b * g - a * h) + r2 * (a * e - b * d)
    return np.column_stack([x0 / det, x1 / det, x2 / det])


#: Checked layouts by their coordinates (immutable; a layout that fails is not kept).
_LAYOUTS = Memo("sensors.layouts", size=16)


def _checked_layout(config: Sensors) -> Layout:
    """The layout of ``config`` (sensors.sx, sensors.sz), checked (:meth:`Layout.check`),
    once per thread for the same coordinates."""
    def build() -> Layout:
        layout = Layout.from_config(config)
        layout.check()
        return layout

    try:
        sx, sz = np.asarray(config.sx, dtype=float), np.asarray(config.sz, dtype=float)
    except (TypeError, ValueError):
        return build()  # raises the layout's own error
    return _LAYOUTS.get((sx.shape, sx.tobytes(), sz.shape, sz.tobytes()), build)


class RopeSensors:
    """The three rope sensors on the card, sampled once per control period (64 Hz).

    Call :meth:`reset` at the start of a run (restarts the seeded noise and the velocity
    filter), then once per sample ``readings = read(delta, delta_dot)`` and
    ``delta_hat, delta_dot_hat = estimate(readings)``. Same seed, same readings.
    """

    def __init__(self, config: Sensors, sample_rate: float, seed: int | None = None) -> None:
        self.config = config
        self.layout = _checked_layout(config)
        if config.estimator == "exact" and not self.layout.is_paper_form():
            estimate_eq12(self.layout, np.zeros(3))  # raises the LayoutError explaining why
        if config.estimator not in ESTIMATORS:
            raise SensorError(f"sensors.estimator: unknown {config.estimator!r}")
        if not sample_rate > 0:
            raise SensorError(f"sample rate must be > 0 Hz, got {sample_rate!r}")
        self.sample_time = 1.0 / sample_rate
        self.seed = config.seed if seed is None else seed
        self.position_adc = Adc(config.adc_bits, config.position_full_scale)
        self.velocity_adc = Adc(config.adc_bits, config.velocity_full_scale)
        # (bits, half range in codes, LSB) of each converter, for the per-sample _convert
        self._position_codes = (config.adc_bits, 2 ** (config.adc_bits - 1) if config.adc_bits
                                else 0, self.position_adc.step)
        self._velocity_codes = (config.adc_bits, 2 ** (config.adc_bits - 1) if config.adc_bits
                                else 0, self.velocity_adc.step)
        # Exact discretisation of the first-order lag 1/(tau s + 1) for a signal held over Ts.
        self._lag = 1.0 - math.exp(-2.0 * math.pi * config.velocity_filter_cutoff
                                   * self.sample_time)
        self._sx = tuple(float(v) for v in self.layout.sx)
        self._sz = tuple(float(v) for v in self.layout.sz)
        self._offset = tuple(float(v) for v in config.offset)
        # eq. 9 inverse with its rows reordered to [gamma, alpha, beta]
        inv = np.linalg.inv(design_matrix(self.layout))[[2, 0, 1]]
        self._inv = tuple(tuple(float(v) for v in row) for row in inv)
        # the compiled kernels (repro.model.sensor_kernel) of the loop's two per-sample calls,
        # where the configuration has one: measured velocities, the exact estimator
        from repro.model import sensor_kernel as kernel

        consts = np.zeros(kernel.K_SIZE)
        consts[kernel.K_SX:kernel.K_SX + 3] = self._sx
        consts[kernel.K_SZ:kernel.K_SZ + 3] = self._sz
        consts[kernel.K_OFF:kernel.K_OFF + 3] = self._offset
        consts[kernel.K_POS_STD] = config.position_noise_std
        consts[kernel.K_VEL_STD] = config.velocity_noise_std
        for at, (bits, half, step) in ((kernel.K_POS_ADC, self._position_codes),
                                       (kernel.K_VEL_ADC, self._velocity_codes)):
            consts[at:at + 4] = (bits, -half, half - 1, step)
        self._kernel_consts = consts
        self._kernel_out = np.empty(6)
        self._read_kernel = (kernel.read_measured if config.velocity_source == "measured"
                             else None)
        self._estimate_kernel = kernel.estimate_exact if config.estimator == "exact" else None
        self._measure_kernel = (kernel.measure_exact if self._read_kernel is not None
                                and self._estimate_kernel is not None else None)
        self._measure_run_kernel = (kernel.measure_exact_run if self._measure_kernel is not None
                                    else None)
        self.reset()

    @classmethod
    def from_params(cls, params: Params, seed: int | None = None) -> RopeSensors:
        """Sensors of a parameter set, sampled at ``simulation.sample_rate``."""
        return cls(params.sensors, params.simulation.sample_rate, seed)

    def reset(self) -> None:
        """Restart the noise generator from the seed and clear the differentiator."""
        self._rng = np.random.default_rng(self.seed)
        # rows of 6 normals drawn ahead from the generator, a block at a time (:meth:`_read1`),
        # and the index of the next row to use
        self._noise = np.empty((0, 6))
        self._noise_next = 0
        self._previous_m: list[float] | None = None
        self._velocity = [0.0, 0.0, 0.0]

    def warm_kernels(self) -> None:
        """Load (or compile) the compiled kernels now, on scratch numbers, leaving the sensors'
        state as it is: for a loop on a clock (repro.loop.realtime), whose first sample must
        not wait for numba."""
        scratch = np.empty(6)
        if self._read_kernel is not None:
            self._read_kernel(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, self._kernel_consts, np.zeros(6),
                              scratch)
        if self._estimate_kernel is not None:
            self._estimate_kernel(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, self._kernel_consts, scratch)

    def _noise_rows(self, n: int) -> np.ndarray:
        """The next ``n`` rows (n, 6) of the noise stream, the rows drawn ahead first: the
        generator's stream is the same whether it is drawn 6 or 6 N normals at a time."""
        take = min(n, len(self._noise) - self._noise_next)
        head = self._noise[self._noise_next:self._noise_next + take]
        self._noise_next += take
        return np.concatenate([head, self._rng.standard_normal((n - take, 6))])

    def _next_noise_row(self) -> np.ndarray:
        """The next row (6,) of the noise stream, not yet taken (the caller advances
        ``_noise_next`` once it uses it): drawn _NOISE_BLOCK rows at a time, one generator
        call a second of samples, not one a sample."""
        if self._noise_next == len(self._noise):
            self._noise = self._rng.standard_normal((_NOISE_BLOCK, 6))
            self._noise_next = 0
        return self._noise[self._noise_next]

    def _noise_row(self) -> np.ndarray:
        """The next row (6,) of the noise stream, taken (one a sample, whatever is used)."""
        row = self._next_noise_row()
        self._noise_next += 1
        return row

    def read(self, delta: Any, delta_dot: Any) -> Readings:
        """Sample the sensors at the true deflections ``delta`` (m, rad, rad) and rates."""
        delta = np.array(delta, dtype=float)
        delta_dot = np.array(delta_dot, dtype=float)
        if delta.shape != (3,) or delta_dot.shape != (3,):
            raise SensorError(f"read: delta and delta_dot must have shape (3,), got "
                              f"{delta.shape} and {delta_dot.shape}")
        m, m_dot = self._read1(delta.tolist(), delta_dot.tolist())
        return Readings(m=np.array(m), m_dot=np.array(m_dot), delta=delta, delta_dot=delta_dot)

    def _read1(self, d: list[float], rates: list[float]) -> tuple[list[float], list[float]]:
        """:meth:`read` on one sample's plain floats: (m, m_dot) as lists. Written out for the
        64 Hz loop: the floating-point operations of :func:`_z1`, :func:`_jac1` and a
        ``sum`` over the Jacobian's rows, in their order (the tests compare them)."""
        g, a, b = d
        r0, r1, r2 = rates
        isfinite = math.isfinite
        # a finite sum has finite terms (a sum that overflows gets the full check)
        if not isfinite(g + a + b + r0 + r1 + r2) and not (
                isfinite(g) and isfinite(a) and isfinite(b) and isfinite(r0)
                and isfinite(r1) and isfinite(r2)):
            raise SensorError(f"read: non-finite deflections {_fmt(np.array(d))}, "
                              f"{_fmt(np.array(rates))}")
        c = self.config
        sx, sz, off = self._sx, self._sz, self._offset
        ca, sa, sb, cb = math.cos(a), math.sin(a), math.sin(b), math.cos(b)
        ca_sb, sa_sb, ca_cb = ca * sb, sa * sb, -ca * cb
        # One row of 6 normals per sample (positions, then velocities), whatever is used
        n0, n1, n2, n3, n4, n5 = self._noise_row().tolist()
        pos_std = c.position_noise_std
        m = self._convert([g - ca_sb * sx[0] - sa * sz[0] + off[0] + pos_std * n0,
                           g - ca_sb * sx[1] - sa * sz[1] + off[1] + pos_std * n1,
                           g - ca_sb * sx[2] - sa * sz[2] + off[2] + pos_std * n2],
                          self._position_codes)
        if c.velocity_source == "measured":
            # zdot_i = sum(J_i . rates): 0 + 1.0 r0 + J_i1 r1 + J_i2 r2, as sum() adds them
            vel_std = c.velocity_noise_std
            m_dot = self._convert(
                [0.0 + r0 + (sa_sb * sx[0] - ca * sz[0]) * r1 + (ca_cb * sx[0]) * r2
                 + vel_std * n3,
                 0.0 + r0 + (sa_sb * sx[1] - ca * sz[1]) * r1 + (ca_cb * sx[1]) * r2
                 + vel_std * n4,
                 0.0 + r0 + (sa_sb * sx[2] - ca * sz[2]) * r1 + (ca_cb * sx[2]) * r2
                 + vel_std * n5], self._velocity_codes)
        else:
            # Backward difference (zero on the first sample: the run starts at rest), then the
            # low-pass that keeps the differentiated quantisation steps out of the controller.
            prev = self._previous_m
            diff = ([0.0] * 3 if prev is None
                    else [(m[i] - prev[i]) / self.sample_time for i in range(3)])
            self._velocity = [v + self._lag * (d - v) for v, d in zip(self._velocity, diff,
                                                                      strict=True)]
            m_dot = list(self._velocity)
        self._previous_m = m
        return m, m_dot

    @staticmethod
    def _convert(x: list[float], adc: Adc | tuple[int, int, float]) -> list[float]:
        """:meth:`Adc.convert` on three floats (same rounding: half to even); ``adc`` may be
        the converter's (bits, half range in codes, LSB) as :meth:`__init__` keeps them."""
        bits, half, step = ((adc.bits, 2 ** (adc.bits - 1) if adc.bits else 0, adc.step)
                            if isinstance(adc, Adc) else adc)
        if bits == 0:
            return x
        low, high = -half, half - 1
        return [min(max(round(x[0] / step), low), high) * step,
                min(max(round(x[1] / step), low), high) * step,
                min(max(round(x[2] / step), low), high) * step]

    def estimate(self, readings: Readings) -> tuple[np.ndarray, np.ndarray]:
        """(delta_hat, delta_dot_hat) by the configured estimator; ``true`` returns the truth."""
        if self.config.estimator == "true":
            return readings.delta.copy(), readings.delta_dot.copy()
        x, x_dot = self._estimate1(readings.m.tolist(), readings.m_dot.tolist())
        return np.array(x), np.array(x_dot)

    def _estimate1(self, m: list[float], m_dot: list[float]) -> tuple[list[float], list[float]]:
        """:meth:`estimate` on one sample's plain floats (not for the ``true`` estimator)."""
        method = self.config.estimator
        isfinite = math.isfinite
        # a finite sum has finite terms (a sum that overflows gets the full check)
        if not isfinite(m[0] + m[1] + m[2] + m_dot[0] + m_dot[1] + m_dot[2]) and not (
                isfinite(m[0]) and isfinite(m[1]) and isfinite(m[2]) and isfinite(m_dot[0])
                and isfinite(m_dot[1]) and isfinite(m_dot[2])):
            raise EstimationError(f"readings are not finite: {_fmt(np.array(m))}, "
                                  f"{_fmt(np.array(m_dot))}")
        if method == "linear":
            inv = self._inv
            return ([sum(inv[j][i] * m[i] for i in range(3)) for j in range(3)],
                    [sum(inv[j][i] * m_dot[i] for i in range(3)) for j in range(3)])
        if method == "exact":
            x = list(_eq12(m[0], m[1], m[2], self._sz[0], self._sx[1], _asin1, math.cos))
        else:
            x = self._newton(m)
        return x, _solve1(_jac1(self._sx, self._sz, x[1], x[2]), m_dot, "rate estimate")

    def measure1(self, delta: list[float],
                 delta_dot: list[float]) -> tuple[list[float], list[float], list[float],
                                                  list[float]]:
        """:meth:`measure` on one sample's plain floats, for the 64 Hz loop: (m, m_dot,
        delta_hat, delta_dot_hat) as lists; the same numbers as :meth:`measure`. It is
        :meth:`read1` then :meth:`estimate1`, the two halves a rig splits between the sensors'
        side and the controller's (:mod:`repro.loop.realtime`)."""
        m, m_dot = self._read1(delta, delta_dot)
        return (m, m_dot, *self.estimate1(m, m_dot, delta, delta_dot))

    def sense1(self, delta: list[float], delta_dot: list[float]) -> np.ndarray:
        """:meth:`read1` then :meth:`estimate1` (the batch loop's both halves in one call,
        compiled where the configuration allows): [m, m_dot, delta_hat, delta_dot_hat] as one
        fresh array (12,), the same numbers."""
        kernel = self._measure_kernel
        if kernel is not None:
            out = np.empty(12)
            g, a, b = delta
            r0, r1, r2 = delta_dot
            status = kernel(g, a, b, r0, r1, r2, self._kernel_consts, self._next_noise_row(),
                            out)
            if status == 0:
                self._noise_next += 1
                self._previous_m = out[:3].tolist()
                return out
            # the Python kernels raise with their messages: the read's (taking its noise row
            # as the kernel would), or, the read done, the estimate's
        m, m_dot = self.read1(delta, delta_dot)
        return np.array(m + m_dot + sum(self.estimate1(m, m_dot, delta, delta_dot), []))

    def read1(self, delta: list[float],
              delta_dot: list[float]) -> tuple[list[float], list[float]]:
        """The readings (m, m_dot) (m, m/s, as lists) of one sample at the true deflections
        ``delta`` (m, rad, rad) and rates: noise, A/D and the velocity filter, as
        :meth:`measure1` takes them (compiled where the configuration allows: the same
        numbers, see :mod:`repro.model.sensor_kernel`)."""
        kernel = self._read_kernel
        if kernel is not None:
            out = self._kernel_out
            g, a, b = delta
            r0, r1, r2 = delta_dot
            if kernel(g, a, b, r0, r1, r2, self._kernel_consts, self._next_noise_row(),
                      out) == 0:  # else the Python kernel takes the row and raises
                self._noise_next += 1
                values = out.tolist()
                m = values[:3]
                self._previous_m = m
                return m, values[3:]
        return self._read1(delta, delta_dot)

    def estimate1(self, m: list[float], m_dot: list[float], delta: list[float],
                  delta_dot: list[float]) -> tuple[list[float], list[float]]:
        """(delta_hat, delta_dot_hat) as lists from one sample's readings (eq. 12 or the
        configured estimator; ``true`` returns ``delta`` and ``delta_dot``, the true
        deflections, which only that estimator reads)."""
        if self.config.estimator == "true":
            return list(delta), list(delta_dot)
        kernel = self._estimate_kernel
        if kernel is not None:
            out = self._kernel_out
            m1, m2, m3 = m
            v1, v2, v3 = m_dot
            if kernel(m1, m2, m3, v1, v2, v3, self._kernel_consts, out) == 0:
                values = out.tolist()
                return values[:3], values[3:]
        return self._estimate1(m, m_dot)

    def measure_run(self, delta: np.ndarray, delta_dot: np.ndarray) -> tuple[np.ndarray, ...]:
        """A whole run's readings and estimates at once, from its true deflections ``delta``
        (N, 3) and rates (N, 3): (m, m_dot, delta_hat, delta_dot_hat), each (N, 3), the very
        numbers N calls of :meth:`measure` from a :meth:`reset` give (same noise draws, same
        floating-point operations in the same order, the libm functions of the loop). For runs
        in which nothing reads the sensors while it runs."""
        delta = np.asarray(delta, dtype=float).reshape(-1, 3)
        delta_dot = np.asarray(delta_dot, dtype=float).reshape(-1, 3)
        n = len(delta)
        c = self.config
        if c.velocity_source != "measured" or c.estimator == "newton" or n == 0:
            # recursive (the velocity filter) or iterative: the per-sample kernels, in order
            rows = [self.measure1(d, dd) for d, dd in zip(delta.tolist(), delta_dot.tolist(),
                                                          strict=True)]
            out = [np.array([r[i] for r in rows], dtype=float).reshape(n, 3) for i in range(4)]
            return tuple(out)
        if not (np.all(np.isfinite(delta)) and np.all(np.isfinite(delta_dot))):
            raise SensorError("read: non-finite deflections in the run")
        noise = self._noise_rows(n)
        if self._measure_run_kernel is not None:
            # the loop's compiled kernel row by row (its numbers are the Python kernels', and
            # those are the vectorised ones below: the tests check both); a row it cannot
            # read or estimate leaves it to the numpy path, which raises with the reason
            out = np.empty((n, 12))
            if self._measure_run_kernel(np.ascontiguousarray(delta),
                                        np.ascontiguousarray(delta_dot), self._kernel_consts,
                                        noise, out) < 0:
                self._previous_m = out[-1, :3].tolist()
                return tuple(np.ascontiguousarray(out[:, i:i + 3]) for i in range(0, 12, 3))
        return self._measure_run_numpy(delta, delta_dot, noise)

    def _measure_run_numpy(self, delta: np.ndarray, delta_dot: np.ndarray,
                           noise: np.ndarray) -> tuple[np.ndarray, ...]:
        """:meth:`measure_run` vectorised with numpy, the run's noise rows ``noise`` (N, 6)
        drawn (any configuration but a velocity filter or Newton's estimate)."""
        n = len(delta)
        c = self.config
        sx, sz, off = self._sx, self._sz, self._offset
        g, a, b = delta[:, 0], delta[:, 1], delta[:, 2]
        ca, sa, sb, cb = _map(math.cos, a), _map(math.sin, a), _map(math.sin, b), _map(math.cos, b)
        ca_sb = ca * sb
        z = np.empty((n, 3))
        zdot = np.empty((n, 3))
        for i in range(3):  # the order of _z1, _jac1 and read's sum
            z[:, i] = g - ca_sb * sx[i] - sa * sz[i]
            zdot[:, i] = (delta_dot[:, 0] + (sa * sb * sx[i] - ca * sz[i]) * delta_dot[:, 1]
                          + (-ca * cb * sx[i]) * delta_dot[:, 2])
        m = _convert_many(np.column_stack([z[:, i] + off[i] + c.position_noise_std * noise[:, i]
                                           for i in range(3)]), self.position_adc)
        m_dot = _convert_many(zdot + c.velocity_noise_std * noise[:, 3:], self.velocity_adc)
        self._previous_m = m[-1].tolist()
        if c.estimator == "true":
            return m, m_dot, delta.copy(), delta_dot.copy()
        if not (np.all(np.isfinite(m)) and np.all(np.isfinite(m_dot))):
            raise EstimationError("readings are not finite")
        if c.estimator == "linear":
            inv = self._inv
            lin = [np.column_stack([inv[j][0] * v[:, 0] + inv[j][1] * v[:, 1] + inv[j][2] * v[:, 2]
                                    for j in range(3)]) for v in (m, m_dot)]
            return m, m_dot, lin[0], lin[1]
        x = np.column_stack(_eq12(m[:, 0], m[:, 1], m[:, 2], sz[0], sx[1], _asin_many,
                                  lambda v: _map(math.cos, v)))
        x_dot = _solve_many(x[:, 1], x[:, 2], sx, sz, m_dot)
        return m, m_dot, x, x_dot

    def _newton(self, m: list[float]) -> list[float]:
        """:func:`estimate_newton` for one sample."""
        inv = self._inv
        x = [sum(inv[j][i] * m[i] for i in range(3)) for j in range(3)]
        for _ in range(_NEWTON_MAX_ITER):
            z = _z1(self._sx, self._sz, *x)
            dx = _solve1(_jac1(self._sx, self._sz, x[1], x[2]),
                         [z[i] - m[i] for i in range(3)], "exact estimate")
            x = [x[i] - dx[i] for i in range(3)]
            if not all(math.isfinite(v) for v in x) or max(abs(x[1]), abs(x[2])) >= math.pi / 2:
                break
            if all(abs(dx[i]) <= _NEWTON_TOL * (1.0 + abs(x[i])) for i in range(3)):
                return x
        raise EstimationError("exact estimate: no platform pose with |alpha|, |beta| < 90 deg "
                              "reproduces these readings (Newton on eq. 6 did not converge)")

    def saturation(self, t: np.ndarray, m: np.ndarray, m_dot: np.ndarray) -> list[str]:
        """One line per channel whose readings hit the A/D's full scale during a run (``t`` s,
        readings ``m`` (N, 3) m and ``m_dot`` (N, 3) m/s as logged): a clipped sensor feeds the
        dampers a constant, so such a run must not pass as a clean "ok"."""
        channels = [("m", "m", m, self.position_adc)]
        if self.config.velocity_source == "measured":  # a differentiated rate has no A/D
            channels.append(("m_dot", "m/s", m_dot, self.velocity_adc))
        t = np.asarray(t, dtype=float)
        out = []
        for name, unit, values, adc in channels:
            hit = adc.at_full_scale(np.asarray(values, dtype=float).reshape(len(t), 3))
            for i in np.flatnonzero(hit.any(axis=0)):
                k = np.flatnonzero(hit[:, i])
                out.append(f"sensor {name}{i + 1} at the A/D's full scale (+-{adc.full_scale:g} "
                           f"{unit}) in {k.size} of {len(t)} samples from t = {t[k[0]]:.3f} s")
        return out

    def measure(self, delta: Any, delta_dot: Any) -> tuple[Readings, np.ndarray, np.ndarray]:
        """``read`` then ``estimate``: (readings, delta_hat, delta_dot_hat)."""
        readings = self.read(delta, delta_dot)
        return (readings, *self.estimate(readings))
