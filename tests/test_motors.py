"""Motors and joint friction (issue 12): armature in the plant's mass matrix, the regularised
Coulomb friction's creep and sliding, the integrator's convergence with it, and the
controller's model against the Robotics Toolbox's PUMA 560 with motors and friction."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from repro.control.computed_torque import ComputedTorque
from repro.loop.simulate import simulate
from repro.loop.trajectories import bench_motion
from repro.model.params import load_params
from repro.model.plant import N_BASE, ExudynPlant, build_tree, static_deflection
from repro.model.puma import (
    ArmModel,
    bias_torques,
    friction_torques,
    gravity_torques,
    link_side_motors,
    mass_matrix,
    rnea,
)
from repro.model.signals import Reference, SampledMeasurement


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def tree(params):
    return build_tree(params)


def test_link_side_conventions(params):
    """Armature Jm G^2, viscous B G^2, Coulomb (Tc+ - Tc-)/2 |G|, zone friction_zone / |G|."""
    a = params.arm
    m = link_side_motors(params)
    np.testing.assert_allclose(m["armature"], a.motor_inertia * a.gear_ratio ** 2, rtol=1e-15)
    np.testing.assert_allclose(m["viscous"], a.motor_viscous * a.gear_ratio ** 2, rtol=1e-15)
    np.testing.assert_allclose(m["coulomb"], 0.5 * (a.motor_coulomb_positive
                                                    - a.motor_coulomb_negative)
                               * np.abs(a.gear_ratio), rtol=1e-15)
    # joint 2's armature is Jm G^2 = 200e-6 * 107.815^2 = 2.3248 kg m^2
    assert m["armature"][1] == pytest.approx(2.32481, abs=1e-5)
    np.testing.assert_allclose(m["zone"] * np.abs(a.gear_ratio), a.friction_zone, rtol=1e-15)


def test_mass_matrix_diagonal_grows_by_exactly_the_armature(params, tree):
    """Exudyn's M (tree + ObjectGenericODE2) minus the bare tree's is diag(0, 0, 0, Jm G^2)."""
    bare = replace(tree, armature=np.zeros(tree.n))
    with_motors = ExudynPlant(params, tree=tree)
    without = ExudynPlant(params, tree=bare)
    expected = np.diag(np.concatenate([np.zeros(N_BASE), link_side_motors(params)["armature"]]))
    rng = np.random.default_rng(11)
    for _ in range(3):
        q = np.concatenate([rng.uniform(-0.05, 0.05, N_BASE), rng.uniform(-2, 2, 6)])
        m1, _ = with_motors.mass_matrix_and_forces(q, np.zeros(tree.n))
        m0, _ = without.mass_matrix_and_forces(q, np.zeros(tree.n))
        np.testing.assert_allclose(m1 - m0, expected, rtol=0, atol=1e-14)
        np.testing.assert_allclose(tree.mass_matrix(q) - bare.mass_matrix(q), expected,
                                   rtol=0, atol=1e-14)
        # and the controller's model: the same armature on its joint diagonal
        theta = q[N_BASE:]
        arm = ArmModel.from_params(params)
        rigid = ArmModel.from_params(params, armature_scale=np.zeros(6))
        np.testing.assert_allclose(mass_matrix(arm, theta) - mass_matrix(rigid, theta),
                                   expected[N_BASE:, N_BASE:], rtol=0, atol=1e-14)


def _held(params, tree, extra: np.ndarray, n_samples: int, substeps: int = 16,
          gravity: bool = True):
    """The plant from its static equilibrium at the rest pose under the constant holding
    torques plus ``extra`` (6,) N m (without gravity: from q = 0 under ``extra`` alone)."""
    theta = np.array(params.arm.rest_pose)
    if gravity:
        q0 = np.concatenate([static_deflection(tree, theta), theta])
        u = -tree.gravity_forces(q0)[N_BASE:] + extra
    else:
        q0, u = np.concatenate([np.zeros(N_BASE), theta]), extra
    log = ExudynPlant(params, gravity=gravity).run(q0, np.zeros(tree.n), n_samples,
                                                   lambda k, t, q, qd: u, substeps=substeps)
    return q0, u, log


def test_a_joint_below_its_coulomb_level_creeps_no_faster_than_the_law_says(params, tree):
    """Joint 6 (the wrist roll: its link's COM is on its axis and it hardly couples to the
    platform, so the torque on it is the applied one) under half its Coulomb torque: the
    friction is coulomb tanh(rate / zone) + viscous rate, so the joint creeps at the rate
    where that balances the torque, below zone atanh(1/2) = 0.55 zone, and no faster, rather
    than sticking. Gravity off, so that the other joints need no holding torques."""
    j = N_BASE + 5
    tau = 0.5 * tree.coulomb[j]
    extra = np.zeros(6)
    extra[5] = tau
    _, _, log = _held(params, tree, extra, 64, gravity=False)  # 1 s
    rate = log.qd[:, j]
    zone = tree.friction_zone[j]
    creep = brentq(lambda v: tree.coulomb[j] * math.tanh(v / zone) + tree.viscous[j] * v - tau,
                   0.0, zone)
    assert creep < math.atanh(0.5) * zone
    assert np.max(np.abs(rate)) <= math.atanh(0.5) * zone
    assert np.max(rate) <= creep * (1 + 1e-6)
    # it settles at that creep within a few of the zone's time constants (~10 ms)
    np.testing.assert_allclose(rate[8:], creep, rtol=1e-3)
    # and the other joints, under no torque, hardly move
    assert np.all(np.abs(log.qd[:, N_BASE:j]) < 1e-3 * tree.friction_zone[N_BASE:j])


def _independent_run(tree, q0: np.ndarray, u: np.ndarray, duration: float) -> np.ndarray:
    """The same motion by Pinocchio's forward dynamics (ABA, armature included) with the
    springs, damping and friction law, integrated by scipy's DOP853 at tight tolerances."""
    model = tree._pin
    data = model.createData()
    force = np.concatenate([np.zeros(N_BASE), u])

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        q, qd = x[:tree.n], x[tree.n:]
        tau = force - tree.stiffness * q - tree.damping * qd + tree.friction_forces(qd)
        return np.concatenate([qd, pin.aba(model, data, q, qd, tau)])

    sol = solve_ivp(rhs, (0.0, duration), np.concatenate([q0, np.zeros(tree.n)]),
                    method="DOP853", rtol=1e-11, atol=1e-13, max_step=1e-3,
                    t_eval=np.arange(int(round(duration * 64)) + 1) / 64.0)
    return sol.y[:tree.n].T


