"""Design time of the same-information bound: a discrete LQG damper that sees only what the PD
and NN dampers see, the rope sensors' deflection estimate [delta; delta_dot] after the same
deflection reference (``damper.deflection_reference``), and acts on joints 2 and 3 on top of the
same computed torque. Its cost is the LQR's (:func:`repro.identify.lqr_design.weights`, ``[lqr]``),
so the LQR (all information) and the LQG (same information) bound one cost.

The design model (:func:`design_model`), about the rest pose:

* the sampled closed loop of :func:`repro.identify.lqr_design.linearise` (plant + eq. 2, zoh at
  Ts), z[k+1] = A z[k] + B u_d[k] + G w[k], G the loop's input matrix of all six joint torques
  and w white torque (``lqg.noise_ratio`` x ``lqg.joint_torque_noise_std``, N m, held over a
  sample);
* ``initial-rest``: the measurement is y = C z + v, C the delta and delta_dot rows of z;
* ``high-pass``: six filter states s, exactly the damper's discrete filter
  y_k = a (y_k-1 + x_k - x_k-1), a = tau / (tau + Ts), on x = C z: with s_k = a (y_k-1 - x_k-1),
  s[k+1] = a s[k] + a (a - 1) C z[k] and y[k] = s[k] + a C z[k] + v[k], so the model's y IS the
  high-passed signal (s = 0 at the start at rest, as the filter's first output is 0).

The motion's excitation of the base (:func:`motion_excitation`, issue 32 item 3): the arm's
motion along the run's reference pushes on the platform, which a model about a pose at rest
does not contain; a filter that knows only joint-torque noise explains that base motion as
torques on the joints and invents joint errors that the gain's servo terms then fight. The
model therefore adds white generalised forces on the three base coordinates (through the
loop's own input matrix of base forces, :attr:`repro.identify.lqr_design.LinearLoop.b_base`),
sized from the motion: per base coordinate, the standard deviation over the motion of the
generalised force that holding the base at rest takes while the arm follows the reference
(M(q) qdd - gravity - Coriolis forces, base rows, q = [0, theta_d]). The numbers are the
motion's, not tuned; a run at rest (``hold``) gets none.

Measurement noise (:func:`estimate_noise_covariance`): each rope reading's error is Gaussian
noise plus uniform quantisation (:func:`repro.model.sensors.effective_noise_std`), mapped to
delta and delta_dot by the estimator of eq. 12 linearised at rest (A^-1 of eq. 9). Through the
high-pass filter the exact noise is the filtered white noise, whose spectrum vanishes at zero
frequency: a steady-state Kalman filter on that model has no stabilising solution (it would
integrate the filter back, rebuilding the quasi-static sag the high-pass is there to remove).
The design therefore takes the filtered noise as white on y with the filtered noise's variance,
2 a^2 / (1 + a) times the estimate's (the sum of the filter's squared impulse response).

The damper (:class:`repro.control.lqg_damper.LQGDamper`) measures y[k] at t_k and applies
u_d[k] over [t_k, t_k+1) (:mod:`repro.loop.simulate`): a current estimator, x_hat[k|k] =
x_hat[k|k-1] + M (y[k] - C x_hat[k|k-1]), u_d[k] = -K x_hat[k|k], x_hat[k+1|k] = A x_hat[k|k] +
B u_d[k], with M = P C' (C P C' + V)^-1 from the a-priori covariance P of ``control.dlqe``
(whose own gain L = A M is the predictor's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
import scipy.linalg

from repro.control.lqg_damper import MEASURED_STATES
from repro.identify.lqr_design import LinearLoop, dlqr, kept_by_arrays, linearise, weights
from repro.model.params import Params
from repro.model.plant import N_BASE, build_tree
from repro.model.sensors import Adc, Layout, design_matrix, effective_noise_std


def highpass_coefficient(cutoff_hz: float, ts: float) -> float:
    """a = tau / (tau + Ts), tau = 1 / (2 pi cutoff) (Hz, s): the deflection reference's
    discrete high-pass (:class:`repro.control.deflection.DeflectionReference`)."""
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    return tau / (tau + ts)


def highpass_noise_gain(a: float) -> float:
    """Variance of the high-pass's output per unit variance of white input: the sum of its
    squared impulse response a, a (a - 1), a^2 (a - 1), ...: a^2 + (1 - a)^2 a^2 / (1 - a^2) =
    2 a^2 / (1 + a)."""
    return 2.0 * a * a / (1.0 + a)


def estimate_noise_covariance(params: Params) -> np.ndarray:
    """(6, 6) covariance of the estimate [delta; delta_dot] (m, rad, rad; m/s, rad/s, rad/s)
    from the three rope readings' noise and quantisation, through the estimator linearised at
    rest (delta = A^-1 m, delta_dot = A^-1 m_dot, rows in [gamma, alpha, beta] order).
    ``sensors.velocity_source = differentiated``: the rate noise of the backward difference and
    low-pass (cross-correlation with the positions neglected). ValueError for
    ``sensors.estimator = true`` (no noise: the Kalman filter has no measurement noise)."""
    s = params.sensors
    if s.estimator == "true":
        raise ValueError("lqg: sensors.estimator = 'true' has no measurement noise; the Kalman "
                         "filter needs the sensors' noise (use exact, newton or linear)")
    layout = Layout.from_config(s)
    layout.check()
    inv = np.linalg.inv(design_matrix(layout))[[2, 0, 1]]
    pos = effective_noise_std(s.position_noise_std, Adc(s.adc_bits, s.position_full_scale))
    if s.velocity_source == "measured":
        vel = effective_noise_std(s.velocity_noise_std, Adc(s.adc_bits, s.velocity_full_scale))
    else:
        ts = 1.0 / params.simulation.sample_rate
        lag = 1.0 - math.exp(-2.0 * math.pi * s.velocity_filter_cutoff * ts)
        # r_k = (1 - lag) r_k-1 + lag (n_k - n_k-1) / Ts: c (1 - z^-1) / (1 - b z^-1), variance
        # c^2 2 / (1 + b) per unit of white input, c = lag / Ts, b = 1 - lag
        vel = pos * (lag / ts) * math.sqrt(2.0 / (2.0 - lag))
    cov = np.zeros((6, 6))
    cov[:3, :3] = pos**2 * inv @ inv.T
    cov[3:, 3:] = vel**2 * inv @ inv.T
    return cov


@dataclass(frozen=True)
class LqgModel:
    """The LQG's design model: x[k+1] = a x + b u_d + g w, y = c x + v, E[w w'] = w_cov,
    E[v v'] = v_cov; x = [z (18); s (6, high-pass only)]; ``q`` (the LQR's Q, zero on s) and
    ``r`` weigh x and u_d."""

    a: np.ndarray        # (n, n)
    b: np.ndarray        # (n, 2) per N m on joints 2, 3
    g: np.ndarray        # (n, 6) per N m on joints 1-6
    c: np.ndarray        # (6, n) y = [delta; delta_dot] (SI), filtered in high-pass mode
    w_cov: np.ndarray    # (6, 6) N^2 m^2
    v_cov: np.ndarray    # (6, 6) SI^2
    q: np.ndarray        # (n, n)
    r: np.ndarray        # (2, 2) 1/(N m)^2
    mode: str            # damper.deflection_reference
    highpass: float      # a of the filter (0 for initial-rest)
    loop: LinearLoop

    @property
    def n(self) -> int:
        return self.a.shape[0]


def motion_excitation(params: Params, trajectory: str | None) -> np.ndarray:
    """(3,) N, N m, N m: the motion's excitation of the base coordinates [gamma, alpha, beta]
    (module docstring): the standard deviation over the motion of ``trajectory`` (sampled at
    the loop's rate) of the generalised force that holds the base at rest while the arm
    follows the reference; zeros for no trajectory or ``hold``."""
    if trajectory is None or trajectory == "hold":
        return np.zeros(N_BASE)
    from repro.loop.trajectories import make_trajectory, sample

    motion = make_trajectory(params, trajectory)
    ts = 1.0 / params.simulation.sample_rate
    times = np.arange(0.0, motion.motion_time + ts / 2, ts)
    theta, theta_dot, theta_ddot = sample(motion, times)
    tree = build_tree(params)
    zero = np.zeros(N_BASE)
    forces = np.empty((len(times), N_BASE))
    for k in range(len(times)):
        q = np.concatenate([zero, theta[k]])
        qd = np.concatenate([zero, theta_dot[k]])
        qdd = np.concatenate([zero, theta_ddot[k]])
        f = tree.mass_matrix(q) @ qdd - tree.gravity_forces(q) - tree.velocity_forces(q, qd)
        forces[k] = f[:N_BASE]
    return forces.std(axis=0)


def design_model(params: Params, rho: float | None = None,
                 loop: LinearLoop | None = None,
                 excitation: np.ndarray | None = None) -> LqgModel:
    """The LQG's design model of ``params`` (see the module docstring); ``rho`` overrides
    ``lqr.rho`` in the cost, ``loop`` reuses a :func:`linearise` result, ``excitation`` (3,)
    N, N m, N m: the motion's white forces on the base coordinates (:func:`motion_excitation`;
    None: none)."""
    loop = loop if loop is not None else linearise(params)
    q18, r = weights(params, rho)
    n18 = loop.a.shape[0]
    c18 = np.zeros((len(MEASURED_STATES), n18))
    c18[np.arange(len(MEASURED_STATES)), list(MEASURED_STATES)] = 1.0
    torque_var = (params.lqg.noise_ratio
                  * np.asarray(params.lqg.joint_torque_noise_std, dtype=float)) ** 2
    if excitation is not None and np.any(np.asarray(excitation) > 0):
        g18 = np.hstack([loop.b_arm, loop.b_base])
        w_cov = np.diag(np.concatenate([torque_var, np.asarray(excitation, dtype=float) ** 2]))
    else:
        g18, w_cov = loop.b_arm, np.diag(torque_var)
    v_x = estimate_noise_covariance(params)
    mode = params.damper.deflection_reference
    if mode == "initial-rest":
        return LqgModel(a=loop.a, b=loop.b, g=g18, c=c18, w_cov=w_cov, v_cov=v_x,
                        q=q18, r=r, mode=mode, highpass=0.0, loop=loop)
    hp = highpass_coefficient(params.damper.highpass_cutoff, loop.ts)
    nf = c18.shape[0]
    a = np.block([[loop.a, np.zeros((n18, nf))], [hp * (hp - 1.0) * c18, hp * np.eye(nf)]])
    b = np.vstack([loop.b, np.zeros((nf, loop.b.shape[1]))])
    g = np.vstack([g18, np.zeros((nf, g18.shape[1]))])
    c = np.hstack([hp * c18, np.eye(nf)])
    q = scipy.linalg.block_diag(q18, np.zeros((nf, nf)))
    return LqgModel(a=a, b=b, g=g, c=c, w_cov=w_cov, v_cov=highpass_noise_gain(hp) * v_x,
                    q=q, r=r, mode=mode, highpass=hp, loop=loop)


@kept_by_arrays
def kalman(a: np.ndarray, g: np.ndarray, c: np.ndarray, w_cov: np.ndarray,
           v_cov: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steady-state Kalman filter of x+ = a x + g w, y = c x + v by ``control.dlqe``:
    (P a-priori covariance, M current-estimator gain P c' (c P c' + V)^-1, L = a M the
    predictor's gain that dlqe returns)."""
    # the process noise as a covariance on the state, symmetrised: G W G' formed inside dlqe
    # can miss its symmetry check by round-off when W's entries span many decades
    gwg = g @ w_cov @ g.T
    big_l, p, _ = control.dlqe(a, np.eye(a.shape[0]), c, (gwg + gwg.T) / 2, v_cov)
    p = np.asarray(p)
    m = np.linalg.solve(c @ p @ c.T + v_cov, c @ p).T
    return p, m, np.asarray(big_l)


