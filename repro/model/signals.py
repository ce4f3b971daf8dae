"""What crosses the 64 Hz sample boundary of the closed loop: the desired joint state a
trajectory gives (:class:`Reference`) and what a controller measures (:class:`SampledMeasurement`).

Below both the trajectories and the controllers, so that neither depends on the other.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class SampledMeasurement:
    """What the controller sees at one sample instant."""

    t: float                  # s
    theta: np.ndarray         # (6,) rad, joint encoders
    theta_dot: np.ndarray     # (6,) rad/s
    # the deflection estimate the dampers use (from the rope sensors, eq. 9/12, unless a
    # config bypasses them); gamma m, alpha and beta rad
    delta: np.ndarray = field(default_factory=lambda: np.zeros(3))
    delta_dot: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def of(cls, t: float, theta: np.ndarray, theta_dot: np.ndarray, delta: np.ndarray,
           delta_dot: np.ndarray) -> SampledMeasurement:
        """The measurement ``cls(t, theta, theta_dot, delta, delta_dot)`` (equal to it, as
        frozen), made at half the cost: the frozen dataclass's ``__init__`` sets each field
        through ``object.__setattr__``, and the loop makes one a sample."""
        m = object.__new__(cls)
        m.__dict__.update(t=t, theta=theta, theta_dot=theta_dot, delta=delta,
                          delta_dot=delta_dot)
        return m


@dataclass(frozen=True)
class Reference:
    """Desired joint motion at one sample instant."""

    theta: np.ndarray         # (6,) rad
    theta_dot: np.ndarray     # (6,) rad/s
    theta_ddot: np.ndarray    # (6,) rad/s^2

    @classmethod
    def of(cls, theta: np.ndarray, theta_dot: np.ndarray, theta_ddot: np.ndarray) -> Reference:
        """``cls(theta, theta_dot, theta_ddot)`` at half the cost (a run makes one a sample;
        see :meth:`SampledMeasurement.of`)."""
        r = object.__new__(cls)
        r.__dict__.update(theta=theta, theta_dot=theta_dot, theta_ddot=theta_ddot)
        return r


#: The timing signals of a real-time run (:mod:`repro.loop.realtime`), one per sample, as
#: (name, unit, description): the run store lists them with the other signals.
TIMING_SIGNALS: tuple[tuple[str, str, str], ...] = (
    ("rt_release_jitter", "s", "real time: release of the sample's measurement minus its ideal "
     "instant t0 + k Ts (monotonic clock)"),
    ("rt_compute_time", "s", "real time: the controller's compute time for the sample "
     "(estimate, computed torque, damper), on the controller's clock"),
    ("rt_latency", "s", "real time: release of the measurement to arrival of its torques at "
     "the plant (NaN: never arrived)"),
    ("rt_miss", "-", "real time: 1 if the sample's torque missed its deadline (the previous "
     "torque was held), else 0"),
    ("rt_safe", "-", "real time: 1 if the safe torque was applied (controller lost), else 0"),
    ("rt_lost_messages", "-", "real time: messages detected lost (sample-counter gaps) at this "
     "sample"),
    ("rt_duplicate_messages", "-", "real time: duplicated messages detected (and discarded) at "
     "this sample"),
)