def test_above_its_coulomb_level_a_joint_accelerates_as_the_net_torque_says(params, tree):
    """Joint 1 under twice its Coulomb torque slides (far outside the zone) and the whole
    plant's motion agrees with an independent integration of Pinocchio's dynamics with the
    same friction law."""
    j = N_BASE
    extra = np.zeros(6)
    extra[0] = 2.0 * tree.coulomb[j]
    q0, u, log = _held(params, tree, extra, 16, substeps=256)  # 0.25 s
    assert log.qd[-1, j] > 20 * tree.friction_zone[j]
    # initial acceleration: net torque (applied minus the Coulomb level) over the joint's
    # effective inertia (the rest of the plant free): about (52 - 26) / 3.7 = 7 rad/s^2
    minv = np.linalg.inv(tree.mass_matrix(q0))
    accel = minv[j, j] * (extra[0] - tree.coulomb[j])
    assert log.qd[2, j] / log.t[2] == pytest.approx(accel, rel=0.05)
    reference = _independent_run(tree, q0, u, 0.25)
    assert np.max(np.abs(log.q - reference)) < 1e-8


def test_the_step_converges_with_friction(params):
    """The closed loop on the bench motion (joints 2 and 3 start, stop and reverse, so they
    pass through the friction law's steep part at rest): the joint angles converge as the step
    shrinks at RK44's fourth order (the smooth tanh law keeps it; a linear zone's kinks held it
    near second order), and at the base file's step they are within 1e-6 rad (a hundredth of a
    PUMA encoder count, ~1e-4 rad at the link) of a 256-step one."""
    motion = bench_motion(params)
    duration = 2.0  # the first out move and half the way back
    plant = ExudynPlant(params)
    base = params.simulation.substeps
    runs = {sub: simulate(params, motion, duration, plant=plant, substeps=sub).theta
            for sub in sorted({2, 4, 8, 16, 32, 256, base})}
    errors = {sub: float(np.max(np.abs(runs[sub] - runs[256]))) for sub in (2, 4, 8, 16, 32)}
    subs = sorted(errors)
    for a, b in zip(subs, subs[1:], strict=False):
        assert errors[b] < errors[a], errors
    # fourth order: 2^4 = 16 per halving; over 3 halvings 4096 (second order would give 64)
    assert errors[4] / errors[32] > 1000.0, errors
    assert float(np.max(np.abs(runs[base] - runs[256]))) < 1e-6


