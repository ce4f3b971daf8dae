"""What the environment's policy sees, by name: the one definition the environment
(:mod:`repro.env.platform_env`) and a policy run as a damper
(:class:`repro.control.policy_damper.PolicyDamper`) both build their observation from, so a
policy reads the same numbers in both.

Every entry is computed from what a damper's ``step`` is given (the deflection estimate of the
rope sensors, eq. 9/12, the joint encoders and the reference), in SI units:

- ``delta_hat`` (3): gamma (m), alpha, beta (rad), the rope sensors' estimate, what the paper's
  dampers see (the default, with ``delta_dot_hat``);
- ``delta_dot_hat`` (3): its rate (m/s, rad/s);
- ``delta_hp``, ``delta_dot_hp`` (3 each): the same through the dampers' first-order high-pass
  at ``damper.highpass_cutoff`` (the contest's one deflection signal: the quasi-static sag of
  the pose removed), m, rad and m/s, rad/s;
- ``joint_error`` (2): E = theta_des - theta on joints 2 and 3 (rad), the damped joints;
- ``joint_rate_error`` (2): its rate (rad/s).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from repro.control.deflection import DeflectionReference
from repro.model.params import Params

#: The observation entries and their sizes, in the order they may be named.
OBSERVATIONS = {"delta_hat": 3, "delta_dot_hat": 3, "delta_hp": 3, "delta_dot_hp": 3,
                "joint_error": 2, "joint_rate_error": 2}
#: What the paper's dampers see: the deflection estimate and its rate (section III).
DEFAULT_OBSERVATION = ("delta_hat", "delta_dot_hat")
#: Each entry's unit, per component.
UNITS = {"delta_hat": ("m", "rad", "rad"), "delta_dot_hat": ("m/s", "rad/s", "rad/s"),
         "delta_hp": ("m", "rad", "rad"), "delta_dot_hp": ("m/s", "rad/s", "rad/s"),
         "joint_error": ("rad", "rad"), "joint_rate_error": ("rad/s", "rad/s")}


def check_names(names: Sequence[str]) -> tuple[str, ...]:
    """``names`` as a tuple, or ValueError in one line naming the known ones."""
    names = tuple(names)
    bad = [n for n in names if n not in OBSERVATIONS]
    if bad or not names or len(set(names)) != len(names):
        raise ValueError(f"observation {list(names)}: expected distinct names among "
                         f"{', '.join(OBSERVATIONS)}" + (f" (unknown {bad[0]!r})" if bad else ""))
    return names


def labels(names: Sequence[str]) -> list[str]:
    """One label per component, ``name[i] (unit)``."""
    return [f"{n}[{i}] ({u})" for n in names for i, u in enumerate(UNITS[n])]


class Observer:
    """The observation vector of ``names`` (float64, SI) at each sample; ``reset`` before an
    episode (it restarts the high-pass filter, whose first call sets its zero)."""

    def __init__(self, names: Sequence[str], params: Params, sample_time: float) -> None:
        self.names = check_names(names)
        self.size = sum(OBSERVATIONS[n] for n in self.names)
        self._highpass = (DeflectionReference("high-pass", params.damper.highpass_cutoff,
                                              sample_time, "SI")
                          if {"delta_hp", "delta_dot_hp"} & set(self.names) else None)

    def reset(self) -> None:
        if self._highpass is not None:
            self._highpass.reset()

    def __call__(self, delta_hat: np.ndarray, delta_dot_hat: np.ndarray, theta: np.ndarray,
                 theta_dot: np.ndarray, theta_des: np.ndarray,
                 theta_dot_des: np.ndarray) -> np.ndarray:
        """The observation (size,) from the deflection estimate (3,), its rate (3,), the
        encoders (6,) and the reference (6,) of one sample; call it once per sample."""
        if self.names == DEFAULT_OBSERVATION:  # the paper's dampers' view: no more to build
            return np.concatenate((delta_hat, delta_dot_hat)).astype(float, copy=False)
        parts = {"delta_hat": delta_hat, "delta_dot_hat": delta_dot_hat}
        if self._highpass is not None:
            parts["delta_hp"], parts["delta_dot_hp"] = self._highpass(
                np.ascontiguousarray(delta_hat, dtype=float),
                np.ascontiguousarray(delta_dot_hat, dtype=float))
        if "joint_error" in self.names:
            parts["joint_error"] = np.asarray(theta_des)[1:3] - np.asarray(theta)[1:3]
        if "joint_rate_error" in self.names:
            parts["joint_rate_error"] = (np.asarray(theta_dot_des)[1:3]
                                         - np.asarray(theta_dot)[1:3])
        return np.concatenate([np.asarray(parts[n], dtype=float) for n in self.names])
