"""Fig. 7 of the paper (section V): response to trajectory T1 (fast), PD damper of eq. 13.

Caption: "(a) Sensor 2 (b) Sensor 3. The dashed lines correspond to K_dp = K_dv = 0 and
the solid lines correspond to K_dp = 8, K_dv = 0."
"""

from __future__ import annotations

from repro.figures.curves import Line
from repro.figures.sensor_figure import SensorFigure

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


_SPEC = SensorFigure(FIGURE, FIGURE_NAME, TITLE, LINES)
curves, plot, draw = _SPEC.curves, _SPEC.plot, _SPEC.draw
