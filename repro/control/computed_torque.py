"""Rigid-body computed-torque (inverse dynamics) control, eq. 2 of the paper."""

from __future__ import annotations

import numpy as np

from repro.model.params import Params
from repro.model.puma import ArmModel, inverse_dynamics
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