def test_the_base_step_meets_the_bench_accuracy_target(params):
    """At the base file's step the joint angles of the bench motion's four moves (3.2 s; the
    decay after them errs less) are within 1e-6 rad of a 4x finer step: issue 14's accuracy
    target, which ``repro bench`` reports over the whole 10 s (at Ts/2 the whole motion
    errs 1.18e-6 rad, at the base file's Ts/3 1.9e-7)."""
    motion = bench_motion(params)
    plant = ExudynPlant(params)
    sub = params.simulation.substeps
    coarse, fine = (simulate(params, motion, 3.5, plant=plant, substeps=s).theta
                    for s in (sub, 4 * sub))
    assert float(np.max(np.abs(coarse - fine))) <= 1e-6


# ---------------------------------------------------------------------------------------------
# The controller's model against the Robotics Toolbox for Python's Puma560
# ---------------------------------------------------------------------------------------------

# Values of roboticstoolbox-python 1.5.0 (PyPI), models.DH.Puma560() (Corke & Armstrong-Helouvry
# 1994 with Jm, G, B, Tc; d1 = 0.672 m as in base.toml), gravity [0, 0, -9.81], computed with
#   puma = rtb.models.DH.Puma560(); nc = puma.nofriction(coulomb=True, viscous=False)
#   nc.rne(Q, QD, QDD); puma.inertia(Q); puma.gravload(Q); puma.rne(Q, +-QD, QDD)
# and typed in here (the toolbox pulls in ROS and visualisation packages, too heavy for a test
# dependency). Its rne adds Jm G^2 qdd, B G^2 qd and |G| Tc(sign qd) at the link side.
Q = np.array([0.3, -0.4, 0.5, 0.2, -0.7, 0.1])
QD = np.array([0.5, -0.8, 1.1, -0.6, 0.9, -1.2])
QDD = np.array([1.0, -2.0, 1.5, 3.0, -2.5, 2.0])
RTB_RNE_VISCOUS = np.array([5.177621558391787, 18.833886855495606, 4.965678910691263,
                            0.3322965062885287, -0.028593625358514674, 0.12935433769521643])
RTB_RNE_FULL = np.array([29.90900605839179, 11.179021855495607, 12.054910510691263,
                         -0.9527186537114712, 0.6374133546414853, -0.6758486623047837])
RTB_RNE_FULL_NEG = np.array([-27.860028709559014, 47.61356668241561, -9.430419768127575,
                             1.677878461925111, -1.840586563042235, 0.9510067055508964])
RTB_GRAVLOAD = np.array([2.0870817552099037e-15, 3.4084631694020040e+01, -6.0966125472305599e-01,
                         -3.6099476403572738e-04, 1.5995733117307669e-02, 0.0])
RTB_INERTIA_DIAG = np.array([3.6528238754380178, 4.0848481941731816, 0.93813442057980023,
                             0.19251452584487563, 0.17134845165700002, 0.19410450566800005])
RTB_INERTIA_01_02_12 = np.array([0.10856926871163915, -0.13834368366018038,
                                 0.18659021790749103])


def test_controller_model_matches_the_robotics_toolbox(params):
    """Our Pinocchio model of the PUMA 560 with motors (controller side, no mismatch) against
    the Robotics Toolbox's independent implementation: inverse dynamics with armature and
    viscous friction, the mass matrix with armature, the gravity load, at round-off."""
    model = ArmModel.from_params(params)
    np.testing.assert_allclose(rnea(model, Q, QD, QDD), RTB_RNE_VISCOUS, rtol=0, atol=1e-12)
    np.testing.assert_allclose(gravity_torques(model, Q), RTB_GRAVLOAD, rtol=0, atol=1e-12)
    mm = mass_matrix(model, Q)
    np.testing.assert_allclose(np.diag(mm), RTB_INERTIA_DIAG, rtol=0, atol=1e-13)
    np.testing.assert_allclose(mm[[0, 0, 1], [1, 2, 2]], RTB_INERTIA_01_02_12, rtol=0,
                               atol=1e-13)


