"""Modal velocity feedback: an example of a researcher's own damper for ``repro``.

It adds damping to each of the platform's three vibration modes (heave gamma, tilts alpha and
beta, coupled through the arm's mass) and leaves the rest to computed torque::

    Q = -C delta_dot,    C = M Phi diag(2 ZETA_ADD omega_i) Phi' M      (3 x 3)
    u_d = S_v Q                                                       (6,) N m

delta_dot (m/s, rad/s) is the rate of the deflections estimated from the rope sensors (eq. 9/12,
through the run's deflection reference: the high-pass by default, so the static sag is not
fought); M (3 x 3) and the mass-normalised mode shapes Phi, omega_i (rad/s) come from
``repro.model.plant.natural_frequencies`` with the arm locked at its rest pose, so
Phi' C Phi = diag(2 ZETA_ADD omega_i): every mode gets ZETA_ADD more damping ratio if the
torques reached the platform as Q. S_v (6 x 3), the rate columns of the run's sign matrix
(eq. 14), sends each component of Q to joints 2 and 3 with the sign that opposes it, the
approximation the paper's PD damper (eq. 13) makes with K_dv: by sign, not through the true
transmission. Each joint's torque is then limited to +-U_MAX.

Used from an experiment file as ``damper = "modal_damper.py:ModalDamper"`` (the path relative
to that file); see this folder's README.md.
"""

from __future__ import annotations

import numpy as np

from repro.control.deflection import DeflectionReference
from repro.model.params import Params
from repro.model.plant import build_tree, natural_frequencies, static_deflection
from repro.model.signals import Reference, SampledMeasurement

#: Damping ratio added to each platform mode (-). Assumed: 0.05 is 2.5 times the platform's own
#: 2 % (platform.damping_ratio in experiments/base.toml), enough to shorten the decay visibly
#: (time constant 1 / (zeta omega) from 3.2 s to 0.9 s at the 2.5 Hz lowest mode) while the
#: torques stay a few N m, far below joint 2's 97 N m limit (arm.torque_limit).
ZETA_ADD = 0.05

#: Torque limit of the damper on each joint (N m). Assumed: 10 N m, about 10 % of the smaller
#: of joint 2's and 3's limits (97 and 52 N m): a noise spike in the estimated rates cannot
#: take over the computed-torque controller's authority.
U_MAX = 10.0


class ModalDamper:
    """modal velocity feedback: ZETA_ADD more damping on each platform mode, via the signs"""

    #: It needs the sign matrix of eq. 14 (the run's config then carries it).
    uses_sign_matrix = True

    def __init__(self, params: Params, sample_time: float, sign_matrix: np.ndarray,
                 reference: DeflectionReference) -> None:
        tree = build_tree(params, locked_arm=True)
        freqs, phi = natural_frequencies(tree)
        omega = 2.0 * np.pi * freqs                                 # rad/s
        # M where natural_frequencies linearises (the static sag), so Phi' M Phi = I
        mass = tree.mass_matrix(static_deflection(tree, np.zeros(0)))  # kg, kg m, kg m^2
        self.c = mass @ phi @ np.diag(2.0 * ZETA_ADD * omega) @ phi.T @ mass  # SI rates -> Q
        self.s_v = np.asarray(sign_matrix, dtype=float)[:, 3:]      # (6, 3), -
        self.reference = reference
        self._last = np.zeros(6)

    def reset(self) -> None:
        self.reference.reset()
        self._last = np.zeros(6)

    def step(self, measurement: SampledMeasurement, reference: Reference) -> np.ndarray:
        _, delta_dot = self.reference(measurement.delta, measurement.delta_dot)
        rate_si = delta_dot / self.reference.scale                  # delta units -> m/s, rad/s
        self._last = np.clip(self.s_v @ (-self.c @ rate_si), -U_MAX, U_MAX)
        return self._last

    def state(self) -> dict[str, float]:
        return {}
