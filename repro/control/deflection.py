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
        self._scale6 = np.concatenate([self.scale, self.scale])
        # discrete first-order high-pass y_k = a (y_k-1 + x_k - x_k-1), a = tau / (tau + Ts)
        tau = 1.0 / (2.0 * math.pi * cutoff_hz)
        self._a = tau / (tau + sample_time)
        self.reset()

    @classmethod
    def from_params(cls, damper: DamperParams, sample_time: float) -> DeflectionReference:
        return cls(damper.deflection_reference, damper.highpass_cutoff, sample_time,
                   damper.delta_units)

    def reset(self) -> None:
        self._zero: np.ndarray | None = None
        self._prev = np.zeros(6)
        self._out = np.zeros(6)

    def __call__(self, delta: np.ndarray, delta_dot: np.ndarray) -> tuple[np.ndarray,
                                                                          np.ndarray]:
        """(delta, delta_dot) to regulate, in delta units; the first call sets the zero."""
        y = self.vector(delta, delta_dot)
        return y[:3], y[3:]

    def vector(self, delta: np.ndarray, delta_dot: np.ndarray) -> np.ndarray:
        """What :meth:`__call__` returns, as one (6,) array [delta; delta_dot] (the built-in
        dampers' per-sample call: the same numbers without splitting and joining them)."""
        x = np.concatenate([delta, delta_dot])
        if self._zero is None:
            # the sensors are zeroed at the initial rest: the static sag is not vibration
            self._zero = np.concatenate([delta, np.zeros(3)])
            self._prev = x.copy()  # x itself is written in place below
        if self.mode == "initial-rest":
            np.subtract(x, self._zero, out=x)  # x is this call's own array: no copies
            return np.multiply(x, self._scale6, out=x)
        self._out = self._a * (self._out + x - self._prev)
        self._prev = x
        return self._out * self._scale6
