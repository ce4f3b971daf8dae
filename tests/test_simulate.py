"""The 64 Hz closed loop with computed torque (eq. 2): equilibrium, tracking, zero-order hold."""

from __future__ import annotations

import numpy as np
import pytest

from repro.control.computed_torque import ComputedTorque
from repro.loop.simulate import closed_loop_equilibrium, simulate
from repro.loop.trajectories import Hold, MinimumJerkMoves, bench_motion, minimum_jerk
from repro.model.params import load_params
from repro.model.plant import N_BASE, ExudynPlant
from repro.model.puma import ArmModel, mass_matrix
from repro.model.signals import Reference, SampledMeasurement


@pytest.fixture(scope="module")
def params():
    return load_params()


def test_run_starts_at_the_closed_loop_equilibrium_and_stays(params):
    r = simulate(params, Hold(params.arm.rest_pose), 2.0)
    assert np.max(np.abs(r.q - r.q[0])) < 1e-10
    assert np.max(np.abs(r.qd)) < 1e-9
    # the mismatched model leaves a steady joint error; its sign follows the model's
    # under-estimated gravity: joint 2 sags below its target (theta_2 < theta_2,des)
    assert r.joint_error[0, 1] > 1e-4


def test_perfect_model_has_no_steady_error_on_a_stiff_base(params):
    stiff = params.replace(**{"controller.model_mass_scale": [1.0] * 6,
                              "controller.model_inertia_scale": [1.0] * 6,
                              "platform.stiffness": [5e8, 6e7, 6e7]})
    # springs 10^4 stiffer (modes near 400 Hz): small enough steps for RK44
    r = simulate(stiff, Hold(stiff.arm.rest_pose), 0.5, substeps=256)
    assert np.max(np.abs(r.joint_error)) < 1e-6


def test_tracking_error_follows_the_error_dynamics_design(params):
    """With a perfect model on a near-rigid base, eq. 2 makes theta'' = v: the joint error of a
    step follows the sampled double integrator exactly. Joint friction off: the torque held over
    a sample cannot follow the friction's change within it (the armature stays, modelled
    exactly)."""
    stiff = params.replace(**{"controller.model_mass_scale": [1.0] * 6,
                              "controller.model_inertia_scale": [1.0] * 6,
                              "platform.stiffness": [5e8, 6e7, 6e7],
                              "arm.motor_viscous": [0.0] * 6,
                              "arm.motor_coulomb_positive": [0.0] * 6,
                              "arm.motor_coulomb_negative": [0.0] * 6})
    plant = ExudynPlant(stiff)
    ct = ComputedTorque.from_params(stiff)
    target = np.array(stiff.arm.rest_pose) + np.array([0, 0.01, 0, 0, 0, 0])
    q0 = closed_loop_equilibrium(plant.tree, ct, Reference(np.array(stiff.arm.rest_pose),
                                                           np.zeros(6), np.zeros(6)))
    log = plant.run(q0, np.zeros(plant.n), 64, substeps=256,
                    on_sample=lambda k, t, q, qd: ct.step(
                        SampledMeasurement(t, q[N_BASE:], qd[N_BASE:]),
                        Reference(target, np.zeros(6), np.zeros(6))))
    e = target[1] - log.q[:, N_BASE + 1]
    # exact sampled-data prediction: theta'' = v is held over each sample, so
    # e_k+1 = e_k + Ts e'_k + Ts^2/2 a_k, e'_k+1 = e'_k + Ts a_k, a_k = -(Kp e_k + Kv e'_k)
    kp, kv, ts = stiff.controller.kp[1], stiff.controller.kv[1], 1.0 / 64.0
    pred = np.empty_like(e)
    x, xd = 0.01, 0.0
    for k in range(len(e)):
        pred[k] = x
        a = -(kp * x + kv * xd)
        x, xd = x + ts * xd + 0.5 * ts**2 * a, xd + ts * a
    # what is left is the base's residual compliance (1e4 times the reference springs)
    assert np.max(np.abs(e - pred)) < 1e-3 * 0.01
    # and the continuous design, E'' + Kv E' + Kp E = 0, is close to it at 64 Hz
    wn = np.sqrt(kp)
    design = 0.01 * (1 + wn * log.t) * np.exp(-wn * log.t)  # critically damped
    assert np.max(np.abs(e - design)) < 0.06 * 0.01


