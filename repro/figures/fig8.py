"""Fig. 8 of the paper (section V): response to trajectory T1 (fast), neural-network damper.

Caption: "(a) Sensor 2 (b) Sensor 3. The solid lines correspond to the neural network
controller and the dashed lines correspond to the inverse dynamics controller (K_dp = K_dv = 0)."
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from repro.figures.curves import Curve, Line
from repro.figures.sensor_figure import draw_sensor_figure, plot_sensor_figure, sensor_curves
from repro.figures.style import FORMATS

FIGURE = 8
#: File stem of the figure and the experiment (``experiments/fig8.toml``) whose runs it shows.
FIGURE_NAME = EXPERIMENT = "fig8"
TITLE = "Fig. 8: T1 (fast), neural-network damper vs inverse dynamics"
#: The caption's lines (the solid one drawn first, so that the dashed one stays visible on
#: top of it where the two coincide): solid NN, dashed inverse dynamics with Kdp = Kdv = 0.
LINES = (
    Line("nn", "neural network", {"linestyle": "-", "color": "k"}),
    Line("kd0", "inverse dynamics, Kdp = Kdv = 0", {"linestyle": "--", "color": "C0"}),
)


def curves(runs: Mapping[str, Any]) -> list[Curve]:
    """The plotted curves (:func:`repro.figures.sensor_figure.sensor_curves`)."""
    return sensor_curves(FIGURE, LINES, runs)


def plot(runs: Mapping[str, Any]) -> Figure:
    """The figure, from the experiment's stored runs by label."""
    return plot_sensor_figure(FIGURE, TITLE, LINES, runs)


def draw(runs: Mapping[str, Any], out_dir: str | Path,
         formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Draw and save as ``<out_dir>/fig8.<format>``; returns the paths."""
    return draw_sensor_figure(FIGURE_NAME, FIGURE, TITLE, LINES, runs, out_dir, formats)
