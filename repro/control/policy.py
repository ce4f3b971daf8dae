"""A policy saved to a file: observation -> damper torque on joints 2 and 3 (N m).

The file is JSON (``format`` :data:`FORMAT`): the observation's names
(:mod:`repro.control.observation`), a linear map and its input scale, and how it was made::

    {"format": "repro-linear-policy-1", "observation": ["delta_hat", "delta_dot_hat"],
     "scale": [...] (1/unit of each component), "weights": [[...], [...]] (N m, 2 x size),
     "bias": [0.0, 0.0] (N m), "about": {...}}

    action = clip(weights @ (scale * observation) + bias, -limit, +limit)

with ``limit`` the motors' torque limits on joints 2 and 3 (``arm.torque_limit``), applied by
whoever runs it (the environment's action space, the damper). Floats cross JSON by ``repr``,
exactly, so a saved policy acts to the bit as the one that was saved.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from repro.control.observation import OBSERVATIONS, check_names

FORMAT = "repro-linear-policy-1"


@dataclass(frozen=True)
class LinearPolicy:
    """``weights @ (scale * obs) + bias``: weights (2, size) N m per scaled unit, scale (size,)
    1/unit, bias (2,) N m; ``observation`` the names of obs's entries."""

    observation: tuple[str, ...]
    weights: np.ndarray
    scale: np.ndarray
    bias: np.ndarray = field(default_factory=lambda: np.zeros(2))
    about: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = check_names(self.observation)
        size = sum(OBSERVATIONS[n] for n in names)
        for name, value, shape in (("weights", self.weights, (2, size)),
                                   ("scale", self.scale, (size,)), ("bias", self.bias, (2,))):
            a = np.array(value, dtype=float)
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise ValueError(f"policy {name}: expected finite numbers of shape {shape}, "
                                 f"got {a.shape}")
            object.__setattr__(self, name, a)
        object.__setattr__(self, "observation", names)

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The torques (2,) N m on joints 2 and 3 (before the limits)."""
        return self.weights @ (self.scale * np.asarray(observation, dtype=float)) + self.bias

    def to_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "observation": list(self.observation),
                "scale": self.scale.tolist(), "weights": self.weights.tolist(),
                "bias": self.bias.tolist(), "about": dict(self.about)}

    def save(self, path: str | Path) -> Path:
        """Write the policy as JSON (atomically); its path."""
        from repro.fileio import atomic_write_text

        return Path(atomic_write_text(Path(path), json.dumps(self.to_dict(), indent=1) + "\n"))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "policy") -> LinearPolicy:
        if not isinstance(d, Mapping) or d.get("format") != FORMAT:
            raise ValueError(f"{where}: not a {FORMAT} file")
        try:
            return cls(tuple(d["observation"]), np.array(d["weights"], dtype=float),
                       np.array(d["scale"], dtype=float),
                       np.array(d.get("bias", [0.0, 0.0]), dtype=float), dict(d.get("about", {})))
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"{where}: {e}") from None

    @classmethod
    def load(cls, path: str | Path) -> LinearPolicy:
        """The policy saved at ``path``; ValueError in one line if it is not one."""
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except OSError as e:
            raise ValueError(f"{path}: cannot read the policy ({e.strerror or e})") from None
        except ValueError:
            raise ValueError(f"{path}: not JSON") from None
        return cls.from_dict(d, str(path))


def zero_policy(observation: Sequence[str], scale: Sequence[float]) -> LinearPolicy:
    """The policy that outputs no torque: rigid-body control."""
    names = check_names(observation)
    size = sum(OBSERVATIONS[n] for n in names)
    return LinearPolicy(names, np.zeros((2, size)), np.asarray(scale, dtype=float))
