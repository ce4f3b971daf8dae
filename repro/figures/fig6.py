"""Fig. 6 of the paper: the trajectories used in the experiments (section V).

(a) T1: the desired angles of joints 2 and 3 over time, slow and fast variants. (b) T2: the
desired end-effector path in the X-Z plane (world frame, undeflected base) and the joint angles
of joints 2 and 3 that inverse kinematics gives for it. The trajectories are evaluated, not
simulated.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from repro.figures.style import FORMATS, new_figure, save_figure, style
from repro.loop.trajectories import make_trajectory, sample
from repro.model.endpoint import desired_end_effector_world
from repro.model.params import Params

#: File stem of the figure.
FIGURE_NAME = "fig6"
#: Rate (Hz) at which the trajectories are evaluated for plotting.
PLOT_RATE = 200.0
#: Rest shown after the longest motion, s.
REST_SHOWN = 1.0


@dataclass(frozen=True)
class Fig6Data:
    """The evaluated curves: per trajectory name, times (s), theta (rad) and, for T2, the
    desired end-effector path in the world frame (m)."""

    times: dict[str, np.ndarray]
    theta: dict[str, np.ndarray]
    t2_path: np.ndarray           # (N, 3) m
    motion_time: dict[str, float]


def fig6_data(params: Params) -> Fig6Data:
    """Evaluate T1-slow, T1-fast and T2 on a :data:`PLOT_RATE` grid up to their motion's end plus
    :data:`REST_SHOWN` s (the same time span for the T1 variants, to compare their speeds)."""
    trajectories = {n: make_trajectory(params, n) for n in ("T1-slow", "T1-fast", "T2")}
    motion = {n: float(tr.motion_time) for n, tr in trajectories.items()}
    span = {"T1-slow": max(motion["T1-slow"], motion["T1-fast"]) + REST_SHOWN,
            "T1-fast": max(motion["T1-slow"], motion["T1-fast"]) + REST_SHOWN,
            "T2": motion["T2"] + REST_SHOWN}
    times, theta = {}, {}
    for name, tr in trajectories.items():
        times[name] = np.linspace(0.0, span[name], int(round(span[name] * PLOT_RATE)) + 1)
        theta[name] = sample(tr, times[name])[0]
    path = desired_end_effector_world(params, theta["T2"])
    return Fig6Data(times=times, theta=theta, t2_path=path, motion_time=motion)


def plot_fig6(params: Params) -> Figure:
    """Fig. 6 as a figure (2 x 2 panels); call inside :func:`repro.figures.style.style` or use
    :func:`draw_fig6`."""
    data = fig6_data(params)
    fig = new_figure()
    (ax_j2, ax_path), (ax_j3, ax_t2) = fig.subplots(2, 2)
    for name, ls in (("T1-slow", "--"), ("T1-fast", "-")):
        t, th = data.times[name], data.theta[name]
        ax_j2.plot(t, th[:, 1], ls, color="C0", label=name)
        ax_j3.plot(t, th[:, 2], ls, color="C1", label=name)
    ax_j2.set_title(r"(a) T1: joint 2")
    ax_j3.set_title(r"(a) T1: joint 3")
    ax_j2.set_ylabel(r"$\theta_{2,d}$ (rad)")
    ax_j3.set_ylabel(r"$\theta_{3,d}$ (rad)")
    for ax in (ax_j2, ax_j3):
        ax.set_xlabel("t (s)")
        ax.legend(loc="best")

    path = data.t2_path
    ax_path.plot(path[:, 0], path[:, 2], "-", color="k", label="desired path")
    ax_path.plot(path[0, 0], path[0, 2], "o", color="C3", label="start = end (rest pose)")
    # the direction of travel: arrows at a quarter and three quarters of the motion's time
    t2_times = data.times["T2"]
    for frac in (0.25, 0.75):
        i, j = np.searchsorted(t2_times, [frac * data.motion_time["T2"],
                                          (frac + 0.03) * data.motion_time["T2"]])
        ax_path.annotate("", xy=(path[j, 0], path[j, 2]), xytext=(path[i, 0], path[i, 2]),
                         arrowprops={"arrowstyle": "-|>", "color": "C3", "lw": 1.2})
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set_title("(b) T2: end effector in the X-Z plane")
    ax_path.set_xlabel("x (m)")
    ax_path.set_ylabel("z (m)")
    ax_path.legend(loc="center")

    t, th = data.times["T2"], data.theta["T2"]
    ax_t2.plot(t, th[:, 1], "-", color="C0", label=r"$\theta_{2,d}$")
    ax_t2.plot(t, th[:, 2], "-", color="C1", label=r"$\theta_{3,d}$")
    ax_t2.set_title("(b) T2: joints 2 and 3 (inverse kinematics)")
    ax_t2.set_xlabel("t (s)")
    ax_t2.set_ylabel("joint angle (rad)")
    ax_t2.legend(loc="best")
    return fig


def draw_fig6(params: Params, out_dir: str | Path, formats: tuple[str, ...] = FORMATS
              ) -> list[Path]:
    """Draw Fig. 6 and save it as ``<out_dir>/fig6.<format>``; returns the paths."""
    with style():
        fig = plot_fig6(params)
        return save_figure(fig, out_dir, FIGURE_NAME, formats)
