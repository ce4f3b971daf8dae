"""Design time of the second same-information bound: the optimal *static* output feedback on the
deflection estimate, u_d (joints 2, 3) = -F y, y = [delta; delta_dot] (SI) after the same
deflection reference the PD and NN see (``damper.deflection_reference``), F a full 2 x 6 gain.
The PD of eq. 13, u_d = -S (K_dp delta + K_dv delta_dot) with S the sign matrix's rows 2 and 3,
is the special case F = S diag(K_dp, K_dp, K_dp, K_dv, K_dv, K_dv).

Model and cost are the LQG's (:func:`repro.identify.lqg_design.design_model`: the rest pose's
sampled closed loop, augmented with the high-pass filter's states, torque noise w on the six
joints and measurement noise v on y; the LQR's Bryson weights with ``lqr.rho``). With
x+ = A x + B u + G w, y = C x + v and u = -F y the closed loop is

    x+ = A_cl x + G w - B F v,   A_cl = A - B F C,

and the expected cost per sample in steady state is (the same number as
:func:`repro.identify.lqg_design.expected_cost` of the static controller)

    J(F) = tr(Q P) + tr(R F (C P C' + V) F'),   P = A_cl P A_cl' + G W G' + B F V F' B'.

Its gradient (:func:`cost_and_gradient`), with the adjoint L = A_cl' L A_cl + Q + C' F' R F C,
is the static-output-feedback necessary condition with measurement noise:

    dJ/dF = 2 [(R + B' L B) F (C P C' + V) - B' L A P C'].

The design (:func:`design_sof`) evaluates F = 0 and a small grid of PDs of eq. 13's form (both
signs of the paper's S), starts from the cheapest stable one and runs BFGS on log J over a
scaled gain (F = diag(s_u) F~ diag(1 / s_y), s_u the Bryson torque scales, s_y the measurement's
standard deviation with no damper, so that F~ ~ 1 is a torque of one Bryson scale per standard
deviation of the signal). J is infinite at the stability boundary and outside it (returned as
inf: the line search backs off), so the descent never leaves the stable set, and the result is
no worse than its start, hence than every PD of the grid and the zero gain, by construction.

Stopping rule: BFGS stops when the gradient of log J in the scaled gain is below
:data:`GRADIENT_TOLERANCE` (max norm). A gradient of 1e-6 bounds the remaining first-order
improvement to a relative 1e-6 per unit of scaled gain: far below anything the model's own
errors (the rest-pose linearisation, the white stand-in for the filtered noise) can resolve, and
reached in a few tens of iterations; :data:`MAX_ITERATIONS` bounds the work.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
import scipy.optimize

from repro.identify.lqg_design import LqgModel, design_model
from repro.identify.lqr_design import LinearLoop
from repro.model.params import Params

#: BFGS's stopping tolerance: max |d log J / d F~| (see the module docstring).
GRADIENT_TOLERANCE = 1e-6
#: BFGS's iteration cap (a design converges in a few tens).
MAX_ITERATIONS = 500
#: The starting grid of PD gains of eq. 13's form, SI (N m/m or N m/rad; N m s/m or N m s/rad):
#: 0 and one point per decade over the span of the dampers' PD range (registry.PD_TUNABLES) and
#: below it, where the model's PDs are stable.
START_KDP = (0.0, 1.0, 10.0, 100.0, 1.0e3, 1.0e4)
START_KDV = (0.0, 0.1, 1.0, 10.0, 100.0, 1.0e3)


def pd_gain(sign_rows: np.ndarray, kdp: float, kdv: float) -> np.ndarray:
    """F (2, 6) of the PD of eq. 13, u_d = -S (K_dp delta + K_dv delta_dot), S (2, 6) the sign
    matrix's rows of joints 2 and 3."""
    return np.asarray(sign_rows, dtype=float) * np.array([kdp] * 3 + [kdv] * 3)


def closed_loop_radius(model: LqgModel, gain: np.ndarray) -> float:
    """max |eig(A - B F C)| (< 1: stable)."""
    a_cl = model.a - model.b @ gain @ model.c
    return float(np.max(np.abs(np.linalg.eigvals(a_cl))))


def cost_and_gradient(model: LqgModel, gain: np.ndarray) -> tuple[float, np.ndarray]:
    """(J, dJ/dF) of u_d = -F y on the model (module docstring); (inf, nan) if unstable."""
    a, b, c, q, r, v = model.a, model.b, model.c, model.q, model.r, model.v_cov
    f = np.asarray(gain, dtype=float)
    a_cl = a - b @ f @ c
    if np.max(np.abs(np.linalg.eigvals(a_cl))) >= 1.0:
        return math.inf, np.full(f.shape, np.nan)
    bf = b @ f
    forcing = model.g @ model.w_cov @ model.g.T + bf @ v @ bf.T
    p = scipy.linalg.solve_discrete_lyapunov(a_cl, forcing)
    fc = f @ c
    lam = scipy.linalg.solve_discrete_lyapunov(a_cl.T, q + fc.T @ r @ fc)
    y_cov = c @ p @ c.T + v
    cost = float(np.trace(q @ p) + np.trace(r @ f @ y_cov @ f.T))
    grad = 2.0 * ((r + b.T @ lam @ b) @ f @ y_cov - b.T @ lam @ a @ p @ c.T)
    return cost, grad


def cost(model: LqgModel, gain: np.ndarray) -> float:
    """J of u_d = -F y on the model (inf if unstable)."""
    return cost_and_gradient(model, gain)[0]


