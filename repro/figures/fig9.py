"""Fig. 9 of the paper (section V): response to trajectory T2 (X-Z contour), NN damper.

Caption: "(a) Sensor 2 (b) Sensor 3. The solid lines correspond to the neural network
controller and the dashed lines correspond to the inverse dynamics controller (K_dp = 4,
K_dv = 0.25)."
"""

from __future__ import annotations

from repro.figures.curves import Line
from repro.figures.sensor_figure import SensorFigure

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


_SPEC = SensorFigure(FIGURE, FIGURE_NAME, TITLE, LINES)
curves, plot, draw = _SPEC.curves, _SPEC.plot, _SPEC.draw
