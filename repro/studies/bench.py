"""Benchmark of the closed loop: real-time factor and accuracy against a 4x finer step.

Times are medians of several runs (the machines here are shared and noisy); nothing is asserted.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from repro.loop.simulate import simulate
from repro.loop.trajectories import bench_motion
from repro.model.params import Params
from repro.model.plant import ExudynPlant


@dataclass(frozen=True)
class BenchResult:
    substeps: int
    runs: int
    simulated_time: float       # s per run
    wall_times: tuple[float, ...]  # s
    max_joint_error: float      # rad, against substeps * refine
    refine: int
    controller_time_median: float  # s per sample
    controller_time_max: float     # s per sample
    sample_time: float          # s, the loop's budget per sample

    @property
    def wall_median(self) -> float:
        return statistics.median(self.wall_times)

    @property
    def real_time_factor(self) -> float:
        return self.simulated_time / self.wall_median


def run_bench(params: Params, runs: int = 5, substeps: int | None = None, refine: int = 4,
              progress: Callable[[str], None] | None = None) -> BenchResult:
    """Computed torque at the sampling rate on the bench motion (``params.bench``): ``runs``
    timed runs, then one run at ``refine`` times more steps for the error."""
    substeps = substeps or params.simulation.substeps
    duration = params.bench.duration
    motion = bench_motion(params)
    plant = ExudynPlant(params)
    simulate(params, motion, 0.25, plant=plant, substeps=substeps)  # warm-up (imports, caches)
    walls = []
    result = None
    for i in range(runs):
        start = time.perf_counter()
        result = simulate(params, motion, duration, plant=plant, substeps=substeps)
        walls.append(time.perf_counter() - start)
        if progress:
            progress(f"run {i + 1}/{runs}: {walls[-1]:.3f} s")
    assert result is not None
    fine = simulate(params, motion, duration, plant=plant, substeps=substeps * refine)
    err = float(np.max(np.abs(result.theta - fine.theta)))
    return BenchResult(substeps=substeps, runs=runs, simulated_time=float(result.t[-1]),
                       wall_times=tuple(walls), max_joint_error=err, refine=refine,
                       controller_time_median=float(np.median(result.compute_time)),
                       controller_time_max=float(np.max(result.compute_time)),
                       sample_time=1.0 / params.simulation.sample_rate)