def test_coulomb_levels_are_the_mean_of_the_toolbox_directions(params):
    """The toolbox's Coulomb torques, rne(full) - rne(viscous only), are |G| Tc+ for a positive
    rate and |G| Tc- for a negative one; ours is their mean magnitude, in both directions."""
    model = ArmModel.from_params(params, coulomb_compensation=True)
    at_qd = RTB_RNE_FULL - RTB_RNE_VISCOUS  # |G| Tc(sign QD), Tc- < 0
    viscous = friction_torques(ArmModel.from_params(params), QD)
    rne_viscous_neg = RTB_RNE_VISCOUS - 2 * viscous  # rne is even in qd apart from friction
    at_minus_qd = RTB_RNE_FULL_NEG - rne_viscous_neg  # |G| Tc(-sign QD)
    # per joint: the level for a positive joint rate and for a negative one
    tc_up = np.where(QD > 0, at_qd, at_minus_qd)
    tc_down = np.where(QD > 0, at_minus_qd, at_qd)
    np.testing.assert_allclose(tc_up, params.arm.motor_coulomb_positive
                               * np.abs(params.arm.gear_ratio), rtol=1e-12)
    np.testing.assert_allclose(tc_down, params.arm.motor_coulomb_negative
                               * np.abs(params.arm.gear_ratio), rtol=1e-12)
    np.testing.assert_allclose(model.coulomb, 0.5 * (tc_up - tc_down), rtol=1e-12)
    # all QD are far outside the zones: full levels (tanh(10) = 1 - 4e-9), signed by the rate
    assert np.all(np.abs(QD) > 10 * model.friction_zone)
    np.testing.assert_allclose(friction_torques(model, QD) - viscous,
                               model.coulomb * np.sign(QD), rtol=5e-9)


def test_coulomb_compensation_is_a_switch_off_by_default(params):
    assert params.controller.coulomb_compensation == "off"
    off = ComputedTorque.from_params(params)
    on = ComputedTorque.from_params(params.replace(**{"controller.coulomb_compensation": "on"}))
    assert not off.model.coulomb_compensation and on.model.coulomb_compensation
    meas = SampledMeasurement(0.0, Q, QD)
    ref = Reference(Q, QD, QDD)
    # QD is 10 zones or more from rest: the full level to tanh(10) = 1 - 4e-9
    np.testing.assert_allclose(on.step(meas, ref) - off.step(meas, ref),
                               on.model.coulomb * np.sign(QD), rtol=5e-9)
    # the controller's model carries armature and viscous friction with their mismatch scales
    np.testing.assert_allclose(off.model.armature, link_side_motors(params)["armature"]
                               * params.controller.model_armature_scale, rtol=1e-15)
    np.testing.assert_allclose(off.model.viscous, link_side_motors(params)["viscous"]
                               * params.controller.model_viscous_scale, rtol=1e-15)
    scaled = params.replace(**{"controller.model_armature_scale": [0.5] * 6,
                               "controller.model_viscous_scale": [2.0] * 6})
    m = ComputedTorque.from_params(scaled).model
    np.testing.assert_allclose(m.armature, 0.5 * link_side_motors(params)["armature"])
    np.testing.assert_allclose(bias_torques(m, Q, QD) - bias_torques(off.model, Q, QD),
                               off.model.viscous * QD, rtol=1e-12)


def test_servo_frequencies_tend_to_the_locked_arm_as_the_servo_stiffens(params):
    """With the arm held ever more stiffly (Kp -> large), the platform modes of the servo
    linearisation tend to those of the locked arm, with or without the armature."""
    from repro.model.plant import _platform_modes, natural_frequencies, servo_frequencies

    locked, _ = natural_frequencies(build_tree(params, locked_arm=True))
    stiff = params.replace(**{"controller.kp": [1e7] * 6})
    for armature in (True, False):
        freqs = _platform_modes(*servo_frequencies(stiff, armature=armature))
        np.testing.assert_allclose(freqs, locked, rtol=1e-4)
    # at the base file's Kp the arm is not rigid on the platform and the armature matters
    soft = _platform_modes(*servo_frequencies(params))
    rigid = _platform_modes(*servo_frequencies(params, armature=False))
    assert np.all(np.abs(soft - locked) > 1e-2) and np.all(np.abs(soft - rigid) > 1e-2)