@dataclass(frozen=True)
class LinearController:
    """A discrete linear output feedback x_c+ = a x_c + b y, u_d = c x_c + d y (the controller
    of an LQG, or a static gain with no state: a 0 x 0)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray

    @classmethod
    def static(cls, gain: np.ndarray) -> LinearController:
        """u_d = -gain y (e.g. the PD of eq. 13 on joints 2 and 3)."""
        gain = np.asarray(gain, dtype=float)
        return cls(np.zeros((0, 0)), np.zeros((0, gain.shape[1])), np.zeros((gain.shape[0], 0)),
                   -gain)


@dataclass(frozen=True)
class LqgDesign:
    """The LQG of a :class:`LqgModel`: u_d (joints 2, 3) = -gain x_hat[k|k], x_hat by the
    current estimator with ``kalman_gain`` M (see the module docstring)."""

    gain: np.ndarray          # (2, n) N m per unit of x
    kalman_gain: np.ndarray   # (n, 6) current estimator's M
    predictor_gain: np.ndarray  # (n, 6) dlqe's L = A M
    covariance: np.ndarray    # (n, n) a-priori error covariance P
    model: LqgModel
    closed_poles: np.ndarray  # eigenvalues of plant + filter + gain (2 n, z-plane)
    open_poles: np.ndarray    # eigenvalues of the model's A (computed torque alone)

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.closed_poles)))

    @property
    def controller(self) -> LinearController:
        """The damper as an output feedback of y: x_c = x_hat[k|k-1]."""
        md = self.model
        phi = np.eye(md.n) - self.kalman_gain @ md.c
        a_bk = md.a - md.b @ self.gain
        return LinearController(a_bk @ phi, a_bk @ self.kalman_gain, -self.gain @ phi,
                                -self.gain @ self.kalman_gain)


def closed_loop(model: LqgModel, ctrl: LinearController) -> tuple[np.ndarray, np.ndarray,
                                                                  np.ndarray, np.ndarray,
                                                                  np.ndarray]:
    """The model closed by ``ctrl``: (A_cl, B_w, B_v, C_u, D_u) with X = [x; x_c],
    X+ = A_cl X + B_w w + B_v v and u_d = C_u X + D_u v."""
    a, b, c = model.a, model.b, model.c
    nc = ctrl.a.shape[0]
    a_cl = np.block([[a + b @ ctrl.d @ c, b @ ctrl.c], [ctrl.b @ c, ctrl.a]])
    b_w = np.vstack([model.g, np.zeros((nc, model.g.shape[1]))])
    b_v = np.vstack([b @ ctrl.d, ctrl.b])
    return a_cl, b_w, b_v, np.hstack([ctrl.d @ c, ctrl.c]), ctrl.d


def closed_loop_radius(model: LqgModel, ctrl: LinearController) -> float:
    """max |eig| of the model closed by ``ctrl`` (< 1: stable)."""
    return float(np.max(np.abs(np.linalg.eigvals(closed_loop(model, ctrl)[0]))))


def expected_cost(model: LqgModel, ctrl: LinearController) -> float:
    """E[x' Q x + u_d' R u_d] per sample in steady state under the model's noise (discrete
    Lyapunov equation); inf if the closed loop is unstable."""
    a_cl, b_w, b_v, c_u, d_u = closed_loop(model, ctrl)
    if np.max(np.abs(np.linalg.eigvals(a_cl))) >= 1.0:
        return math.inf
    forcing = b_w @ model.w_cov @ b_w.T + b_v @ model.v_cov @ b_v.T
    sigma = scipy.linalg.solve_discrete_lyapunov(a_cl, forcing)
    n = model.n
    cost_x = np.trace(model.q @ sigma[:n, :n])
    cost_u = np.trace(model.r @ (c_u @ sigma @ c_u.T + d_u @ model.v_cov @ d_u.T))
    return float(cost_x + cost_u)


def design_lqg(params: Params, rho: float | None = None,
               loop: LinearLoop | None = None,
               excitation: np.ndarray | None = None) -> LqgDesign:
    """The LQG of ``params`` about the rest pose: ``control.dlqr`` with the LQR's weights
    (``rho`` overrides ``lqr.rho``) and ``control.dlqe`` with the model's noise (the motion's
    ``excitation`` of the base included, :func:`design_model`)."""
    model = design_model(params, rho, loop, excitation)
    k, _ = dlqr(model.a, model.b, model.q, model.r)
    p, m, big_l = kalman(model.a, model.g, model.c, model.w_cov, model.v_cov)
    partial = LqgDesign(gain=k, kalman_gain=m, predictor_gain=big_l, covariance=p, model=model,
                        closed_poles=np.zeros(0), open_poles=np.linalg.eigvals(model.a))
    poles = np.linalg.eigvals(closed_loop(model, partial.controller)[0])
    return LqgDesign(gain=k, kalman_gain=m, predictor_gain=big_l, covariance=p, model=model,
                     closed_poles=poles, open_poles=partial.open_poles)


def resolve_lqg(params: Params, trajectory: str | None = None) -> dict[str, Any]:
    """``{"lqg_controller": {...}, "lqg_source": text}`` for a run's ``config["design"]``: the
    design model's a, b, c (plain lists), the LQR gain K and the Kalman gain M of
    :class:`repro.control.lqg_damper.LQGDamper`, with the deflection reference they assume;
    the model holds the excitation of the run's ``trajectory`` (:func:`motion_excitation`)."""
    excitation = motion_excitation(params, trajectory)
    d = design_lqg(params, excitation=excitation)
    md = d.model
    ctrl = {"a": md.a.tolist(), "b": md.b.tolist(), "c": md.c.tolist(),
            "gain": d.gain.tolist(), "kalman_gain": d.kalman_gain.tolist(),
            "deflection_reference": md.mode, "highpass": md.highpass}
    return {"lqg_controller": ctrl,
            "lqg_source": (f"discrete LQG (control.dlqe + control.dlqr, zoh at "
                           f"{1 / md.loop.ts:g} Hz) about the rest pose on the {md.mode} "
                           f"deflection estimate, rho = {params.lqr.rho:g}, joint-torque "
                           f"noise x {params.lqg.noise_ratio:g}, the motion's "
                           f"excitation of the base {_forces_text(excitation)}, closed-loop "
                           f"spectral radius {d.spectral_radius:.4f}")}


def _forces_text(excitation: np.ndarray) -> str:
    if not np.any(excitation > 0):
        return "none (no motion)"
    return (f"(std over {('gamma', 'alpha', 'beta')}) {excitation[0]:.3g} N, "
            f"{excitation[1]:.3g} N m, {excitation[2]:.3g} N m")
