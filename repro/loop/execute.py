"""One closed-loop run from its plain-dict configuration: what a worker process executes.

:func:`execute_run` needs nothing but the config (``{"params": ..., "run": ...}``, see
:func:`repro.runs.experiment.run_config`): it builds the parameter set, the trajectory, the
damper (a registered one or a user's class, :func:`repro.control.registry.damper_kind`) and the
plant itself, so it runs in any process, and returns the store's columns
(:data:`repro.runs.store.SIGNALS`) with the run's status.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from repro.model.params import load_params_from_dict


@dataclass
class RunOutcome:
    """What a run gives the store: its columns, status ("ok", "unstable", "failed") and
    reason, the wall time (s) and ``facts``, model quantities the readers of the run need and
    must not recompute (e.g. ``start_readings``: the noise-free rope readings at t = 0, m)."""

    columns: dict[str, np.ndarray]
    status: str
    reason: str
    wall_time: float
    facts: dict[str, Any] = field(default_factory=dict)


def execute_run(config: Mapping[str, Any]) -> RunOutcome:
    """Simulate one run from its plain-dict config (builds everything itself: safe in a worker
    process). A run that raises is returned as status "failed" with the reason. A user's
    damper class runs contained (:mod:`repro.control.contain`): what it does wrong is a failed
    run with the reason, what it printed is kept in ``facts["damper_output"]``."""
    from repro.control.contain import DamperError

    start = time.perf_counter()
    opened: list[Any] = []
    _OPENED.stack = [*getattr(_OPENED, "stack", []), opened]
    facts: dict[str, Any] = {}
    try:
        try:
            result = _simulate_config(config)
        finally:
            _OPENED.stack = _OPENED.stack[:-1]
            for damper in opened:
                output = damper.close()
                if output:
                    facts["damper_output"] = output
    except DamperError as e:  # the user's damper: its reason as it is
        return RunOutcome({"t": np.zeros(0)}, "failed", str(e), time.perf_counter() - start,
                          facts)
    except Exception as e:  # noqa: BLE001 - a failed point is recorded, the rest go on
        return RunOutcome({"t": np.zeros(0)}, "failed", f"{type(e).__name__}: {e}",
                          time.perf_counter() - start, facts)
    columns = result_columns(result)
    return RunOutcome(columns, result.status, result.reason, time.perf_counter() - start,
                      {**run_facts(result), **facts})


def run_facts(result: Any) -> dict[str, Any]:
    """``start_readings``: the noise-free readings of rope sensors 1-3 (m, eq. 6 plus
    ``sensors.offset``) at the run's first stored true deflection (the closed loop's static
    equilibrium), the level the figures plot the readings from."""
    from repro.model.sensors import Layout, exact_readings

    if not len(result.delta):
        return {}
    s = result.params.sensors
    start = exact_readings(Layout(s.sx, s.sz), result.delta[0]) + np.asarray(s.offset)
    return {"start_readings": [float(v) for v in start]}


#: Per thread, the contained dampers each running :func:`execute_run` opened (it ends them).
_OPENED = threading.local()


def _simulate_config(config: Mapping[str, Any]):  # noqa: ANN202 - ClosedLoopResult
    from repro.loop.simulate import simulate
    from repro.model.plant import shared_plant

    parts = build_run(config)
    # the worker's plant for these plant parameters, built once (repro.model.memo)
    with shared_plant(parts.params) as plant:
        return simulate(parts.params, parts.motion, parts.duration, damper=parts.damper,
                        plant=plant)


@dataclass
class RunParts:
    """What a run's config builds: the parameter set, the trajectory, the simulated duration
    (s) and the damper (None: rigid-body control only)."""

    params: Any    # repro.model.params.Params
    motion: Any    # repro.loop.trajectories.JointTrajectory
    duration: float
    damper: Any    # repro.control.base.Damper | None


def build_run(config: Mapping[str, Any]) -> RunParts:
    """The parts of a run from its plain-dict config (:func:`execute_run`'s, and the real-time
    controller process's, :mod:`repro.loop.realtime`); ValueError if a user's damper file
    changed since the run was configured."""
    from repro.control.registry import is_class_path, make_damper
    from repro.loop.trajectories import make_trajectory

    params = load_params_from_dict(config["params"])
    run = config["run"]
    motion = make_trajectory(params, run["trajectory"])
    design = config.get("design", {})
    runtime = config.get("runtime", {})
    # a user's file damper: the key holds its path relative to the experiment file, the
    # runtime section (not hashed) where it is now
    name = runtime.get("damper", run["damper"])
    signs = design.get("sign_matrix")
    signs = None if signs is None else np.array(signs)
    if is_class_path(name):
        damper = make_damper(params, name, signs, design, duration=float(run["duration"]),
                             budget=runtime.get("damper_budget"),
                             damper_args=run.get("damper_args"))
        stack = getattr(_OPENED, "stack", None)
        if stack:  # a ContainedDamper: execute_run ends it and keeps what it printed
            stack[-1].append(damper)
    else:
        damper = make_damper(params, name, signs, design)
    return RunParts(params, motion, float(run["duration"]), damper)


def result_columns(result: Any) -> dict[str, np.ndarray]:
    """The store's columns (``repro.runs.store.SIGNALS``) of a closed-loop result."""
    from repro.model.endpoint import arm_end_points, deflect, desired_end_effector_world
    from repro.model.plant import build_tree

    p = result.params
    cols: dict[str, np.ndarray] = {"t": result.t}

    def add(prefix: str, values: np.ndarray, names: tuple[str, ...] | None = None) -> None:
        for i in range(values.shape[1]):
            cols[names[i] if names else f"{prefix}{i + 1}"] = values[:, i]

    add("theta", result.theta)
    add("theta_dot", result.theta_dot)
    add("theta_des", result.theta_des)
    add("theta_dot_des", result.theta_dot_des)
    add("u_c", result.u_c)
    add("u_d", result.u_d)
    add("u", result.u)
    add("", result.delta, ("gamma", "alpha", "beta"))
    add("", result.delta_dot, ("gamma_dot", "alpha_dot", "beta_dot"))
    add("m", result.m)
    add("m_dot", result.m_dot)
    add("", result.delta_hat, ("gamma_hat", "alpha_hat", "beta_hat"))
    add("", result.delta_dot_hat, ("gamma_dot_hat", "alpha_dot_hat", "beta_dot_hat"))
    # the undeflected arm's end points once, moved with the true and with the sensed platform
    arm = arm_end_points(p, result.theta, build_tree(p))
    add("", deflect(result.delta, arm), ("x_ee", "y_ee", "z_ee"))
    add("", desired_end_effector_world(p, result.theta_des).reshape(-1, 3),
        ("x_ee_des", "y_ee_des", "z_ee_des"))
    add("", deflect(result.delta_hat, arm), ("x_ee_hat", "y_ee_hat", "z_ee_hat"))
    if "nn_weight_norm" in result.damper_state:
        cols["nn_weight_norm"] = result.damper_state["nn_weight_norm"]
    return cols
