"""Calibration of the neural damper's assumed learning gains on a target of its own (issue 13).

The paper gives no eta, K1, K2 (only the products eta K1 and eta K2 matter; eta = 1/s here).
They are never tuned on the paper's experiments (T1, T2). The rule, fixed before its results:

- Scenarios: free decay after a torque pulse (:data:`PULSE_FRACTION` of the joint's torque
  limit for :data:`PULSE_TIME`) on joint 2 and on joint 3, with the arm held by computed torque
  at the rest pose and at T1's end pose (``arm.rest_pose + trajectories.t1_move``: the other
  end of the motions the damper serves, where the arm's reach and the modes differ), on the
  nominal plant and on :data:`PERTURBED_PLANTS` plants drawn like the Monte Carlo's
  (:func:`repro.studies.montecarlo.draw_sample` / ``perturbed_params`` with
  ``experiments/montecarlo.toml``'s ranges, also the sensor noise and the NN's seed, but from
  :data:`PLANT_SEED`, not the Monte Carlo's seed, so the calibration never sees the plants the
  Monte Carlo judges). Plus the bench motion (``repro bench``'s joint-2/3 moves, not T1 or T2)
  on the nominal plant, for stability only.
- Measure: per pulse scenario, the RMS over :data:`WINDOW` of the platform's elastic
  deflection sqrt((delta - delta(0))' K (delta - delta(0))) with the NN over the same without a
  damper (rigid-body control); K is the scenario plant's spring rates, which weigh gamma, alpha
  and beta by the energy they hold, so an unexcited coordinate does not dominate the ratio.
- Choice: over the grid :data:`GRID_K1` x :data:`GRID_K2`, among the points stable on every
  pulse scenario at the gains themselves and stable on every scenario (pulses and the bench
  motion) at :data:`MARGIN` times both gains, the least mean ratio over the pulse scenarios.
- Margin :data:`MARGIN` = 3: the learning's speed grows with the vibration's amplitude squared
  (dJ/dw = e dPhi/dw with e ~ K delta and dPhi/dw ~ tanh(input_scale delta) ~ delta), so gains
  stable at 3x cover vibrations sqrt(3) = 1.7 times those of the calibration pulses, and the
  plants, poses, noise and seeds not drawn; the former doubling covered only 1.4 times, and a
  point at the edge of the grid's stable region is not a learning rate to keep.
- The margin achieved: the chosen gains are run at the multiples :data:`MARGIN_PROBES` on every
  scenario; the largest stable multiple below the first unstable one is reported.
- Ablation (:func:`ablation`): the chosen gains learning, the same net frozen (eta = 0: with
  zero output weights it outputs nothing, i.e. rigid-body control), the former random output
  initialisation frozen and learning, on the same pulse scenarios.

Runs go through an executor (:mod:`repro.runs.executors`: serial or a process pool, ``repro
calibrate-nn -j 2``); each task is one gain point on every scenario, its plants built once.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from repro.control.registry import make_damper
from repro.identify.signs import SignMatrices
from repro.loop.simulate import simulate
from repro.loop.trajectories import Hold, bench_motion
from repro.model.params import Params
from repro.model.plant import ExudynPlant
from repro.runs.executors import Executor, SerialExecutor, TaskFailure
from repro.studies.montecarlo import draw_sample, load_montecarlo_spec, perturbed_params

#: Pulse torque as a fraction of the joint's limit arm.torque_limit (-), assumed: 0.4 gives a
#: clearly visible vibration (0.1-0.6 mrad of tilt) with room left for the servo's feedback.
PULSE_FRACTION = 0.4
#: The pulsed joints (0-based): joints 2 and 3, the ones the damper drives and the ones whose
#: reactions excite the platform most (section V).
PULSE_JOINTS = (1, 2)
#: Pulse length (s), assumed: 8 samples at 64 Hz, a third of the fastest mode's period (4 Hz),
#: so the pulse excites all three modes.
PULSE_TIME = 0.125
#: Where the residual vibration is measured (s), assumed: after 1 s the NN has had 64 samples
#: to learn; 4 s is 10-16 periods of the 2.5-4 Hz modes. The run ends at WINDOW[1].
WINDOW = (1.0, 5.0)
#: Perturbed plants (-), assumed: 3 draws beside the nominal plant keep the command under 3
#: minutes on 2 cores (each plant is 4 pulse scenarios).
PERTURBED_PLANTS = 3
#: Seed of the calibration's plant draws (-), assumed: any fixed seed other than
#: experiments/montecarlo.toml's (20240607), so the calibration does not see the Monte Carlo's
#: plants.
PLANT_SEED = 13_2026
#: Stability margin (-): the chosen gains are stable at MARGIN times themselves on every
#: scenario (why 3: the module docstring).
MARGIN = 3.0
#: Multiples of the chosen gains probed for the margin achieved (-): steps of about 1.4.
MARGIN_PROBES = (3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0, 32.0)
#: eta K1 with eta = 1/s (N m/[delta]^2/s): half decades; 0 is pure rate learning.
GRID_K1 = (0.0, 300.0, 1000.0, 3000.0, 10000.0)
#: eta K2 (N m s^2/[delta]^2/s): half decades around K1/350, the ratio at which both terms of J
#: weigh a 3 Hz vibration alike ((2 pi 3 Hz)^2 = 355 1/s^2).
GRID_K2 = (3.0, 10.0, 30.0, 100.0)


@dataclass(frozen=True)
class Scenario:
    """One calibration scenario: a plant's parameters, a pose (rad) and a pulse (0-based joint,
    N m), or the bench motion from the rest pose (``pulse_joint`` None: stability only)."""

    name: str
    plant: str
    params: Params
    pose: tuple[float, ...]
    pulse_joint: int | None
    pulse_torque: float
    sign_matrix: tuple[tuple[float, ...], ...]

    @property
    def is_pulse(self) -> bool:
        return self.pulse_joint is not None


def calibration_plants(params: Params) -> list[tuple[str, Params]]:
    """The nominal plant and :data:`PERTURBED_PLANTS` draws like the Monte Carlo's."""
    spec = dataclasses.replace(load_montecarlo_spec(), params=params, seed=PLANT_SEED)
    plants = [("nominal", params)]
    for i in range(PERTURBED_PLANTS):
        plants.append((f"drawn{i}", perturbed_params(params, draw_sample(spec, i),
                                                     spec.vary_nn_seed)))
    return plants


