"""The optimal linear damper (issue 13): u_d = -K z, a discrete LQR gain on the sampled closed
loop, designed above the loop (:mod:`repro.identify.lqr_design`) and read from the run's
``config["design"]["lqr_gain"]``.

z = [delta (3), e (6), delta_dot (3), e_dot (6)]: the deflection estimate the other dampers see
(the rope sensors' ``measurement.delta``, ``delta_dot``, through a
:class:`repro.control.deflection.DeflectionReference` of mode ``lqr.deflection_reference``, always
in SI units since the gain is), and
the joint errors e = theta_des - theta minus their value at the first sample (the static offset
of the controller's model mismatch, which the linear model's equilibrium already holds).
"""

from __future__ import annotations

import numpy as np

from repro.control.deflection import DeflectionReference
from repro.model.signals import Reference, SampledMeasurement

#: The joints u_d acts on (0-based): 2 and 3, as the PD and NN dampers (section III).
INPUT_JOINTS = (1, 2)
#: The state's entries, in order.
STATE = ("gamma", "alpha", "beta", *(f"e{j}" for j in range(1, 7)),
         "gamma_dot", "alpha_dot", "beta_dot", *(f"e_dot{j}" for j in range(1, 7)))
N_STATE = len(STATE)
# the input joints as a slice (a slice costs less than a fancy index at every sample)
_INPUTS = slice(INPUT_JOINTS[0], INPUT_JOINTS[-1] + 1)
assert tuple(range(6)[_INPUTS]) == INPUT_JOINTS


class LQRDamper:
    """u_d (6,) N m: -gain @ z on joints 2 and 3, zero elsewhere (see the module docstring)."""

    def __init__(self, gain: np.ndarray, reference: DeflectionReference) -> None:
        self.gain = np.array(gain, dtype=float)
        if self.gain.shape != (len(INPUT_JOINTS), N_STATE):
            raise ValueError(f"LQR gain must be {len(INPUT_JOINTS)}x{N_STATE}, got "
                             f"{self.gain.shape}")
        self.reference = reference
        self._minus_gain = -self.gain
        self.reset()

    def reset(self) -> None:
        self.reference.reset()
        self._e0: np.ndarray | None = None

    def step(self, measurement: SampledMeasurement, reference: Reference) -> np.ndarray:
        delta, delta_dot = self.reference(measurement.delta, measurement.delta_dot)
        e = np.asarray(reference.theta) - measurement.theta
        if self._e0 is None:
            self._e0 = e.copy()
        e_dot = np.asarray(reference.theta_dot) - measurement.theta_dot
        z = np.concatenate([delta, e - self._e0, delta_dot, e_dot])
        u = np.zeros(6)
        # (-gain) @ z as before (its zeros keep their signs), by ndarray.dot: matmul's BLAS
        # call and numbers at less overhead
        u[_INPUTS] = self._minus_gain.dot(z)
        return u

    def state(self) -> dict[str, float]:
        return {}
