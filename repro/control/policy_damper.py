"""A policy as a damper (issue 36 item 3): a saved observation -> action map on joints 2 and 3.

``PolicyDamper(policy="file.json")`` loads a :class:`repro.control.policy.LinearPolicy` and, at
every sample, builds the observation it names from its measurement and reference
(:class:`repro.control.observation.Observer`, the environment's own definition), and returns
u_d = [0, a_2, a_3, 0, 0, 0] N m with a = the policy's output clipped at the motors' torque
limits on joints 2 and 3 (the environment's action space). So a policy trained in
:class:`repro.env.PlatformEnv` acts in :func:`repro.loop.simulate.simulate` exactly as in the
environment: the same observation, the same torques, the same run to the bit
(tests/test_env.py).

It is a user's damper class for the contest and the experiments, run contained like any other
(:mod:`repro.control.contain`): ``damper = "repro.control.policy_damper:PolicyDamper"`` with
``damper_args = {policy = "/path/to/policy.json"}`` in an experiment's ``[[runs]]`` (a relative
path is relative to the working directory), or a subclass that names its file
(``examples/policy/trained_policy.py``) for ``repro contest --damper``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from repro.control.observation import Observer
from repro.control.policy import LinearPolicy
from repro.model.params import Params
from repro.model.signals import Reference, SampledMeasurement

#: The damped joints' indices among the six (joints 2 and 3).
DAMPED = (1, 2)


class PolicyDamper:
    """a saved policy (observation -> torque on joints 2 and 3) as a damper"""

    #: The policy reads the deflection estimate directly: no sign matrix.
    uses_sign_matrix = False

    def __init__(self, params: Params, sample_time: float, sign_matrix: Any = None,
                 reference: Any = None, policy: str | Path | LinearPolicy | None = None
                 ) -> None:
        if policy is None:
            raise ValueError("PolicyDamper needs policy= (a saved policy's file)")
        self.policy = policy if isinstance(policy, LinearPolicy) else LinearPolicy.load(policy)
        self.observer = Observer(self.policy.observation, params, sample_time)
        limit = np.asarray(params.arm.torque_limit, dtype=float)[list(DAMPED)]
        self._low, self._high = -limit, limit
        self._last = np.zeros(2)

    def reset(self) -> None:
        self.observer.reset()
        self._last = np.zeros(2)

    def step(self, measurement: SampledMeasurement, reference: Reference) -> np.ndarray:
        """u_d (6,) N m: the policy's torques on joints 2 and 3, clipped at their limits."""
        m = measurement
        obs = self.observer(m.delta, m.delta_dot, m.theta, m.theta_dot, reference.theta,
                            reference.theta_dot)
        a = np.minimum(np.maximum(self.policy(obs), self._low), self._high)
        self._last = a
        u = np.zeros(6)
        u[list(DAMPED)] = a
        return u

    def state(self) -> dict[str, float]:
        return {"policy_u2": float(self._last[0]), "policy_u3": float(self._last[1])}
