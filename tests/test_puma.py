"""Tests of repro.model.puma (Pinocchio's algorithms): known PUMA 560 values and an independent
Lagrangian implementation, with and without the motors' armature and viscous friction.

The reference implementation below builds M(q) from link Jacobians and h2(q, qd) from the
Lagrangian (Christoffel symbols of dM/dq, gradient of the potential energy). The derivatives
are taken by complex step, dF/dx = Im F(x + i h) / h with h = 1e-30: no subtraction, so no
cancellation and a truncation error O(h^2) far below rounding; the reference is exact to
rounding and the comparisons can be tight.
"""

from __future__ import annotations

import numpy as np
import pytest

from repro.model.params import load_params
from repro.model.puma import (
    ArmModel,
    bias_torques,
    end_effector_position,
    forward_kinematics,
    gravity_torques,
    jacobian,
    link_transforms,
    mass_matrix,
    rnea,
)

# Corke's Puma560 (standard DH, Robotics Toolbox), with d1 = 0 as in the toolbox's model.
PUMA = dict(
    dh_a=[0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0],
    dh_d=[0.0, 0.0, 0.15005, 0.4318, 0.0, 0.0],
    dh_alpha=[np.pi / 2, 0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0.0],
    mass=[0.0, 17.4, 4.8, 0.82, 0.34, 0.09],
    com=[[0, 0, 0], [-0.3638, 0.006, 0.2275], [-0.0203, -0.0141, 0.070], [0, 0.019, 0],
         [0, 0, 0], [0, 0, 0.032]],
    inertia=[[0, 0.35, 0], [0.13, 0.524, 0.539], [0.066, 0.086, 0.0125],
             [1.8e-3, 1.3e-3, 1.8e-3], [0.3e-3, 0.4e-3, 0.3e-3], [0.15e-3, 0.15e-3, 0.04e-3]],
    g=9.81,
)
G = 9.81
CSTEP = 1e-30  # complex-step size


def puma() -> ArmModel:
    return ArmModel(**PUMA)


def random_model(seed: int) -> ArmModel:
    """Random link data without the PUMA's zeros and symmetries."""
    rng = np.random.default_rng(seed)
    mass = rng.uniform(0.5, 10.0, 6)
    # principal inertias of random boxes (so they satisfy the triangle inequality)
    sides = rng.uniform(0.05, 0.6, (6, 3)) ** 2
    inertia = mass[:, None] / 12.0 * (sides.sum(axis=1, keepdims=True) - sides)
    return ArmModel(dh_a=rng.uniform(-0.5, 0.5, 6), dh_d=rng.uniform(-0.5, 0.5, 6),
                    dh_alpha=rng.uniform(-np.pi, np.pi, 6), mass=mass,
                    com=rng.uniform(-0.3, 0.3, (6, 3)), inertia=inertia,
                    g=rng.uniform(5.0, 15.0))


def puma_with_motors() -> ArmModel:
    """Corke's Puma560 with the toolbox's motors at the link side: armature Jm G^2 and
    viscous friction B G^2 (Coulomb compensation off)."""
    gear = np.array([-62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686])
    jm = np.array([200e-6, 200e-6, 200e-6, 33e-6, 33e-6, 33e-6])
    b = np.array([1.48e-3, 0.817e-3, 1.38e-3, 71.2e-6, 82.6e-6, 36.7e-6])
    return ArmModel(**PUMA, armature=jm * gear**2, viscous=b * gear**2)


MODELS = {"puma": puma, "puma_motors": puma_with_motors, "rand1": lambda: random_model(1),
          "rand2": lambda: random_model(2), "rand3": lambda: random_model(3)}


@pytest.fixture(params=list(MODELS))
def model(request: pytest.FixtureRequest) -> ArmModel:
    return MODELS[request.param]()


def configurations(seed: int, n: int = 4) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(100 + seed)
    return [(rng.uniform(-np.pi, np.pi, 6), rng.uniform(-2, 2, 6), rng.uniform(-5, 5, 6))
            for _ in range(n)]


# ---------------------------------------------------------------------------------------------
# Independent reference (works for complex q, for complex-step derivatives)
# ---------------------------------------------------------------------------------------------

