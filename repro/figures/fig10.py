"""Fig. 10 of the paper (section V): the end effector's path for trajectory T2 in the X-Z plane.

Caption: "(a) With the neural network controller (dash). (b) Without neural network (+)
(K_dp = 4, K_dv = 0.25). The solid line corresponds to the desired trajectory."

Positions are the world frame's x and z (m) of the arm's DH frame 6 origin: desired = the
desired joint angles on the undeflected base; reproduced = the plant's true end point (base
deflection included, as the paper's "kinematic model ... including the compliant base"),
shifted by its static offset from the desired one at t = 0
(:func:`repro.analysis.metrics.endpoint_xz`).
Panel (c) is not in the paper: the end-point error over time (mm), because millimetre
deviations are hard to see on a 0.2 m contour.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from repro.analysis.metrics import endpoint_error, endpoint_xz
from repro.figures.curves import Curve, Line, mark_stop, require_runs, seeded_legend
from repro.figures.style import FORMATS, new_figure, save_figure, style

FIGURE = 10
#: File stem of the figure and the experiment (``experiments/fig10.toml``) whose runs it shows.
FIGURE_NAME = EXPERIMENT = "fig10"
TITLE = "Fig. 10: T2 in the X-Z plane (world frame)"
DESIRED = Line("desired", "desired", {"linestyle": "-", "color": "k", "linewidth": 1.0})
#: Panel (a): the NN run (dash); panel (b): without NN (+).
LINES = (
    Line("nn", "with NN (dash)", {"linestyle": "--", "color": "C3"}),
    Line("kdp4-kdv0.25", "without NN (+), Kdp = 4, Kdv = 0.25",
         {"linestyle": "none", "marker": "+", "markersize": 4, "color": "C0"}),
)
PANEL_OF = {"nn": "a", "kdp4-kdv0.25": "b"}
#: Legends of panels (a) and (b), short enough to fit inside the contour, clear of its path.
PATH_LEGENDS = {"nn": "with NN (dash)", "kdp4-kdv0.25": "without NN (+)\nKdp = 4, Kdv = 0.25"}
X_NAME, Z_NAME = "X, world frame (m)", "Z, world frame (m)"
T_NAME, E_NAME = "t (s)", "X-Z end-point error (mm)"


def curves(runs: Mapping[str, Any]) -> list[Curve]:
    """Panels (a), (b): the desired path and the run's end point (x, z in m); panel (c): the
    end-point error of each run over time (t in s, error in mm)."""
    runs = dict(runs)
    require_runs(FIGURE, LINES, runs)
    out = []
    for line in LINES:
        run = runs[line.run]
        panel = PANEL_OF[line.run]
        out.append(Curve(panel, "desired", run.column("x_ee_des"), run.column("z_ee_des"),
                         X_NAME, Z_NAME))
        x, z = endpoint_xz(run)
        out.append(Curve(panel, line.run, x, z, X_NAME, Z_NAME, run.status, run.stop_note))
    for line in LINES:
        run = runs[line.run]
        out.append(Curve("c", line.run, run.t, endpoint_error(run) * 1e3, T_NAME, E_NAME,
                         run.status, run.stop_note))
    return out


def plot(runs: Mapping[str, Any]) -> Figure:
    """The figure (call inside :func:`repro.figures.style.style`)."""
    runs = dict(runs)
    cs = {c.key: c for c in curves(runs)}
    fig = new_figure()
    axes = fig.subplot_mosaic([["a", "b"], ["c", "c"]], height_ratios=[2.0, 1.0])
    titles = {"a": "(a) with the neural network", "b": "(b) without the neural network"}
    for line in LINES:
        panel = PANEL_OF[line.run]
        ax = axes[panel]
        run = runs[line.run]
        d = cs[f"{panel}/desired"]
        ax.plot(d.x, d.y, label=DESIRED.legend, **DESIRED.style)
        c = cs[f"{panel}/{line.run}"]
        short = Line(line.run, PATH_LEGENDS[line.run], line.style)
        ax.plot(c.x, c.y, label=seeded_legend(short, runs).replace(", seed", "\nseed"),
                **line.style)
        mark_stop(ax, run, c.x, c.y)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(titles[panel])
        ax.set_xlabel(X_NAME)
        ax.set_ylabel(Z_NAME)
        # inside the closed contour, where no point of the path is
        ax.legend(loc="center", fontsize=6, frameon=False)
    ax = axes["c"]
    for line in LINES:
        run = runs[line.run]
        c = cs[f"c/{line.run}"]
        style_c = dict(line.style)
        if style_c.get("linestyle") == "none":  # markers of panel (b) as a thin line here
            style_c = {"linestyle": "-", "color": style_c.get("color", "C0"), "linewidth": 0.8}
        ax.plot(c.x, c.y, label=seeded_legend(line, runs), **style_c)
        mark_stop(ax, run, c.x, c.y)
    motion_end = max(runs[ln.run].motion_time for ln in LINES)
    if motion_end > 0:
        ax.axvline(motion_end, color="0.5", linestyle=":", linewidth=0.8, label="end of motion")
    ax.set_title("(c) not in the paper: distance of the end point from the desired one")
    ax.set_xlabel(T_NAME)
    ax.set_ylabel(E_NAME)
    ax.legend(loc="upper right")
    fig.suptitle(TITLE)
    return fig


def draw(runs: Mapping[str, Any], out_dir: str | Path,
         formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Draw and save as ``<out_dir>/fig10.<format>``; returns the paths."""
    with style():
        fig = plot(runs)
        return save_figure(fig, out_dir, FIGURE_NAME, formats)