def calibration_scenarios(params: Params, signs: SignMatrices | None = None) -> list[Scenario]:
    """Every pulse scenario (plants x poses x pulses), then the bench motion (nominal plant)."""
    signs = signs if signs is not None else SignMatrices()
    rest = np.array(params.arm.rest_pose, dtype=float)
    poses = {"rest": rest, "t1-end": rest + np.array(params.trajectories.t1_move)}
    out = []
    for plant, p in calibration_plants(params):
        s = tuple(map(tuple, signs.matrix(p).tolist()))
        for pose, theta in poses.items():
            for j in PULSE_JOINTS:
                out.append(Scenario(f"{plant}/{pose}/joint{j + 1}", plant, p,
                                    tuple(theta.tolist()), j,
                                    PULSE_FRACTION * float(p.arm.torque_limit[j]), s))
    s = tuple(map(tuple, signs.matrix(params).tolist()))
    out.append(Scenario("nominal/bench-motion", "nominal", params, tuple(rest.tolist()),
                        None, 0.0, s))
    return out


def elastic_rms(params: Params, t: np.ndarray, delta: np.ndarray,
                window: tuple[float, float] = WINDOW) -> float:
    """RMS over ``window`` of sqrt(d' K d), d = delta - delta(0) (sqrt(J): twice the springs'
    elastic energy)."""
    w = (t >= window[0]) & (t <= window[1])
    d = delta[w] - delta[0]
    return float(np.sqrt(np.mean(d**2 @ np.asarray(params.platform.stiffness, dtype=float))))


def _run(scenario: Scenario, nn: dict[str, Any] | None, plant: ExudynPlant,
         window: tuple[float, float]) -> tuple[str, float]:
    """Status and elastic RMS of one scenario with the NN's ``nn`` changes (None: no damper)."""
    p = scenario.params.replace(**nn) if nn else scenario.params
    damper = make_damper(p, "nn", np.array(scenario.sign_matrix)) if nn is not None else None
    if scenario.is_pulse:
        j, torque = scenario.pulse_joint, scenario.pulse_torque

        def pulse(t: float) -> np.ndarray:
            u = np.zeros(6)
            if t < PULSE_TIME - 1e-12:
                u[j] = torque
            return u

        r = simulate(p, Hold(np.array(scenario.pose)), window[1], plant=plant, damper=damper,
                     disturbance=pulse)
    else:
        r = simulate(p, bench_motion(p), p.bench.duration, plant=plant, damper=damper)
    if r.status != "ok" or not scenario.is_pulse:
        return r.status, float("nan")
    return r.status, elastic_rms(p, r.t, r.delta, window)


