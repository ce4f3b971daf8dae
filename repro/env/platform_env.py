"""The closed loop as a Gymnasium environment (issue 36 item 2): ``PlatformEnv``.

One step is one 64 Hz sample of :func:`repro.loop.simulate.simulate`'s loop, built from the
same pieces: the closed loop's static equilibrium as the start, the reference sampled at the
sample instants, computed torque (eq. 2) along it, the rope sensors (eq. 8, noise seeded from
``reset(seed=...)``) and the plant (eq. 1) advanced by :class:`repro.model.plant.PlantStepper`.
The action is the damper's torque u_d on joints 2 and 3 (N m, bounded by the motors' torque
limits there, ``arm.torque_limit``: the dampers have no limit of their own), added to u_c as
``simulate`` adds a damper's; a zero action is rigid-body control, the run
``simulate(params, trajectory, duration)`` of the condition to the bit.

An episode is one of the contest's operating conditions (``experiments/contest.toml``: its
trajectory, duration and computed-torque gains; ``trajectory``, ``kp``, ``kv``, ``duration``
change them). It ends truncated after the condition's duration, or terminated where the state
leaves ``simulation.unstable_*`` (as ``simulate`` stops an unstable run).

Reward (the contest's two metrics, :mod:`repro.analysis.metric_registry`, per sample): at the
sample k reached by a step,

    r_k = -( v_k / (N_w V^2) + e_k / (N E^2) )
    v_k = ((m2_k - m2_0)^2 + (m3_k - m3_0)^2) / 2   (m^2) at t_k >= the motion's end, else 0
    e_k = ((E2_k - E2_0)^2 + (E3_k - E3_0)^2) / 2   (rad^2), E = theta_des - theta

with m_i the rope readings (noise included), m_i0 their noise-free level at the start, N the
episode's samples with t = 0's (whose e_0 is 0), N_w those at or after the motion's end, and
V (m), E (rad) rigid-body control's residual vibration and dynamic joint-2/3 error in the
condition (one ``simulate`` run at ``sensors.seed``; ``reward_scales`` sets them). The return
is then -(vibration'^2 + error'^2): the mean square of the readings about their start level over the
residual window, and the dynamic error's square (exactly), each over rigid-body control's. The
contest's metrics themselves (about the window's mean, the noise floor removed) are in the last
step's ``info`` (``residual_vibration`` m, ``dynamic_error`` rad and their ratios). An unstable
step's reward is :data:`UNSTABLE_REWARD`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from repro.control.computed_torque import ComputedTorque
from repro.control.observation import DEFAULT_OBSERVATION, Observer, labels
from repro.loop.simulate import _instability, sampled_reference, simulate, start_equilibrium
from repro.loop.trajectories import make_trajectory
from repro.model.params import Params
from repro.model.plant import N_BASE, ExudynPlant
from repro.model.sensors import Layout, RopeSensors, exact_readings

#: The condition an environment runs when none is named (the paper's Fig. 7/8 motion).
DEFAULT_CONDITION = "T1-fast, Kp 100"
#: Reward of the step that leaves the stable region (-): 50 times rigid-body control's whole
#: episode (-(1 + 1) with the scales at rigid-body control's, about -2): an unstable policy
#: reads worse than any stable one it could have been.
UNSTABLE_REWARD = -100.0
#: The damped joints (0-based indices into the six arm joints): 2 and 3.
DAMPED = (1, 2)


def condition_params(condition: str = DEFAULT_CONDITION, trajectory: str | None = None,
                     kp: float | None = None, kv: float | None = None,
                     duration: float | None = None, params: Params | None = None
                     ) -> tuple[Params, str, float]:
    """The parameter set (the contest's base with the condition's overrides, or ``params``
    with them), trajectory name and duration (s) of a contest condition, with ``kp`` (1/s^2)
    and ``kv`` (1/s) on every joint, ``trajectory`` and ``duration`` replacing the
    condition's where given. ValueError in one line for an unknown condition."""
    from repro.model.params import ParamsError
    from repro.studies.contest.spec import load_contest_spec

    try:
        spec = load_contest_spec(conditions=(condition,), with_motions=False, dampers=("pd",))
    except ParamsError as e:
        raise ValueError(str(e)) from None
    cond = spec.conditions[0]
    p = cond.params if params is None else (params.replace(**cond.overrides)
                                            if cond.overrides else params)
    changes: dict[str, Any] = {}
    if kp is not None:
        changes["controller.kp"] = [float(kp)] * 6
    if kv is not None:
        changes["controller.kv"] = [float(kv)] * 6
    if changes:
        p = p.replace(**changes)
    return p, trajectory or cond.trajectory, float(duration or cond.duration)


