"""Benchmark of the closed loop: real-time factor and accuracy against a 4x finer step.

Two loops on the bench motion (``params.bench``): computed torque alone (rigid-only, the rope
sensors read after the run) and with the NN damper (section III.A) and the rope sensors in the
loop at every sample. Times are medians of several runs, wall and CPU (the machines here are
shared and noisy: the CPU time is what the loop itself costs); nothing is asserted.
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

#: The loops ``run_bench`` times: name -> damper kind (None: computed torque alone).
CASES = {"rigid": None, "nn": "nn"}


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
    cpu_times: tuple[float, ...] = ()  # s, the process's CPU time of each timed run
    case: str = "rigid"         # a key of CASES

    @property
    def wall_median(self) -> float:
        return statistics.median(self.wall_times)

    @property
    def real_time_factor(self) -> float:
        return self.simulated_time / self.wall_median

    @property
    def cpu_real_time_factor(self) -> float:
        """Simulated time over the median CPU time of a run (what the wall factor would be on
        an idle core)."""
        return self.simulated_time / statistics.median(self.cpu_times)


def run_bench(params: Params, runs: int = 5, substeps: int | None = None, refine: int = 4,
              progress: Callable[[str], None] | None = None, case: str = "rigid",
              sign_matrix: np.ndarray | None = None) -> BenchResult:
    """The loop ``case`` (see :data:`CASES`) at the sampling rate on the bench motion:
    ``runs`` timed runs, then one run at ``refine`` times more steps for the error. The NN case
    needs the ``sign_matrix`` of eq. 14 (default: identified, :class:`SignMatrices`)."""
    from repro.control.registry import make_damper

    if case not in CASES:
        raise ValueError(f"bench case must be one of {', '.join(CASES)}, got {case!r}")
    substeps = substeps or params.simulation.substeps
    duration = params.bench.duration
    motion = bench_motion(params)
    plant = ExudynPlant(params)
    kind = CASES[case]
    if kind is not None and sign_matrix is None:
        from repro.identify.signs import SignMatrices

        sign_matrix = SignMatrices().matrix(params)

    def run(seconds: float, steps: int):  # noqa: ANN202 - ClosedLoopResult
        damper = None if kind is None else make_damper(params, kind, sign_matrix)
        return simulate(params, motion, seconds, plant=plant, substeps=steps, damper=damper)

    run(0.25, substeps)  # warm-up (imports, caches)
    walls, cpus = [], []
    result = None
    for i in range(runs):
        start, cpu = time.perf_counter(), time.process_time()
        result = run(duration, substeps)
        walls.append(time.perf_counter() - start)
        cpus.append(time.process_time() - cpu)
        if progress:
            progress(f"{case} run {i + 1}/{runs}: {walls[-1]:.3f} s (CPU {cpus[-1]:.3f} s)")
    assert result is not None
    fine = run(duration, substeps * refine)
    err = float(np.max(np.abs(result.theta - fine.theta)))
    return BenchResult(substeps=substeps, runs=runs, simulated_time=float(result.t[-1]),
                       wall_times=tuple(walls), max_joint_error=err, refine=refine,
                       controller_time_median=float(np.median(result.compute_time)),
                       controller_time_max=float(np.max(result.compute_time)),
                       sample_time=1.0 / params.simulation.sample_rate,
                       cpu_times=tuple(cpus), case=case)
