"""Controllers of section III: computed torque (eq. 2) and, later, the vibration dampers."""

from repro.control.base import Controller
from repro.control.computed_torque import ComputedTorque
from repro.model.signals import Reference, SampledMeasurement

__all__ = ["ComputedTorque", "Controller", "Reference", "SampledMeasurement"]
