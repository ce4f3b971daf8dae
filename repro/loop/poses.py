"""The named poses of the platform's mode studies (``repro resonance``, ``repro linearize``): the
rest pose, the far end of T1's out move and T2 half way round (its unshaped reference)."""

from __future__ import annotations

import numpy as np

from repro.loop.trajectories import make_trajectory, sample
from repro.model.params import Params

#: The poses by name, in the order the studies report them.
POSES = ("rest", "T1-far", "T2-half")


def pose_of(params: Params, name: str) -> np.ndarray:
    """(6,) rad: the pose called ``name`` (:data:`POSES`)."""
    rest = np.array(params.arm.rest_pose, dtype=float)
    if name == "rest":
        return rest
    if name == "T1-far":
        return rest + np.asarray(params.trajectories.t1_move, dtype=float)
    if name == "T2-half":
        plain = params.replace(**{"trajectories.shaper": "none"})
        t2 = make_trajectory(plain, "T2")
        return sample(t2, np.array([0.5 * t2.motion_time]))[0][0]
    raise ValueError(f"unknown pose {name!r} (known: {', '.join(POSES)})")
