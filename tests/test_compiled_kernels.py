"""The compiled per-sample kernels (issue 25) against the Python/numpy code they replace.

The rope sensors' kernels (repro.model.sensor_kernel) must give the Python kernels' numbers to
the bit and raise the same errors, the tree's forward kinematics (repro.model.tree_kernel)
Pinocchio's to the bit; the neural damper's (repro.control.nn_kernel) rounds its dot
products and tanh differently from numpy, and must stay within the stated per-step rounding and
the stated run tolerance, whose reason (far below the integrator's own error) is checked too.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from repro.control import nn_kernel
from repro.control.nn_damper import Network, NNDamper
from repro.control.registry import make_damper
from repro.loop.simulate import simulate
from repro.loop.trajectories import bench_motion
from repro.model.params import load_params
from repro.model.plant import ExudynPlant, Tree, build_tree
from repro.model.sensors import EstimationError, RopeSensors, SensorError
from repro.model.signals import Reference, SampledMeasurement


@pytest.fixture(scope="module")
def params():
    return load_params()


def with_nn(params, **changes):
    return dataclasses.replace(params, nn=dataclasses.replace(params.nn, **changes))


# ------------------------------------------------------------------------- the rope sensors


def deflections(n: int, seed: int, sensors: RopeSensors) -> list[tuple[list, list]]:
    """Platform-sized deflections and rates, with every 5th position on an A/D tie (half an
    LSB between two codes: rounding half to even decides it) and some beyond full scale."""
    rng = np.random.default_rng(seed)
    step = sensors.position_adc.step or 1e-5
    out = []
    for i in range(n):
        d = (rng.normal(size=3) * [4e-3, 6e-3, 6e-3]).tolist()
        r = (rng.normal(size=3) * [0.06, 0.17, 0.17]).tolist()
        if i % 5 == 0:
            d[0] = (round(d[0] / step) + 0.5) * step
            d[1] = d[2] = 0.0  # m_i = gamma exactly: the tie reaches the converter
        if i % 11 == 0:
            d[0] *= 40.0  # clipped at the A/D's full scale
        out.append((d, r))
    return out


def bits(values: list[float]) -> bytes:
    return np.array(values, dtype=float).tobytes()


@pytest.mark.parametrize("changes", [
    {}, {"adc_bits": 0}, {"offset": np.array([1e-3, -2e-3, 5e-4])},
    {"position_noise_std": 0.0, "velocity_noise_std": 0.0}, {"adc_bits": 8},
    # a general layout (every term of eq. 6 nonzero, so a reordered sum shows), read only
    {"sx": np.array([0.1, 0.6, -0.2]), "sz": np.array([0.6, 0.05, 0.3]), "adc_bits": 0,
     "estimator": "newton"}])
def test_sensor_kernels_are_the_python_kernels_to_the_bit(params, changes):
    config = params.replace(**{f"sensors.{k}": v for k, v in changes.items()})
    fast, slow = RopeSensors.from_params(config), RopeSensors.from_params(config)
    assert fast._read_kernel is not None
    assert (fast._estimate_kernel is not None) == (config.sensors.estimator == "exact")
    ties = 0
    for d, r in deflections(300, 3, fast):
        m, m_dot = fast.read1(d, r)
        # the same noise row, the same numbers (bits: -0.0 is not +0.0 here)
        assert bits(m + m_dot) == bits(sum(slow._read1(d, r), []))
        step = fast.position_adc.step
        ties += bool(step) and abs(d[0] / step - round(d[0] / step)) == 0.5
        try:
            expected = slow._estimate1(m, m_dot)
        except EstimationError as e:
            with pytest.raises(EstimationError, match="^" + str(e).replace("(", r"\(")
                               .replace(")", r"\)") + "$"):
                fast.estimate1(m, m_dot, d, r)
            continue
        assert bits(sum(fast.estimate1(m, m_dot, d, r), [])) == bits(sum(expected, []))
    assert ties > 0 or not fast.position_adc.step
    assert fast._previous_m == slow._previous_m and fast._noise_next == slow._noise_next


def test_sensor_kernels_leave_the_errors_to_the_python_kernels(params):
    sensors = RopeSensors.from_params(params)
    with pytest.raises(SensorError, match="non-finite deflections"):
        sensors.read1([float("nan"), 0.0, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(EstimationError, match=r"\(m3 - m1\)/Sz1 = 1.66667 is outside"):
        sensors.estimate1([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], None, None)
    with pytest.raises(EstimationError, match="not finite"):
        sensors.estimate1([0.0, float("inf"), 0.0], [0.0, 0.0, 0.0], None, None)
    # a failed read takes its noise row as the Python kernel does: the stream goes on alike
    other = RopeSensors.from_params(params)
    with pytest.raises(SensorError):
        other._read1([float("nan"), 0.0, 0.0], [0.0, 0.0, 0.0])
    assert sensors.read1([1e-3, 0.0, 0.0], [0.0] * 3) == other._read1([1e-3, 0.0, 0.0], [0.0] * 3)


def test_the_loop_reads_what_the_whole_run_reads(params):
    """A damped run's in-loop readings (the kernels) are measure_run's of its deflections."""
    motion = bench_motion(params)
    run = simulate(params, motion, 3.0, damper=make_damper(params, "pd", np.eye(6)))
    again = RopeSensors.from_params(params).measure_run(run.delta, run.delta_dot)
    for logged, whole in zip((run.m, run.m_dot, run.delta_hat, run.delta_dot_hat), again,
                             strict=True):
        assert np.array_equal(logged, whole)


# ------------------------------------------------------------------------ the neural damper


@pytest.mark.parametrize("activation", ["tanh", "logistic"])
def test_compiled_train_step_is_numpys_within_rounding(activation):
    rng = np.random.default_rng(8)
    compiled = Network(6, 6, 2, activation, 0.7, seed=4, output_init="random")
    numpy = Network(6, 6, 2, activation, 0.7, seed=4, output_init="random")
    for _ in range(300):
        x, e, rate = rng.normal(size=6), rng.normal(size=2), float(rng.uniform(0, 0.1))
        y = nn_kernel.train_step(compiled._w, compiled._grad, x, e, rate, 6,
                                 activation == "tanh")
        expected = numpy.train_step(x, e, rate)
        np.testing.assert_allclose(y, expected, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(compiled.weights(), numpy.weights(), rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(compiled._grad, numpy._grad, rtol=1e-12, atol=1e-13)


def test_compiled_damper_step_is_numpys_step(params):
    """The same torque on joints 2 and 3 only, the same cost to the bit (elementwise IEEE
    arithmetic), the weight norm within rounding, over a vibrating input."""
    signs = np.sign(np.random.default_rng(2).normal(size=(6, 6)))
    made = {}
    for kernel in ("compiled", "numpy"):
        made[kernel] = make_damper(with_nn(params, kernel=kernel, output_init="random"), "nn",
                                   signs)
    assert made["compiled"]._compiled and not made["numpy"]._compiled
    ref = Reference(np.zeros(6), np.zeros(6), np.zeros(6))
    for k in range(200):
        t = k / 64.0
        delta = np.array([2e-3 * np.sin(16 * t), 4e-3 * np.sin(17 * t), -3e-3 * np.cos(21 * t)])
        rate = np.array([0.03 * np.cos(16 * t), 0.07 * np.cos(17 * t), 0.06 * np.sin(21 * t)])
        m = SampledMeasurement(t, np.zeros(6), np.zeros(6), delta, rate)
        u, expected = made["compiled"].step(m, ref), made["numpy"].step(m, ref)
        assert u[[0, 3, 4, 5]].tolist() == [0.0] * 4
        assert k < 5 or np.all(u[1:3] != 0)  # the high-pass starts from zero
        np.testing.assert_allclose(u, expected, rtol=1e-11, atol=1e-12)
        got, want = made["compiled"].state(), made["numpy"].state()
        assert got["nn_cost"] == want["nn_cost"]
        assert got["nn_weight_norm"] == pytest.approx(want["nn_weight_norm"], rel=1e-13)
    made["compiled"].reset()
    fresh = make_damper(with_nn(params, output_init="random"), "nn", signs)
    assert made["compiled"].state() == fresh.state()  # reset restarts the net and the log


@pytest.mark.parametrize("changes", [{}, {"output_init": "random", "activation": "logistic"}])
def test_a_compiled_nn_run_is_within_the_run_tolerance(params, changes):
    """The bench motion with the NN in the loop: the compiled run's joint angles are within
    RUN_TOLERANCE of numpy's, and that tolerance is over 1000 times below the integrator's own
    error there (the loop against a 4x finer step), the reason the tolerance gives."""
    from repro.identify.signs import SignMatrices

    plant = ExudynPlant(params)
    motion = bench_motion(params)
    signs = SignMatrices().matrix(params)

    def run(kernel: str, substeps: int | None = None):
        p = with_nn(params, kernel=kernel, **changes)
        return simulate(p, motion, params.bench.duration, plant=plant, substeps=substeps,
                        damper=make_damper(p, "nn", signs))

    compiled, numpy = run("compiled"), run("numpy")
    assert compiled.status == numpy.status == "ok"
    assert np.max(np.abs(numpy.u_d)) > 1.0  # the net does push
    assert np.max(np.abs(compiled.theta - numpy.theta)) <= nn_kernel.RUN_TOLERANCE
    finer = run("numpy", params.simulation.substeps * 4)
    assert np.max(np.abs(finer.theta - numpy.theta)) > 1000 * nn_kernel.RUN_TOLERANCE


def test_the_numpy_kernel_is_the_reference_path(params):
    """nn.kernel = "numpy" runs Network.train_step, the tested numpy path."""
    damper = make_damper(with_nn(params, kernel="numpy"), "nn", np.eye(6))
    assert isinstance(damper, NNDamper) and not damper._compiled


def test_warming_the_sensor_kernels_changes_no_reading(params):
    warmed, cold = RopeSensors.from_params(params), RopeSensors.from_params(params)
    warmed.warm_kernels()
    for d, r in deflections(70, 5, cold):  # over a noise block's end
        assert bits(sum(warmed.read1(d, r), [])) == bits(sum(cold.read1(d, r), []))


def test_the_compiled_nn_takes_any_measurement_the_numpy_one_takes(params):
    """Lists or float32 arrays (not what the loop passes) go through the reference's own
    vector and the compiled damper step: the same torques as the fused call's."""
    signs = np.sign(np.random.default_rng(4).normal(size=(6, 6)))
    fused, other = (make_damper(with_nn(params, output_init="random"), "nn", signs)
                    for _ in range(2))
    ref = Reference(np.zeros(6), np.zeros(6), np.zeros(6))
    for k in range(50):
        delta = np.array([2e-3 * np.sin(k / 5), 1e-3 * np.cos(k / 7), 0.0])
        rate = np.array([0.01 * np.cos(k / 5), 0.0, 3e-3 * np.sin(k / 3)])
        u = fused.step(SampledMeasurement(0.0, np.zeros(6), np.zeros(6), delta, rate), ref)
        v = other.step(SampledMeasurement(0.0, np.zeros(6), np.zeros(6), delta.tolist(),
                                          rate.tolist()), ref)
        assert u.tobytes() == v.tobytes()
        assert fused.state() == other.state()


