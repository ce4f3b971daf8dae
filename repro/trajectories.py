"""Desired joint motions theta_d(t) for the closed loop (paper Fig. 6; T1 and T2 come later).

A trajectory is a callable ``t -> Reference`` (rad, rad/s, rad/s^2) with continuous
acceleration, so that eq. 2's feed-forward term never jumps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from repro.control.base import Reference
from repro.params import Params


class JointTrajectory(Protocol):
    def __call__(self, t: float) -> Reference: ...


def minimum_jerk(s: float) -> tuple[float, float, float]:
    """Quintic 10 s^3 - 15 s^4 + 6 s^5 on s in [0, 1]: value, d/ds, d2/ds2 (zero velocity and
    acceleration at both ends)."""
    s = min(max(s, 0.0), 1.0)
    s2, s3 = s * s, s * s * s
    return (10 * s3 - 15 * s3 * s + 6 * s3 * s2,
            30 * s2 - 60 * s3 + 30 * s2 * s2,
            60 * s - 180 * s2 + 120 * s3)


@dataclass(frozen=True)
class Hold:
    """Stay at ``theta`` (rad)."""

    theta: np.ndarray

    def __call__(self, t: float) -> Reference:
        z = np.zeros(6)
        return Reference(np.array(self.theta, dtype=float), z, z)


@dataclass(frozen=True)
class MinimumJerkMoves:
    """Alternate minimum-jerk moves between ``start`` and ``start + move`` (rad), each of
    ``move_time`` s, ``moves`` times, then hold."""

    start: np.ndarray
    move: np.ndarray
    move_time: float
    moves: int

    def __call__(self, t: float) -> Reference:
        k = int(t // self.move_time)
        if k >= self.moves:
            # an odd number of moves ends out at start + move, an even one back at start
            end = self.start + self.move if self.moves % 2 else self.start
            z = np.zeros(6)
            return Reference(np.array(end, dtype=float), z, z)
        s = (t - k * self.move_time) / self.move_time
        value, ds, dds = minimum_jerk(s)
        sign = 1.0 if k % 2 == 0 else -1.0
        origin = self.start if k % 2 == 0 else self.start + self.move
        theta = origin + sign * value * self.move
        return Reference(theta, sign * ds / self.move_time * self.move,
                         sign * dds / self.move_time**2 * self.move)

    @property
    def motion_time(self) -> float:
        """Time (s) at which the last move ends."""
        return self.moves * self.move_time


def bench_motion(params: Params) -> MinimumJerkMoves:
    """The benchmark's fast joint-2/3 motion (``params.bench``) from the rest pose."""
    b = params.bench
    return MinimumJerkMoves(start=np.array(params.arm.rest_pose), move=np.array(b.move),
                            move_time=b.move_time, moves=b.moves)