def ref_transforms(m: ArmModel, q: np.ndarray) -> list[np.ndarray]:
    """T_0 .. T_6 as the product of the four elementary DH transforms."""
    dt = np.result_type(q, float)

    def rot_z(t):
        c, s = np.cos(t), np.sin(t)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=dt)

    def rot_x(t):
        c, s = np.cos(t), np.sin(t)
        return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]], dtype=dt)

    def trans(x, z):
        t = np.eye(4, dtype=dt)
        t[0, 3], t[2, 3] = x, z
        return t

    out = [np.eye(4, dtype=dt)]
    for i in range(6):
        out.append(out[-1] @ rot_z(q[i]) @ trans(0.0, m.dh_d[i]) @ trans(m.dh_a[i], 0.0)
                   @ rot_x(m.dh_alpha[i]))
    return out


def ref_coms(m: ArmModel, q: np.ndarray) -> list[np.ndarray]:
    ts = ref_transforms(m, q)
    return [ts[i + 1][:3, :3] @ m.com[i] + ts[i + 1][:3, 3] for i in range(6)]


def ref_mass_matrix(m: ArmModel, q: np.ndarray) -> np.ndarray:
    """M = sum_i m_i Jv_i^T Jv_i + Jw_i^T R_i I_i R_i^T Jw_i (COM Jacobians)."""
    ts = ref_transforms(m, q)
    coms = ref_coms(m, q)
    mm = np.zeros((6, 6), dtype=np.result_type(q, float))
    for i in range(6):
        jv = np.zeros((3, 6), dtype=mm.dtype)
        jw = np.zeros((3, 6), dtype=mm.dtype)
        for j in range(i + 1):  # joint j+1 turns about z_j through o_j
            z, o = ts[j][:3, 2], ts[j][:3, 3]
            jv[:, j] = np.cross(z, coms[i] - o)
            jw[:, j] = z
        r = ts[i + 1][:3, :3]
        inertia = r @ np.diag(m.inertia[i]) @ r.T
        mm += m.mass[i] * jv.T @ jv + jw.T @ inertia @ jw
    return mm + np.diag(m.armature)  # the rotors turn at G theta_dot: G^2 Jm on the diagonal


def ref_potential(m: ArmModel, q: np.ndarray) -> complex:
    return sum(m.mass[i] * m.g * c[2] for i, c in enumerate(ref_coms(m, q)))


def cstep(f, q: np.ndarray, k: int) -> np.ndarray:
    """Complex-step derivative of f at q along joint k."""
    dq = np.zeros(6, dtype=complex)
    dq[k] = 1j * CSTEP
    return np.imag(f(q + dq)) / CSTEP


