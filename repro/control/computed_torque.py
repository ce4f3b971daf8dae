"""Rigid-body computed-torque (inverse dynamics) control, eq. 2 of the paper."""

from __future__ import annotations

from collections.abc import Callable, Sequence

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

    def reference_torque(self, theta_des: Sequence[Sequence[float]],
                         theta_dot_des: Sequence[Sequence[float]],
                         theta_ddot_des: Sequence[Sequence[float]]
                         ) -> Callable[[int, np.ndarray, np.ndarray], np.ndarray]:
        """:meth:`step` along a reference known ahead, for the rigid loop's per-sample call
        (:func:`repro.loop.simulate.simulate`): ``torque(k, theta, theta_dot)`` is u_c (6,) N m
        at sample k of the reference's rows (6 floats each, rad, rad/s, rad/s^2, as
        ``ndarray.tolist`` gives them) for the encoders ``theta``, ``theta_dot`` (float arrays
        (6,)), a fresh array each call. v is formed on plain floats, written out joint by
        joint: numpy's overhead on six numbers costs more than the arithmetic, and the same
        operations in the same order as :meth:`step` give its numbers to the bit (the tests
        compare them). The gains are taken as they are now."""
        (p1, p2, p3, p4, p5, p6), (c1, c2, c3, c4, c5, c6) = self.kp.tolist(), self.kv.tolist()
        inverse_dynamics_ = inverse_dynamics_function(self.model)
        array = np.array

        def torque(k: int, theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
            t1, t2, t3, t4, t5, t6 = theta.tolist()
            w1, w2, w3, w4, w5, w6 = theta_dot.tolist()
            d1, d2, d3, d4, d5, d6 = theta_des[k]
            s1, s2, s3, s4, s5, s6 = theta_dot_des[k]
            a1, a2, a3, a4, a5, a6 = theta_ddot_des[k]
            # v = theta_dd_des + Kv E_dot + Kp E, summed in that order as step's
            v = array([a1 + c1 * (s1 - w1) + p1 * (d1 - t1), a2 + c2 * (s2 - w2) + p2 * (d2 - t2),
                       a3 + c3 * (s3 - w3) + p3 * (d3 - t3), a4 + c4 * (s4 - w4) + p4 * (d4 - t4),
                       a5 + c5 * (s5 - w5) + p5 * (d5 - t5), a6 + c6 * (s6 - w6) + p6 * (d6 - t6)])
            return inverse_dynamics_(theta, theta_dot, v)

        return torque
