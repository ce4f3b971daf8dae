"""Benchmark of the closed loop: real-time factor and accuracy against a 4x finer step.

Two loops on the bench motion (``params.bench``): computed torque alone (rigid-only, the rope
sensors read after the run) and with the NN damper (section III.A) and the rope sensors in the
loop at every sample. Times are medians of several runs, wall and CPU (the machines here are
shared and noisy: the CPU time is what the loop itself costs); nothing is asserted.

Each loop is also measured against its machine's ceiling: the plant alone, replaying the
torques the loop applied (the same Exudyn integration, sample by sample, with nothing of the
controller, dampers or sensors). It repeats the loop's joint angles exactly (the bench reports
the difference), and its rate is the fastest this loop can run here with this integrator.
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
    # the plant alone replaying the loop's torques: CPU time of each replay (s), and its
    # largest joint-angle difference from the loop's run (rad; 0 when the replay is exact)
    replay_cpu_times: tuple[float, ...] = ()
    replay_max_difference: float = float("nan")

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

    @property
    def plant_real_time_factor(self) -> float:
        """The ceiling: simulated time over the median CPU time of the plant alone (Exudyn
        integrating the loop's torques, sample by sample)."""
        return self.simulated_time / statistics.median(self.replay_cpu_times)

    @property
    def loop_share_of_ceiling(self) -> float:
        """The loop's CPU rate as a fraction of the plant-alone ceiling (1: the controller,
        dampers, sensors and logging cost nothing): the median over the runs of each replay's
        CPU time over its loop run's (taken in turn, so that the machine's drift cancels)."""
        return statistics.median(r / c for r, c in zip(self.replay_cpu_times, self.cpu_times,
                                                        strict=True))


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
    walls, cpus, replays = [], [], []
    result = None
    replay_error = 0.0
    for i in range(runs):
        start, cpu = time.perf_counter(), time.process_time()
        result = run(duration, substeps)
        walls.append(time.perf_counter() - start)
        cpus.append(time.process_time() - cpu)
        # the plant alone right after each loop run: the machine's speed drifts, and pairs
        # taken in turn keep the ratio of the two honest
        replay_cpu, replayed_q = replay_plant(plant, result.q[0], result.u, substeps)
        replays.append(replay_cpu)
        replay_error = max(replay_error, float(np.max(np.abs(replayed_q - result.q))))
        if progress:
            progress(f"{case} run {i + 1}/{runs}: {walls[-1]:.3f} s (CPU {cpus[-1]:.3f} s; "
                     f"plant alone {replay_cpu:.3f} s)")
    assert result is not None
    fine = run(duration, substeps * refine)
    err = float(np.max(np.abs(result.theta - fine.theta)))
    return BenchResult(substeps=substeps, runs=runs, simulated_time=float(result.t[-1]),
                       wall_times=tuple(walls), max_joint_error=err, refine=refine,
                       controller_time_median=float(np.median(result.compute_time)),
                       controller_time_max=float(np.max(result.compute_time)),
                       sample_time=1.0 / params.simulation.sample_rate,
                       cpu_times=tuple(cpus), case=case, replay_cpu_times=tuple(replays),
                       replay_max_difference=replay_error)


def replay_plant(plant: ExudynPlant, q0: np.ndarray,
                 torques: np.ndarray, substeps: int) -> tuple[float, np.ndarray]:
    """Integrate the plant from (q0, at rest) under the logged ``torques`` (N, 6) N m, one per
    sample: the CPU time (s) and the joint angles (N, n) rad, which repeat a loop run's
    exactly when ``torques`` are that run's applied torques."""
    def applied(k: int, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return torques[k]

    cpu = time.process_time()
    log = plant.run(q0, np.zeros(plant.n), len(torques) - 1, applied, substeps=substeps)
    return time.process_time() - cpu, log.q
