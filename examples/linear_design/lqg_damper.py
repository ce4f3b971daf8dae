"""An output-feedback damper designed with python-control from ``repro``'s linear model.

The design (:func:`design`), all on the sampled loop at 64 Hz about the rest pose that
``repro.identify.linear_model.linear_plant`` gives (``repro linearize`` prints it) as a
``control.StateSpace`` from u_d2, u_d3 (N m) to the deflections and their rates:

1. the measured signal: the six outputs gamma, alpha, beta (m, rad, rad) and their rates, the
   deflection estimate every damper sees; with the run's ``damper.deflection_reference =
   "high-pass"`` each goes through the same first-order high-pass the damper receives,
   H(z) = a (z - 1) / (z - a), a = tau / (tau + Ts), tau = 1 / (2 pi cutoff), appended with
   ``control.append`` and put after the plant with ``control.series``;
2. the state feedback: ``control.dlqr`` on that model, u = -K x, with Bryson's weights on the
   deflections and their rates only (the platform's vibration, ``[lqr]``'s deflection scales,
   times RHO) and on the torque (``lqr.torque_scale``); the servo's joint errors are left to
   the computed torque;
3. the observer: ``control.dlqe`` with white torque noise on joints 2 and 3
   (``lqg.joint_torque_noise_std``, through B) and the rope sensors' noise on the estimate
   (``repro.identify.lqg_design.estimate_noise_covariance``, times the high-pass's noise gain);
   the current estimator x[k|k] = x[k|k-1] + M (y[k] - C x[k|k-1]), M = P C' (C P C' + V)^-1;
4. the controller as a ``control.StateSpace`` (x_c = x[k|k-1]): x_c+ = A_c x_c + B_c y,
   u_d = C_c x_c + D_c y; the loop it closes on the model is checked stable
   (``control.feedback``) before it is used.

Used as a user damper: ``--damper examples/linear_design/lqg_damper.py:LinearLqgDamper`` in
``repro contest`` (``rho`` is its tunable) or ``damper = "lqg_damper.py:LinearLqgDamper"`` in an
experiment file; ``python examples/linear_design/lqg_damper.py`` prints the design.
"""

from __future__ import annotations

import math

import control
import numpy as np

from repro.control.deflection import DeflectionReference
from repro.identify.linear_model import LinearPlant, linear_plant, load_plant
from repro.model.params import Params
from repro.model.signals import Reference, SampledMeasurement

#: The measured outputs, in the order the damper stacks them (SI units).
MEASURED = ("gamma", "alpha", "beta", "gamma_dot", "alpha_dot", "beta_dot")
#: The joints u_d acts on (0-based: joints 2 and 3).
JOINTS = (1, 2)
#: N m: the damper's torque limit on each joint. Assumed: a fifth of joint 3's 52 N m limit
#: (arm.torque_limit), so a noise burst in the estimate cannot take the servo's authority.
U_MAX = 10.0
#: The weight on the vibration against the torque (-), the contest's tunable. 1: Bryson's rule
#: as [lqr] states it.
RHO = 1.0


def design_model(params: Params, mode: str,
                 plant: LinearPlant | None = None) -> control.StateSpace:
    """The plant from u_d2, u_d3 to :data:`MEASURED`, through the high-pass if ``mode`` is
    "high-pass" (the plant's 18 states first, then the filter's 6). ``plant``: a linear model
    to use (e.g. ``load_plant("model.npz")`` of ``repro linearize --rates --out model.npz``);
    default the closed servo about the rest pose with ``lqr.coulomb``'s friction (the LQR's
    design model: the motion runs the joints beyond the Coulomb law's zone, base.toml says)."""
    if plant is None:
        plant = linear_plant(params, friction=params.lqr.coulomb, rates=True)
    missing = [n for n in MEASURED if n not in plant.outputs]
    if missing:
        raise ValueError(f"linear_design: the model has no output {', '.join(missing)} "
                         f"(write it with repro linearize --rates)")
    system = plant.system
    measured = system[[plant.outputs.index(n) for n in MEASURED], :]
    if mode != "high-pass":
        return measured
    tau = 1.0 / (2.0 * math.pi * params.damper.highpass_cutoff)
    a = tau / (tau + system.dt)
    highpass = control.ss(control.tf([a, -a], [1.0, -a], dt=system.dt))
    return control.series(measured, control.append(*[highpass] * len(MEASURED)))


