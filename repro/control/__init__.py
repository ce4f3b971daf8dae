"""Controllers of section III: computed torque (eq. 2) and, later, the vibration dampers."""

from repro.control.base import Controller, Reference, SampledMeasurement
from repro.control.computed_torque import ComputedTorque

__all__ = ["ComputedTorque", "Controller", "Reference", "SampledMeasurement"]
