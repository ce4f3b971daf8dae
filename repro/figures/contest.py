"""The contest of issue 22 as small multiples: a panel per condition, every damper's front of
residual vibration (over rigid-body control's) against dynamic joint-2/3 error, the bounds,
rigid-body control, the NN's calibrated point and the tracking-error budgets. Drawn from
``data/contest_points.csv`` (:mod:`repro.studies.contest`); never simulates."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import pandas as pd
from matplotlib.lines import Line2D
from matplotlib.ticker import NullFormatter

from repro.analysis.metric_registry import label
from repro.figures.style import FORMATS, new_figure, save_figure, style

#: File stem of the figure under the figures directory.
FIGURE_NAME = "contest"
#: How each contender is drawn, and its name on the figure: what it is and what it knows.
STYLES = {
    "pd": ("tab:green", "o", "PD of eq. 13 (deflection estimate and its rate)"),
    "nn": ("tab:red", "D", "NN of section III.A (same information)"),
    "lqg": ("tab:purple", "v", "same-information bound: LQG on the deflection estimate"),
    "sof": ("tab:olive", "<", "same-information bound, static: optimal gain on the deflection "
            "estimate"),
    "lqr": ("tab:blue", "s", "all information: full-state LQR (exact joint errors too, "
            "initial-rest reference)"),
}


def _style(damper: str) -> tuple[str, str, str]:
    return STYLES.get(damper, ("tab:brown", "^", f"{damper} (user's damper)"))


def draw_contest(points: pd.DataFrame, budgets: Sequence[float], out_dir: str | Path,
                 formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Save ``<out_dir>/contest.<fmt>``: one panel per condition (x: dynamic error, mrad, log;
    y: vibration over rigid-body control's, paired by realisation, log), every damper's stable
    points faint, its front drawn through with each point's median and 90 % interval over the
    search's realisations, the budgets as dashed verticals."""
    conditions = list(dict.fromkeys(points.condition))
    n = len(conditions)
    cols = 2 if n > 1 else 1
    rows = math.ceil(n / cols)
    named: set[str] = set()  # each damper in the legend once, from the first panel it is in
    with style():
        fig = new_figure(figsize=(7.5, 3.2 * rows + 0.6))
        axes = fig.subplots(rows, cols, squeeze=False)
        for i, cond in enumerate(conditions):
            ax = axes[i // cols][i % cols]
            here = points[points.condition == cond]
            rigid = here[here.role == "rigid"].iloc[0]
            v0, e0 = float(rigid.vibration_m), float(rigid.dynamic_error_rad)
            grid = here[(here.role == "grid") & here.stable.astype(bool)]
            for damper, pts in grid.groupby("damper", sort=False):
                color, marker, name = _style(str(damper))
                ax.scatter(1e3 * pts.dynamic_error_rad, pts.vibration_ratio, s=9,
                           color=color, alpha=0.25, marker=marker, linewidths=0)
                front = pts[pts.on_front.astype(bool)].sort_values("dynamic_error_rad")
                x, y = 1e3 * front.dynamic_error_rad, front.vibration_ratio
                ax.errorbar(x, y, fmt=f"{marker}-", color=color, ms=4, lw=1.0,
                            capsize=2, label=None if name in named else name,
                            xerr=[x - 1e3 * front.dynamic_error_lo_rad,
                                  1e3 * front.dynamic_error_hi_rad - x],
                            yerr=[y - front.vibration_ratio_lo, front.vibration_ratio_hi - y])
                named.add(name)
            cal = here[here.role == "calibrated"]
            if len(cal) and bool(cal.iloc[0].stable):
                c = cal.iloc[0]
                x, y = 1e3 * c.dynamic_error_rad, c.vibration_ratio
                ax.errorbar([x], [y], xerr=[[x - 1e3 * c.dynamic_error_lo_rad],
                                            [1e3 * c.dynamic_error_hi_rad - x]],
                            yerr=[[y - c.vibration_ratio_lo], [c.vibration_ratio_hi - y]],
                            fmt="*", color="k", ms=9, capsize=2, zorder=6,
                            label=("NN at its calibrated gains (untuned, paper-faithful, "
                                   "held out)" if i == 0 else None))
            ax.scatter([1e3 * e0], [1.0], marker="s", s=40, color="k", zorder=5,
                       label="rigid-body control only" if i == 0 else None)
            for b in budgets:
                ax.axvline(1e3 * b * e0, color="0.4", ls="--", lw=0.7)
                ax.annotate(f"{b:g}x", (1e3 * b * e0, 1.0), textcoords="offset points",
                            xytext=(2, 6), fontsize=6, color="0.3")
            ax.set_xscale("log")
            ax.set_yscale("log")
            # minor labels of a short log axis overlap: the major ones and the grid suffice
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.set_title(f"{cond} (rigid: {1e3 * v0:.3f} mm, {1e3 * e0:.1f} mrad)")
            ax.set_xlabel(label("dynamic_error"))
            ax.set_ylabel(label("vibration_ratio"))
        for j in range(n, rows * cols):
            axes[j // cols][j % cols].set_visible(False)
        fig.legend(loc="outside lower center", ncol=2, fontsize=6.5)
        fig.suptitle("One tuning rule for every damper, read at equal tracking error\n"
                     "(residual vibration after the motion: m2 and m3, noise floor removed)",
                     fontsize=8.5)
        return save_figure(fig, out_dir, FIGURE_NAME, formats)



#: File stem of the motion variants' figure.
MOTIONS_FIGURE = "contest_motions"


def draw_motions(motions: pd.DataFrame, out_dir: str | Path,
                 formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Save ``<out_dir>/contest_motions.<fmt>`` (issue 26): per condition, residual vibration
    over the unshaped motion's rigid-body control against the move time, for every motion
    variant and damper (hollow: over the tracking budget); nothing if there are no variants."""
    if motions is None or motions.empty:
        return []
    conditions = list(dict.fromkeys(motions.condition))
    # one legend entry per damper drawn in any panel: a damper whose points are all hollow
    # in the first panel (over the budget there), or absent from it, is still named
    handles: dict[str, Line2D] = {}
    with style():
        fig = new_figure(figsize=(7.5, 3.4))
        axes = fig.subplots(1, len(conditions), squeeze=False)[0]
        for ax, cond in zip(axes, conditions, strict=True):
            here = motions[motions.condition == cond]
            for damper, grp in here.groupby("damper", sort=False):
                color, marker, name = (("k", "s", "rigid-body control only")
                                       if damper == "none" else _style(str(damper)))
                grp = grp.sort_values("move_time_s")
                inside = grp.within_budget.astype(bool) | (damper == "none")
                ax.plot(grp.move_time_s, grp.vibration_ratio, ":", color=color, lw=0.8)
                ax.scatter(grp.move_time_s[inside], grp.vibration_ratio[inside], color=color,
                           marker=marker, s=22, zorder=4)
                ax.scatter(grp.move_time_s[~inside], grp.vibration_ratio[~inside],
                           facecolors="none", edgecolors=color, marker=marker, s=22, zorder=4)
                if grp.vibration_ratio.notna().any():
                    handles.setdefault(name, Line2D([], [], ls="", color=color, marker=marker,
                                                    ms=5))
            rigid = here[here.damper == "none"]
            for row in rigid.itertuples():
                ax.annotate(row.motion, (row.move_time_s, row.vibration_ratio), fontsize=6,
                            textcoords="offset points", xytext=(3, 3), color="0.3")
            ax.set_yscale("log")
            ax.set_title(cond)
            ax.set_xlabel("move time, the shaper's added time included (s)")
            ax.set_ylabel(label("vibration_ratio"))
        fig.legend(list(handles.values()), list(handles), loc="outside lower center", ncol=2,
                   fontsize=6.5)
        fig.suptitle("Shape the motion, damp it, or both: each damper at its tuned point "
                     "(hollow: tracks worse than the budget)", fontsize=8.5)
        return save_figure(fig, out_dir, MOTIONS_FIGURE, formats)
