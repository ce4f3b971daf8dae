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

import contextlib
import dataclasses
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the loop and the plant are imported when a bench runs (repro bench --help
    from repro.model.params import Params  # reads CASES alone)
    from repro.model.plant import ExudynPlant

#: The loops ``run_bench`` times: name -> damper kind (None: computed torque alone). Every
#: damper but "rigid" reads the rope sensors in the loop; each runs at the parameter file's
#: gains and weights (base.toml: the PD at kdp = kdv = 0, which still senses and computes).
CASES = {"rigid": None, "pd": "pd", "nn": "nn", "lqr": "lqr", "sof": "sof", "lqg": "lqg"}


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
    from repro.control.registry import damper_kind, make_damper
    from repro.loop.simulate import simulate
    from repro.loop.trajectories import bench_motion
    from repro.model.plant import ExudynPlant

    if case not in CASES:
        raise ValueError(f"bench case must be one of {', '.join(CASES)}, got {case!r}")
    substeps = substeps or params.simulation.substeps
    duration = params.bench.duration
    motion = bench_motion(params)
    plant = ExudynPlant(params)
    kind = CASES[case]
    design = damper_design(params, kind)
    if kind is not None and damper_kind(kind).uses_sign_matrix and sign_matrix is None:
        from repro.identify.signs import SignMatrices

        sign_matrix = SignMatrices().matrix(params)

    def run(seconds: float, steps: int):  # noqa: ANN202 - ClosedLoopResult
        damper = None if kind is None else make_damper(params, kind, sign_matrix, design)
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


def damper_design(params: Params, kind: str | None) -> dict:
    """The design numbers damper ``kind`` takes (``config["design"]`` of a run, as
    :func:`repro.runs.experiment.run_config` resolves them: the LQR's gain, the LQG's
    controller, the SOF's gain); {} for the others."""
    from repro.control.registry import damper_kind

    if kind is None:
        return {}
    from repro.runs.experiment import resolve_designs

    # the bench's motion is no named trajectory: the designs' models hold no excitation
    return resolve_designs(params, damper_kind(kind).design)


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


# ---------------------------------------------------------------------------------------------
# The contest's throughput (repro bench --sweep)


@dataclass(frozen=True)
class ContestThroughput:
    """Runs per second of the contest's own runs (its first round's configs, stored as the
    contest stores them) on process pools of 1 and more workers, warm workers, in rounds; and
    each round's runs' closed loop alone in this process, timed right before the round (the
    machine's speed drifts: pairs taken in turn compare)."""

    points: int                          # runs per round
    duration: float                      # s simulated per run
    dampers: tuple[str, ...]             # the dampers the rounds' runs use ("none": rigid)
    rates: dict[int, tuple[float, ...]]  # workers -> runs/s of each round (wall)
    loop_times: tuple[float, ...]        # s per run of the loop alone in each round (wall)
    loads: dict[int, tuple[float, ...]]  # workers -> 1-min load average after each round
    startup: dict[int, float]            # workers -> s to start and warm the pool

    @property
    def rounds(self) -> int:
        return len(self.loop_times)

    def median_rate(self, workers: int) -> float:
        """Median runs/s over the rounds on ``workers`` workers."""
        return statistics.median(self.rates[workers])

    @property
    def loop_rate(self) -> float:
        """Runs/s of the closed loop alone (plant, trajectory, damper built beforehand, nothing
        stored): one over the median loop time per run."""
        return 1.0 / statistics.median(self.loop_times)

    def per_worker_share(self, workers: int) -> float:
        """The contest's rate per worker over the loop's rate: the median over the rounds of
        (runs/s on ``workers``) / ``workers`` x (the loop's s per run of that round). 1: the
        set-up, the columns, the transfer and the store cost nothing (issue 25: >= 0.8)."""
        return statistics.median(rate / workers * loop for rate, loop in
                                 zip(self.rates[workers], self.loop_times, strict=True))

    @property
    def speedup(self) -> float:
        """The most workers' rate over 1 worker's: the median over the rounds of the pairs
        timed in turn (issue 25: >= 1.8 on 2 workers)."""
        most = max(self.rates)
        return statistics.median(a / b for a, b in zip(self.rates[most], self.rates[1],
                                                       strict=True))


def contest_configs(duration: float | None = None, condition: str | None = None
                    ) -> dict[str, dict]:
    """The contest's first-round run configs in one condition (default: the contest file's
    first), every damper's declared grid and seeds and the rigid reference, at ``duration`` s
    (default: the condition's), ordered so that consecutive runs take the dampers in turn."""
    from repro.identify.signs import SignMatrices
    from repro.studies.contest import first_round_configs, load_contest_spec

    spec = load_contest_spec(with_motions=False, robustness_plants=0)
    cond = spec.condition(condition) if condition is not None else spec.conditions[0]
    if duration is not None:
        cond = dataclasses.replace(cond, duration=float(duration))
    spec = dataclasses.replace(spec, conditions=(cond,))
    return dampers_in_turn(first_round_configs(spec, SignMatrices()))


def dampers_in_turn(configs: dict[str, dict]) -> dict[str, dict]:
    """``configs`` reordered so that consecutive runs take the dampers in turn (each damper's
    runs in their order): any run of them is a mix of the contest's dampers."""
    by_damper: dict[str, list[str]] = {}
    for key, config in configs.items():
        by_damper.setdefault(config["run"]["damper"], []).append(key)
    longest = max(map(len, by_damper.values()), default=0)
    order = [keys[i] for i in range(longest) for keys in by_damper.values() if i < len(keys)]
    return {key: configs[key] for key in order}


def run_contest_throughput(configs: dict[str, dict], workers: tuple[int, ...] = (1, 2),
                           points: int | None = None, rounds: int = 3,
                           progress: Callable[[str], None] | None = None) -> ContestThroughput:
    """Time ``rounds`` rounds of ``points`` runs of ``configs`` (taken in order, a new chunk
    each round, wrapping around; default: all of them every round) on a process pool of each
    size in ``workers`` (1 is always timed), the pools' rounds in turn, results stored into a
    scratch store as the contest stores them; before each round, its runs' closed loop alone
    in this process.

    Why all of them by default: the contest hands its runs to the workers in batches (a
    cold ``make reproduce``: 951 runs in 8 batches of 5 to 512, 937 of them in batches of 40 or
    more), and a batch's last runs wait for each other (a worker idles while the other ends
    its last run): a round of a dozen runs (six a worker) pays that wait once every six runs,
    the contest once every hundred or more."""
    from repro.runs.executors import ProcessExecutor, run_points
    from repro.runs.store import RunStore

    if not configs:
        raise ValueError("contest throughput: no configs to run")
    workers = tuple(sorted({1, *workers}))
    keys = list(configs)
    # a run twice in one round would be computed once
    points = len(keys) if points is None else min(points, len(keys))

    def chunk(i: int) -> dict[str, dict]:
        return {keys[(i * points + j) % len(keys)]: configs[keys[(i * points + j) % len(keys)]]
                for j in range(points)}

    def warm(n: int) -> dict[str, dict]:
        # every damper's first run, 0.25 s, twice per worker: imports, Exudyn, the caches
        first: dict[str, dict] = {}
        for c in configs.values():
            first.setdefault(c["run"]["damper"], c)
        # distinct labels (part of the key): the runner computes identical configs once
        return {f"warm/{d}/{j}": {**c, "run": {**c["run"], "label": f"warm{j}",
                                               "duration": min(0.25, c["run"]["duration"])}}
                for d, c in first.items() for j in range(2 * n)}

    loop_times = []
    for c in warm(1).values():
        _loop_alone(c)  # this process's warm-up
    rates: dict[int, list[float]] = {n: [] for n in workers}
    loads: dict[int, list[float]] = {n: [] for n in workers}
    startup: dict[int, float] = {}
    with contextlib.ExitStack() as pools:
        executors = {}
        for n in workers:
            start = time.perf_counter()
            executors[n] = pools.enter_context(ProcessExecutor(n))
            with tempfile.TemporaryDirectory() as tmp:
                run_points(warm(n), RunStore(tmp), executors[n], force=True)
            startup[n] = time.perf_counter() - start
        for i in range(rounds):
            # the round's runs' loops alone right before it (the pools' workers idle)
            runs = list(chunk(i).values())
            loop_times.append(sum(_loop_alone(c) for c in runs) / len(runs))
            for n in workers:
                with tempfile.TemporaryDirectory() as tmp:
                    start = time.perf_counter()
                    run_points(chunk(i), RunStore(tmp), executors[n], force=True)
                    rates[n].append(points / (time.perf_counter() - start))
                loads[n].append(os.getloadavg()[0])
                if progress:
                    progress(f"{executors[n].describe()}: round {i + 1}/{rounds}: "
                             f"{rates[n][-1]:.2f} runs/s (loop alone {loop_times[i]:.3f} s "
                             f"per run; load {loads[n][-1]:.2f})")
    dampers = tuple(dict.fromkeys(c["run"]["damper"] for i in range(rounds)
                                  for c in chunk(i).values()))
    return ContestThroughput(points=points, duration=float(configs[keys[0]]["run"]["duration"]),
                             dampers=dampers, rates={n: tuple(r) for n, r in rates.items()},
                             loop_times=tuple(loop_times),
                             loads={n: tuple(v) for n, v in loads.items()}, startup=startup)


def _loop_alone(config: dict) -> float:
    """Wall time (s) of a run's closed loop alone: :func:`simulate` with the plant, the
    trajectory and the damper of its config built beforehand (as :func:`run_bench` times)."""
    from repro.loop.execute import build_run
    from repro.loop.simulate import simulate
    from repro.model.plant import shared_plant

    parts = build_run(config)
    with shared_plant(parts.params) as plant:
        start = time.perf_counter()
        simulate(parts.params, parts.motion, parts.duration, damper=parts.damper, plant=plant)
        return time.perf_counter() - start
