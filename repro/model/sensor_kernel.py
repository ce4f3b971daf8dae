"""The rope sensors' per-sample arithmetic compiled (numba), for the 64 Hz loop: the readings of
:meth:`repro.model.sensors.RopeSensors.read1` (velocity measured by the sensors) and the eq. 12
estimate of :meth:`~repro.model.sensors.RopeSensors.estimate1` (the ``exact`` estimator).

The same floating-point operations in the same order as the Python kernels in
:mod:`repro.model.sensors` (IEEE products, sums and quotients, the C library's sin, cos and
asin, rounding half to even): the same numbers to the bit, which the tests check. Where the
Python kernel raises (non-finite deflections, readings no pose gives, a singular Jacobian),
these return a nonzero status and the caller runs the Python kernel, which raises with its
message.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Layout of the constants vector (RopeSensors._kernel_consts)
K_SX, K_SZ, K_OFF, K_POS_STD, K_VEL_STD = 0, 3, 6, 9, 10
K_POS_ADC, K_VEL_ADC = 11, 15  # each: [bits, lowest code, highest code, LSB]
K_SIZE = 19


@njit(cache=True, nogil=True)
def _convert(x: float, consts: np.ndarray, at: int) -> float:
    """One reading to the nearest code (half to even, as Python's round), clipped, times the
    LSB; unchanged with 0 bits."""
    if consts[at] == 0.0:
        return x
    # + 0.0: a code of zero is +0.0, as Python's int 0 is (rint gives -0.0 for -0.3)
    code = np.rint(x / consts[at + 3]) + 0.0
    return min(max(code, consts[at + 1]), consts[at + 2]) * consts[at + 3]


@njit(cache=True, nogil=True, error_model="numpy")
def read_measured(g: float, a: float, b: float, r0: float, r1: float, r2: float,
                  consts: np.ndarray, noise: np.ndarray, out: np.ndarray) -> int:
    """Readings [m1, m2, m3, m1_dot, m2_dot, m3_dot] (m, m/s) into ``out`` at the deflections
    (g m, a, b rad) and rates, with one row of 6 normals ``noise``; 1 (nothing written) if a
    deflection or rate is not finite."""
    if not (math.isfinite(g) and math.isfinite(a) and math.isfinite(b) and math.isfinite(r0)
            and math.isfinite(r1) and math.isfinite(r2)):
        return 1
    ca, sa, sb, cb = math.cos(a), math.sin(a), math.sin(b), math.cos(b)
    ca_sb, sa_sb, ca_cb = ca * sb, sa * sb, -ca * cb
    pos_std, vel_std = consts[K_POS_STD], consts[K_VEL_STD]
    for i in range(3):
        sx, sz = consts[K_SX + i], consts[K_SZ + i]
        out[i] = _convert(g - ca_sb * sx - sa * sz + consts[K_OFF + i] + pos_std * noise[i],
                          consts, K_POS_ADC)
        out[3 + i] = _convert(0.0 + r0 + (sa_sb * sx - ca * sz) * r1 + (ca_cb * sx) * r2
                              + vel_std * noise[3 + i], consts, K_VEL_ADC)
    return 0


@njit(cache=True, nogil=True, error_model="numpy")
def estimate_exact(m1: float, m2: float, m3: float, v1: float, v2: float, v3: float,
                   consts: np.ndarray, out: np.ndarray) -> int:
    """[gamma, alpha, beta, their rates] (m, rad, rad, /s) into ``out`` from the readings m
    and their rates v by eq. 12 and the reading Jacobian of eq. 6; nonzero (``out``
    undefined) where the Python kernel raises."""
    if not (math.isfinite(m1 + m2 + m3 + v1 + v2 + v3) or (
            math.isfinite(m1) and math.isfinite(m2) and math.isfinite(m3)
            and math.isfinite(v1) and math.isfinite(v2) and math.isfinite(v3))):
        return 1
    arg = (m3 - m1) / consts[K_SZ]
    if not abs(arg) <= 1.0:
        return 2
    alpha = math.asin(arg)
    cos_a = math.cos(alpha)
    if cos_a == 0.0:
        return 3
    arg = (m3 - m2) / (consts[K_SX + 1] * cos_a)
    if not abs(arg) <= 1.0:
        return 2
    beta = math.asin(arg)
    # _solve1(_jac1(sx, sz, alpha, beta), m_dot): Cramer's rule, in its order
    ca, sa, sb, cb = math.cos(alpha), math.sin(alpha), math.sin(beta), math.cos(beta)
    j = np.empty((3, 3))
    for i in range(3):
        sx, sz = consts[K_SX + i], consts[K_SZ + i]
        j[i, 0] = 1.0
        j[i, 1] = sa * sb * sx - ca * sz
        j[i, 2] = -ca * cb * sx
    a_, b_, c_ = j[0, 0], j[0, 1], j[0, 2]
    d_, e_, f_ = j[1, 0], j[1, 1], j[1, 2]
    g_, h_, k_ = j[2, 0], j[2, 1], j[2, 2]
    co0, co1, co2 = e_ * k_ - f_ * h_, f_ * g_ - d_ * k_, d_ * h_ - e_ * g_
    det = a_ * co0 + b_ * co1 + c_ * co2
    if det == 0.0 or not math.isfinite(det):
        return 4
    x0 = v1 * co0 + v2 * (c_ * h_ - b_ * k_) + v3 * (b_ * f_ - c_ * e_)
    x1 = v1 * co1 + v2 * (a_ * k_ - c_ * g_) + v3 * (c_ * d_ - a_ * f_)
    x2 = v1 * co2 + v2 * (b_ * g_ - a_ * h_) + v3 * (a_ * e_ - b_ * d_)
    out[0], out[1], out[2] = m3, alpha, beta
    out[3], out[4], out[5] = x0 / det, x1 / det, x2 / det
    return 0


@njit(cache=True, nogil=True, error_model="numpy")
def measure_exact(g: float, a: float, b: float, r0: float, r1: float, r2: float,
                  consts: np.ndarray, noise: np.ndarray, out: np.ndarray) -> int:
    """:func:`read_measured` then :func:`estimate_exact` in one call: [m, m_dot, delta_hat,
    delta_dot_hat] (12,) into ``out``; 1 if the read failed (nothing is valid), 2 or more if
    the estimate failed (the readings in ``out[:6]`` are valid)."""
    status = read_measured(g, a, b, r0, r1, r2, consts, noise, out)
    if status != 0:
        return status
    status = estimate_exact(out[0], out[1], out[2], out[3], out[4], out[5], consts, out[6:])
    return 0 if status == 0 else status + 1


@njit(cache=True, nogil=True, error_model="numpy")
def measure_exact_run(delta: np.ndarray, delta_dot: np.ndarray, consts: np.ndarray,
                      noise: np.ndarray, out: np.ndarray) -> int:
    """:func:`measure_exact` row by row over a run: true deflections ``delta`` (N, 3) and
    rates (N, 3), noise rows (N, 6), [m, m_dot, delta_hat, delta_dot_hat] into ``out``
    (N, 12); -1 if every row succeeded, else the index of the first that did not."""
    for k in range(delta.shape[0]):
        status = measure_exact(delta[k, 0], delta[k, 1], delta[k, 2], delta_dot[k, 0],
                               delta_dot[k, 1], delta_dot[k, 2], consts, noise[k], out[k])
        if status != 0:
            return k
    return -1
