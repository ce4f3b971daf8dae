"""Maps of the PD gain sweep (issue 7): residual vibration, RMS joint error and stability over
(K_dp, K_dv) of eq. 13, with the best PD point and the NN damper's value on the same axes.

The gain axes are categorical (one cell per grid value, 0 included), labelled with the gains in
``damper.delta_units``. Unstable points are grey and marked "U" (with the time they were
stopped on the stability map), failed points "F". The NN's value is drawn on each colour bar
as a line and, on the vibration map, as the contour where PD equals it. Plotting never
simulates: it reads a :class:`repro.studies.sweep.SweepResult`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm
from matplotlib.figure import Figure

from repro.analysis.metric_registry import label, name
from repro.figures.style import FORMATS, new_figure, save_figure, style
from repro.studies.sweep import SweepResult


def figure_name(trajectory: str, tag: str = "") -> str:
    """File stem of a trajectory's sweep figure."""
    return f"sweep_pd_{trajectory}" + (f"_{tag}" if tag else "")


def _ticks(ax: Axes, r: SweepResult) -> None:
    ax.set_xticks(range(len(r.kdp)), [f"{v:g}" for v in r.kdp], rotation=45)
    ax.set_yticks(range(len(r.kdv)), [f"{v:g}" for v in r.kdv])
    ax.set_xlabel(f"$K_{{dp}}$ (N m/[delta], {r.delta_units})")
    ax.set_ylabel(f"$K_{{dv}}$ (N m s/[delta], {r.delta_units})")
    ax.grid(False)


def _marks(ax: Axes, r: SweepResult, status: np.ndarray) -> None:
    for i in range(len(r.kdv)):
        for j in range(len(r.kdp)):
            s = status[i, j]
            if s != "ok":
                ax.text(j, i, "U" if s == "unstable" else "F", ha="center", va="center",
                        fontsize=6, color="k")
    best = r.best()
    if best is not None:
        j = int(np.flatnonzero(r.kdp == best.kdp)[0])
        i = int(np.flatnonzero(r.kdv == best.kdv)[0])
        ax.plot(j, i, marker="*", color="w", markeredgecolor="k", markersize=11,
                linestyle="none")


def _value_map(fig: Figure, ax: Axes, r: SweepResult, values: np.ndarray, scale: float,
               unit: str, title: str, nn_value: float, status: np.ndarray,
               contour_nn: bool, limit: float | None = None) -> None:
    v = values.astype(float) * scale
    ok = np.isfinite(v) & (v > 0) & (status == "ok")
    masked = np.ma.masked_where(~ok, v)
    lo, hi = (np.nanmin(v[ok]), np.nanmax(v[ok])) if ok.any() else (1e-3, 1.0)
    nn = nn_value * scale
    if np.isfinite(nn) and nn > 0:
        lo, hi = min(lo, nn), max(hi, nn)
    if limit is not None and np.isfinite(limit) and limit > 0:
        # the colour scale reaches past the limit, so its dashed line is always drawn
        lo, hi = min(lo, limit * scale / 1.05), max(hi, limit * scale * 1.05)
    if hi <= lo:
        hi = lo * 1.01
    cmap = colormaps["viridis"].with_extremes(bad="0.8")
    im = ax.imshow(masked, origin="lower", cmap=cmap, norm=LogNorm(lo, hi), aspect="auto")
    cbar = fig.colorbar(im, ax=ax, shrink=0.9)
    cbar.set_label(unit)
    if limit is not None and lo < limit * scale < hi:
        cbar.ax.axhline(limit * scale, color="k", linewidth=1.2, linestyle="--")
        cbar.ax.text(1.05, limit * scale, " limit", color="k", fontsize=6, va="center",
                     transform=cbar.ax.get_yaxis_transform())
        if ok.sum() >= 4 and np.nanmin(v[ok]) < limit * scale < np.nanmax(v[ok]):
            ax.contour(np.arange(len(r.kdp)), np.arange(len(r.kdv)),
                       np.ma.masked_invalid(np.where(ok, v, np.nan)), levels=[limit * scale],
                       colors="k", linewidths=1.0, linestyles="--")
    if np.isfinite(nn) and nn > 0:
        cbar.ax.axhline(nn, color="r", linewidth=1.5)
        cbar.ax.text(1.05, nn, " NN", color="r", fontsize=6, va="center",
                     transform=cbar.ax.get_yaxis_transform())
        if contour_nn and ok.sum() >= 4 and lo < nn < hi:
            filled = np.where(ok, v, np.nan)
            ax.contour(np.arange(len(r.kdp)), np.arange(len(r.kdv)),
                       np.ma.masked_invalid(filled), levels=[nn], colors="r",
                       linewidths=1.0, linestyles="--")
    _marks(ax, r, status)
    _ticks(ax, r)
    ax.set_title(title)


