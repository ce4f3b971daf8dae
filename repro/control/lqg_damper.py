"""The same-information bound: a discrete LQG damper that sees only the deflection estimate
[delta; delta_dot] (m, rad, rad and their rates, SI) after the deflection reference, as the PD
and NN dampers do, and drives joints 2 and 3. Designed above the loop
(:mod:`repro.identify.lqg_design`) and read from the run's ``config["design"]["lqg_controller"]``.

Timing (:mod:`repro.loop.simulate`): at t_k the loop samples the sensors and the damper's torque
is held from t_k to t_k+1, so the estimator is a current one (no delay): update with y[k], then
u_d[k] = -K x_hat[k|k], then predict x_hat[k+1|k] = A x_hat[k|k] + B u_d[k].
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from repro.control.deflection import DeflectionReference
from repro.control.lqr_damper import INPUT_JOINTS, STATE
from repro.model.signals import Reference, SampledMeasurement

#: The entries of the LQR's state z that the rope sensors estimate: delta, then delta_dot.
MEASURED_STATES = tuple(STATE.index(n) for n in ("gamma", "alpha", "beta", "gamma_dot",
                                                 "alpha_dot", "beta_dot"))


class LQGDamper:
    """u_d (6,) N m: -K x_hat[k|k] on joints 2 and 3, zero elsewhere, x_hat from a Kalman
    filter on the deflection estimate (see the module docstring)."""

    uses_sign_matrix = False

    def __init__(self, a: Any, b: Any, c: Any, gain: Any, kalman_gain: Any,
                 reference: DeflectionReference) -> None:
        self.a, self.b, self.c = (np.array(x, dtype=float) for x in (a, b, c))
        self.gain = np.array(gain, dtype=float)
        self.kalman_gain = np.array(kalman_gain, dtype=float)
        n, nu, ny = self.a.shape[0], len(INPUT_JOINTS), len(MEASURED_STATES)
        shapes = {"a": (self.a, (n, n)), "b": (self.b, (n, nu)), "c": (self.c, (ny, n)),
                  "gain": (self.gain, (nu, n)), "kalman_gain": (self.kalman_gain, (n, ny))}
        for name, (value, shape) in shapes.items():
            if value.shape != shape:
                raise ValueError(f"LQG {name} must be {shape[0]}x{shape[1]}, got {value.shape}")
        self.reference = reference
        # per sample: x_c = phi x_p + M y, u = -K x_c, x_p = (A - B K) x_c
        self._phi = np.eye(n) - self.kalman_gain @ self.c
        self._a_bk = self.a - self.b @ self.gain
        self._minus_gain = -self.gain  # (-K) x: the signs of its zeros as -K @ x gives them
        self._joints = list(INPUT_JOINTS)
        self.reset()

    @classmethod
    def from_design(cls, design: Mapping[str, Any],
                    reference: DeflectionReference) -> LQGDamper:
        """From a run's ``config["design"]["lqg_controller"]``; ValueError if the design
        assumed another deflection reference than ``reference``'s mode."""
        mode = design.get("deflection_reference")
        if mode != reference.mode:
            raise ValueError(f"LQG designed for deflection reference {mode!r}, the run uses "
                             f"{reference.mode!r}")
        return cls(design["a"], design["b"], design["c"], design["gain"],
                   design["kalman_gain"], reference)

    def reset(self) -> None:
        self.reference.reset()
        self._x_pred = np.zeros(self.a.shape[0])  # x_hat[k|k-1]: at rest, the model's zero
        self._x_hat = self._x_pred

    def step(self, measurement: SampledMeasurement, reference: Reference) -> np.ndarray:
        y = self.reference.vector(measurement.delta, measurement.delta_dot)
        # (ndarray.dot: matmul's BLAS calls and numbers at less overhead)
        x = self._phi.dot(self._x_pred) + self.kalman_gain.dot(y)  # update with y[k]
        v = self._minus_gain.dot(x)          # u_d[k] = (-K) x, held to t_k+1
        self._x_pred = self._a_bk.dot(x)     # predict x_hat[k+1|k]
        self._x_hat = x
        u = np.zeros(6)
        u[self._joints] = v
        return u

    @property
    def estimate(self) -> np.ndarray:
        """x_hat[k|k] after the last step (the model's state, SI; zeros after reset)."""
        return self._x_hat.copy()

    def state(self) -> dict[str, float]:
        return {}
