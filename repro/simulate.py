"""The closed loop: plant (eq. 1) + controllers sampled at 64 Hz with a zero-order hold.

With the computed-torque controller alone (u_d = 0) this is the paper's "rigid body control
only" baseline (section V). The run starts from the closed loop's static equilibrium: the
springs carry the weight, and the arm rests where the controller's torque balances gravity
(with a mismatched model that is not exactly at theta_des).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from repro.control.base import Controller, Reference, SampledMeasurement
from repro.control.computed_torque import ComputedTorque
from repro.params import Params
from repro.plant import N_BASE, ExudynPlant, Tree
from repro.trajectories import JointTrajectory


@dataclass
class ClosedLoopResult:
    """Time series of one closed-loop run, one row per sample instant t_k = k Ts."""

    t: np.ndarray              # (N+1,) s
    q: np.ndarray              # (N+1, 9) plant coordinates [gamma alpha beta theta1..6]
    qd: np.ndarray             # (N+1, 9) their rates
    theta_des: np.ndarray      # (N+1, 6) rad
    theta_dot_des: np.ndarray  # (N+1, 6) rad/s
    u_c: np.ndarray            # (N+1, 6) N m, computed torque requested (eq. 2)
    u: np.ndarray              # (N+1, 6) N m, applied after saturation, held over the sample
    compute_time: np.ndarray   # (N+1,) s, controller wall time per sample
    params: Params = field(repr=False)

    @property
    def delta(self) -> np.ndarray:
        """(N+1, 3) true deflections gamma (m), alpha, beta (rad)."""
        return self.q[:, :N_BASE]

    @property
    def theta(self) -> np.ndarray:
        """(N+1, 6) joint angles, rad."""
        return self.q[:, N_BASE:]

    @property
    def joint_error(self) -> np.ndarray:
        """(N+1, 6) E = theta_des - theta, rad."""
        return self.theta_des - self.theta


def closed_loop_equilibrium(tree: Tree, controller: Controller, reference: Reference,
                            tol: float = 1e-12, max_iter: int = 50) -> np.ndarray:
    """Plant coordinates q (9,) at rest where springs, gravity and the controller's torque for
    ``reference`` balance: Q_g(q) - K q + [0; u_c(theta)] = 0 (Newton's method)."""
    zeros = np.zeros(tree.n - N_BASE)

    def residual(q: np.ndarray) -> np.ndarray:
        u = controller.step(SampledMeasurement(0.0, q[N_BASE:], zeros), reference)
        r = tree.gravity_forces(q) - tree.stiffness * q
        r[N_BASE:] += u
        return r

    q = np.concatenate([np.zeros(N_BASE), reference.theta])
    scale = np.maximum(np.abs(tree.gravity_forces(q)), 1.0)
    for _ in range(max_iter):
        r = residual(q)
        if np.all(np.abs(r) <= tol * scale):
            return q
        jac = np.empty((tree.n, tree.n))
        h = 1e-7
        for k in range(tree.n):
            e = np.zeros(tree.n)
            e[k] = h
            jac[:, k] = (residual(q + e) - residual(q - e)) / (2 * h)
        q = q - np.linalg.solve(jac, r)
    raise RuntimeError("closed-loop equilibrium: Newton iteration did not converge")


def simulate(params: Params, trajectory: JointTrajectory, duration: float,
             controller: Controller | None = None, substeps: int | None = None,
             plant: ExudynPlant | None = None) -> ClosedLoopResult:
    """Run the 64 Hz closed loop for ``duration`` s (rounded to whole samples).

    ``controller`` defaults to computed torque (eq. 2) with the parameter set's gains and
    model; ``plant`` may be passed to reuse an Exudyn system between runs.
    """
    plant = plant if plant is not None else ExudynPlant(params)
    controller = controller if controller is not None else ComputedTorque.from_params(params)
    ts = 1.0 / params.simulation.sample_rate
    n_samples = int(round(duration / ts))
    theta_des = np.empty((n_samples + 1, 6))
    theta_dot_des = np.empty((n_samples + 1, 6))
    u_c = np.empty((n_samples + 1, 6))
    compute_time = np.empty(n_samples + 1)

    controller.reset()
    q0 = closed_loop_equilibrium(plant.tree, controller, trajectory(0.0))
    controller.reset()

    def on_sample(k: int, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        start = time.perf_counter()
        ref = trajectory(t)
        u = controller.step(SampledMeasurement(t, q[N_BASE:], qd[N_BASE:]), ref)
        compute_time[k] = time.perf_counter() - start
        theta_des[k], theta_dot_des[k], u_c[k] = ref.theta, ref.theta_dot, u
        return u

    log = plant.run(q0, np.zeros(plant.n), n_samples, on_sample, substeps=substeps)
    return ClosedLoopResult(t=log.t, q=log.q, qd=log.qd, theta_des=theta_des,
                            theta_dot_des=theta_dot_des, u_c=u_c, u=log.u,
                            compute_time=compute_time, params=params)

