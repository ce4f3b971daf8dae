"""The closed loop: plant (eq. 1) + controllers sampled at 64 Hz with a zero-order hold.

u = u_c + u_d (section III): computed torque (eq. 2) plus an optional vibration damper (PD,
eq. 13, or the neural damper of section III.A). The dampers see the rope sensors' estimate of
the deflections (eq. 9/12), never the plant's true state, unless ``sensors.estimator = "true"``.
With u_d = 0 this is the paper's "rigid body control only" baseline (section V).

The run starts from the closed loop's static equilibrium: the springs carry the weight, and the
arm rests where the controller's torque balances gravity (with a mismatched model that is not
exactly at theta_des). A run whose state leaves the stated physical bounds
(``simulation.unstable_*``) or turns non-finite stops there with status "unstable". A run whose
sensor readings reach the A/D's full scale (clipping) says so in ``warnings`` and ``reason``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from operator import itemgetter

import numpy as np

from repro.control.base import Controller, Damper
from repro.control.computed_torque import ComputedTorque
from repro.loop.trajectories import JointTrajectory, sample
from repro.model.memo import Memo, params_key
from repro.model.params import Params, ParamsError
from repro.model.plant import N_ARM, N_BASE, ExudynPlant, Tree
from repro.model.sensors import RopeSensors
from repro.model.signals import Reference, SampledMeasurement


@dataclass
class ClosedLoopResult:
    """Time series of one closed-loop run, one row per sample instant t_k = k Ts."""

    t: np.ndarray              # (N+1,) s
    q: np.ndarray              # (N+1, 9) plant coordinates [gamma alpha beta theta1..6]
    qd: np.ndarray             # (N+1, 9) their rates
    theta_des: np.ndarray      # (N+1, 6) rad
    theta_dot_des: np.ndarray  # (N+1, 6) rad/s
    u_c: np.ndarray            # (N+1, 6) N m, computed torque requested (eq. 2)
    u_d: np.ndarray            # (N+1, 6) N m, damper torque requested
    u: np.ndarray              # (N+1, 6) N m, applied after saturation, held over the sample
    m: np.ndarray              # (N+1, 3) m, rope sensor readings m1..m3 (eq. 8)
    m_dot: np.ndarray          # (N+1, 3) m/s
    delta_hat: np.ndarray      # (N+1, 3) estimated gamma (m), alpha, beta (rad)
    delta_dot_hat: np.ndarray  # (N+1, 3)
    damper_state: dict[str, np.ndarray]  # logged damper scalars, each (N+1,)
    compute_time: np.ndarray   # (N+1,) s, controllers' wall time per sample
    status: str                # "ok" or "unstable"
    reason: str                # why a run is unstable ("" when ok)
    stop_time: float           # s, time of the last sample (the instability's, if any)
    params: Params = field(repr=False)
    warnings: tuple[str, ...] = ()  # e.g. sensors at the A/D's full scale; also in ``reason``

    @property
    def delta(self) -> np.ndarray:
        """(N+1, 3) true deflections gamma (m), alpha, beta (rad)."""
        return self.q[:, :N_BASE]

    @property
    def delta_dot(self) -> np.ndarray:
        return self.qd[:, :N_BASE]

    @property
    def theta(self) -> np.ndarray:
        """(N+1, 6) joint angles, rad."""
        return self.q[:, N_BASE:]

    @property
    def theta_dot(self) -> np.ndarray:
        return self.qd[:, N_BASE:]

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
        try:
            q = q - np.linalg.solve(jac, r)
        except np.linalg.LinAlgError:  # no stiffness left on a coordinate: no rest state
            raise ParamsError("closed-loop equilibrium: singular (a coordinate with no "
                              "restoring force, or lost in rounding): check controller.kp, "
                              "platform.stiffness and the masses and inertias") from None
    raise RuntimeError("closed-loop equilibrium: Newton iteration did not converge")


#: Closed-loop equilibria of the default controller (computed torque from the parameters) by
#: its values, the plant's tree and the reference at t = 0.
_EQUILIBRIA = Memo("simulate.equilibria", size=16)


def start_equilibrium(params: Params, tree: Tree, controller: Controller,
                      reference: Reference) -> np.ndarray:
    """:func:`closed_loop_equilibrium` for ``controller`` = computed torque from ``params``
    (:meth:`ComputedTorque.from_params`, built from ``arm``, ``gravity``, ``controller``),
    found once per thread for the same values, tree and reference (rad, rad/s, rad/s^2)."""
    key = (params_key(params, "arm", "gravity", "controller"), id(tree),
           np.concatenate([reference.theta, reference.theta_dot,
                           reference.theta_ddot]).tobytes())
    kept_tree, q0 = _EQUILIBRIA.get(key, lambda: (tree, closed_loop_equilibrium(
        tree, controller, reference)))
    if kept_tree is not tree:  # another tree at a reused address: not this one's
        q0 = closed_loop_equilibrium(tree, controller, reference)
    return q0.copy()


#: The reference sampled at a run's instants (arrays and their rows as plain floats) by the
#: trajectory and the instants: a study's runs share their motion (make_trajectory's memo).
_REFERENCES = Memo("simulate.references", size=4)


def sampled_reference(trajectory: JointTrajectory, rows: int, ts: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[list[float]],
                                 list[list[float]], list[list[float]], list[Reference]]:
    """theta_des (rad), theta_dot_des (rad/s), theta_ddot_des (rad/s^2) at t_k = k ``ts`` (s),
    k < ``rows``, each (rows, 6), then the same as rows of plain floats (``ndarray.tolist``),
    then each instant's :class:`Reference` (views of the arrays' rows). Found once per thread
    for the same trajectory object if it is a frozen dataclass (its samples are then a function
    of it; any other is sampled afresh): shared, so the arrays are read-only."""
    def build() -> tuple:
        # a known function of time: one vectorised pass costs less than a call per sample
        arrays = tuple(np.array(a, dtype=float) for a in sample(trajectory,
                                                                 np.arange(rows) * ts))
        for a in arrays:  # the cache's own copies, shared between runs: read-only
            a.setflags(write=False)
        references = [Reference.of(*rows_k) for rows_k in zip(*arrays, strict=True)]
        return (trajectory, *arrays, *(a.tolist() for a in arrays), references)

    params_ = getattr(type(trajectory), "__dataclass_params__", None)
    if params_ is None or not params_.frozen:
        return build()[1:]
    kept, *values = _REFERENCES.get((id(trajectory), rows, ts), build)
    if kept is not trajectory:  # another trajectory at a reused address: not this one's
        return build()[1:]
    return tuple(values)  # type: ignore[return-value]


def simulate(params: Params, trajectory: JointTrajectory, duration: float,
             controller: Controller | None = None, damper: Damper | None = None,
             sensors: RopeSensors | None = None, substeps: int | None = None,
             plant: ExudynPlant | None = None,
             disturbance: Callable[[float], np.ndarray] | None = None) -> ClosedLoopResult:
    """Run the 64 Hz closed loop for ``duration`` s (rounded to whole samples).

    ``controller`` defaults to computed torque (eq. 2) with the parameter set's gains and
    model, ``sensors`` to the parameter set's rope sensors; ``damper`` (u_d) to none. ``plant``
    may be passed to reuse an Exudyn system between runs. ``disturbance(t) -> (6,)`` N m is
    added to the torques (used to identify the sign matrix).
    """
    plant = plant if plant is not None else ExudynPlant(params)
    default_controller = controller is None
    controller = controller if controller is not None else ComputedTorque.from_params(params)
    sensors = sensors if sensors is not None else RopeSensors.from_params(params)
    ts = 1.0 / params.simulation.sample_rate
    n_samples = int(round(duration / ts))
    rows = n_samples + 1
    theta_des = np.zeros((rows, 6))
    theta_dot_des = np.zeros((rows, 6))
    u_c = np.zeros((rows, 6))
    u_d = np.zeros((rows, 6))
    m = np.zeros((rows, 3))
    m_dot = np.zeros((rows, 3))
    delta_hat = np.zeros((rows, 3))
    delta_dot_hat = np.zeros((rows, 3))
    compute_time = np.zeros(rows)
    damper_log: dict[str, np.ndarray] = {}
    bound_delta = params.simulation.unstable_deflection.tolist()
    bound_error = params.simulation.unstable_joint_error
    outcome = {"reason": ""}

    # the reference at every sample instant t_k = k Ts, at once (the lists: for the bounds
    # check and the fast path, plain floats per sample); the arrays copied, the run's own
    (theta_des[:], theta_dot_des[:], _, theta_des_lists, theta_dot_des_lists,
     theta_ddot_des_lists, references) = sampled_reference(trajectory, rows, ts)
    # The rigid loop's fast path: the default computed torque alone (no damper, no
    # disturbance, nothing sensed in the loop) is eq. 2 along the reference's rows
    # (ComputedTorque.reference_torque), with no Reference, SampledMeasurement or ControlOutput
    # built per sample; SampleController's numbers to the bit (tests/test_simulate.py)
    add_damper = damper is not None or disturbance is not None
    # (with a damper, SampleController takes the same function for eq. 2)
    reference_torque = (controller.reference_torque(theta_des_lists, theta_dot_des_lists,
                                                    theta_ddot_des_lists)
                        if default_controller else None)
    torque = reference_torque if not add_damper else None
    start_reference = references[0]
    controller.reset()
    q0 = (start_equilibrium(params, plant.tree, controller, start_reference)
          if default_controller else closed_loop_equilibrium(plant.tree, controller,
                                                             start_reference))
    delta0 = q0[:N_BASE].tolist()
    controller.reset()
    sensors.reset()
    if damper is not None:
        damper.reset()
    # Nothing in a loop without a damper reads the rope sensors (computed torque uses the
    # joints only): they are then read after the run from the logged deflections, all samples
    # at once, with the same numbers (RopeSensors.measure_run).
    sense_in_loop = senses_in_loop(controller, damper)
    step = SampleController(controller, damper, sensors, sense_in_loop, reference_torque)

    (z0, z1, z2), (b0, b1, b2) = delta0, bound_delta
    # what a sample gives, appended (an append costs less than a row write; the torques are
    # fresh arrays) and written into the run's arrays after it: u_c, the compute times, the
    # damper's torques and logged scalars, and m, m_dot, delta_hat, delta_dot_hat in one row
    torques: list[np.ndarray] = []
    times: list[float] = []
    damper_torques: list[np.ndarray] = []
    states: list[dict[str, float]] = []
    sensed_rows: list[list[float]] = []
    perf_counter, isfinite = time.perf_counter, math.isfinite

    def on_sample(k: int, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray | None:
        qs, qds = q.tolist(), qd.tolist()
        # the bounds on plain floats, written out joint by joint (max() over a map costs more);
        # only a state outside them (or one whose sum is not finite) gets the full check, which
        # names the reason (a finite sum has finite terms)
        des = theta_des_lists[k]
        g, a, b, t1, t2, t3, t4, t5, t6 = qs
        d1, d2, d3, d4, d5, d6 = des
        if not (isfinite(sum(qs) + sum(qds)) and abs(g - z0) <= b0 and abs(a - z1) <= b1
                and abs(b - z2) <= b2 and abs(d1 - t1) <= bound_error
                and abs(d2 - t2) <= bound_error and abs(d3 - t3) <= bound_error
                and abs(d4 - t4) <= bound_error and abs(d5 - t5) <= bound_error
                and abs(d6 - t6) <= bound_error):
            reason = _instability(qs, qds, delta0, des, bound_delta, bound_error)
            if reason:
                outcome["reason"] = f"{reason} at t = {t:.4f} s"
                return None
        start = perf_counter()
        if torque is not None:
            u = torque(k, q[N_BASE:], qd[N_BASE:])
            times.append(perf_counter() - start)
            torques.append(u)
            return u
        ref = references[k]
        if sense_in_loop:
            delta, delta_dot = [g, a, b], qds[:N_BASE]
            row = sensors.sense1(delta, delta_dot)  # the readings and their estimate
            out = step.step(t, q[N_BASE:], qd[N_BASE:], None, None, delta, delta_dot, ref, k,
                            row)
            sensed_rows.append(row)
        else:
            out = step.step(t, q[N_BASE:], qd[N_BASE:], None, None, None, None, ref, k)
        u, ud = out.u_c, out.u_d
        times.append(perf_counter() - start)
        torques.append(u)
        if damper is not None:
            damper_torques.append(ud)
            states.append(step.state())
        if not add_damper:
            return u  # u_d = 0 (a torque of -0.0 would read +0.0 with the zero added)
        total = u + ud if ud is not None else u + 0.0  # + 0.0: u_d's zero row, as added
        if disturbance is not None:
            total = total + disturbance(t)
        return total

    log = plant.run(q0, np.zeros(plant.n), n_samples, on_sample, substeps=substeps)
    n = len(log.t)
    done = len(torques)  # samples with a torque: n, or n - 1 for a run stopped unstable
    if done:
        u_c[:done] = torques
        compute_time[:done] = times
    if damper is not None:
        if done:
            u_d[:done] = damper_torques
        keys = list(states[0]) if states else []
        if not all(len(state) == len(keys) for state in states):  # keys that come and go
            keys = list(dict.fromkeys(key for state in states for key in state))
        for key in keys:
            values = damper_log[key] = np.zeros(rows)
            try:  # the same keys in every sample (the built-in dampers): one pass in C
                values[:done] = np.fromiter(map(itemgetter(key), states), float, done)
            except KeyError:
                values[:done] = [state.get(key, 0.0) for state in states]
            if done < n and done:  # the stopping sample: the last state the damper had
                values[done] = values[done - 1]
    # the last row of an unstable run was never measured: only rows with readings count
    measured = n - 1 if outcome["reason"] else n
    if sense_in_loop:
        sensed = np.zeros((rows, 12))
        if sensed_rows:  # none if the run stopped at its first sample
            sensed[:len(sensed_rows)] = sensed_rows
        m, m_dot, delta_hat, delta_dot_hat = (np.ascontiguousarray(sensed[:, i:i + 3])
                                              for i in range(0, 12, 3))
    else:
        (m[:measured], m_dot[:measured], delta_hat[:measured],
         delta_dot_hat[:measured]) = sensors.measure_run(log.q[:measured, :N_BASE],
                                                         log.qd[:measured, :N_BASE])
    notes = tuple(sensors.saturation(log.t[:measured], m[:measured], m_dot[:measured]))
    reason = "; ".join([outcome["reason"], *notes] if outcome["reason"] else notes)
    return ClosedLoopResult(
        t=log.t, q=log.q, qd=log.qd, theta_des=theta_des[:n], theta_dot_des=theta_dot_des[:n],
        u_c=u_c[:n], u_d=u_d[:n], u=log.u, m=m[:n], m_dot=m_dot[:n], delta_hat=delta_hat[:n],
        delta_dot_hat=delta_dot_hat[:n],
        damper_state={key: v[:n] for key, v in damper_log.items()},
        compute_time=compute_time[:n], status="unstable" if outcome["reason"] else "ok",
        reason=reason, stop_time=float(log.t[-1]), params=params, warnings=notes)


def senses_in_loop(controller: Controller, damper: Damper | None) -> bool:
    """Whether the loop reads the rope sensors at every sample: a damper reads the deflection
    estimate, and so does a controller unless it says ``reads_deflections = False``."""
    return damper is not None or getattr(controller, "reads_deflections", True)


@dataclass
class ControlOutput:
    """What the controller side gives for one sample: u_c (6,) N m (eq. 2), u_d (6,) N m (the
    damper's, None without a damper) and the deflection estimate it used (3 floats each, m,
    rad, rad and their rates, as lists or arrays (3,); None when nothing reads the sensors in
    the loop)."""

    u_c: np.ndarray
    u_d: np.ndarray | None
    delta_hat: list[float] | np.ndarray | None
    delta_dot_hat: list[float] | np.ndarray | None


class SampleController:
    """The controller's side of one sample, the one code the batch loop (:func:`simulate`)
    and the real-time controller process (:mod:`repro.loop.realtime`) run: the deflection
    estimate from the rope readings (eq. 12), computed torque (eq. 2) and the damper, whose
    torque is checked (:func:`_damper_output`). Which torque is applied when (the zero-order
    hold, saturation) is the caller's: the plant's."""

    def __init__(self, controller: Controller, damper: Damper | None, sensors: RopeSensors,
                 sense_in_loop: bool,
                 reference_torque: Callable[[int, np.ndarray, np.ndarray], np.ndarray]
                 | None = None) -> None:
        self.controller = controller
        self.damper = damper
        self.sensors = sensors
        self.sense_in_loop = sense_in_loop
        # the controller's step along the run's reference rows, where the caller has it
        # (ComputedTorque.reference_torque: the same numbers, without numpy's overhead)
        self._reference_torque = reference_torque
        self._zeros3 = np.zeros(3)

    def step(self, t: float, theta: np.ndarray, theta_dot: np.ndarray,
             m: list[float] | None, m_dot: list[float] | None, delta: list[float] | None,
             delta_dot: list[float] | None, ref: Reference, k: int | None = None,
             sensed: np.ndarray | None = None) -> ControlOutput:
        """One sample at time ``t`` (s): joint encoders ``theta`` (6,) rad and ``theta_dot``
        rad/s, rope readings ``m`` (3) m and ``m_dot`` m/s (ignored when the loop does not
        sense), the true deflections ``delta``, ``delta_dot`` (read only by the ``true``
        estimator) and the reference of the sample, ``ref``, which is row ``k`` of the
        reference the controller side was given (``reference_torque``), if it was.
        ``sensed``, if given, is the sample's readings and estimate already made
        (:meth:`RopeSensors.sense1`, (12,)): the estimate is then taken from it (as views)."""
        if self.sense_in_loop:
            if sensed is not None:
                estimate, rate_estimate = sensed[6:9], sensed[9:12]
                meas = SampledMeasurement.of(t, theta, theta_dot, estimate, rate_estimate)
            else:
                estimate, rate_estimate = self.sensors.estimate1(m, m_dot, delta, delta_dot)
                meas = SampledMeasurement.of(t, theta, theta_dot, np.array(estimate),
                                             np.array(rate_estimate))
        else:
            estimate = rate_estimate = None
            meas = SampledMeasurement.of(t, theta, theta_dot, self._zeros3, self._zeros3)
        torque = self._reference_torque
        u = (torque(k, theta, theta_dot) if torque is not None and k is not None
             else self.controller.step(meas, ref))
        u_d = (_damper_output(self.damper.step(meas, ref), t) if self.damper is not None
               else None)
        return ControlOutput(u, u_d, estimate, rate_estimate)

    def state(self) -> dict[str, float]:
        """The damper's loggable scalars after the last step ({} without a damper)."""
        return self.damper.state() if self.damper is not None else {}