@pytest.mark.parametrize("changes", [{}, {"estimator": "true"}, {"estimator": "linear"},
                                     {"velocity_source": "differentiated"}])
def test_sense1_is_read1_then_estimate1_to_the_bit(params, changes):
    """The batch loop's one call per sample (the fused kernel where the configuration has
    one) gives read1's readings and estimate1's estimate, and leaves the stream alike."""
    config = params.replace(**{f"sensors.{k}": v for k, v in changes.items()})
    fused, split = RopeSensors.from_params(config), RopeSensors.from_params(config)
    assert (fused._measure_kernel is not None) == (changes == {})
    for d, r in deflections(150, 6, fused):
        m, m_dot = split.read1(d, r)
        try:
            expected = m + m_dot + sum(split.estimate1(m, m_dot, d, r), [])
        except EstimationError as e:
            with pytest.raises(EstimationError, match=str(e)[:20].replace("(", r"\(")):
                fused.sense1(d, r)
            continue
        assert fused.sense1(d, r).tobytes() == bits(expected)
    assert fused._previous_m == split._previous_m and fused._noise_next == split._noise_next


def test_sense1_raises_what_the_python_kernels_raise_and_keeps_the_stream(params):
    """A non-finite deflection: read1's error, no noise row taken. Readings no pose gives
    (an offset pushes (m3 - m1)/Sz1 past 1 at a 1.5 rad tilt, no A/D to clip it): the read is
    done, so its noise row is taken, and estimate1's error is raised."""
    config = params.replace(**{"sensors.adc_bits": 0,
                               "sensors.offset": np.array([-0.01, 0.0, 0.0])})
    fused, split = RopeSensors.from_params(config), RopeSensors.from_params(config)
    with pytest.raises(SensorError, match="non-finite deflections"):
        fused.sense1([float("nan"), 0.0, 0.0], [0.0] * 3)
    with pytest.raises(SensorError):
        split.read1([float("nan"), 0.0, 0.0], [0.0] * 3)
    tilted = [0.0, 1.5, 0.0]
    with pytest.raises(EstimationError, match=r"\(m3 - m1\)/Sz1 = 1.01"):
        fused.sense1(tilted, [0.0] * 3)
    m, m_dot = split.read1(tilted, [0.0] * 3)
    with pytest.raises(EstimationError, match=r"\(m3 - m1\)/Sz1 = 1.01"):
        split.estimate1(m, m_dot, tilted, [0.0] * 3)
    d, r = [1e-3, 2e-3, -1e-3], [0.01, 0.0, 0.02]
    m, m_dot = split.read1(d, r)
    assert fused.sense1(d, r)[:6].tobytes() == bits(m + m_dot)
    assert fused._previous_m == split._previous_m


