"""Design time of the optimal linear damper (issue 13): the sampled closed loop linearised about a
pose and its discrete LQR gain, resolved above the loop into a run's ``config["design"]``.

The model (:func:`linearise`): the plant of eq. 1 on its 9 coordinates [gamma, alpha, beta,
theta_1..6] (:class:`repro.model.plant.Tree`: Pinocchio's M(q) with the motors' armature,
gravity, the platform's springs and damping, the joints' viscous friction), linearised about
the closed loop's static equilibrium at the pose, discretised with a zero-order hold at Ts
(``control.c2d``), and closed with the computed-torque controller's own sampled feedback
(eq. 2 linearised, :class:`repro.control.computed_torque.ComputedTorque`), since the damper's
u_d is added to u_c. Its inputs are u_d on joints 2 and 3; its state
z = [delta (3), e (6), delta_dot (3), e_dot (6)], deviations from the equilibrium, with
e = theta_des - theta.

The gain (:func:`design_lqr`): ``control.dlqr`` with Bryson weights (``params.lqr``):
Q = diag(rho / s_delta^2, 1 / s_e^2, rho / s_delta_dot^2, 1 / s_e_dot^2), R = diag(1 / s_u^2),
u_d = -K z. The design takes a fraction of a second, so it is not cached on disk.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from repro.control.computed_torque import ComputedTorque
from repro.control.lqr_damper import INPUT_JOINTS
from repro.loop.simulate import closed_loop_equilibrium
from repro.model.memo import Memo, params_key
from repro.model.params import Params
from repro.model.plant import N_ARM, N_BASE, PLANT_GROUPS, Tree, build_tree
from repro.model.signals import Reference, SampledMeasurement

#: Central-difference step of the numerical Jacobians (m, rad, rad/s): small against the
#: millimetre deflections, large against float rounding of forces of order 100 N (relative
#: error about 1e-10 / h^2 ... h^2 terms: 1e-6 gives about 1e-8 relative accuracy).
FD_STEP = 1e-6


@dataclass(frozen=True)
class LinearLoop:
    """The sampled closed loop z[k+1] = A z[k] + B u_d[k] about ``pose`` (state order of
    :data:`repro.control.lqr_damper.STATE`); ``q0`` the equilibrium's 9 coordinates."""

    a: np.ndarray      # (18, 18)
    b: np.ndarray      # (18, 2) per N m on joints 2, 3
    pose: np.ndarray   # (6,) rad, theta_des
    q0: np.ndarray     # (9,) m, rad
    ts: float          # s
    b_arm: np.ndarray | None = None  # (18, 6) per N m on joints 1-6 (a torque disturbance's B)
    b_base: np.ndarray | None = None  # (18, 3) per N, N m on gamma, alpha, beta (a force on
    #                                    the base coordinates: the motion's excitation's B)


def state_transform() -> np.ndarray:
    """T with z = T [q - q0; qd]: the arm coordinates turn into errors e = theta_des - theta."""
    signs = np.concatenate([np.ones(N_BASE), -np.ones(N_ARM)])
    return np.diag(np.concatenate([signs, signs]))


def _plant_jacobians(params: Params, tree: Tree, q0: np.ndarray) -> tuple[np.ndarray,
                                                                        np.ndarray]:
    """d(force)/dq and d(force)/dqd (9 x 9) of the plant's right-hand side at rest at q0:
    gravity minus springs (numerically), platform damping and viscous friction (plus the
    Coulomb law's slope at rest if ``lqr.coulomb = "zone"``); Coriolis terms vanish at qd = 0."""
    n = tree.n

    def static(q: np.ndarray) -> np.ndarray:
        return tree.gravity_forces(q) - tree.stiffness * q

    dq = np.empty((n, n))
    for k in range(n):
        e = np.zeros(n)
        e[k] = FD_STEP
        dq[:, k] = (static(q0 + e) - static(q0 - e)) / (2 * FD_STEP)
    slope = tree.damping + tree.viscous
    if params.lqr.coulomb == "zone":
        slope = slope + tree.coulomb / tree.friction_zone
    return dq, -np.diag(slope)


