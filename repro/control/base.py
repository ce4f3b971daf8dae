"""The interface every controller of the 64 Hz loop shares."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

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


class Controller(Protocol):
    """A discrete-time controller: ``reset`` before a run, ``step`` once per sample."""

    def reset(self) -> None: ...

    def step(self, measurement: SampledMeasurement, reference: Reference) -> np.ndarray:
        """Joint torques (6,) in N m to hold until the next sample."""
        ...


class Damper(Controller, Protocol):
    """A vibration damper (u_d of section III): a controller with loggable internal state."""

    def state(self) -> dict[str, float]:
        """Scalars to log after each step (e.g. the NN's weight norm)."""
        ...