def test_torques_are_held_between_samples_and_saturated(params):
    r = simulate(params, bench_motion(params), 1.0)
    assert np.all(np.abs(r.u) <= params.arm.torque_limit + 1e-12)
    # applied = requested where not saturated
    ok = np.abs(r.u_c) < params.arm.torque_limit
    assert np.array_equal(r.u[ok], r.u_c[ok])
    assert np.allclose(np.diff(r.t), 1.0 / 64.0, rtol=0, atol=1e-12)


def test_computed_torque_is_eq2(params):
    model = ArmModel.controller_model(params)
    ct = ComputedTorque.from_params(params)
    rng = np.random.default_rng(4)
    theta, theta_dot = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
    ref = Reference(rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6))
    u = ct.step(SampledMeasurement(0.0, theta, theta_dot), ref)
    v = (ref.theta_ddot + params.controller.kv * (ref.theta_dot - theta_dot)
         + params.controller.kp * (ref.theta - theta))
    from repro.model.puma import bias_torques
    expected = mass_matrix(model, theta) @ v + bias_torques(model, theta, theta_dot)
    assert np.allclose(u, expected, rtol=0, atol=1e-10)


def test_bench_motion_is_smooth_and_returns(params):
    m = bench_motion(params)
    assert isinstance(m, MinimumJerkMoves)
    ts = np.linspace(0, m.motion_time + 1, 4001)
    refs = [m(t) for t in ts]
    acc = np.array([r.theta_ddot for r in refs])
    pos = np.array([r.theta for r in refs])
    # continuous acceleration: no jump larger than what one grid step of a smooth curve gives
    assert np.max(np.abs(np.diff(acc, axis=0))) < 0.1
    assert np.allclose(pos[-1], params.arm.rest_pose)  # 4 moves: out, back, out, back
    assert np.all(pos >= params.arm.joint_lower) and np.all(pos <= params.arm.joint_upper)
    # derivatives are consistent with the positions
    vel = np.array([r.theta_dot for r in refs])
    fd = np.gradient(pos, ts, axis=0)
    assert np.max(np.abs(fd - vel)) < 1e-3
    value, ds, dds = minimum_jerk(0.5)
    assert value == pytest.approx(0.5) and ds == pytest.approx(1.875) and dds == pytest.approx(0)


def test_compute_time_is_measured(params):
    r = simulate(params, bench_motion(params), 0.5)
    # measured at every sample; its size is the benchmark's business (shared, noisy machines),
    # only its order is checked: well inside the 15.6 ms budget of the original loop
    assert np.all(r.compute_time > 0)
    assert np.median(r.compute_time) < 0.1 / 64.0


class _SensingController(ComputedTorque):
    """Computed torque that does not declare ``reads_deflections = False``: the loop then
    reads the rope sensors at every sample, as for a damper run."""

    reads_deflections = True


def test_rigid_only_runs_read_the_sensors_after_the_run_with_the_same_numbers(params):
    # rigid-only: the sensors are read after the run from the logged deflections; with a
    # controller that may read them, at every sample. Same seeded noise, same readings.
    motion = bench_motion(params)
    after = simulate(params, motion, 2.0)
    during = simulate(params, motion, 2.0,
                      controller=_SensingController.from_params(params))
    assert np.array_equal(after.q, during.q)
    for name in ("m", "m_dot", "delta_hat", "delta_dot_hat"):
        a, b = getattr(after, name), getattr(during, name)
        assert np.array_equal(a, b), name
    assert np.ptp(after.m[:, 0]) > 10 * params.sensors.position_full_scale / 2**11


