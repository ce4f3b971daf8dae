"""The neural damper's per-sample arithmetic compiled (numba): the training step and output of
:class:`repro.control.nn_damper.Network` and the cost signal of
:meth:`repro.control.nn_damper.NNDamper.step`, in one call a sample.

The same equations in the same order as the numpy path, with two differences of rounding only
(``nn.kernel`` in experiments/base.toml chooses the path; "numpy" gives the numpy path's bits):

- the matrix-vector products are summed left to right, where numpy's OpenBLAS kernels sum in
  blocks of SIMD lanes (with fused multiply-adds);
- tanh and exp are the C library's, where numpy uses its own SIMD versions on AVX-512 machines.

Both are correctly rounded to within an ulp or two, so a step's outputs agree to about 1e-15
relative. The tolerance a run is held to, and its reason, are in :data:`RUN_TOLERANCE`. The
elementwise products and sums (the input scaling, the cost signal e, the gradient's outer
products, the Euler step) are IEEE operations and agree to the bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from repro.control.deflection_kernel import regulated as reference_kernel

#: rad: the largest joint-angle difference a run with the compiled kernel may have from the
#: same run with numpy's (tests/test_compiled_kernels.py). The reason: both are the same equations
#: rounded differently, and a difference below the integrator's own error cannot be told
#: apart from it; 1e-9 rad is over 1000 times below that error on the bench motion (the loop
#: against a 4x finer step: about 4e-5 rad with the NN, 2e-7 rad without, repro bench), and
#: 1e-4 of the smallest encoder resolution a PUMA controller has (about 1e-5 rad).
RUN_TOLERANCE = 1e-9

# Layout of the per-run constants vector (NNDamper._consts)
C_SCALE, C_K1, C_K2, C_SGN_D, C_SGN_V, C_RATE, C_HIDDEN, C_TANH, C_SIZE = (
    0, 6, 9, 12, 18, 24, 25, 26, 27)


@njit(cache=True, nogil=True)
def _activation(z: float, use_tanh: bool) -> float:
    return math.tanh(z) if use_tanh else 1.0 / (1.0 + math.exp(-z))


@njit(cache=True, nogil=True)
def train_step(w: np.ndarray, grad: np.ndarray, x: np.ndarray, e: np.ndarray, rate: float,
               n_hidden: int, use_tanh: bool) -> np.ndarray:
    """:meth:`Network.train_step` on the weight vector ``w`` (layout of
    :meth:`Network.weights`: W1 row-major, b1, W2 row-major, b2) with its gradient buffer
    ``grad``: w <- w - rate (e' dPhi/dw)' at the input ``x``, then the output Phi(x) (n_out,)
    of the updated net. ``w`` and ``grad`` are updated in place."""
    n_in, n_out = x.shape[0], e.shape[0]
    o_b1 = n_hidden * n_in
    o_w2 = o_b1 + n_hidden
    o_b2 = o_w2 + n_out * n_hidden
    h = np.empty(n_hidden)
    for i in range(n_hidden):
        s = 0.0
        for j in range(n_in):
            s += w[i * n_in + j] * x[j]
        z = s + w[o_b1 + i]
        if use_tanh:
            hi = math.tanh(z)
            dhi = 1.0 - hi * hi
        else:
            hi = 1.0 / (1.0 + math.exp(-z))
            dhi = hi * (1.0 - hi)
        h[i] = hi
        back = 0.0  # (W2' e)_i
        for k in range(n_out):
            back += w[o_w2 + k * n_hidden + i] * e[k]
        grad[o_b1 + i] = back * dhi  # dz_i
    for i in range(n_hidden):
        for j in range(n_in):
            grad[i * n_in + j] = grad[o_b1 + i] * x[j]
    for k in range(n_out):
        for i in range(n_hidden):
            grad[o_w2 + k * n_hidden + i] = e[k] * h[i]
        grad[o_b2 + k] = e[k]
    for m in range(w.shape[0]):
        grad[m] = rate * grad[m]
        w[m] = w[m] - grad[m]
    for i in range(n_hidden):
        s = 0.0
        for j in range(n_in):
            s += w[i * n_in + j] * x[j]
        h[i] = _activation(s + w[o_b1 + i], use_tanh)
    y = np.empty(n_out)
    for k in range(n_out):
        s = 0.0
        for i in range(n_hidden):
            s += w[o_w2 + k * n_hidden + i] * h[i]
        y[k] = s + w[o_b2 + k]
    return y


@njit(cache=True, nogil=True)
def sensed_step(delta: np.ndarray, delta_dot: np.ndarray, ref_state: np.ndarray,
                ref_consts: np.ndarray, consts: np.ndarray, w: np.ndarray, grad: np.ndarray,
                u: np.ndarray, log: np.ndarray) -> None:
    """:func:`damper_step` on the deflection estimate ``delta``, ``delta_dot`` (3 + 3, SI)
    regulated by the damper's deflection reference (its state and constants,
    :func:`repro.control.deflection_kernel.regulated`): one call a sample for both."""
    regulated = np.empty(6)
    reference_kernel(delta, delta_dot, ref_state, ref_consts, regulated)
    damper_step(regulated, consts, w, grad, u, log)


@njit(cache=True, nogil=True)
def damper_step(regulated: np.ndarray, consts: np.ndarray, w: np.ndarray, grad: np.ndarray,
                u: np.ndarray, log: np.ndarray) -> None:
    """One sample of :meth:`NNDamper.step` from the regulated deflection ``regulated`` (6,)
    [delta; delta_dot] in delta units: trains the net (``w``, ``grad`` in place) and writes
    u_d into ``u`` (6,) N m (joints 2 and 3; the others zero) and [|w|, J] into ``log``."""
    x = np.empty(6)
    for i in range(6):
        x[i] = consts[C_SCALE + i] * regulated[i]
    d0, d1, d2 = regulated[0], regulated[1], regulated[2]
    v0, v1, v2 = regulated[3], regulated[4], regulated[5]
    a0, a1, a2 = consts[C_K1] * d0, consts[C_K1 + 1] * d1, consts[C_K1 + 2] * d2
    b0, b1, b2 = consts[C_K2] * v0, consts[C_K2 + 1] * v1, consts[C_K2 + 2] * v2
    s, t = C_SGN_D, C_SGN_V  # 3 x 2, row-major: deflection i, damped joint j at 2 i + j
    e = np.empty(2)
    e[0] = ((a0 * consts[s] + a1 * consts[s + 2] + a2 * consts[s + 4])
            + (b0 * consts[t] + b1 * consts[t + 2] + b2 * consts[t + 4]))
    e[1] = ((a0 * consts[s + 1] + a1 * consts[s + 3] + a2 * consts[s + 5])
            + (b0 * consts[t + 1] + b1 * consts[t + 3] + b2 * consts[t + 5]))
    y = train_step(w, grad, x, e, consts[C_RATE], int(consts[C_HIDDEN]),
                   consts[C_TANH] != 0.0)
    for i in range(6):
        u[i] = 0.0
    u[1], u[2] = y[0], y[1]
    norm = 0.0
    for m in range(w.shape[0]):
        norm += w[m] * w[m]
    log[0] = math.sqrt(norm)
    log[1] = 0.5 * ((d0 * a0 + d1 * a1 + d2 * a2) + (v0 * b0 + v1 * b1 + v2 * b2))