def _controller_jacobian(ct: ComputedTorque, theta0: np.ndarray, ref: Reference) -> np.ndarray:
    """d u_c / d [q; qd] (6 x 18) of eq. 2 at rest at theta0 (the controller sees the joints
    only: zero on the deflection columns)."""
    out = np.zeros((N_ARM, 2 * (N_BASE + N_ARM)))
    zero = np.zeros(N_ARM)
    for k in range(N_ARM):
        e = np.zeros(N_ARM)
        e[k] = FD_STEP
        for rate, col in ((False, N_BASE + k), (True, 2 * N_BASE + N_ARM + k)):
            plus = (theta0, e) if rate else (theta0 + e, zero)
            minus = (theta0, -e) if rate else (theta0 - e, zero)
            up = ct.step(SampledMeasurement(0.0, *plus), ref)
            down = ct.step(SampledMeasurement(0.0, *minus), ref)
            out[:, col] = (up - down) / (2 * FD_STEP)
    return out


@dataclass(frozen=True)
class SampledPlant:
    """The plant alone linearised about the closed loop's equilibrium at ``pose`` and sampled
    with a zero-order hold, x = [q - q0; qd] (SI): x[k+1] = ``ad`` x + ``bd`` u + ``bb`` f
    (u the six joint torques, f generalised forces on gamma, alpha, beta, both deviations from
    the equilibrium's); eq. 2's sampled feedback is u_c[k] = u_c0 + ``feedback`` x[k]."""

    ad: np.ndarray        # (18, 18)
    bd: np.ndarray        # (18, 6) per N m on joints 1-6
    bb: np.ndarray        # (18, 3) per N, N m on the base coordinates
    feedback: np.ndarray  # (6, 18) d u_c / d x
    pose: np.ndarray      # (6,) rad, theta_des
    q0: np.ndarray        # (9,) m, rad
    mass: np.ndarray      # (9, 9) M(q0), SI
    ts: float             # s


def sampled_plant(params: Params, pose: np.ndarray | None = None) -> SampledPlant:
    """:class:`SampledPlant` about holding ``pose`` (rad; default ``arm.rest_pose``), the
    Coulomb law as ``lqr.coulomb`` says (:func:`_plant_jacobians`)."""
    pose = np.array(params.arm.rest_pose if pose is None else pose, dtype=float)
    tree = build_tree(params)
    ct = ComputedTorque.from_params(params)
    ref = Reference(pose, np.zeros(N_ARM), np.zeros(N_ARM))
    q0 = closed_loop_equilibrium(tree, ct, ref)
    n = tree.n
    mass = tree.mass_matrix(q0)
    m_inv = np.linalg.inv(mass)
    dq, dqd = _plant_jacobians(params, tree, q0)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [m_inv @ dq, m_inv @ dqd]])
    b = np.vstack([np.zeros((n, N_ARM)), m_inv[:, N_BASE:]])  # all six joint torques
    ts = 1.0 / params.simulation.sample_rate
    sampled = control.c2d(control.ss(a, b, np.eye(2 * n), 0.0), ts, method="zoh")
    # generalised forces on the three base coordinates, discretised on their own (so that the
    # joint torques' numbers stay those of the design without them)
    base = np.vstack([np.zeros((n, N_BASE)), m_inv[:, :N_BASE]])
    bb = np.asarray(control.c2d(control.ss(a, base, np.eye(2 * n), 0.0), ts, method="zoh").B)
    return SampledPlant(ad=np.asarray(sampled.A), bd=np.asarray(sampled.B), bb=bb,
                        feedback=_controller_jacobian(ct, pose, ref), pose=pose, q0=q0,
                        mass=mass, ts=ts)


#: The groups the sampled closed loop is built from (the plant's, the sampling rate, eq. 2's
#: gains and model), besides ``lqr.coulomb`` and the pose: what :func:`linearise` is kept by.
LOOP_GROUPS = (*PLANT_GROUPS, "controller")
#: Linearised loops by their inputs: every design of a contest condition (each rho, each
#: noise ratio, each realisation) shares its condition's loop (about 17 ms to build).
_LOOPS = Memo("lqr_design.loops", size=16)


def linearise(params: Params, pose: np.ndarray | None = None) -> LinearLoop:
    """The sampled closed loop (plant + eq. 2) linearised about holding ``pose`` (rad; default
    ``arm.rest_pose``, where T1 and T2 start and end); see the module docstring. Kept by its
    inputs (:data:`LOOP_GROUPS`, ``lqr.coulomb``, the pose): the loop is shared, not to be
    changed by its callers."""
    pose = np.array(params.arm.rest_pose if pose is None else pose, dtype=float)
    key = (params_key(params, *LOOP_GROUPS), params.lqr.coulomb, pose.tobytes())
    return _LOOPS.get(key, lambda: _linearise(params, pose))


