"""The static same-information bound: u_d = -F y on joints 2 and 3, y = [delta; delta_dot] (SI)
the deflection estimate after the same deflection reference as the PD and NN dampers, F a full
2 x 6 gain (the PD of eq. 13 is F = S diag(K_dp, K_dp, K_dp, K_dv, K_dv, K_dv)). Designed above
the loop (:mod:`repro.identify.sof_design`: the optimal static output feedback on the LQG's
model and cost) and read from the run's ``config["design"]["sof_gain"]``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from repro.control.deflection import DeflectionReference
from repro.control.lqr_damper import INPUT_JOINTS
from repro.model.signals import Reference, SampledMeasurement


class SOFDamper:
    """u_d (6,) N m: -F y on joints 2 and 3, zero elsewhere (see the module docstring)."""

    uses_sign_matrix = False

    def __init__(self, gain: Any, reference: DeflectionReference) -> None:
        self.gain = np.array(gain, dtype=float)
        if self.gain.shape != (len(INPUT_JOINTS), 6):
            raise ValueError(f"SOF gain must be {len(INPUT_JOINTS)}x6, got {self.gain.shape}")
        self.reference = reference
        # u_d = -F y scattered onto joints 2, 3 in one product
        self._full = np.zeros((6, 6))
        self._full[list(INPUT_JOINTS)] = -self.gain
        self.reset()

    @classmethod
    def from_design(cls, design: Mapping[str, Any], reference: DeflectionReference) -> SOFDamper:
        """From a run's ``config["design"]["sof_gain"]``; ValueError if the design assumed
        another deflection reference than ``reference``'s mode."""
        mode = design.get("deflection_reference")
        if mode != reference.mode:
            raise ValueError(f"SOF designed for deflection reference {mode!r}, the run uses "
                             f"{reference.mode!r}")
        return cls(design["gain"], reference)

    def reset(self) -> None:
        self.reference.reset()

    def step(self, measurement: SampledMeasurement, reference: Reference) -> np.ndarray:
        return self._full.dot(self.reference.vector(measurement.delta, measurement.delta_dot))

    def state(self) -> dict[str, float]:
        return {}
