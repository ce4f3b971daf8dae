"""The interface every controller of the 64 Hz loop shares."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class SampledMeasurement:
    """What the controller sees at one sample instant."""

    t: float                  # s
    theta: np.ndarray         # (6,) rad, joint encoders
    theta_dot: np.ndarray     # (6,) rad/s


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