@pytest.mark.parametrize("case", ["rigid", "nn"])
def test_bench_ceiling_replays_the_loop_exactly(params, case):
    """The bench's plant-alone ceiling integrates the same thing as the loop: replaying the
    applied torques from the loop's initial state repeats its joint angles to the bit (the
    plant keeps no state between runs), so the two times compare the same integration."""
    from repro.studies.bench import run_bench

    short = params.replace(**{"bench.duration": 1.0})
    result = run_bench(short, runs=2, case=case, sign_matrix=np.eye(6) if case == "nn" else None)
    assert result.replay_max_difference == 0.0
    assert len(result.replay_cpu_times) == 2
    assert result.plant_real_time_factor > 0 and 0 < result.loop_share_of_ceiling


def test_a_measurement_made_by_of_is_the_dataclass_s():
    """SampledMeasurement.of (the loop's cheaper constructor) gives the dataclass's object:
    equal, frozen, pickled alike (a contained damper receives it pickled)."""
    import dataclasses
    import pickle

    from repro.model.signals import SampledMeasurement

    args = (0.25, np.arange(6.0), -np.arange(6.0), np.ones(3), np.full(3, 2.0))
    fast, made = SampledMeasurement.of(*args), SampledMeasurement(*args)
    for f in dataclasses.fields(SampledMeasurement):
        assert getattr(fast, f.name) is getattr(made, f.name)
    assert repr(fast) == repr(made)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.t = 1.0
    again = pickle.loads(pickle.dumps(fast))
    assert repr(again) == repr(made) and type(again) is SampledMeasurement


def _columns(r):
    """A run's logged numbers by name (compute_time, a wall time, left out)."""
    names = ("t", "q", "qd", "theta_des", "theta_dot_des", "u_c", "u_d", "u", "m", "m_dot",
             "delta_hat", "delta_dot_hat")
    return {name: getattr(r, name) for name in names}


def _same_bits(a, b) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


def _all_joints_motion(params) -> MinimumJerkMoves:
    """Moves of all six joints from the rest pose, there and back in 2 s (the bench motion
    moves joints 2 and 3 only: an error on another joint's torque would pass unseen)."""
    return MinimumJerkMoves(start=np.array(params.arm.rest_pose),
                            move=np.array([0.3, -0.2, 0.25, 0.5, -0.4, 0.6]), move_time=1.0,
                            moves=2)


def test_the_rigid_fast_path_gives_sample_controller_s_torques_to_the_bit(params, monkeypatch):
    """The rigid loop's fast path (the default computed torque, no damper: eq. 2 on plain
    floats, ComputedTorque.reference_torque) gives, sample by sample, the torque the real-time
    loop's SampleController gives at the same state (ComputedTorque.step, numpy), to the bit:
    it fails if either sums v = theta_dd_des + Kv E_dot + Kp E in another order."""
    from repro.loop.simulate import SampleController
    from repro.loop.trajectories import sample
    from repro.model.sensors import RopeSensors

    motion = _all_joints_motion(params)
    real_step = SampleController.step

    def refused(*args, **kwargs):
        raise AssertionError("the default rigid loop went through SampleController")

    monkeypatch.setattr(SampleController, "step", refused)
    fast = simulate(params, motion, 2.0)  # the fast path: SampleController is never called
    monkeypatch.setattr(SampleController, "step", real_step)
    assert fast.status == "ok" and np.all(np.ptp(fast.theta, axis=0) > 0.1)  # all joints move
    theta_ddot_des = sample(motion, fast.t)[2]
    step = SampleController(ComputedTorque.from_params(params), None,
                            RopeSensors.from_params(params), False)
    for k in range(len(fast.t)):
        ref = Reference(fast.theta_des[k], fast.theta_dot_des[k], theta_ddot_des[k])
        out = step.step(float(fast.t[k]), fast.theta[k].copy(), fast.theta_dot[k].copy(),
                        None, None, None, None, ref)
        assert _same_bits(out.u_c, fast.u_c[k]), k
    # and the whole run is the general path's (a controller passed in: SampleController)
    general = simulate(params, motion, 2.0, controller=ComputedTorque.from_params(params))
    for name, values in _columns(general).items():
        assert _same_bits(values, getattr(fast, name)), name
    assert fast.compute_time.shape == general.compute_time.shape
    assert np.all(fast.compute_time > 0)


