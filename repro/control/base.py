"""The interface every controller of the 64 Hz loop shares."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from repro.model.signals import Reference, SampledMeasurement


class Controller(Protocol):
    """A discrete-time controller: ``reset`` before a run, ``step`` once per sample.

    A controller whose ``step`` never reads ``measurement.delta`` / ``delta_dot`` may say so
    with a class attribute ``reads_deflections = False`` (the loop then reads the rope sensors
    after the run); without it the loop assumes it does."""

    def reset(self) -> None: ...

    def step(self, measurement: SampledMeasurement, reference: Reference) -> np.ndarray:
        """Joint torques (6,) in N m to hold until the next sample."""
        ...


class Damper(Controller, Protocol):
    """A vibration damper (u_d of section III): a controller with loggable internal state."""

    def state(self) -> dict[str, float]:
        """Scalars to log after each step (e.g. the NN's weight norm)."""
        ...
