"""Figure of the sensor-placement study: each layout drawn on the X-shaped platform (top view,
world frame {0}), annotated with cond(A) (eq. 10) and the Monte Carlo RMS estimation errors.

Draws the table that :func:`repro.studies.placement.placement_study` computed (or its saved CSV); it
never computes the study itself.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import pandas as pd  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from repro.fileio import atomic_write  # noqa: E402

#: Pinned style, so the figure does not depend on the user's matplotlibrc.
STYLE = {"font.family": "DejaVu Sans", "font.size": 7.0, "axes.titlesize": 8.0,
         "axes.linewidth": 0.6, "lines.linewidth": 1.0, "savefig.dpi": 150,
         "figure.dpi": 100, "svg.hashsalt": "repro"}
FIGURE_NAME = "placement.png"
_COLUMNS = 4
_ZOOM_BELOW = 0.05  # inset a zoom when all sensors lie within this fraction of the arm length


def _draw_platform(ax, half_length: float, radius: float) -> None:
    ax.plot([-half_length, half_length], [0, 0], color="0.75", lw=6, solid_capstyle="butt",
            zorder=1)
    ax.plot([0, 0], [-half_length, half_length], color="0.75", lw=6, solid_capstyle="butt",
            zorder=1)
    t = [2 * math.pi * k / 200 for k in range(201)]
    ax.plot([radius * math.cos(v) for v in t], [radius * math.sin(v) for v in t], "--",
            color="0.5", lw=0.6, zorder=1)


def _draw_sensors(ax, x: list[float], y: list[float], scale: float = 1.0,
                  labels: bool = True) -> None:
    ax.plot([v * scale for v in x], [v * scale for v in y], "o", color="C3", ms=5, zorder=3)
    for i, (xi, yi) in enumerate(zip(x, y, strict=True) if labels else ()):
        ax.annotate(str(i + 1), (xi * scale, yi * scale), textcoords="offset points",
                    xytext=(4, 4), fontsize=7, color="C3", zorder=4)


def plot_placement(table: pd.DataFrame, path: str | Path) -> Path:
    """Draw every layout of the placement ``table`` and save the PNG at ``path``."""
    path = Path(path)
    n = len(table)
    rows = max(1, math.ceil(n / _COLUMNS))
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(2.6 * _COLUMNS, 3.0 * rows), layout="constrained")
        FigureCanvasAgg(fig)
        axes = fig.subplots(rows, _COLUMNS, squeeze=False).ravel()
        for ax, r in zip(axes, table.itertuples(), strict=False):
            a, big_r = float(r.arm_half_length_m), float(r.platform_radius_m)
            # World position of sensor i at rest: (x0, y0) = (-S_zi, S_xi) (eq. 7).
            x = [-r.sz1_m, -r.sz2_m, -r.sz3_m]
            y = [r.sx1_m, r.sx2_m, r.sx3_m]
            extent = max(max(abs(v) for v in x), max(abs(v) for v in y))
            zoom = extent < _ZOOM_BELOW * a
            _draw_platform(ax, a, big_r)
            _draw_sensors(ax, x, y, labels=not zoom)
            lim = 1.12 * max(a, big_r)
            ax.set_xlim(-lim, lim)
            ax.set_ylim(-lim, lim)
            ax.set_aspect("equal")
            ax.set_xlabel("$x_0 = -S_z$ (m)")
            ax.set_ylabel("$y_0 = S_x$ (m)")
            ax.set_title(r.layout)
            if zoom:  # the sensors crowd the centre: show them magnified, in mm
                inset = ax.inset_axes([0.62, 0.62, 0.36, 0.36])
                _draw_sensors(inset, x, y, scale=1e3)
                half = 1.3e3 * extent
                inset.axhline(0, color="0.75", lw=3, zorder=1)
                inset.axvline(0, color="0.75", lw=3, zorder=1)
                inset.set_xlim(-half, half)
                inset.set_ylim(-half, half)
                inset.set_aspect("equal")
                inset.tick_params(labelsize=5)
                inset.set_xlabel("zoom, mm", fontsize=5, labelpad=1)
            ax.text(0.02, 0.02,
                    f"cond(A) = {r.cond_m:.3g} (m), {r.cond_mm:.3g} (mm)\n"
                    f"RMS $\\gamma$ {r.rms_gamma_m * 1e6:.3g} um\n"
                    f"RMS $\\alpha$ {r.rms_alpha_rad * 1e6:.3g} urad, "
                    f"$\\beta$ {r.rms_beta_rad * 1e6:.3g} urad",
                    transform=ax.transAxes, fontsize=6, va="bottom", ha="left",
                    bbox={"boxstyle": "round", "fc": "white", "ec": "0.7", "alpha": 0.9})
        for ax in axes[n:]:
            ax.set_axis_off()
        fig.suptitle("Sensor placement (section IV.A): layouts minimising cond(A) of eq. 10; "
                     "grey: the X's arms, dashed: platform radius")
        atomic_write(path, lambda tmp: fig.savefig(tmp, format="png",
                                                   metadata={"Software": None}))
    return path


def plot_placement_csv(csv_path: str | Path, path: str | Path) -> Path:
    """Draw the figure from a saved ``placement.csv``."""
    return plot_placement(pd.read_csv(csv_path), path)
