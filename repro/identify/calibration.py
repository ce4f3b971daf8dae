"""Calibration of the neural damper's assumed learning gains on a target of its own.

The paper gives no eta, K1, K2 (only the products eta K1 and eta K2 matter). They are not tuned
on the paper's experiments (T1, T2): the target is the free decay of the platform after a short
torque pulse on joint 2 with the arm holding its rest pose. Over a grid of (eta K1, eta K2), the
chosen point is the one with the smallest residual vibration among those that stay stable with
both gains doubled (a learning rate at the edge of instability is not one to keep) and that stay
stable on the benchmark's fast joint-2/3 motion (``repro bench``'s, not the paper's T1 or T2).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from repro.control.registry import make_damper
from repro.identify.signs import sign_matrix
from repro.loop.simulate import simulate
from repro.loop.trajectories import Hold, bench_motion
from repro.model.params import Params
from repro.model.plant import ExudynPlant

#: The calibration scenario (assumed): pulse on joint 2 at the rest pose, then free decay.
PULSE_JOINT = 1             # joint 2, 0-based
PULSE_TORQUE = 40.0         # N m, about 40 % of joint 2's limit: a clearly visible vibration
PULSE_TIME = 0.125          # s, 8 samples
WINDOW = (1.0, 6.0)         # s, where the residual vibration is measured
GRID_K1 = (0.0, 30.0, 100.0, 300.0, 1000.0, 3000.0)  # eta K1 with eta = 1/s: N m/[delta]^2 / s
GRID_K2 = (1.0, 3.0, 10.0, 30.0, 100.0)  # eta K2: N m s^2/[delta]^2 / s


@dataclass(frozen=True)
class CalibrationPoint:
    k1: float
    k2: float
    status: str
    residual_ratio: float   # mean over gamma, alpha, beta of RMS(with NN) / RMS(no damper)
    stable_doubled: bool
    stable_on_motion: bool


def pulse(t: float) -> np.ndarray:
    u = np.zeros(6)
    if t < PULSE_TIME - 1e-12:
        u[PULSE_JOINT] = PULSE_TORQUE
    return u


def residual_rms(t: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """RMS of delta - delta(0) over the calibration window (m, rad, rad)."""
    w = (t >= WINDOW[0]) & (t <= WINDOW[1])
    return np.sqrt(np.mean((delta[w] - delta[0]) ** 2, axis=0))


def calibrate_nn(params: Params,
                 progress: Callable[[str], None] | None = None) -> list[CalibrationPoint]:
    """Evaluate the grid; see the module docstring."""
    plant = ExudynPlant(params)
    hold = Hold(np.array(params.arm.rest_pose))
    duration = WINDOW[1]
    base = simulate(params, hold, duration, plant=plant, disturbance=pulse)
    base_rms = residual_rms(base.t, base.delta)
    signs = sign_matrix(params)  # the K's do not change it: identified once

    def run(k1: float, k2: float) -> tuple[str, float]:
        q = params.replace(**{"nn.eta": 1.0, "nn.k1": [k1] * 3, "nn.k2": [k2] * 3})
        r = simulate(q, hold, duration, plant=plant, damper=make_damper(q, "nn", signs),
                     disturbance=pulse)
        if r.status != "ok":
            return r.status, float("nan")
        return r.status, float(np.mean(residual_rms(r.t, r.delta) / base_rms))

    def stable_on_motion(k1: float, k2: float) -> bool:
        q = params.replace(**{"nn.eta": 1.0, "nn.k1": [k1] * 3, "nn.k2": [k2] * 3})
        motion = bench_motion(q)
        r = simulate(q, motion, params.bench.duration, plant=plant,
                     damper=make_damper(q, "nn", signs))
        return r.status == "ok"

    points = []
    for k1 in GRID_K1:
        for k2 in GRID_K2:
            status, ratio = run(k1, k2)
            ok = status == "ok"
            doubled = ok and run(2 * k1, 2 * k2)[0] == "ok"
            moving = ok and stable_on_motion(k1, k2)
            points.append(CalibrationPoint(k1, k2, status, ratio, doubled, moving))
            if progress:
                progress(f"eta K1 = {k1:g}, eta K2 = {k2:g}: {status}, ratio {ratio:.3f}")
    return points


def choose(points: list[CalibrationPoint]) -> CalibrationPoint:
    """The smallest residual among points stable with doubled gains and on the motion."""
    ok = [p for p in points if p.status == "ok" and p.stable_doubled and p.stable_on_motion]
    if not ok:
        raise RuntimeError("NN calibration: no grid point is stable with doubled gains and on "
                           "the bench motion")
    return min(ok, key=lambda p: p.residual_ratio)