def contest_metrics(t: np.ndarray, m: np.ndarray, theta: np.ndarray, theta_des: np.ndarray,
                    motion_time: float, params: Params) -> tuple[float, float]:
    """The contest's residual vibration (m) and dynamic joint-2/3 error (rad) of a run's
    samples: ``t`` (N,) s, rope readings ``m`` (N, 3) m, joints ``theta`` and ``theta_des``
    (N, 6) rad; the registry's functions (:mod:`repro.analysis.metrics`) on it."""
    import pandas as pd

    from repro.analysis import metrics as mt
    from repro.runs.store import StoredRun

    frame = pd.DataFrame({"t": t, "m2": m[:, 1], "m3": m[:, 2],
                          **{f"theta{j}": theta[:, j - 1] for j in (2, 3)},
                          **{f"theta_des{j}": theta_des[:, j - 1] for j in (2, 3)}})
    run = StoredRun.from_frame("env", frame, motion_time=motion_time,
                               duration=float(t[-1]), config={"params": params.to_dict()})
    return (mt.residual_vibration(run, motion_time, math.inf)[0],
            mt.dynamic_joint_error_rms(run))


def rigid_scales(params: Params, trajectory: Any, duration: float,
                 plant: ExudynPlant | None = None) -> tuple[float, float]:
    """Rigid-body control's residual vibration (m) and dynamic error (rad) in a condition:
    one :func:`simulate` run at ``sensors.seed``."""
    r = simulate(params, trajectory, duration, plant=plant)
    return contest_metrics(r.t, r.m, r.theta, r.theta_des, trajectory.motion_time, params)


