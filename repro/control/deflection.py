"""What the dampers regulate: the deflection from the initial rest, or its vibrating part.

The static deflection changes with the arm's pose (its centre of mass moves), so a damper that
drives the deflection from the initial rest to zero also fights that quasi-static offset, at a
cost in joint tracking. ``initial-rest`` is the paper's J as written; ``high-pass`` removes the
slow part with a first-order high-pass filter and damps only the vibration.
"""

from __future__ import annotations

import math

import numpy as np

from repro.model.params import DELTA_UNITS, delta_unit_scale
from repro.model.params import Damper as DamperParams

#: Factors from SI (m, rad, rad) to the dampers' delta units (damper.delta_units), e.g.
#: "SI" [1, 1, 1], "mm-mrad" [1e3, 1e3, 1e3], "cm-deg" [100, 180/pi, 180/pi].
UNIT_SCALE = {name: np.array(delta_unit_scale(name)) for name in DELTA_UNITS}


class DeflectionReference:
    """Turns the sampled estimate (SI) into the dampers' regulated deflection (delta units)."""

    def __init__(self, mode: str, cutoff_hz: float, sample_time: float, units: str) -> None:
        if mode not in ("initial-rest", "high-pass"):
            raise ValueError(f"unknown deflection reference {mode!r}")
        self.mode = mode
        self.scale = UNIT_SCALE[units]
        self._scale = tuple(float(v) for v in self.scale)
        # discrete first-order high-pass y_k = a (y_k-1 + x_k - x_k-1), a = tau / (tau + Ts)
        tau = 1.0 / (2.0 * math.pi * cutoff_hz)
        self._a = tau / (tau + sample_time)
        from repro.control import deflection_kernel as kernel  # numba: loaded when used

        self._kernel = kernel.regulated
        self._consts = np.array([self._a, *self._scale, float(mode == "high-pass")])
        self._state = np.zeros(kernel.S_SIZE)
        self.reset()

    @classmethod
    def from_params(cls, damper: DamperParams, sample_time: float) -> DeflectionReference:
        return cls(damper.deflection_reference, damper.highpass_cutoff, sample_time,
                   damper.delta_units)

    def reset(self) -> None:
        # the filter's state (repro.control.deflection_kernel's layout): the zero (set by the
        # first call), the previous input and the high-pass output
        self._state[:] = 0.0

    def __call__(self, delta: np.ndarray, delta_dot: np.ndarray) -> tuple[np.ndarray,
                                                                          np.ndarray]:
        """(delta, delta_dot) to regulate, in delta units; the first call sets the zero."""
        y = self.vector(delta, delta_dot)
        return y[:3], y[3:]

    @staticmethod
    def kernel_takes(delta: object, delta_dot: object) -> bool:
        """Whether the compiled kernel takes ``delta``, ``delta_dot`` as they are: float
        arrays (3,)."""
        return (type(delta) is np.ndarray and type(delta_dot) is np.ndarray
                and delta.shape == delta_dot.shape == (3,) and delta.dtype == np.float64
                and delta_dot.dtype == np.float64)

    def vector(self, delta: np.ndarray, delta_dot: np.ndarray) -> np.ndarray:
        """What :meth:`__call__` returns, as one (6,) array [delta; delta_dot] (the built-in
        dampers' per-sample call: the same numbers without splitting and joining them).
        Compiled (:mod:`repro.control.deflection_kernel`): numpy's elementwise numbers for
        [delta; delta_dot] - zero, times the units' scale (initial rest) or the high-pass
        recursion a ((y + x) - x_prev), without the dozen Python operations a sample."""
        if not self.kernel_takes(delta, delta_dot):
            x = np.concatenate([delta, delta_dot]).astype(float)
            if x.shape != (6,):
                raise ValueError(f"deflection reference: delta and delta_dot must have 3 "
                                 f"entries each, got shape {x.shape}")
            delta, delta_dot = x[:3], x[3:]
        # the sensors are zeroed at the initial rest: the static sag is not vibration
        out = np.empty(6)
        self._kernel(delta, delta_dot, self._state, self._consts, out)
        return out
