"""Fig. 8 of the paper (section V): response to trajectory T1 (fast), neural-network damper.

Caption: "(a) Sensor 2 (b) Sensor 3. The solid lines correspond to the neural network
controller and the dashed lines correspond to the inverse dynamics controller (K_dp = K_dv = 0)."
"""

from __future__ import annotations

from repro.figures.curves import Line
from repro.figures.sensor_figure import SensorFigure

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


_SPEC = SensorFigure(FIGURE, FIGURE_NAME, TITLE, LINES)
curves, plot, draw = _SPEC.curves, _SPEC.plot, _SPEC.draw