class PlatformEnv(gymnasium.Env):
    """The PUMA 560 on its compliant platform under computed torque; the agent is the damper
    on joints 2 and 3 (see the module's docstring for the reward and the episode).

    ``observation``: the names of :data:`repro.control.observation.OBSERVATIONS` (default the
    deflection estimate and its rate, what the paper's dampers see); ``reward_scales``: (V m,
    E rad), default rigid-body control's metrics in the condition."""

    metadata = {"render_modes": []}

    def __init__(self, condition: str = DEFAULT_CONDITION, trajectory: str | None = None,
                 kp: float | None = None, kv: float | None = None,
                 duration: float | None = None,
                 observation: Sequence[str] = DEFAULT_OBSERVATION,
                 reward_scales: tuple[float, float] | None = None,
                 params: Params | None = None) -> None:
        self.params, self.trajectory_name, self.duration = condition_params(
            condition, trajectory, kp, kv, duration, params)
        self.condition = condition
        p = self.params
        self.trajectory = make_trajectory(p, self.trajectory_name)
        self.sample_time = 1.0 / p.simulation.sample_rate
        self.n_samples = int(round(self.duration / self.sample_time))
        if self.n_samples < 1:
            raise ValueError(f"duration {self.duration} s: shorter than one sample")
        self.plant = ExudynPlant(p)
        self.observer = Observer(observation, p, self.sample_time)
        self.sensors = RopeSensors.from_params(p)
        limit = np.asarray(p.arm.torque_limit, dtype=float)[list(DAMPED)]
        self.action_space = spaces.Box(-limit, limit, dtype=np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.observer.size,),
                                            dtype=np.float64)
        self.observation_labels = labels(self.observer.names)
        if reward_scales is None:
            reward_scales = rigid_scales(p, self.trajectory, self.duration, self.plant)
            if self.duration <= self.trajectory.motion_time:  # no residual window: unused
                reward_scales = (1.0, reward_scales[1])
        self.reward_scales = tuple(float(v) for v in reward_scales)
        if not all(v > 0 and math.isfinite(v) for v in self.reward_scales):
            raise ValueError(f"reward_scales {self.reward_scales}: expected two positive "
                             f"numbers (m, rad)")
        self._limits = (self.action_space.low.tolist(), self.action_space.high.tolist())
        self._u_d = np.zeros(6)
        self._setup_loop()
        self._stepper = None

    # -- what every episode shares

    def _setup_loop(self) -> None:
        p, rows, ts = self.params, self.n_samples + 1, self.sample_time
        (self.theta_des, self.theta_dot_des, _, self._des_lists, des_dot, des_ddot,
         self._references) = sampled_reference(self.trajectory, rows, ts)
        controller = ComputedTorque.from_params(p)
        # eq. 2 along the reference's rows, as simulate's loop computes it
        self._torque = controller.reference_torque(self._des_lists, des_dot, des_ddot)
        controller.reset()
        self.q0 = start_equilibrium(p, self.plant.tree, controller, self._references[0])
        self._delta0 = self.q0[:N_BASE].tolist()
        self._bound_delta = p.simulation.unstable_deflection.tolist()
        self._bound_error = p.simulation.unstable_joint_error
        s = p.sensors
        # the readings' noise-free level at the start (the reward's vibration zero)
        self._m0 = (exact_readings(Layout(s.sx, s.sz), self.q0[:N_BASE])
                    + np.asarray(s.offset)).tolist()
        motion = self.trajectory.motion_time
        t = np.arange(rows) * ts
        self._in_window = (t >= motion - 1e-9).tolist()  # metrics.window_mask's slack
        n_window = max(1, sum(self._in_window[1:]))
        v, e = self.reward_scales
        self._w_vibration = 1.0 / (n_window * v * v)
        self._w_error = 1.0 / (rows * e * e)

    # -- the Gymnasium API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode at the closed loop's equilibrium. ``seed`` is the rope sensors'
        noise seed (``sensors.seed + i`` is the contest's realisation i); without one, a
        seed is drawn from the environment's generator."""
        super().reset(seed=seed)
        noise_seed = int(seed) if seed is not None else int(self.np_random.integers(2**31))
        self.noise_seed = noise_seed
        if self._stepper is not None:
            self._stepper.close()
        self.sensors.seed = noise_seed  # reset restarts the noise from it
        self.sensors.reset()
        self.observer.reset()
        self._stepper = self.plant.stepper(self.n_samples)
        q, qd = self._stepper.start(self.q0, np.zeros(self.plant.n))
        self.k = 0
        self._log_q, self._log_qd, self._log_m = [q], [qd], []
        self._e0 = (self.theta_des[0, list(DAMPED)] - q[N_BASE:][list(DAMPED)]).tolist()
        self._done = False
        obs, reason = self._observe(q, qd)
        info: dict[str, Any] = {"t": 0.0, "noise_seed": noise_seed}
        if reason:  # the start itself outside the bounds (simulate's run of one sample)
            self._finish()
            info.update(status="unstable", reason=f"{reason} at t = 0.0000 s")
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One sample: hold u_c + u_d (``action``: u_d on joints 2 and 3, N m, clipped at the
        limits) over Ts, integrate, read the sensors: (observation, reward, terminated,
        truncated, info). A step out of the bounds observes zeros (nothing was read)."""
        if self._stepper is None or self._done:
            raise RuntimeError("PlatformEnv.step: call reset() first (the episode ended)")
        a2, a3 = np.asarray(action, dtype=float).reshape(2).tolist()
        if not math.isfinite(a2 + a3):  # as simulate refuses a damper's (_damper_output)
            raise ValueError(f"PlatformEnv.step: a non-finite action {[a2, a3]} at t = "
                             f"{self.k * self.sample_time:.4f} s")
        (l2, l3), (h2, h3) = self._limits
        u_d = self._u_d  # zero but on joints 2 and 3: u = u_c + u_d, as simulate adds it
        u_d[1] = min(max(a2, l2), h2)
        u_d[2] = min(max(a3, l3), h3)
        self._stepper.hold(self._u_c + u_d)
        q, qd = self._stepper.advance()
        self.k += 1
        self._log_q.append(q)
        self._log_qd.append(qd)
        obs, reason = self._observe(q, qd)
        t = self.k * self.sample_time
        info: dict[str, Any] = {"t": t}
        if reason:
            self._finish()
            return obs, UNSTABLE_REWARD, True, False, {**info, "status": "unstable",
                                                       "reason": f"{reason} at t = {t:.4f} s"}
        reward = -self._cost(q)
        truncated = self.k >= self.n_samples
        if truncated:
            self._finish()
            info.update(status="ok", **self.episode_metrics())
        return obs, reward, False, truncated, info

    def close(self) -> None:
        if self._stepper is not None:
            self._stepper.close()
            self._stepper = None

    # -- one sample

    def _observe(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, str]:
        """The sample's bounds check (simulate's), readings, u_c and observation."""
        k = self.k
        qs, qds = q.tolist(), qd.tolist()
        self._qs = qs
        if not self._within(qs, qds, self._des_lists[k]):
            reason = _instability(qs, qds, self._delta0, self._des_lists[k],
                                  self._bound_delta, self._bound_error)
            if reason:
                return np.zeros(self.observer.size), reason
        row = self.sensors.sense1(qs[:N_BASE], qds[:N_BASE])
        self._log_m.append(row[:3])
        theta, theta_dot = q[N_BASE:], qd[N_BASE:]
        self._u_c = self._torque(k, theta, theta_dot)
        obs = self.observer(row[6:9], row[9:12], theta, theta_dot, self.theta_des[k],
                            self.theta_dot_des[k])
        return obs, ""

    def _within(self, qs: list[float], qds: list[float], des: list[float]) -> bool:
        """simulate's fast bounds check on plain floats (False: the full check names why)."""
        g, a, b, t1, t2, t3, t4, t5, t6 = qs
        d1, d2, d3, d4, d5, d6 = des
        (z0, z1, z2), (b0, b1, b2), be = self._delta0, self._bound_delta, self._bound_error
        return (math.isfinite(sum(qs) + sum(qds)) and abs(g - z0) <= b0
                and abs(a - z1) <= b1 and abs(b - z2) <= b2 and abs(d1 - t1) <= be
                and abs(d2 - t2) <= be and abs(d3 - t3) <= be and abs(d4 - t4) <= be
                and abs(d5 - t5) <= be and abs(d6 - t6) <= be)

    def _cost(self, q: np.ndarray) -> float:
        """v_k / (N_w V^2) + e_k / (N E^2) of the module's docstring at the sample reached."""
        k, m0 = self.k, self._m0
        cost = 0.0
        if self._in_window[k]:
            _, m2, m3 = self._log_m[-1].tolist()
            d2, d3 = m2 - m0[1], m3 - m0[2]
            cost += self._w_vibration * 0.5 * (d2 * d2 + d3 * d3)
        e0, des, qs = self._e0, self._des_lists[k], self._qs
        e2 = des[1] - qs[N_BASE + 1] - e0[0]
        e3 = des[2] - qs[N_BASE + 2] - e0[1]
        return float(cost + self._w_error * 0.5 * (e2 * e2 + e3 * e3))

    def _finish(self) -> None:
        self._done = True
        self._stepper.close()

    def episode_metrics(self) -> dict[str, float]:
        """The contest's metrics of the episode so far (the whole one at its end): residual
        vibration (m), dynamic joint-2/3 error (rad) and each over rigid-body control's
        (``reward_scales``)."""
        n = len(self._log_m)
        q = np.array(self._log_q[:n])
        v, e = contest_metrics(np.arange(n) * self.sample_time, np.array(self._log_m),
                               q[:, N_BASE:], self.theta_des[:n], self.trajectory.motion_time,
                               self.params)
        return {"residual_vibration": v, "dynamic_error": e,
                "vibration_ratio": v / self.reward_scales[0],
                "error_ratio": e / self.reward_scales[1]}

    @property
    def q(self) -> np.ndarray:
        """The plant's sampled coordinates of the episode so far, (k+1, 9) m, rad."""
        return np.array(self._log_q)

    @property
    def qd(self) -> np.ndarray:
        """Their rates, (k+1, 9) m/s, rad/s."""
        return np.array(self._log_qd)