def _weights(params: Params, n: int, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """Q (n x n) on the 3 deflections (states 0-2) and their rates (9-11), R (2 x 2)."""
    w = params.lqr
    q = np.zeros(n)
    q[0:3] = rho / np.asarray(w.deflection_scale) ** 2
    q[9:12] = rho / np.asarray(w.deflection_rate_scale) ** 2
    return np.diag(q), np.diag(1.0 / np.asarray(w.torque_scale) ** 2)


def _noise(params: Params, model: control.StateSpace, mode: str) -> tuple[np.ndarray,
                                                                             np.ndarray]:
    """(W 2 x 2 N^2 m^2 on joints 2, 3; V 6 x 6 on the measured signal, SI^2)."""
    from repro.identify.lqg_design import (
        estimate_noise_covariance,
        highpass_coefficient,
        highpass_noise_gain,
    )

    std = np.asarray(params.lqg.joint_torque_noise_std)[list(JOINTS)]
    v = estimate_noise_covariance(params)
    if mode == "high-pass":
        v = v * highpass_noise_gain(highpass_coefficient(params.damper.highpass_cutoff,
                                                         model.dt))
    return np.diag(std**2), v


def design(params: Params, mode: str, rho: float = RHO, plant: LinearPlant | None = None
           ) -> tuple[control.StateSpace, control.StateSpace]:
    """(the design model, the controller from :data:`MEASURED` to u_d2, u_d3); ValueError if
    the loop they close is not stable. ``plant``: as :func:`design_model`."""
    model = design_model(params, mode, plant)
    a, b, c = np.asarray(model.A), np.asarray(model.B), np.asarray(model.C)
    q, r = _weights(params, a.shape[0], rho)
    k, _, _ = control.dlqr(model, q, r)
    w, v = _noise(params, model, mode)
    _, p, _ = control.dlqe(a, b, c, w, v)
    m = np.linalg.solve(c @ p @ c.T + v, c @ p).T
    phi = np.eye(a.shape[0]) - m @ c
    a_bk = a - b @ k
    ctrl = control.ss(a_bk @ phi, a_bk @ m, -k @ phi, -k @ m, model.dt,
                      inputs=list(MEASURED), outputs=["u_d2", "u_d3"])
    closed = control.feedback(model, ctrl, sign=1)
    radius = float(np.max(np.abs(closed.poles())))
    if radius >= 1.0:
        raise ValueError(f"linear_design: the loop is unstable on its own model (spectral "
                         f"radius {radius:.4f}, rho = {rho:g})")
    return model, ctrl


class LinearLqgDamper:
    """LQG on the deflection estimate, designed with python-control from repro's linear model"""

    uses_sign_matrix = False
    #: The contest tunes rho over this range (log grid, by the contest's rule).
    tunables = {"rho": {"range": [0.1, 10.0], "unit": "-", "zero": False,
                        "why": "the vibration's weight against the torque: two decades about "
                               "Bryson's rule (rho = 1)"}}

    def __init__(self, params: Params, sample_time: float, sign_matrix: None,
                 reference: DeflectionReference, rho: float = RHO) -> None:
        self.reference = reference
        _, self.controller = design(params, reference.mode, float(rho))
        c = self.controller
        self._a, self._b = np.asarray(c.A), np.asarray(c.B)
        self._c, self._d = np.asarray(c.C), np.asarray(c.D)
        self._x = np.zeros(self._a.shape[0])

    def reset(self) -> None:
        self.reference.reset()
        self._x[:] = 0.0

    def step(self, measurement: SampledMeasurement, reference: Reference) -> np.ndarray:
        delta, delta_dot = self.reference(measurement.delta, measurement.delta_dot)
        scale = np.asarray(self.reference.scale)          # SI -> delta units
        y = np.concatenate([np.asarray(delta) / scale, np.asarray(delta_dot) / scale])
        u = self._c @ self._x + self._d @ y
        self._x = self._a @ self._x + self._b @ y
        out = np.zeros(6)
        out[list(JOINTS)] = np.clip(u, -U_MAX, U_MAX)
        return out

    def state(self) -> dict[str, float]:
        return {}


if __name__ == "__main__":
    import sys

    from repro.model.params import load_params

    params = load_params()
    given = load_plant(sys.argv[1]) if len(sys.argv) > 1 else None  # a repro linearize file
    for mode in ("initial-rest", "high-pass"):
        model, ctrl = design(params, mode, plant=given)
        closed = control.feedback(model, ctrl, sign=1)
        print(f"{mode}: model {model.nstates} states, controller {ctrl.nstates} states")
        for name, sys_ in (("model alone", model), ("closed loop", closed)):
            wn, zeta, poles = control.damp(sys_, doprint=False)
            light = sorted((w / (2 * math.pi), z) for w, z, s in zip(wn, zeta, poles,
                                                                       strict=True)
                           if s.imag > 0 and z < 0.3)
            print(f"  {name}'s lightly damped modes: " + ", ".join(
                f"{f:.3f} Hz zeta {z:.3f}" for f, z in light))
