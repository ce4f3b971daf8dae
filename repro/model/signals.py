"""What crosses the 64 Hz sample boundary of the closed loop: the desired joint state a
trajectory gives (:class:`Reference`) and what a controller measures (:class:`SampledMeasurement`).

Below both the trajectories and the controllers, so that neither depends on the other.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class SampledMeasurement:
    """What the controller sees at one sample instant."""

    t: float                  # s
    theta: np.ndarray         # (6,) rad, joint encoders
    theta_dot: np.ndarray     # (6,) rad/s
    # the deflection estimate the dampers use (from the rope sensors, eq. 9/12, unless a
    # config bypasses them); gamma m, alpha and beta rad
    delta: np.ndarray = field(default_factory=lambda: np.zeros(3))
    delta_dot: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class Reference:
    """Desired joint motion at one sample instant."""

    theta: np.ndarray         # (6,) rad
    theta_dot: np.ndarray     # (6,) rad/s
    theta_ddot: np.ndarray    # (6,) rad/s^2