# ------------------------------------------------------------------ the tree's end points


def tree_poses(n: int, seed: int, deflected: bool) -> np.ndarray:
    """Joint rows of the plant's tree: arm angles over the joints' whole turn, the platform at
    rest or deflected by some ten times its static sag."""
    rng = np.random.default_rng(seed)
    qs = np.zeros((n, 9))
    qs[:, 3:] = rng.uniform(-math.pi, math.pi, (n, 6))
    if deflected:
        qs[:, :3] = rng.normal(size=(n, 3)) * [0.05, 0.05, 0.05]
    return qs


@pytest.mark.parametrize("deflected", [False, True])
@pytest.mark.parametrize("changes", [{}, {"dh_alpha": np.array([1.2, -0.3, 0.7, 2.0, -1.1,
                                                                0.4])}])
def test_tree_points_are_pinocchios_to_the_bit(params, deflected, changes):
    """Tree.points_world (compiled) against Pinocchio's forwardKinematics row by row
    (Tree.point_world) for every joint frame: the same bits, signed zeros included, on the
    plant's tree and on one with general DH twists (every rotation entry nonzero)."""
    p = dataclasses.replace(params, arm=dataclasses.replace(params.arm, **changes))
    tree = build_tree(p)
    qs = tree_poses(400, 3, deflected)
    local = np.array([0.013, -0.02, 0.0437])
    for link in range(tree.n):
        fast = tree.points_world(qs, link, local)
        slow = np.array([tree.point_world(q, link, local) for q in qs])
        assert fast.tobytes() == slow.tobytes(), f"link {link}"