def _damper_output(u_d: object, t: float) -> np.ndarray:
    """The damper's torque ``u_d`` checked: shape (6,) N m and finite, else ValueError (the run
    is stored as "failed" with that reason; a scalar would otherwise broadcast silently into
    all six joints). Cheap, it runs at 64 Hz: no copy of a float array, one sum for NaN/inf."""
    if type(u_d) is np.ndarray and u_d.dtype == np.float64 and u_d.shape == (6,):
        u = u_d  # the built-in dampers' case: nothing to convert, only NaN/inf to check
    else:
        try:
            u = np.asarray(u_d, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"damper step returned {type(u_d).__name__} at t = {t:.4f} s, "
                             f"expected an array (6,) of N m") from None
        if u.shape != (6,):
            raise ValueError(f"damper step returned shape {u.shape} at t = {t:.4f} s, "
                             f"expected (6,) N m")
    if not math.isfinite(sum(u.tolist())):  # numpy's sum() costs more on 6 numbers
        raise ValueError(f"damper step returned a non-finite torque at t = {t:.4f} s: "
                         f"{u.tolist()}")
    return u


def _instability(qs: list[float], qds: list[float], delta0: list[float],
                 theta_des: list[float], bound_delta: list[float], bound_error: float) -> str:
    """Why the sampled state (``qs``, ``qds``: the plant's coordinates and rates) is outside
    the physical bounds ("" if it is not). Plain floats: this runs at every sample and numpy's
    overhead on 9-vectors would dominate it."""
    if not (all(map(math.isfinite, qs)) and all(map(math.isfinite, qds))):
        return "non-finite state"
    for i, name in enumerate(("gamma", "alpha", "beta")):
        if abs(qs[i] - delta0[i]) > bound_delta[i]:
            return f"deflection {name} beyond its bound"
    for j in range(N_ARM):
        err = abs(theta_des[j] - qs[N_BASE + j])
        if err > bound_error:
            return f"joint {j + 1} error {err:.3f} rad beyond bound"
    return ""