@pytest.mark.parametrize("changes", [
    {"controller.coulomb_compensation": "on"},
    # stopped early by a tight bound: the loop's "unstable" path
    {"simulation.unstable_joint_error": 0.002},
], ids=["coulomb", "unstable"])
def test_the_rigid_fast_path_runs_as_the_general_path(params, changes):
    p = params.replace(**changes)
    motion = _all_joints_motion(p)
    fast = simulate(p, motion, 2.0)
    general = simulate(p, motion, 2.0, controller=ComputedTorque.from_params(p))
    assert (fast.status, fast.reason, fast.stop_time) == (general.status, general.reason,
                                                          general.stop_time)
    if "simulation.unstable_joint_error" in changes:
        assert fast.status == "unstable" and len(fast.t) < 129
    for name, values in _columns(general).items():
        assert _same_bits(values, getattr(fast, name)), name


def test_the_sampled_reference_is_kept_for_a_frozen_trajectory_only(params):
    """simulate's reference samples are kept per trajectory object when it is a frozen
    dataclass (its samples are a function of it); any other trajectory is sampled afresh,
    so one that changes between runs is followed."""
    from repro.loop.simulate import sampled_reference
    from repro.model import memo

    motion = _all_joints_motion(params)
    first = sampled_reference(motion, 65, 1.0 / 64.0)
    hits = memo.stats()["simulate.references"][0]
    again = sampled_reference(motion, 65, 1.0 / 64.0)
    assert memo.stats()["simulate.references"][0] == hits + 1
    assert all(a is b for a, b in zip(first, again, strict=True))

    class Moving:  # not frozen: its reference may change between runs
        def __init__(self, offset: float) -> None:
            self.offset = offset

        def __call__(self, t: float) -> Reference:
            return Reference(np.array(params.arm.rest_pose) + self.offset, np.zeros(6),
                             np.zeros(6))

    moving = Moving(0.0)
    before = simulate(params, moving, 0.25)
    moving.offset = 0.01
    after = simulate(params, moving, 0.25)
    assert np.allclose(after.theta_des - before.theta_des, 0.01, rtol=0, atol=1e-12)


class _Logging:
    """A damper that pushes nothing and logs a scalar each sample, and a second one on odd
    samples only."""

    def reset(self) -> None:
        self.k = -1

    def step(self, measurement, reference) -> np.ndarray:
        self.k += 1
        return np.zeros(6)

    def state(self) -> dict[str, float]:
        return {"k": float(self.k), **({"odd": 1.0} if self.k % 2 else {})}


def test_a_dampers_logged_scalars_are_kept_per_sample_even_when_keys_come_and_go(params):
    run = simulate(params, bench_motion(params), 0.5, damper=_Logging())
    n = len(run.t)
    assert run.damper_state["k"].tolist() == [float(k) for k in range(n)]
    assert run.damper_state["odd"].tolist() == [float(k % 2) for k in range(n)]
    # stopped unstable by a tight bound: the stopping sample repeats the last state the damper
    # had; stopped at the first sample (the rest pose is off the bound already): no state
    for bound, samples in ((0.01, 8), (1e-6, 1)):
        tight = params.replace(**{"simulation.unstable_joint_error": bound})
        stopped = simulate(tight, bench_motion(params), 2.0, damper=_Logging())
        assert stopped.status == "unstable" and len(stopped.t) == samples
        k = stopped.damper_state.get("k", np.zeros(0)).tolist()
        assert k == ([float(i) for i in range(samples - 1)] + [samples - 2.0] if samples > 1
                     else [])


def test_the_shared_reference_is_read_only_and_the_runs_own_copy_is_not(params):
    """simulate's kept reference samples are shared between runs: a damper writing into its
    Reference fails (the next run would read what it wrote); the logged theta_des is the
    run's own array."""
    class Writer(_Logging):
        def step(self, measurement, reference):
            reference.theta[0] += 1.0
            return np.zeros(6)

    with pytest.raises(ValueError, match="read-only"):
        simulate(params, bench_motion(params), 0.1, damper=Writer())
    run = simulate(params, bench_motion(params), 0.1)
    run.theta_des[0, 0] += 1.0  # the run's own
    assert simulate(params, bench_motion(params), 0.1).theta_des[0, 0] != run.theta_des[0, 0]
