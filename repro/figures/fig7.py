"""Fig. 7 of the paper (section V): response to trajectory T1 (fast), PD damper of eq. 13.

Caption: "(a) Sensor 2 (b) Sensor 3. The dashed lines correspond to K_dp = K_dv = 0 and
the solid lines correspond to K_dp = 8, K_dv = 0."
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from repro.figures.curves import Curve, Line
from repro.figures.sensor_figure import draw_sensor_figure, plot_sensor_figure, sensor_curves
from repro.figures.style import FORMATS

FIGURE = 7
#: File stem of the figure and the experiment (``experiments/fig7.toml``) whose runs it shows.
FIGURE_NAME = EXPERIMENT = "fig7"
TITLE = "Fig. 7: T1 (fast), PD damper of eq. 13"
#: The caption's lines (the solid one drawn first, so that the dashed one stays visible on
#: top of it where the two coincide): dashed Kdp = Kdv = 0, solid Kdp = 8, Kdv = 0.
LINES = (
    Line("kdp8", "Kdp = 8, Kdv = 0", {"linestyle": "-", "color": "k"}),
    Line("kd0", "Kdp = Kdv = 0", {"linestyle": "--", "color": "C0"}),
)


def curves(runs: Mapping[str, Any]) -> list[Curve]:
    """The plotted curves (:func:`repro.figures.sensor_figure.sensor_curves`)."""
    return sensor_curves(FIGURE, LINES, runs)


def plot(runs: Mapping[str, Any]) -> Figure:
    """The figure, from the experiment's stored runs by label."""
    return plot_sensor_figure(FIGURE, TITLE, LINES, runs)


def draw(runs: Mapping[str, Any], out_dir: str | Path,
         formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Draw and save as ``<out_dir>/fig7.<format>``; returns the paths."""
    return draw_sensor_figure(FIGURE_NAME, FIGURE, TITLE, LINES, runs, out_dir, formats)
