"""Fig. 9 of the paper (section V): response to trajectory T2 (X-Z contour), NN damper.

Caption: "(a) Sensor 2 (b) Sensor 3. The solid lines correspond to the neural network
controller and the dashed lines correspond to the inverse dynamics controller (K_dp = 4,
K_dv = 0.25)."
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from repro.figures.curves import Curve, Line
from repro.figures.sensor_figure import draw_sensor_figure, plot_sensor_figure, sensor_curves
from repro.figures.style import FORMATS

FIGURE = 9
#: File stem of the figure and the experiment (``experiments/fig9.toml``) whose runs it shows.
FIGURE_NAME = EXPERIMENT = "fig9"
TITLE = "Fig. 9: T2, neural-network damper vs inverse dynamics (Kdp = 4, Kdv = 0.25)"
#: The caption's lines (the solid one drawn first, so that the dashed one stays visible on
#: top of it where the two coincide): solid NN, dashed inverse dynamics with Kdp = 4, Kdv = 0.25.
LINES = (
    Line("nn", "neural network", {"linestyle": "-", "color": "k"}),
    Line("kdp4-kdv0.25", "inverse dynamics, Kdp = 4, Kdv = 0.25",
         {"linestyle": "--", "color": "C0"}),
)


def curves(runs: Mapping[str, Any]) -> list[Curve]:
    """The plotted curves (:func:`repro.figures.sensor_figure.sensor_curves`)."""
    return sensor_curves(FIGURE, LINES, runs)


def plot(runs: Mapping[str, Any]) -> Figure:
    """The figure, from the experiment's stored runs by label."""
    return plot_sensor_figure(FIGURE, TITLE, LINES, runs)


def draw(runs: Mapping[str, Any], out_dir: str | Path,
         formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Draw and save as ``<out_dir>/fig9.<format>``; returns the paths."""
    return draw_sensor_figure(FIGURE_NAME, FIGURE, TITLE, LINES, runs, out_dir, formats)