def test_tree_points_on_random_placements_are_pinocchios_to_the_bit():
    """A tree of random placements (every product inexact, every joint kind, each joint its
    own random frame): the kernel's rounding is still Pinocchio's, frame by frame."""
    rng = np.random.default_rng(5)

    def rotation() -> np.ndarray:
        q, r = np.linalg.qr(rng.normal(size=(3, 3)))
        q = q * np.sign(np.diag(r))
        return q if np.linalg.det(q) > 0 else q * [-1.0, 1.0, 1.0]  # a rotation, no mirror

    joints = ("Pz", "Ry", "Rx", "Rz", "Rz", "Rx", "Ry")
    n = len(joints)
    tree = Tree(joints=joints, rotations=np.array([rotation() for _ in range(n)]),
                offsets=rng.normal(size=(n, 3)) * 0.5, masses=np.ones(n),
                coms=np.zeros((n, 3)), inertias=np.array([np.eye(3)] * n),
                gravity=np.array([0.0, 0.0, -9.81]), stiffness=np.zeros(n),
                damping=np.zeros(n))
    qs = rng.uniform(-3.0, 3.0, (500, n))
    local = np.array([0.3, -0.1, 0.2])
    for link in range(n):
        fast = tree.points_world(qs, link, local)
        slow = np.array([tree.point_world(q, link, local) for q in qs])
        assert fast.tobytes() == slow.tobytes(), f"link {link}"


def test_tree_points_refuse_a_link_outside_the_tree(params):
    tree = build_tree(params)
    with pytest.raises(IndexError, match="link 9 out of range"):
        tree.points_world(np.zeros((2, 9)), 9, np.zeros(3))