def evaluate(config: dict[str, Any]) -> dict[str, Any]:
    """The task of one gain point (what a worker runs): every scenario of ``config``
    (``scenarios``, ``nn``: parameter changes or None, ``window``), stopping at the first
    unstable one if ``stop_on_unstable``. Returns ``status`` and ``rms`` per scenario name."""
    plants: dict[str, ExudynPlant] = {}
    status, rms = {}, {}
    for sc in config["scenarios"]:
        if sc.plant not in plants:
            plants[sc.plant] = ExudynPlant(sc.params)
        status[sc.name], rms[sc.name] = _run(sc, config["nn"], plants[sc.plant],
                                             config["window"])
        if config["stop_on_unstable"] and status[sc.name] != "ok":
            break
    return {"status": status, "rms": rms}


def nn_changes(k1: float, k2: float, **extra: Any) -> dict[str, Any]:
    """The parameter changes of a gain point (eta = 1/s, K1 = k1, K2 = k2 on all three)."""
    return {"nn.eta": 1.0, "nn.k1": [k1] * 3, "nn.k2": [k2] * 3, **extra}


@dataclass(frozen=True)
class CalibrationPoint:
    """One grid point: status per pulse scenario at the gains, per scenario at MARGIN x them,
    and the residual ratios (elastic RMS with NN / without) per pulse scenario."""

    k1: float
    k2: float
    status: dict[str, str]
    ratios: dict[str, float]
    margin_status: dict[str, str]

    @property
    def stable(self) -> bool:
        return bool(self.status) and all(s == "ok" for s in self.status.values())

    @property
    def stable_at_margin(self) -> bool:
        return bool(self.margin_status) and all(s == "ok" for s in self.margin_status.values())

    @property
    def residual_ratio(self) -> float:
        """Mean ratio over the pulse scenarios (NaN if any is unstable)."""
        return float(np.mean(list(self.ratios.values()))) if self.stable else float("nan")

    def first_unstable(self, at_margin: bool = False) -> str:
        """The first scenario not "ok" ("" if none)."""
        s = self.margin_status if at_margin else self.status
        return next((k for k, v in s.items() if v != "ok"), "")


def choose(points: Sequence[CalibrationPoint]) -> CalibrationPoint:
    """The least mean residual ratio among the points stable on every pulse scenario and at
    MARGIN x their gains on every scenario."""
    ok = [p for p in points if p.stable and p.stable_at_margin]
    if not ok:
        raise RuntimeError(f"NN calibration: no grid point is stable at {MARGIN:g}x its gains "
                           f"on every scenario")
    return min(ok, key=lambda p: p.residual_ratio)


@dataclass(frozen=True)
class CalibrationResult:
    """The grid, the chosen point, the margin achieved (largest stable probe, first unstable
    probe or NaN and where) and the ablation rows."""

    scenarios: list[Scenario]
    baseline: dict[str, float]
    points: list[CalibrationPoint]
    chosen: CalibrationPoint
    margin_stable: float
    margin_unstable: float
    margin_failure: str
    ablation: list[dict[str, Any]]


def _map(executor: Executor, items: list[tuple[str, dict[str, Any]]]) -> dict[str, dict]:
    out = {}
    for key, result in executor.map(items, evaluate):
        if isinstance(result, TaskFailure):
            raise RuntimeError(f"NN calibration: {key}: {result.reason}")
        out[key] = result
    return out


