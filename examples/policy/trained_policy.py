"""The policy examples/policy/train_linear.py trained, as a damper for the contest:
``repro contest --damper examples/policy/trained_policy.py:TrainedPolicy``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from repro.control.policy_damper import PolicyDamper

#: The trained policy, saved beside this file by train_linear.py.
POLICY = Path(__file__).resolve().parent / "linear_policy.json"


class TrainedPolicy(PolicyDamper):
    """linear policy trained by CMA-ES in the Gymnasium environment (examples/policy)"""

    def __init__(self, params: Any, sample_time: float, sign_matrix: Any = None,
                 reference: Any = None) -> None:
        super().__init__(params, sample_time, sign_matrix, reference, policy=POLICY)
