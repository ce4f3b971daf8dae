"""The deflection reference's per-sample arithmetic compiled (numba): numpy's elementwise
numbers for :class:`repro.control.deflection.DeflectionReference` (IEEE products and sums in
the same order: the same bits), in one call a sample instead of a dozen Python operations."""

from __future__ import annotations

import numpy as np
from numba import njit

# Layout of the state vector: the zero, the previous input, the high-pass output (6 each),
# then 1.0 once the zero is set
S_ZERO, S_PREV, S_OUT, S_STARTED, S_SIZE = 0, 6, 12, 18, 19
# Layout of the constants: the high-pass coefficient a, the units' scale (3), the mode
C_A, C_SCALE, C_HIGHPASS, C_SIZE = 0, 1, 4, 5


@njit(cache=True, nogil=True)
def regulated(delta: np.ndarray, delta_dot: np.ndarray, state: np.ndarray,
              consts: np.ndarray, out: np.ndarray) -> None:
    """[delta; delta_dot] (3 + 3, SI) into ``out`` (6,) in delta units: minus the zero, times
    the scale (initial rest), or the high-pass y_k = a ((y_k-1 + x_k) - x_k-1) times the scale;
    the first call sets the zero (the deflections at the initial rest, zero rates)."""
    x = np.empty(6)
    for i in range(3):
        x[i] = delta[i]
        x[3 + i] = delta_dot[i]
    if state[S_STARTED] == 0.0:
        for i in range(6):
            state[S_ZERO + i] = x[i] if i < 3 else 0.0
            state[S_PREV + i] = x[i]
        state[S_STARTED] = 1.0
    if consts[C_HIGHPASS] == 0.0:
        for i in range(6):
            out[i] = (x[i] - state[S_ZERO + i]) * consts[C_SCALE + i % 3]
        return
    a = consts[C_A]
    for i in range(6):
        o = a * ((state[S_OUT + i] + x[i]) - state[S_PREV + i])
        state[S_OUT + i] = o
        state[S_PREV + i] = x[i]
        out[i] = o * consts[C_SCALE + i % 3]