def plot_sweep(r: SweepResult) -> Figure:
    """Three maps of one sweep: (a) residual vibration, (b) RMS joint error, (c) stability."""
    fig = new_figure(figsize=(13.0, 4.4))
    ax_v, ax_e, ax_s = fig.subplots(1, 3)
    status = r.grid("status")
    nn_note = (f"NN (1 seed) {r.nn.status}" if not r.nn.stable
               else "red: NN (1 seed), dashed: PD = NN")
    _value_map(fig, ax_v, r, r.grid("vibration_m"), 1e3, label("residual_vibration"),
               f"(a) {r.trajectory}: {name('residual_vibration')}\n"
               f"({nn_note}; star: best PD; U unstable)", r.nn.vibration, status, True)
    _value_map(fig, ax_e, r, r.grid("joint_error_rad"), 1e3, label("joint_error"),
               f"(b) {r.trajectory}: {name('joint_error')}\n(red: NN; dashed: best-PD limit "
               f"{r.tracking_tolerance:g}x rigid; U unstable)",
               r.nn.joint_error, status, False, r.tracking_limit)
    codes = {"ok": 0, "unstable": 1, "failed": 2}
    grid = np.vectorize(lambda s: codes.get(s, 2))(status).astype(float)
    cmap = ListedColormap(["#4daf4a", "#e41a1c", "#984ea3"])
    ax_s.imshow(grid, origin="lower", cmap=cmap, norm=BoundaryNorm([-0.5, 0.5, 1.5, 2.5], 3),
                aspect="auto")
    stop = r.grid("stop_time_s")
    for i in range(len(r.kdv)):
        for j in range(len(r.kdp)):
            if status[i, j] == "unstable":
                ax_s.text(j, i, f"{float(stop[i, j]):.1f}", ha="center", va="center",
                          fontsize=5.5, color="w")
    best = r.best()
    if best is not None:
        j = int(np.flatnonzero(r.kdp == best.kdp)[0])
        i = int(np.flatnonzero(r.kdv == best.kdv)[0])
        ax_s.plot(j, i, marker="*", color="w", markeredgecolor="k", markersize=11,
                  linestyle="none")
    _ticks(ax_s, r)
    n_bad = int((status == "unstable").sum())
    ax_s.set_title(f"(c) {r.trajectory}: stable (green), unstable (red, {n_bad};\n"
                   f"number: stop time in s), failed (purple)")
    return fig


def draw_sweep_maps(results: Sequence[SweepResult], out_dir: str | Path,
                    formats: tuple[str, ...] = FORMATS, tag: str = "") -> list[Path]:
    """Save :func:`plot_sweep` of each result as
    ``<out_dir>/sweep_pd_<trajectory>[_<tag>].<fmt>``."""
    paths: list[Path] = []
    with style():
        for r in results:
            paths += save_figure(plot_sweep(r), out_dir, figure_name(r.trajectory, tag),
                                 formats)
    return paths
