"""Physics tests of the plant (eq. 1): analytic results, invariants, independent
implementations and integrator convergence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from repro.model.params import load_params
from repro.model.plant import (
    N_BASE,
    ExudynPlant,
    build_tree,
    natural_frequencies,
    platform_point_local,
    static_deflection,
)


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def tree(params):
    return build_tree(params)


def equilibrium(tree, theta):
    return np.concatenate([static_deflection(tree, theta), theta])


def test_static_sag_of_gamma_is_total_weight_over_spring_rate(params, tree):
    # Q_gamma = -m g exactly, because gamma is the first joint and vertical.
    m = (params.platform.mass + params.arm.pedestal_mass + float(np.sum(params.arm.mass)))
    expected = -m * params.gravity.g / params.platform.stiffness[0]
    for theta in (params.arm.rest_pose, np.array([0.3, 0.7, -1.2, 0.4, 0.5, 0.6])):
        gamma = static_deflection(tree, theta)[0]
        assert gamma == pytest.approx(expected, rel=1e-9)


def test_exudyn_stays_at_the_solved_equilibrium(params):
    locked = build_tree(params, locked_arm=True)
    q0 = static_deflection(locked, np.zeros(0))
    plant = ExudynPlant(params, tree=locked)
    log = plant.run(q0, np.zeros(N_BASE), 64, lambda k, t, q, qd: np.zeros(6))
    # 1 s of simulation; a wrong sag would oscillate with amplitude |error|
    assert np.max(np.abs(log.q - q0)) < 1e-9 * abs(q0[0])
    assert np.max(np.abs(log.qd)) < 1e-9


def test_held_arm_has_no_initial_acceleration(params, tree):
    q0 = equilibrium(tree, params.arm.rest_pose)
    hold = -tree.gravity_forces(q0)[N_BASE:]
    plant = ExudynPlant(params)
    log = plant.run(q0, np.zeros(tree.n), 4, lambda k, t, q, qd: hold)
    # the held arm is an unstable equilibrium (inverted forearm), but over 1/16 s round-off
    # cannot grow to anything measurable
    assert np.max(np.abs(log.q - q0)) < 1e-12


def test_kinematics_agree_with_exudyn(params, tree):
    plant = ExudynPlant(params)
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = rng.uniform(-1.0, 1.0, tree.n)
        for link in range(tree.n):
            local = rng.uniform(-0.5, 0.5, 3)
            assert np.allclose(tree.point_world(q, link, local),
                               plant.point_world(q, link, local), atol=1e-12, rtol=0)


def test_platform_points_follow_eq6(params, tree):
    """The plant's platform frame is the paper's frame {3}: world z of (Sx, 0, Sz) is eq. 6."""
    plant = ExudynPlant(params)
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = np.concatenate([rng.uniform(-0.3, 0.3, N_BASE), rng.uniform(-1, 1, 6)])
        gamma, alpha, beta = q[:N_BASE]
        sx, sz = rng.uniform(-0.6, 0.6, 2)
        eq6 = np.array([math.sin(alpha) * math.sin(beta) * sx - math.cos(alpha) * sz,
                        math.cos(beta) * sx,
                        -math.cos(alpha) * math.sin(beta) * sx - math.sin(alpha) * sz + gamma])
        local = platform_point_local(sx, sz)
        assert np.allclose(plant.point_world(q, 2, local), eq6, atol=1e-12, rtol=0)
        assert np.allclose(tree.point_world(q, 2, local), eq6, atol=1e-12, rtol=0)


def _dominant_frequency(signal: np.ndarray, dt: float) -> float:
    """Peak of the Hann-windowed, zero-padded FFT, refined by parabolic interpolation."""
    x = (signal - signal.mean()) * np.hanning(len(signal))
    n_fft = 16 * len(x)
    spec = np.abs(np.fft.rfft(x, n_fft))
    i = int(np.argmax(spec[1:])) + 1
    a, b, c = np.log(spec[i - 1: i + 2])
    shift = 0.5 * (a - c) / (a - 2 * b + c)
    return (i + shift) / (n_fft * dt)


def test_natural_frequencies_match_fft_of_free_vibration(params):
    locked = build_tree(params, locked_arm=True)
    freqs, shapes = natural_frequencies(locked)
    q0 = static_deflection(locked, np.zeros(0))
    plant = ExudynPlant(params, tree=locked, damping=False)
    dt = plant.sample_time
    n_samples = 30 * 64  # 30 s: 75-120 periods
    for f_lin, shape in zip(freqs, shapes.T, strict=True):
        # small amplitude along one mode shape: a single-frequency response
        amp = 1e-5 / np.max(np.abs(shape))
        log = plant.run(q0 + amp * shape, np.zeros(N_BASE), n_samples,
                        lambda k, t, q, qd: np.zeros(6))
        j = int(np.argmax(np.abs(shape)))
        f_fft = _dominant_frequency(log.q[:, j], dt)
        assert f_fft == pytest.approx(f_lin, rel=1e-3)
    # the frequencies of the full tree with the arm at rest are the same linearisation
    full = natural_frequencies(build_tree(params), params.arm.rest_pose)[0]
    assert np.allclose(full, freqs, rtol=1e-9)


def test_energy_is_conserved_without_damping_and_torque(params, tree):
    """With the platform's damping and the joints' friction off (the armature stays: it is
    inertia, conservative), the total energy from Pinocchio's M and potential is constant."""
    assert np.all(tree.armature[N_BASE:] > 0.1)  # the rotors' kinetic energy is in the test
    plant = ExudynPlant(params, damping=False, friction=False)
    q0 = equilibrium(tree, params.arm.rest_pose)
    qd0 = np.zeros(tree.n)
    qd0[N_BASE:] = [0.5, 0.5, -0.5, 1.0, 1.0, 1.0]  # and gravity makes the arm swing freely
    log = plant.run(q0, qd0, 640, lambda k, t, q, qd: np.zeros(6), substeps=16)
    kinetic = np.array([tree.kinetic_energy(q, qd) for q, qd in zip(log.q, log.qd, strict=True)])
    total = kinetic + np.array([tree.potential_energy(q) for q in log.q])
    assert np.max(np.abs(total - total[0])) < 1e-6 * np.max(kinetic)
    # and the damping and the friction, each on its own, dissipate energy
    for damped in (ExudynPlant(params, friction=False), ExudynPlant(params, damping=False)):
        log = damped.run(q0, qd0, 640, lambda k, t, q, qd: np.zeros(6), substeps=16)
        e_end = tree.kinetic_energy(log.q[-1], log.qd[-1]) + tree.potential_energy(log.q[-1])
        assert e_end < total[0] - 1e-3