@dataclass(frozen=True)
class SofDesign:
    """The optimal static output feedback of a :class:`LqgModel`: u_d (joints 2, 3) = -gain y."""

    gain: np.ndarray          # (2, 6) SI: N m per m or rad, N m s per m or rad
    cost: float               # J at the gain
    start_cost: float         # J at the start (the best of zero and the PD grid)
    start: str                # which start: "zero" or "pd K_dp=..., K_dv=..., sign ..."
    zero_cost: float          # J with no damper
    pd_cost: float            # J of the best PD of the start grid (inf if none is stable)
    iterations: int
    evaluations: int
    converged: bool
    message: str
    spectral_radius: float
    model: LqgModel


def _scales(model: LqgModel) -> tuple[np.ndarray, np.ndarray]:
    """(s_u (2,), s_y (6,)): the Bryson torque scales and the measurement's std with no damper
    (of the model's forcing; its noise's std where a channel would be 0)."""
    s_u = 1.0 / np.sqrt(np.diag(model.r))
    p0 = scipy.linalg.solve_discrete_lyapunov(model.a, model.g @ model.w_cov @ model.g.T)
    var = np.diag(model.c @ p0 @ model.c.T + model.v_cov)
    return s_u, np.sqrt(np.maximum(var, np.finfo(float).tiny))


def design_sof(params: Params, rho: float | None = None,
               loop: LinearLoop | None = None,
               excitation: np.ndarray | None = None) -> SofDesign:
    """The optimal static output feedback of ``params`` (module docstring); ``rho`` overrides
    ``lqr.rho``, ``loop`` reuses a linearisation, ``excitation`` is the motion's on the base
    (the LQG's model's, :func:`repro.identify.lqg_design.motion_excitation`). ValueError if no
    start is stable."""
    model = design_model(params, rho, loop, excitation)
    rows = np.asarray(params.damper.paper_sign_matrix, dtype=float)[1:3]
    zero = np.zeros((2, model.c.shape[0]))
    zero_cost = cost(model, zero)
    best = (zero_cost, zero, "zero")
    pd_best = math.inf
    for sign in (1.0, -1.0):
        for kdp in START_KDP:
            for kdv in START_KDV:
                if kdp == 0.0 and kdv == 0.0:
                    continue
                f = sign * pd_gain(rows, kdp, kdv)
                j = cost(model, f)
                pd_best = min(pd_best, j)
                if j < best[0]:
                    best = (j, f, f"pd K_dp={kdp:g}, K_dv={kdv:g}, sign {sign:+g}")
    start_cost, start_gain, start = best
    if not math.isfinite(start_cost):
        raise ValueError("sof: neither the zero gain nor any PD of the start grid is stable "
                         "on the design model")
    s_u, s_y = _scales(model)
    to_gain = s_u[:, None] / s_y[None, :]   # F = to_gain * F~ (elementwise)

    def objective(x: np.ndarray) -> tuple[float, np.ndarray]:
        f = to_gain * x.reshape(zero.shape)
        j, g = cost_and_gradient(model, f)
        if not math.isfinite(j) or j <= 0.0:
            return math.inf, np.zeros_like(x)
        return math.log(j), (g * to_gain).ravel() / j

    res = scipy.optimize.minimize(objective, (start_gain / to_gain).ravel(), jac=True,
                                  method="BFGS",
                                  options={"gtol": GRADIENT_TOLERANCE, "maxiter": MAX_ITERATIONS,
                                           "norm": np.inf})
    gain = to_gain * res.x.reshape(zero.shape)
    j = cost(model, gain)
    if not (j <= start_cost):   # never worse than the start (nor unstable)
        gain, j = start_gain, start_cost
    return SofDesign(gain=gain, cost=j, start_cost=start_cost, start=start, zero_cost=zero_cost,
                     pd_cost=pd_best, iterations=int(res.nit), evaluations=int(res.nfev),
                     converged=bool(res.success), message=str(res.message),
                     spectral_radius=closed_loop_radius(model, gain), model=model)


#: resolve_sof's results by the sha256 of the parameters' content (bounded: a contest needs one
#: per weight and condition).
_CACHE: dict[str, str] = {}
_CACHE_SIZE = 256


def _resolve(params: Params, trajectory: str | None) -> dict[str, Any]:
    from repro.identify.lqg_design import motion_excitation

    d = design_sof(params, excitation=motion_excitation(params, trajectory))
    md = d.model
    status = "converged" if d.converged else f"not converged ({d.message})"
    return {"sof_gain": {"gain": d.gain.tolist(), "deflection_reference": md.mode,
                         "highpass": md.highpass},
            "sof_source": (f"optimal static output feedback on the {md.mode} deflection "
                           f"estimate about the rest pose (BFGS on log of the expected LQ cost, "
                           f"analytic gradient, gtol {GRADIENT_TOLERANCE:g}: {status} in "
                           f"{d.iterations} iterations from {d.start}), rho = "
                           f"{params.lqr.rho:g}, cost {d.cost / d.zero_cost:.4f} of no "
                           f"damper's (best PD of the start grid {d.pd_cost / d.zero_cost:.4f}), "
                           f"closed-loop spectral radius {d.spectral_radius:.4f}")}


def resolve_sof(params: Params, trajectory: str | None = None) -> dict[str, Any]:
    """``{"sof_gain": {...}, "sof_source": text}`` for a run's ``config["design"]``: the gain F
    (plain lists, SI) of :class:`repro.control.sof_damper.SOFDamper` and the deflection
    reference it assumes. Cached by the parameters' content (a contest resolves the same design
    for every run at one weight); its model holds the excitation of the run's ``trajectory``
    as the LQG's does."""
    text = json.dumps([params.to_dict(), trajectory], sort_keys=True, default=str)
    key = hashlib.sha256(text.encode()).hexdigest()
    if key not in _CACHE:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = json.dumps(_resolve(params, trajectory))
    return json.loads(_CACHE[key])
