"""The PD damper of eq. 13: u_d = S_g (-K_dp delta - K_dv delta_dot)."""

from __future__ import annotations

import numpy as np

from repro.control.deflection import DeflectionReference
from repro.model.signals import Reference, SampledMeasurement


class PDDamper:
    """u_d (6,) = S (6x6) @ [-K_dp delta; -K_dv delta_dot] (eq. 13), delta in the configured
    units; S's columns are gamma, alpha, beta, gamma_dot, alpha_dot, beta_dot (eq. 14/15)."""

    def __init__(self, kdp: float, kdv: float, sign_matrix: np.ndarray,
                 reference: DeflectionReference) -> None:
        self.kdp, self.kdv = float(kdp), float(kdv)
        self.sign_matrix = np.array(sign_matrix, dtype=float)
        if self.sign_matrix.shape != (6, 6):
            raise ValueError(f"sign matrix must be 6x6, got {self.sign_matrix.shape}")
        self.reference = reference
        # -K_dp on delta, -K_dv on delta_dot: the products of eq. 13's vector, elementwise
        self._gains = np.array([-self.kdp] * 3 + [-self.kdv] * 3)

    def reset(self) -> None:
        self.reference.reset()

    def step(self, measurement: SampledMeasurement, reference: Reference) -> np.ndarray:
        y = self.reference.vector(measurement.delta, measurement.delta_dot)
        return self.sign_matrix.dot(self._gains * y)  # matmul's numbers, less overhead

    def state(self) -> dict[str, float]:
        return {}