def _linearise(params: Params, pose: np.ndarray) -> LinearLoop:
    sp = sampled_plant(params, pose)
    # u = u_c + u_d, both held over the sample: u_c[k] = u_c0 + F x[k]
    a_cl = sp.ad + sp.bd @ sp.feedback
    t = state_transform()
    return LinearLoop(a=t @ a_cl @ t, b=t @ sp.bd[:, list(INPUT_JOINTS)], pose=sp.pose,
                      q0=sp.q0, ts=sp.ts, b_arm=t @ sp.bd, b_base=t @ sp.bb)


def weights(params: Params, rho: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Bryson's Q (18 x 18) and R (2 x 2) of ``params.lqr`` (``rho`` overrides lqr.rho)."""
    w = params.lqr
    rho = w.rho if rho is None else float(rho)
    q = np.concatenate([rho / w.deflection_scale**2, 1.0 / w.error_scale**2,
                        rho / w.deflection_rate_scale**2, 1.0 / w.error_rate_scale**2])
    return np.diag(q), np.diag(1.0 / w.torque_scale**2)


@dataclass(frozen=True)
class LqrDesign:
    """A discrete LQR gain on a :class:`LinearLoop`: u_d (joints 2, 3) = -gain z."""

    gain: np.ndarray         # (2, 18) N m per unit of z
    loop: LinearLoop
    closed_poles: np.ndarray  # eigenvalues of A - B K (z-plane)
    open_poles: np.ndarray    # eigenvalues of A (computed torque alone)

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.closed_poles)))


def kept_by_arrays(fn: Callable[..., tuple[np.ndarray, ...]]
                   ) -> Callable[..., tuple[np.ndarray, ...]]:
    """``fn`` of arrays, its results kept by its arguments' bytes (copies handed out): a
    contest designs hundreds of LQGs on one model whose Riccati equations repeat, the
    controller's for every noise ratio at one rho and the filter's for every rho at one noise
    ratio (a DARE of the 24-state model takes 20-30 ms here). The same arguments give the same
    numbers, so keeping them changes none; the oldest go past 512."""
    kept: dict[bytes, tuple[np.ndarray, ...]] = {}

    @functools.wraps(fn)
    def wrapper(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
        h = hashlib.sha256()
        for x in arrays:
            x = np.ascontiguousarray(x, dtype=float)
            h.update(repr(x.shape).encode())
            h.update(x.tobytes())
        key = h.digest()
        if key not in kept:
            if len(kept) >= 512:
                kept.pop(next(iter(kept)))
            kept[key] = tuple(np.array(y, copy=True) for y in fn(*arrays))
        return tuple(np.array(y, copy=True) for y in kept[key])

    return wrapper


@kept_by_arrays
def dlqr(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray,
                                                                            np.ndarray]:
    """python-control's discrete LQR: (K, S) with u = -K x minimising sum x'Qx + u'Ru."""
    k, s, _ = control.dlqr(a, b, q, r)
    return np.asarray(k), np.asarray(s)


def design_lqr(params: Params, pose: np.ndarray | None = None,
               rho: float | None = None) -> LqrDesign:
    """The LQR gain of ``params.lqr`` on the loop linearised about ``pose``."""
    loop = linearise(params, pose)
    q, r = weights(params, rho)
    k, _ = dlqr(loop.a, loop.b, q, r)
    return LqrDesign(gain=k, loop=loop, closed_poles=np.linalg.eigvals(loop.a - loop.b @ k),
                     open_poles=np.linalg.eigvals(loop.a))


def spectral_radius(loop: LinearLoop, gain: np.ndarray) -> float:
    """max |eig(A - B K)| of ``gain`` on ``loop`` (< 1: the sampled loop is stable)."""
    return float(np.max(np.abs(np.linalg.eigvals(loop.a - loop.b @ np.asarray(gain)))))


def resolve_lqr(params: Params) -> dict[str, Any]:
    """``{"lqr_gain": 2 x 18 list, "lqr_source": text}`` for a run's ``config["design"]``: the
    gain designed about ``arm.rest_pose`` (the trajectories' start and end, where the residual
    vibration is measured; ``repro frontier`` reports how it holds at T1's far pose)."""
    d = design_lqr(params)
    return {"lqr_gain": d.gain.tolist(),
            "lqr_source": (f"discrete LQR (control.dlqr, zoh at {1 / d.loop.ts:g} Hz) about "
                           f"the rest pose, rho = {params.lqr.rho:g}, closed-loop spectral "
                           f"radius {d.spectral_radius:.4f}")}
