"""Test dampers for the real-time loop (tests/test_realtime.py): foreign code named by file,
``damper = "tests/rt_dampers.py:SlowDamper"``."""

from __future__ import annotations

import time

import numpy as np

#: Samples at which SlowDamper overruns, and by how much (in sample periods of wall time: one
#: period is beyond the deadline, 0.75 Ts after the release, on any machine).
SLOW_SAMPLES = (5, 12, 13)
OVERRUN = 1.0


class SlowDamper:
    """Test damper: a small torque on joints 2 and 3 that changes every sample, and a sleep of
    OVERRUN sample periods at the samples SLOW_SAMPLES (an injected deadline miss)."""

    uses_sign_matrix = False
    slow_samples = SLOW_SAMPLES

    def __init__(self, params, sample_time, sign_matrix, reference) -> None:
        self.ts = sample_time
        self.calls = 0

    def reset(self) -> None:
        self.calls = 0

    def step(self, measurement, reference) -> np.ndarray:
        self.calls += 1
        k = round(measurement.t / self.ts)
        if k in self.slow_samples:
            time.sleep(OVERRUN * self.ts)
        u = np.zeros(6)
        u[1], u[2] = 0.5 * np.sin(7.0 * measurement.t), -0.5 * np.cos(5.0 * measurement.t)
        return u

    def state(self) -> dict[str, float]:
        return {}


class NaNDamper(SlowDamper):
    """Test damper: a non-finite torque at sample NAN_SAMPLE (the controller's error)."""

    NAN_SAMPLE = 6
    slow_samples = ()

    def step(self, measurement, reference) -> np.ndarray:
        u = super().step(measurement, reference)
        if round(measurement.t / self.ts) == self.NAN_SAMPLE:
            u[1] = np.nan
        return u
