"""The achievable frontier (issue 13): residual vibration against dynamic joint error of the LQR
sweep, its Pareto frontier, the PD grid, the NN over seeds and rigid-body control, from
``data/frontier.csv`` (:mod:`repro.studies.frontier`; never simulates)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from repro.analysis.metric_registry import label
from repro.figures.style import FORMATS, new_figure, save_figure, style
from repro.studies.frontier import frontier_summary, frontier_vibration, pareto_front

#: File stem of the figure under the figures directory.
FIGURE_NAME = "frontier"


def draw_frontier(table: pd.DataFrame, out_dir: str | Path,
                  formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Save the frontier figure as ``<out_dir>/frontier.<fmt>``; lengths in mm, angles in
    mrad."""
    ok = table[table.status == "ok"]
    s = frontier_summary(table)
    with style():
        fig = new_figure(figsize=(7.0, 4.8))
        ax = fig.add_subplot(1, 1, 1)
        pd_ = ok[ok.damper == "pd"]
        ax.scatter(1e3 * pd_.dynamic_error_rad, 1e3 * pd_.vibration_m, s=14, color="0.6",
                   label=f"PD grid (stable points of the default sweep, {len(pd_)})")
        lqr = ok[ok.damper == "lqr"].sort_values("rho")
        ax.plot(1e3 * lqr.dynamic_error_rad, 1e3 * lqr.vibration_m, "o:", color="tab:blue",
                label="LQR, rho swept")
        for row in lqr.itertuples():
            ax.annotate(f"{row.rho:g}", (1e3 * row.dynamic_error_rad, 1e3 * row.vibration_m),
                        textcoords="offset points", xytext=(4, 4), fontsize=7,
                        color="tab:blue")
        errors, _ = pareto_front(table)
        if len(errors):
            top = max(float(ok.dynamic_error_rad.max()), float(errors[-1]))
            x = np.geomspace(errors[0], top, 200)
            ax.plot(1e3 * x, [1e3 * frontier_vibration(table, e) for e in x], color="tab:blue",
                    alpha=0.4, lw=3, label="frontier (Pareto points interpolated, flat beyond)")
        none = ok[ok.damper == "none"]
        ax.scatter(1e3 * none.dynamic_error_rad, 1e3 * none.vibration_m, marker="s", s=50,
                   color="k", label="rigid-body control only", zorder=5)
        if s.nn_stable:
            (vm, v10, v90), (em, e10, e90) = s.nn_vibration, s.nn_error
            ax.errorbar([1e3 * em], [1e3 * vm], xerr=[[1e3 * (em - e10)], [1e3 * (e90 - em)]],
                        yerr=[[1e3 * (vm - v10)], [1e3 * (v90 - vm)]], fmt="D",
                        color="tab:red", capsize=3, zorder=6,
                        label=f"NN, median and p10-p90 over {s.nn_stable} seeds")
        ax.set_xscale("log")
        ax.set_xlabel(label("dynamic_error"))
        ax.set_ylabel(label("residual_vibration"))
        ax.set_title("What a linear damper on joints 2-3 at 64 Hz achieves (T1-fast)")
        ax.legend(fontsize=7, loc="best")
        return save_figure(fig, out_dir, FIGURE_NAME, formats)
