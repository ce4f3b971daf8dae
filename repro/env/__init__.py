"""The closed loop as a Gymnasium environment (issue 36): :class:`PlatformEnv`, registered as
:data:`ENV_ID` when this package is imported::

    import gymnasium, repro.env
    env = gymnasium.make("repro/CompliantPuma-v0", condition="T2, Kp 100")
"""

import gymnasium

from repro.control.observation import DEFAULT_OBSERVATION, OBSERVATIONS, Observer
from repro.control.policy import LinearPolicy, zero_policy
from repro.env.platform_env import (
    DEFAULT_CONDITION,
    UNSTABLE_REWARD,
    PlatformEnv,
    condition_params,
    contest_metrics,
)

#: The environment's registered id (stable: a change to its dynamics or reward gets -v1).
ENV_ID = "repro/CompliantPuma-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="repro.env.platform_env:PlatformEnv")

__all__ = ["DEFAULT_CONDITION", "DEFAULT_OBSERVATION", "ENV_ID", "OBSERVATIONS",
           "UNSTABLE_REWARD", "LinearPolicy", "Observer", "PlatformEnv", "condition_params",
           "contest_metrics", "zero_policy"]
