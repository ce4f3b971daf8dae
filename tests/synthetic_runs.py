"""Synthetic runs with the store's columns, for the figure, claims, report and compare tests.

A run's sensors read a sinusoid at ``freq`` Hz of amplitude ``amp`` (m) during the motion,
decaying as exp(-decay (t - motion_time)) after it, on top of a constant offset; the joints
follow their target with a sinusoidal error of ``joint_err`` rad; the end point runs round a
circle of 0.1 m with a deviation of ``ee_err`` m. Everything is analytic, so tests know the
metrics' true values.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from repro.runs.store import StoredRun

RATE = 64.0
CIRCLE_CENTRE = (0.45, 1.0)
CIRCLE_RADIUS = 0.1


def columns(duration: float = 8.0, motion_time: float = 2.6, amp: float = 3e-4,
            decay: float = 1.0, freq: float = 2.5, joint_err: float = 0.01,
            ee_err: float = 2e-3, ud: float = 0.5, stop: float | None = None,
            nn: bool = False) -> dict[str, np.ndarray]:
    """The columns of one synthetic run (SI units); ``stop`` truncates it (unstable)."""
    t = np.arange(int(round(duration * RATE)) + 1) / RATE
    if stop is not None:
        t = t[t <= stop + 1e-12]
    env = np.where(t <= motion_time, 1.0, np.exp(-decay * (t - motion_time)))
    osc = amp * env * np.sin(2 * math.pi * freq * t)
    cols: dict[str, np.ndarray] = {"t": t}
    for i, (off, gain) in enumerate(((0.01, 1.0), (0.02, 1.0), (0.03, 0.7)), start=1):
        cols[f"m{i}"] = off + gain * osc
    s = np.clip(t / motion_time, 0.0, 1.0)
    for j in range(1, 7):
        des = (0.6 if j == 2 else -0.9 if j == 3 else 0.0) * np.sin(math.pi * s) ** 2
        err = joint_err * env * np.sin(2 * math.pi * 1.3 * t + j)
        cols[f"theta_des{j}"] = des
        cols[f"theta{j}"] = des - err
        cols[f"u_c{j}"] = 10.0 + 5.0 * np.sin(2 * math.pi * 0.5 * t)
        cols[f"u_d{j}"] = ud * env * np.sin(2 * math.pi * freq * t) if j in (2, 3) else 0 * t
    phi = 2 * math.pi * s
    cx, cz = CIRCLE_CENTRE
    xd, zd = cx + CIRCLE_RADIUS * np.cos(phi), cz + CIRCLE_RADIUS * np.sin(phi)
    dev = ee_err * env * np.sin(2 * math.pi * freq * t)
    sag = (0.003, -0.02)  # static offset at t = 0, removed by the metrics
    cols.update(x_ee_des=xd, z_ee_des=zd, y_ee_des=0 * t, x_ee=xd + sag[0] + dev,
                z_ee=zd + sag[1], y_ee=0 * t)
    cols.update(gamma=osc, alpha=0 * t, beta=0 * t)
    if nn:
        cols["nn_weight_norm"] = 2.0 + 0.1 * t
    return cols


SENSORS = {"position_noise_std": 0.0, "adc_bits": 0, "position_full_scale": 0.05}


def config(label: str, damper: str = "pd", kdp: float = 0.0, kdv: float = 0.0,
           trajectory: str = "T1-fast", duration: float = 8.0,
           motion_time: float = 2.6) -> dict:
    return {"params": {"sensors": dict(SENSORS)},
            "run": {"label": label, "damper": damper, "kdp": kdp, "kdv": kdv,
                    "trajectory": trajectory, "duration": duration, "seed": 3,
                    "motion_time": motion_time}}


def run(label: str, damper: str = "pd", kdp: float = 0.0, kdv: float = 0.0,
        status: str = "ok", trajectory: str = "T1-fast", duration: float = 8.0,
        motion_time: float = 2.6, **kw) -> StoredRun:
    """One synthetic :class:`StoredRun` (``kw`` go to :func:`columns`)."""
    cols = columns(duration=duration, motion_time=motion_time, nn=damper == "nn", **kw)
    reason = "" if status == "ok" else f"deflection gamma beyond its bound at t = {cols['t'][-1]}"
    return StoredRun.from_frame(label=label, frame=pd.DataFrame(cols), status=status, reason=reason,
                   motion_time=motion_time, duration=duration,
                   config=config(label, damper, kdp, kdv, trajectory, duration, motion_time))


def figure_runs(figure: int, **overrides) -> dict[str, StoredRun]:
    """Synthetic runs of a figure's experiment, by label; ``overrides[label]`` = kwargs."""
    specs = {
        7: {"kd0": {}, "kdp8": {"kdp": 8.0}, "kd0-slow": {"trajectory": "T1-slow",
                                                          "motion_time": 5.0, "amp": 5e-5}},
        8: {"nn": {"damper": "nn", "decay": 4.0}, "kd0": {}},
        9: {"nn": {"damper": "nn", "decay": 4.0, "duration": 6.0, "motion_time": 2.0},
            "kdp4-kdv0.25": {"kdp": 4.0, "kdv": 0.25, "duration": 6.0, "motion_time": 2.0}},
    }
    specs[10] = {k: dict(v) for k, v in specs[9].items()}
    specs[10]["nn"]["ee_err"] = 0.5e-3
    out = {}
    for label, kw in specs[figure].items():
        kw = {**kw, **overrides.get(label, {})}
        out[label] = run(label, **kw)
    return out


def store_figure_runs(store) -> None:  # noqa: ANN001 - a repro.runs.store.RunStore
    """Store the synthetic runs of Figs. 7-10 under the configs of the shipped experiments."""
    from repro.runs.experiment import load_experiment, run_config, stored_signs

    for n in (7, 8, 9, 10):
        exp = load_experiment(f"fig{n}")
        configs = {spec.label: run_config(exp, spec, stored_signs(store)) for spec in exp.runs}
        # each synthetic run's motion ends when its experiment's trajectory does
        timing = {label: {"motion_time": c["run"]["motion_time"],
                          "duration": c["run"]["duration"]} for label, c in configs.items()}
        runs = figure_runs(n, **timing)
        for spec in exp.runs:
            base = spec.label.split(".s")[0]  # an extra network seed: the same synthetic run
            cols = {k: v.to_numpy() for k, v in runs[base].to_pandas().items()}
            store.put(configs[spec.label], cols, label=spec.label)