def _servo(tree, q_ref):
    """A sampled computed-torque-like servo: torque jumps at every sample, as the real loop."""

    def on_sample(k, t, q, qd):
        g = -tree.gravity_forces(q)[N_BASE:]
        m = tree.mass_matrix(q)[N_BASE:, N_BASE:]
        target = q_ref[N_BASE:] + 0.3 * math.sin(4.0 * t)
        return g + m @ (100.0 * (target - q[N_BASE:]) - 20.0 * qd[N_BASE:])

    return on_sample


def test_integrator_is_fourth_order_with_zero_order_hold(params, tree):
    # friction off: its kink at the zone's edge is not smooth, and costs RK44 its order there
    # (tests/test_motors.py shows the step converges with it)
    plant = ExudynPlant(params, friction=False)
    q0 = equilibrium(tree, params.arm.rest_pose)
    n = 64  # 1 s
    ref = plant.run(q0, np.zeros(tree.n), n, _servo(tree, q0), substeps=64).q
    errors = []
    for sub in (2, 4, 8):
        q = plant.run(q0, np.zeros(tree.n), n, _servo(tree, q0), substeps=sub).q
        errors.append(np.max(np.abs(q - ref)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.5) and np.all(orders < 4.6), (errors, orders)


def test_runs_are_bit_identical(params, tree):
    q0 = equilibrium(tree, params.arm.rest_pose)
    a = ExudynPlant(params).run(q0, np.zeros(tree.n), 64, _servo(tree, q0))
    b = ExudynPlant(params).run(q0, np.zeros(tree.n), 64, _servo(tree, q0))
    assert np.array_equal(a.q, b.q) and np.array_equal(a.qd, b.qd) and np.array_equal(a.u, b.u)


def test_stepper_driven_from_outside_is_the_run_to_the_bit(params, tree):
    # the same servo, its torque computed here between advance() calls instead of inside run's
    # callback: the same numbers (run is the stepper's loop), the torques saturated alike
    q0 = equilibrium(tree, params.arm.rest_pose)
    plant = ExudynPlant(params)
    servo = _servo(tree, q0)
    log = plant.run(q0, np.zeros(tree.n), 32, servo)
    stepper = plant.stepper(32)
    q, qd = stepper.start(q0, np.zeros(tree.n))
    qs, us = [q], []
    for k in range(32):
        us.append(stepper.hold(servo(k, k * plant.sample_time, q, qd)))
        q, qd = stepper.advance()
        qs.append(q)
    with pytest.raises(RuntimeError, match="all 32 sample periods"):
        stepper.advance()
    stepper.close()
    stepper.close()  # a second close does nothing
    assert np.array_equal(np.array(qs), log.q)
    assert np.array_equal(np.array(us), log.u[:32])
    big = plant.stepper(1)
    big.start(q0, np.zeros(tree.n))
    assert np.array_equal(big.hold(np.full(6, 1e4)), params.arm.torque_limit)
    big.close()


def test_torques_saturate_at_the_motor_limits(params, tree):
    q0 = equilibrium(tree, params.arm.rest_pose)
    log = ExudynPlant(params).run(q0, np.zeros(tree.n), 2, lambda k, t, q, qd: np.full(6, 1e4))
    assert np.array_equal(log.u[0], params.arm.torque_limit)


def test_exudyn_dynamics_agree_with_pinocchio(params, tree):
    """Exudyn's C++ kinematic tree with the armature (ObjectGenericODE2) and the joint friction
    (CoordinateSpringDamperExt) against Pinocchio's model of the same tree and the friction law:
    M, gravity, springs, damping, friction and velocity terms, at round-off."""
    plant = ExudynPlant(params)
    rng = np.random.default_rng(5)
    for _ in range(3):
        q = np.concatenate([rng.uniform(-0.05, 0.05, N_BASE), rng.uniform(-2, 2, 6)])
        m_exu, rhs_exu = plant.mass_matrix_and_forces(q, np.zeros(tree.n))
        assert np.allclose(m_exu, tree.mass_matrix(q), rtol=0, atol=1e-12)
        static = tree.gravity_forces(q) - tree.stiffness * q
        assert np.allclose(rhs_exu, static, rtol=0, atol=1e-9)
        # rates inside and outside the friction zones
        for scale in (0.02, 1.5):
            qd = rng.uniform(-scale, scale, tree.n)
            _, rhs_exu = plant.mass_matrix_and_forces(q, qd)
            expected = (static - tree.damping * qd + tree.velocity_forces(q, qd)
                        + tree.friction_forces(qd))
            assert np.allclose(rhs_exu, expected, rtol=0, atol=1e-9)


def test_pinocchio_tree_against_a_jacobian_formula(params, tree):
    """The oracle of Pinocchio's tree: M = sum m Jv'Jv + Jw' R I R' Jw + diag(armature) from
    finite-difference COM Jacobians of the tree's own kinematics (checked against Exudyn in
    test_kinematics_agree_with_exudyn), and gravity as the gradient of the potential energy."""
    rng = np.random.default_rng(8)
    q = np.concatenate([rng.uniform(-0.05, 0.05, N_BASE), rng.uniform(-2, 2, 6)])
    h = 1e-6
    m = np.diag(tree.armature)
    grad = np.empty(tree.n)
    for i in range(tree.n):
        jv = np.empty((3, tree.n))
        jw = np.empty((3, tree.n))
        for k in range(tree.n):
            e = np.zeros(tree.n)
            e[k] = h
            rp, op, _ = tree.frames(q + e)
            rm, om, _ = tree.frames(q - e)
            jv[:, k] = ((op[i] + rp[i] @ tree.coms[i]) - (om[i] + rm[i] @ tree.coms[i])) / (2 * h)
            w = (rp[i] - rm[i]) / (2 * h) @ tree.frames(q)[0][i].T
            jw[:, k] = [w[2, 1], w[0, 2], w[1, 0]]
        r = tree.frames(q)[0][i]
        m = m + tree.masses[i] * jv.T @ jv + jw.T @ r @ tree.inertias[i] @ r.T @ jw
    for k in range(tree.n):
        e = np.zeros(tree.n)
        e[k] = h
        grad[k] = (tree.potential_energy(q + e) - tree.potential_energy(q - e)) / (2 * h)
    # central differences with h = 1e-6: errors ~ 1e-9 relative
    assert np.allclose(tree.mass_matrix(q), m, rtol=0, atol=1e-7)
    assert np.allclose(tree.gravity_forces(q) - tree.stiffness * q, -grad, rtol=0, atol=1e-6)


def test_controller_model_is_the_plant_arm_on_a_fixed_base(params, tree):
    """The controller's DH model (repro.model.puma) and the plant's tree describe the same arm and
    motors: with the platform at its zero, M_theta_theta (armature included), the gravity
    torques and the friction agree."""
    from repro.model.puma import ArmModel, friction_torques, gravity_torques, mass_matrix

    model = ArmModel.from_params(params, coulomb_compensation=True)
    assert np.all(model.armature > 0.1) and np.all(model.viscous > 0.1)
    rng = np.random.default_rng(6)
    for _ in range(5):
        theta = rng.uniform(-2, 2, 6)
        q = np.concatenate([np.zeros(N_BASE), theta])
        assert np.allclose(mass_matrix(model, theta), tree.mass_matrix(q)[N_BASE:, N_BASE:],
                           rtol=0, atol=1e-12)
        assert np.allclose(gravity_torques(model, theta), -tree.gravity_forces(q)[N_BASE:],
                           rtol=0, atol=1e-11)
        qd = rng.uniform(-0.1, 0.1, tree.n)
        assert np.allclose(friction_torques(model, qd[N_BASE:]),
                           -tree.friction_forces(qd)[N_BASE:], rtol=0, atol=1e-14)