def ref_bias(m: ArmModel, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """h2 from the Lagrangian: h_i = sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) qd_j qd_k + dV/dq_i."""
    dm = np.array([cstep(lambda x: ref_mass_matrix(m, x), q, k) for k in range(6)])  # [k, i, j]
    coriolis = (np.einsum("kij,j,k->i", dm, qd, qd) - 0.5 * np.einsum("ijk,j,k->i", dm, qd, qd))
    grav = np.array([cstep(lambda x: ref_potential(m, x), q, k) for k in range(6)])
    return coriolis + grav + m.viscous * qd


# ---------------------------------------------------------------------------------------------
# Known values of Corke's PUMA 560
# ---------------------------------------------------------------------------------------------

def test_forward_kinematics_known_value_at_qz() -> None:
    t = forward_kinematics(puma(), np.zeros(6))
    np.testing.assert_allclose(t[:3, 3], [0.4521, -0.15005, 0.4318], rtol=0, atol=1e-12)
    # at qz the wrist frame is aligned with the base frame
    np.testing.assert_allclose(t[:3, :3], np.eye(3), rtol=0, atol=1e-12)


def test_gravity_at_qz_by_hand() -> None:
    m = puma()
    q = np.zeros(6)
    ts = ref_transforms(m, q)
    coms = ref_coms(m, q)
    tau = gravity_torques(m, q)
    for joint in (2, 3):
        # At qz, joints 2 and 3 turn about z_1 = z_2 = -y_0, so the weight -m g e_z of a COM
        # at horizontal lever arm x (along x_0, from the axis) has moment -m g x about the
        # axis; the motor must supply +m g x to hold the arm static.
        axis, origin = ts[joint - 1][:3, 2], ts[joint - 1][:3, 3]
        np.testing.assert_allclose(axis, [0.0, -1.0, 0.0], atol=1e-15)
        by_hand = sum(m.mass[i] * G * (coms[i][0] - origin[0]) for i in range(joint - 1, 6))
        assert abs(tau[joint - 1] - by_hand) <= 1e-12
    # Robotics Toolbox (no motor inertia): rne(qz, 0, 0) gives about 37.4 N m on joint 2.
    assert 37.0 < tau[1] < 37.9
    # joint 1 is vertical; at qz joints 4-6 carry no gravity moment (COMs on their axes)
    np.testing.assert_allclose(tau[[0, 3, 4, 5]], 0.0, atol=1e-12)


def test_joint1_carries_no_gravity(model: ArmModel) -> None:
    # rotation about the vertical z_0 leaves the potential energy unchanged
    for q, _, _ in configurations(7):
        assert abs(gravity_torques(model, q)[0]) <= 1e-12


# ---------------------------------------------------------------------------------------------
# Kinematics
# ---------------------------------------------------------------------------------------------

def test_link_transforms_match_reference(model: ArmModel) -> None:
    for q, _, _ in configurations(1):
        ts = link_transforms(model, q)
        assert ts.shape == (7, 4, 4)
        np.testing.assert_array_equal(ts[0], np.eye(4))
        np.testing.assert_allclose(ts, np.array(ref_transforms(model, q)), rtol=0, atol=1e-14)
        np.testing.assert_array_equal(forward_kinematics(model, q), ts[-1])
        np.testing.assert_array_equal(end_effector_position(model, q), ts[-1, :3, 3])


def test_jacobian_against_finite_differences(model: ArmModel) -> None:
    # central differences, h = 1e-6: truncation ~ h^2 |x'''| / 6 ~ 1e-13, rounding
    # ~ eps |x| / h ~ 1e-10, so 1e-7 leaves a wide margin yet catches any wrong column.
    h = 1e-6
    for q, _, _ in configurations(2):
        jac = jacobian(model, q)
        r = forward_kinematics(model, q)[:3, :3]
        for k in range(6):
            e = np.zeros(6)
            e[k] = h
            dv = (end_effector_position(model, q + e)
                  - end_effector_position(model, q - e)) / (2 * h)
            np.testing.assert_allclose(jac[:3, k], dv, rtol=0, atol=1e-7)
            # angular part: skew(w) = dR/dq R^T
            dr = (forward_kinematics(model, q + e)[:3, :3]
                  - forward_kinematics(model, q - e)[:3, :3]) / (2 * h)
            w = dr @ r.T
            np.testing.assert_allclose(jac[3:, k], [w[2, 1], w[0, 2], w[1, 0]], rtol=0, atol=1e-7)


# ---------------------------------------------------------------------------------------------
# Dynamics against the independent reference
# ---------------------------------------------------------------------------------------------

def test_mass_matrix_against_jacobian_formula(model: ArmModel) -> None:
    # both are exact up to rounding of O(1 kg m^2) sums: ~1e-15, so 1e-12 is safe but tight
    for q, _, _ in configurations(3):
        mm = mass_matrix(model, q)
        np.testing.assert_allclose(mm, ref_mass_matrix(model, q), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(mm, mm.T)
        assert np.linalg.eigvalsh(mm).min() > 0.0


def test_bias_against_lagrangian(model: ArmModel) -> None:
    # complex-step derivatives are exact to rounding: h2 is O(50 N m), observed error O(1e-13),
    # so 1e-11 is tight but safe
    for q, qd, _ in configurations(4):
        np.testing.assert_allclose(bias_torques(model, q, qd), ref_bias(model, q, qd),
                                   rtol=0, atol=1e-11)
        np.testing.assert_allclose(gravity_torques(model, q), ref_bias(model, q, np.zeros(6)),
                                   rtol=0, atol=1e-11)


def test_rnea_splits_into_mass_matrix_and_bias(model: ArmModel) -> None:
    for q, qd, qdd in configurations(5):
        tau = rnea(model, q, qd, qdd)
        np.testing.assert_allclose(tau, mass_matrix(model, q) @ qdd + bias_torques(model, q, qd),
                                   rtol=0, atol=1e-12)
        np.testing.assert_array_equal(bias_torques(model, q, qd), rnea(model, q, qd, 0 * qdd))
        np.testing.assert_array_equal(gravity_torques(model, q), rnea(model, q, 0 * qd, 0 * qdd))
        np.testing.assert_array_equal(rnea(model, q, qd, qdd), tau)  # deterministic


def test_energy_rate_identity(model: ArmModel) -> None:
    """qd' (tau - g) = d/dt (qd' M qd / 2) = qd' M qdd + qd' Mdot qd / 2 (passivity of M, C).

    Mdot = dM/dq . qd by a 6th-order central difference of mass_matrix along qd, h = 1e-3:
    truncation ~ h^6 ~ 1e-18, rounding ~ eps |M| / h ~ 1e-12, so 1e-9 is a safe bound.
    """
    h = 1e-3
    coef = {1: 45 / 60, 2: -9 / 60, 3: 1 / 60}
    for q, qd, qdd in configurations(6):
        mdot = sum(c * (mass_matrix(model, q + k * h * qd) - mass_matrix(model, q - k * h * qd))
                   for k, c in coef.items()) / h
        power = qd @ (rnea(model, q, qd, qdd) - gravity_torques(model, q) - model.viscous * qd)
        ke_rate = qd @ mass_matrix(model, q) @ qdd + 0.5 * qd @ mdot @ qd
        assert abs(power - ke_rate) <= 1e-9 * max(1.0, abs(power))


# ---------------------------------------------------------------------------------------------
# Construction
# ---------------------------------------------------------------------------------------------

def test_from_params_matches_params() -> None:
    p = load_params()
    m = ArmModel.from_params(p)
    for name in ("dh_a", "dh_d", "dh_alpha", "mass", "com", "inertia"):
        np.testing.assert_array_equal(getattr(m, name), getattr(p.arm, name))
    assert m.g == p.gravity.g
    assert m.dh_d[0] == 0.672  # base height: end effector at qz is 0.672 m above Corke's
    np.testing.assert_allclose(end_effector_position(m, np.zeros(6)),
                               [0.4521, -0.15005, 0.4318 + 0.672], rtol=0, atol=1e-12)


def test_controller_model_applies_scales() -> None:
    p = load_params()
    plant = ArmModel.from_params(p)
    ctrl = ArmModel.controller_model(p)
    ms, js = p.controller.model_mass_scale, p.controller.model_inertia_scale
    assert not np.all(ms == 1.0) and not np.all(js == 1.0)  # else this test proves nothing
    np.testing.assert_array_equal(ctrl.mass, p.arm.mass * ms)
    np.testing.assert_array_equal(ctrl.inertia, p.arm.inertia * js[:, None])
    np.testing.assert_array_equal(ctrl.com, p.arm.com)
    np.testing.assert_array_equal(ctrl.dh_d, p.arm.dh_d)
    # mass-only scaling scales gravity torques link by link; with the base file's scales
    # (link 1 massless, others 0.95) the whole vector scales by 0.95
    q = np.array([0.3, -0.4, 0.5, 0.2, -0.7, 0.1])
    only_mass = ArmModel.from_params(p, mass_scale=ms)
    np.testing.assert_array_equal(only_mass.inertia, p.arm.inertia)
    np.testing.assert_allclose(gravity_torques(only_mass, q), 0.95 * gravity_torques(plant, q),
                               rtol=0, atol=1e-12)
    assert np.abs(mass_matrix(ctrl, q) - mass_matrix(plant, q)).max() > 1e-3


def test_model_is_an_immutable_copy() -> None:
    data = {k: (np.array(v, dtype=float) if k != "g" else v) for k, v in PUMA.items()}
    m = ArmModel(**data)
    before = gravity_torques(m, np.zeros(6))
    data["mass"][1] = 100.0
    np.testing.assert_array_equal(gravity_torques(m, np.zeros(6)), before)
    with pytest.raises(ValueError):
        m.mass[1] = 100.0


def test_bad_shapes_are_rejected() -> None:
    with pytest.raises(ValueError, match="com"):
        ArmModel(**{**PUMA, "com": np.zeros((5, 3))})
    with pytest.raises(ValueError, match="q"):
        rnea(puma(), np.zeros(5), np.zeros(6), np.zeros(6))


def test_end_effector_positions_row_by_row():
    from repro.model.puma import end_effector_positions

    model = ArmModel.from_params(load_params())
    q = np.random.default_rng(4).uniform(-2.0, 2.0, (50, 6))
    one_by_one = np.array([end_effector_position(model, qi) for qi in q])
    assert np.array_equal(end_effector_positions(model, q), one_by_one)
    assert np.ptp(one_by_one, axis=0).min() > 0.1  # the poses do differ
