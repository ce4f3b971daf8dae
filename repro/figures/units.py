"""The units study (issue 13 section 3, :mod:`repro.studies.units`): a 3 x 3 grid of the scales
of delta (lengths m, cm, mm by angles rad, mrad, deg) coloured by how many of the paper's three
PD statements hold, and, at a scale where all three hold, Figs. 7 and 9 redrawn at that reading
by their own modules (``fig7_units``, ``fig9_units``; the main figures are not changed).

Plotting never simulates: the grid reads the study's table, the panels its stored runs.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.colors import BoundaryNorm, ListedColormap

from repro.figures.results import plot_figure
from repro.figures.style import FORMATS, new_figure, save_figure, style
from repro.model.params import ANGLE_UNITS, LENGTH_UNITS

#: File stem of the grid figure.
FIGURE_NAME = "units_study"
#: The caption's circularity statement, on the figure and in the report.
CIRCULARITY = ("Choosing the units so that the paper's statements hold is a reading of the "
               "paper, not a measurement: the paper gives its gains without units.")
_SHORT = {"pass": "yes", "fail": "no", "n/a": "n/a", "not run": "not run"}


def _cell_text(row: Mapping[str, Any]) -> str:
    def value(name: str, digits: str) -> str:
        v = row[f"{name}_value"]
        return "" if v is None or (isinstance(v, float) and math.isnan(v)) else f" {v:{digits}}"

    return (f"(1) {_SHORT.get(row['negligible_verdict'], '?')}{value('negligible', '.2f')}\n"
            f"(2) {_SHORT.get(row['best_verdict'], '?')}{value('best', '.2f')}\n"
            f"(3) {_SHORT.get(row['larger_verdict'], '?')}{value('larger', '.0f')} unstable")


def plot_units(table: pd.DataFrame) -> Any:
    """The 3 x 3 grid (call inside :func:`repro.figures.style.style`): rows lengths, columns
    angles; colour = statements holding (0-3); in each cell each statement's verdict and value
    ((1) least kdp8/kd0 ratio, (2) least / (4, 0.25) vibration, (3) unstable larger points)."""
    lengths, angles = list(LENGTH_UNITS), list(ANGLE_UNITS)
    counts = np.full((len(lengths), len(angles)), np.nan)
    texts = np.full(counts.shape, "", dtype=object)
    for row in table.to_dict("records"):
        length, _, angle = str(row["scale"]).partition("-")
        if length in lengths and angle in angles:
            i, j = lengths.index(length), angles.index(angle)
            counts[i, j] = float(row["holding"])
            texts[i, j] = _cell_text(row)
    fig = new_figure(figsize=(6.4, 5.8))
    ax = fig.subplots()
    cmap = ListedColormap(["#d7301f", "#fc8d59", "#fdcc8a", "#1a9850"]).with_extremes(bad="0.85")
    im = ax.imshow(np.ma.masked_invalid(counts), cmap=cmap,
                   norm=BoundaryNorm([-0.5, 0.5, 1.5, 2.5, 3.5], 4), origin="upper")
    for i in range(len(lengths)):
        for j in range(len(angles)):
            ax.text(j, i, texts[i, j] or "not in the study", ha="center", va="center",
                    fontsize=7, family="monospace")
    ax.set_xticks(range(len(angles)), [f"angles in {a}" for a in angles])
    ax.set_yticks(range(len(lengths)), [f"lengths in {x}" for x in lengths])
    ax.grid(False)
    cbar = fig.colorbar(im, ax=ax, ticks=[0, 1, 2, 3], shrink=0.8)
    cbar.set_label("statements holding (of 3)")
    ax.set_title("Units of delta the PD gains act on: the paper's three statements")
    notes = ["(1) Kdp = 8, Kdv = 0 negligible on T1-fast: least of m2, m3 of the kdp8 / kd0 "
             "residual RMS, holds if >= 0.8 (claim fig7-negligible)",
             "(2) Kdp = 4, Kdv = 0.25 the best on T2's grid: least stable residual / its own, "
             "holds if >= experiments/units.toml's best_tolerance",
             "(3) larger gains unstable on T1-fast: how many of units.larger are unstable, "
             "holds if >= 1", CIRCULARITY]
    fig.supxlabel("\n".join(textwrap.fill(n, 110) for n in notes), fontsize=6, x=0.02,
                  ha="left")
    return fig


def draw_units(table: pd.DataFrame, out_dir: str | Path,
               formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Draw the grid and save ``<out_dir>/units_study.<format>``; returns the paths."""
    with style():
        return save_figure(plot_units(table), out_dir, FIGURE_NAME, formats)


def draw_alternative(figure: int, runs: Mapping[str, Any], units: str, out_dir: str | Path,
                     formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Fig. ``figure`` (7 or 9) drawn by its own module from runs with the PD gains in
    ``units``, saved as ``<out_dir>/fig<n>_units.<format>`` with the reading in its caption."""
    with style():
        fig = plot_figure(figure, runs)
        fig.supxlabel(textwrap.fill(f"Alternative reading: the PD gains act on delta in "
                                    f"{units}. " + CIRCULARITY, 110), fontsize=6)
        return save_figure(fig, out_dir, f"fig{figure}_units", formats)


def draw_units_study(study: Any, out_dir: str | Path,
                     formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """The figures of a :class:`repro.studies.units.UnitsStudy`: the grid, and Figs. 7 and 9
    at the first scale where all three statements hold (none if no scale does)."""
    from repro.studies.units import study_table

    paths = draw_units(study_table(study), out_dir, formats)
    passing = study.passing()
    if passing:
        units = passing[0]
        for figure, name in ((7, "fig7"), (9, "fig9")):
            runs = study.runs[units].get(name)
            if runs:
                paths += draw_alternative(figure, runs, units, out_dir, formats)
    return paths
