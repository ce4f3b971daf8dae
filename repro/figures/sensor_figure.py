"""Fig. 7-9 of the paper: rope sensors 2 and 3 over time, two runs per figure (section V).

Panel (a) is sensor 2, panel (b) sensor 3, both as the reading's change from its value at
t = 0, in mm: the closed loop's static equilibrium at the start, taken noise-free
(:func:`repro.analysis.metrics.start_value`) so that one noise sample does not offset the curve. The
line styles follow the captions (:mod:`repro.figures.fig7` ... ``fig9`` hold each figure's
lines). A dotted vertical line marks the end of the trajectory's motion; an unstable run ends
with a red cross where it was stopped. A line whose run comes in several network seeds (runs
``nn``, ``nn.s1``, ... of ``nn_seeds``) names the seed it draws and shows the seeds' p10-p90
band about it (curves ``<run>.p10`` and ``<run>.p90``), the spread the claims' medians are
taken over.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from repro.analysis.metrics import relative_reading
from repro.figures.curves import (
    Curve,
    Line,
    mark_stop,
    require_runs,
    seed_labels,
    seeded_legend,
)
from repro.figures.style import FORMATS, new_figure, save_figure, style
from repro.runs.store import StoredRun

#: Panels: (panel, sensor column, title).
PANELS = (("a", "m2", "(a) Sensor 2"), ("b", "m3", "(b) Sensor 3"))
X_NAME = "t (s)"


def y_name(column: str) -> str:
    """Axis label of a sensor panel, with its unit and reference."""
    return f"{column} - {column}(0) (mm)"


def _seed_band(run: StoredRun, seeds: list[StoredRun], column: str
               ) -> tuple[np.ndarray, np.ndarray] | None:
    """The p10 and p90 over ``seeds`` (ok runs on ``run``'s samples) of the relative reading
    (mm), or None if fewer than two seeds have them."""
    ys = [relative_reading(r, column) * 1e3 for r in seeds
          if r.status == "ok" and len(r.t) == len(run.t)]
    if len(ys) < 2:
        return None
    stack = np.vstack(ys)
    return np.percentile(stack, 10, axis=0), np.percentile(stack, 90, axis=0)


def sensor_curves(figure: int, lines: tuple[Line, ...], runs: Mapping[str, Any]) -> list[Curve]:
    """The plotted curves: per panel and line, t (s) and the reading relative to t = 0 (mm);
    for a line with several network seeds also the seeds' p10 and p90 (lines
    ``<run>.p10``, ``<run>.p90``)."""
    runs = dict(runs)
    require_runs(figure, lines, runs)
    out = []
    for panel, column, _ in PANELS:
        for line in lines:
            run = runs[line.run]
            y = relative_reading(run, column) * 1e3  # m -> mm
            out.append(Curve(panel=panel, line=line.run, x=run.t, y=y, x_name=X_NAME,
                             y_name=y_name(column), status=run.status, note=run.stop_note))
            band = _seed_band(run, [runs[lb] for lb in seed_labels(line.run, runs)], column)
            if band is not None:
                for q, yq in zip(("p10", "p90"), band, strict=True):
                    out.append(Curve(panel=panel, line=f"{line.run}.{q}", x=run.t, y=yq,
                                     x_name=X_NAME, y_name=y_name(column)))
    return out


def plot_sensor_figure(figure: int, title: str, lines: tuple[Line, ...],
                       runs: Mapping[str, Any]) -> Figure:
    """The figure (call inside :func:`repro.figures.style.style`): (a) sensor 2 above (b)
    sensor 3, on the same time span."""
    runs = dict(runs)
    curves = {c.key: c for c in sensor_curves(figure, lines, runs)}
    fig = new_figure()
    axes = fig.subplots(2, 1)
    motion_end = max(runs[ln.run].motion_time for ln in lines)
    for ax, (panel, column, panel_title) in zip(axes, PANELS, strict=True):
        for line in lines:
            run: StoredRun = runs[line.run]
            c = curves[f"{panel}/{line.run}"]
            lo, hi = curves.get(f"{panel}/{line.run}.p10"), curves.get(f"{panel}/{line.run}.p90")
            if lo is not None and hi is not None:
                n = len(seed_labels(line.run, runs))
                ax.fill_between(lo.x, lo.y, hi.y, color="0.6", alpha=0.45, linewidth=0,
                                label=f"{line.legend}: p10-p90 of the {n} seeds")
            ax.plot(c.x, c.y, label=seeded_legend(line, runs), **line.style)
            mark_stop(ax, run, c.x, c.y)
        if motion_end > 0:
            ax.axvline(motion_end, color="0.5", linestyle=":", linewidth=0.8,
                       label="end of motion")
        ax.set_title(panel_title)
        ax.set_xlabel(X_NAME)
        ax.set_ylabel(y_name(column))
        ax.legend(loc="upper right")
    t_end = max((float(runs[ln.run].t[-1]) for ln in lines if len(runs[ln.run].t)), default=0.0)
    for ax in axes:
        ax.set_xlim(0.0, t_end or None)
    fig.suptitle(title)
    return fig


def draw_sensor_figure(name: str, figure: int, title: str, lines: tuple[Line, ...],
                       runs: Mapping[str, Any], out_dir: str | Path,
                       formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Draw and save as ``<out_dir>/<name>.<format>``; returns the paths."""
    with style():
        fig = plot_sensor_figure(figure, title, lines, runs)
        return save_figure(fig, out_dir, name, formats)


class SensorFigure:
    """One of Figs. 7-9: its number, file stem (also its experiment's name), title and the
    caption's lines; ``curves``, ``plot`` and ``draw`` take the experiment's runs by label."""

    def __init__(self, figure: int, name: str, title: str, lines: tuple[Line, ...]) -> None:
        self.figure, self.name, self.title, self.lines = figure, name, title, lines

    def curves(self, runs: Mapping[str, Any]) -> list[Curve]:
        """The plotted curves (:func:`sensor_curves`)."""
        return sensor_curves(self.figure, self.lines, runs)

    def plot(self, runs: Mapping[str, Any]) -> Figure:
        """The figure, from the experiment's stored runs by label."""
        return plot_sensor_figure(self.figure, self.title, self.lines, runs)

    def draw(self, runs: Mapping[str, Any], out_dir: str | Path,
             formats: tuple[str, ...] = FORMATS) -> list[Path]:
        """Draw and save as ``<out_dir>/<name>.<format>``; returns the paths."""
        return draw_sensor_figure(self.name, self.figure, self.title, self.lines, runs, out_dir,
                                  formats)