def calibrate_nn(params: Params, executor: Executor | None = None, *,
                 grid: Sequence[tuple[float, float]] | None = None,
                 window: tuple[float, float] = WINDOW,
                 margin_probes: Sequence[float] = MARGIN_PROBES,
                 scenarios: list[Scenario] | None = None,
                 progress: Callable[[str], None] | None = None) -> CalibrationResult:
    """Evaluate the grid (default :data:`GRID_K1` x :data:`GRID_K2`) on the scenarios (default
    :func:`calibration_scenarios`), choose, probe the margin and run the ablation."""
    executor = executor if executor is not None else SerialExecutor()
    grid = list(grid) if grid is not None else [(a, b) for a in GRID_K1 for b in GRID_K2]
    scenarios = scenarios if scenarios is not None else calibration_scenarios(params)
    pulses = [s for s in scenarios if s.is_pulse]

    def item(key: str, nn: dict[str, Any] | None, which: list[Scenario], stop: bool
             ) -> tuple[str, dict[str, Any]]:
        return key, {"scenarios": which, "nn": nn, "window": window, "stop_on_unstable": stop}

    items = [item("baseline", None, pulses, False)]
    for k1, k2 in grid:
        items.append(item(f"{k1:g}/{k2:g}/1x", nn_changes(k1, k2), pulses, True))
        items.append(item(f"{k1:g}/{k2:g}/margin", nn_changes(MARGIN * k1, MARGIN * k2),
                          scenarios, True))
    if progress:
        progress(f"{len(grid)} gain points x {len(scenarios)} scenarios "
                 f"({executor.describe()})")
    res = _map(executor, items)
    base = res["baseline"]
    if any(s != "ok" for s in base["status"].values()):
        raise RuntimeError("NN calibration: a scenario is unstable without a damper: "
                           + ", ".join(k for k, s in base["status"].items() if s != "ok"))
    baseline = base["rms"]
    points = []
    for k1, k2 in grid:
        one, m = res[f"{k1:g}/{k2:g}/1x"], res[f"{k1:g}/{k2:g}/margin"]
        ratios = {k: v / baseline[k] for k, v in one["rms"].items()}
        pt = CalibrationPoint(k1, k2, one["status"], ratios, m["status"])
        points.append(pt)
        if progress:
            progress(f"eta K1 = {k1:g}, eta K2 = {k2:g}: ratio {pt.residual_ratio:.3f}, "
                     f"stable at {MARGIN:g}x: {pt.stable_at_margin}")
    best = choose(points)

    # the probes in order, as many at a time as there are workers, until one is unstable
    probes = list(margin_probes)
    stable, unstable, where = 1.0, float("nan"), ""
    for i in range(0, len(probes), executor.workers):
        batch = probes[i:i + executor.workers]
        res = _map(executor, [item(f"probe{f:g}", nn_changes(f * best.k1, f * best.k2),
                                   scenarios, True) for f in batch])
        for f in batch:
            bad = [k for k, s in res[f"probe{f:g}"]["status"].items() if s != "ok"]
            if bad:
                unstable, where = f, bad[0]
                break
            stable = f
        if where:
            break
    return CalibrationResult(scenarios, baseline, points, best, stable, unstable, where,
                             ablation(best, pulses, baseline, executor, window))


#: The ablation's variants: name -> the NN's parameter changes given the chosen (k1, k2).
ABLATION: dict[str, Callable[[float, float], dict[str, Any]]] = {
    "learning (zero output init)": lambda k1, k2: nn_changes(k1, k2),
    "frozen, zero output init (eta = 0: rigid-body)": lambda k1, k2: nn_changes(
        k1, k2, **{"nn.eta": 0.0}),
    "frozen, random output init (eta = 0)": lambda k1, k2: nn_changes(
        k1, k2, **{"nn.eta": 0.0, "nn.output_init": "random"}),
    "learning, random output init": lambda k1, k2: nn_changes(
        k1, k2, **{"nn.output_init": "random"}),
}


def ablation(best: CalibrationPoint, pulses: list[Scenario], baseline: dict[str, float],
             executor: Executor, window: tuple[float, float] = WINDOW) -> list[dict[str, Any]]:
    """Per variant of :data:`ABLATION`: the mean, min and max residual ratio over the pulse
    scenarios and how many are unstable."""
    items = [(name, {"scenarios": pulses, "nn": f(best.k1, best.k2), "window": window,
                     "stop_on_unstable": False}) for name, f in ABLATION.items()]
    res = _map(executor, items)
    rows = []
    for name in ABLATION:
        r = res[name]
        ratios = np.array([r["rms"][k] / baseline[k] for k in baseline])
        ok = np.isfinite(ratios)
        rows.append({"variant": name,
                     "mean ratio": float(np.mean(ratios[ok])) if ok.any() else float("nan"),
                     "min": float(np.min(ratios[ok])) if ok.any() else float("nan"),
                     "max": float(np.max(ratios[ok])) if ok.any() else float("nan"),
                     "unstable": int(np.sum(~ok)), "scenarios": len(ratios)})
    return rows
