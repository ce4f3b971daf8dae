"""Rigid-body computed-torque (inverse dynamics) control, eq. 2 of the paper."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from repro.model.params import Params
from repro.model.puma import ArmModel, inverse_dynamics, inverse_dynamics_function
from repro.model.signals import Reference, SampledMeasurement


class ComputedTorque:
    """u_c = M(theta) v + h2(theta, theta_dot), v = theta_dd_des + Kv E_dot + Kp E (eq. 2),
    E = theta_des - theta, with M and h2 from the controller's fixed-base model of the arm:
    links, the motors' armature (in M) and viscous friction (in h2), Coulomb friction only if
    ``controller.coulomb_compensation`` is on (see :class:`repro.model.puma.ArmModel`).

    One RNEA evaluation (Pinocchio's) gives M v + h2 at once, without forming M.
    """

    #: eq. 2 uses the joints only, never the deflection estimate: a loop without a damper
    #: reads the rope sensors after the run (repro.loop.simulate)
    reads_deflections = False

    def __init__(self, model: ArmModel, kp: np.ndarray, kv: np.ndarray) -> None:
        self.model = model
        self.kp = np.asarray(kp, dtype=float)
        self.kv = np.asarray(kv, dtype=float)

    @classmethod
    def from_params(cls, params: Params) -> ComputedTorque:
        """The controller with the parameter set's gains and its (mismatched) arm model."""
        return cls(ArmModel.controller_model(params), params.controller.kp, params.controller.kv)

    def reset(self) -> None:
        """Computed torque has no internal state."""

    def step(self, measurement: SampledMeasurement, reference: Reference) -> np.ndarray:
        """u_c (6,) in N m."""
        # v = theta_dd_des + Kv E_dot + Kp E in that order, each step into this call's own
        # two arrays (no temporaries: this runs at every sample)
        e = np.subtract(reference.theta, measurement.theta)
        v = np.subtract(reference.theta_dot, measurement.theta_dot)
        np.multiply(self.kv, v, out=v)
        np.add(reference.theta_ddot, v, out=v)
        np.multiply(self.kp, e, out=e)
        np.add(v, e, out=v)
        return inverse_dynamics(self.model, np.asarray(measurement.theta, dtype=float),
                                np.asarray(measurement.theta_dot, dtype=float), v)

    def torque_function(self) -> Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                           np.ndarray], np.ndarray]:
        """:meth:`step` as a function of plain arrays, for the rigid loop's per-sample call
        (:func:`repro.loop.simulate.simulate`): ``(theta, theta_dot, theta_des, theta_dot_des,
        theta_ddot_des)``, float arrays (6,) in rad, rad/s, rad/s^2, to u_c (6,) N m, a fresh
        array each call. The same operations in the same order as :meth:`step`, so the same
        numbers to the bit, in scratch arrays of its own (one function per loop: not to be
        shared between threads) and with the gains as they are now."""
        subtract, multiply, add = np.subtract, np.multiply, np.add
        gains = np.concatenate([self.kp, self.kv])  # [Kp Kv]: one multiply for both terms
        error = np.empty(12)  # [E, E_dot], then [Kp E, Kv E_dot]
        e, e_dot = error[:6], error[6:]
        v = np.empty(6)
        inverse_dynamics_ = inverse_dynamics_function(self.model)

        def torque(theta: np.ndarray, theta_dot: np.ndarray, theta_des: np.ndarray,
                   theta_dot_des: np.ndarray, theta_ddot_des: np.ndarray) -> np.ndarray:
            subtract(theta_des, theta, e)
            subtract(theta_dot_des, theta_dot, e_dot)
            multiply(gains, error, error)
            add(theta_ddot_des, e_dot, v)  # v = theta_dd_des + Kv E_dot + Kp E, as step's
            add(v, e, v)
            return inverse_dynamics_(theta, theta_dot, v)

        return torque
