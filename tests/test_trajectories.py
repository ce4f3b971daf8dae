"""Tests of repro.loop.trajectories (T1, T2 of section V / Fig. 6) and the planar inverse kinematics
of repro.model.puma: rest at both ends, derivatives consistent, continuous acceleration, joint and
torque limits, the contour followed exactly, forward/inverse kinematics round trip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from repro.loop.trajectories import (
    TRAJECTORY_NAMES,
    Hold,
    MinimumJerkMoves,
    bench_motion,
    make_trajectory,
    sample,
    time_law,
    time_law_many,
)
from repro.model.params import load_params
from repro.model.puma import (
    ArmModel,
    end_effector_position,
    inverse_kinematics_xz,
    inverse_kinematics_xz_rates,
    jacobian,
    planar_position,
    rnea,
)

P = load_params()
MODEL = ArmModel.from_params(P)
MOVING = ("T1-slow", "T1-fast", "T2")


@pytest.fixture(scope="module")
def trajectories():
    return {name: make_trajectory(P, name) for name in TRAJECTORY_NAMES}


def grid(traj, rate=400.0, after=0.5):
    return np.linspace(0.0, traj.motion_time + after,
                       int((traj.motion_time + after) * rate) + 1)


def test_lookup_by_name_and_unknown_name(trajectories):
    assert set(trajectories) == {"T1-slow", "T1-fast", "T2", "hold"}
    assert isinstance(trajectories["hold"], Hold)
    with pytest.raises(ValueError, match=r"unknown trajectory 'T3' \(known: T1-slow, T1-fast, "
                                         r"T2, hold\)"):
        make_trajectory(P, "T3")


@pytest.mark.parametrize("name", TRAJECTORY_NAMES)
def test_starts_and_ends_at_rest_at_the_rest_pose(trajectories, name):
    traj = trajectories[name]
    end = traj.motion_time
    assert 0.0 <= end <= 6.0  # "a few seconds" of motion
    for t in (-1.0, 0.0, end, end + 1e-9, end + 3.0):
        ref = traj(t)
        np.testing.assert_allclose(ref.theta, P.arm.rest_pose, atol=1e-12, err_msg=f"t={t}")
        np.testing.assert_allclose(ref.theta_dot, 0.0, atol=1e-12, err_msg=f"t={t}")
        np.testing.assert_allclose(ref.theta_ddot, 0.0, atol=1e-12, err_msg=f"t={t}")


@pytest.mark.parametrize("name", MOVING)
def test_rates_are_the_derivatives_of_the_angles(trajectories, name):
    traj = trajectories[name]
    t = np.linspace(0.01, traj.motion_time - 0.01, 97)
    h = 1e-5
    th_p, thd_p, _ = sample(traj, t + h)
    th_m, thd_m, _ = sample(traj, t - h)
    _, thd, thdd = sample(traj, t)
    # central differences: error O(h^2 * third derivative) ~ 1e-9, rounding ~ 1e-11
    np.testing.assert_allclose((th_p - th_m) / (2 * h), thd, atol=1e-6)
    np.testing.assert_allclose((thd_p - thd_m) / (2 * h), thdd, atol=1e-5)


@pytest.mark.parametrize("name", MOVING)
def test_minimum_jerk_acceleration_is_continuous(name):
    traj = make_trajectory(P.replace(**{"trajectories.profile": "minimum-jerk"}), name)
    t = grid(traj, rate=2000.0)
    _, _, thdd = sample(traj, t)
    # a bounded jerk changes the acceleration by at most jerk * dt between samples; a jump of
    # even 0.1 rad/s^2 (e.g. a segment ending with non-zero acceleration) would show
    jump = np.max(np.abs(np.diff(thdd, axis=0)))
    assert jump < 0.1, jump
    # and right at the segment boundaries of T1 and the end of T2
    for tb in np.unique(np.r_[np.cumsum(getattr(traj, "durations", [])), traj.motion_time]):
        np.testing.assert_allclose(traj(tb - 1e-9).theta_ddot, traj(tb + 1e-9).theta_ddot,
                                   atol=1e-6)


@pytest.mark.parametrize("profile", ["minimum-jerk", "trapezoidal"])
@pytest.mark.parametrize("name", MOVING)
def test_vectorised_samples_are_the_per_call_values(name, profile):
    """``samples`` (the closed loop's precomputed references, the limit check's grid) gives
    what one call per instant gives: T1 to the bit (the same operations), T2 to round-off
    (numpy's vectorised trigonometry); before, within and after the motion and at its ends."""
    traj = make_trajectory(P.replace(**{"trajectories.profile": profile}), name)
    ends = np.r_[0.0, np.cumsum(getattr(traj, "durations", [])), traj.motion_time]
    t = np.r_[-0.5, grid(traj, rate=257.0), ends, ends - 1e-9, ends + 1e-9]
    vectorised = traj.samples(t)
    per_call = [np.array([getattr(traj(float(x)), f) for x in t])
                for f in ("theta", "theta_dot", "theta_ddot")]
    for got, want in zip(vectorised, per_call, strict=True):
        assert got.shape == (len(t), 6)
        if name.startswith("T1"):
            np.testing.assert_array_equal(got, want)
        else:
            scale = max(1.0, float(np.max(np.abs(want))))
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("moves", [4, 3])
def test_the_bench_moves_and_a_hold_sampled_at_once_are_the_per_call_values(moves):
    """The bench's moves and a hold have ``samples`` too (issue 25: the loop evaluates its
    references up front), the per-call numbers to the bit, -0.0 included, at the moves'
    ends and within them."""
    bench = bench_motion(P)
    moving = MinimumJerkMoves(bench.start, np.array([0.1, -0.3, 0.2, 0.0, 0.5, -1.0]), 0.37,
                              moves)
    for traj in (bench, moving, Hold(np.array(P.arm.rest_pose))):
        ends = np.arange(6) * getattr(traj, "move_time", 0.5)
        t = np.r_[np.arange(800) / 64.0, np.linspace(0.0, 5.0, 1001), ends, ends - 1e-9,
                  ends + 1e-9]
        per_call = [np.array([getattr(traj(float(x)), f) for x in t])
                    for f in ("theta", "theta_dot", "theta_ddot")]
        for got, want in zip(traj.samples(t), per_call, strict=True):
            np.testing.assert_array_equal(got, want)
            assert np.array_equal(np.signbit(got), np.signbit(want))


@pytest.mark.parametrize("profile, blend", [("minimum-jerk", 1 / 3), ("trapezoidal", 1 / 3),
                                            ("trapezoidal", 0.5), ("trapezoidal", 0.1)])
def test_the_time_law_on_arrays_is_the_scalar_law_to_the_bit(profile, blend):
    s = np.r_[-1.0, -0.0, 0.0, 1e-300, np.linspace(0.0, 1.0, 1001), blend, 1.0 - blend,
              np.nextafter(blend, 0.0), np.nextafter(1.0 - blend, 2.0), 1.0, 1.5]
    scalar = np.array([time_law(profile, blend)(float(x)) for x in s])
    got = np.column_stack(time_law_many(profile, blend)(s))
    np.testing.assert_array_equal(got, scalar)
    assert np.array_equal(np.signbit(got), np.signbit(scalar))  # -0.0 where the scalar law has it
    with pytest.raises(ValueError, match="blend"):
        time_law_many("trapezoidal", 0.7)


@pytest.mark.parametrize("name", MOVING)
def test_inside_joint_limits(trajectories, name):
    theta, _, _ = sample(trajectories[name], grid(trajectories[name]))
    assert np.all(theta >= P.arm.joint_lower) and np.all(theta <= P.arm.joint_upper)


@pytest.mark.parametrize("name", MOVING)
def test_fixed_base_inverse_dynamics_within_torque_limits(trajectories, name):
    theta, theta_dot, theta_ddot = sample(trajectories[name], grid(trajectories[name], 200.0))
    tau = np.array([rnea(MODEL, q, qd, qdd) for q, qd, qdd in zip(theta, theta_dot, theta_ddot,
                                                                  strict=True)])
    peak = np.max(np.abs(tau), axis=0)
    assert np.all(peak < P.arm.torque_limit), (peak, P.arm.torque_limit)


def test_only_joints_2_and_3_move(trajectories):
    for name in MOVING:
        theta, _, _ = sample(trajectories[name], grid(trajectories[name], 100.0))
        others = theta[:, [0, 3, 4, 5]] - P.arm.rest_pose[[0, 3, 4, 5]]
        assert np.max(np.abs(others)) == 0.0, name
        assert np.ptp(theta[:, 1]) > 0.1 and np.ptp(theta[:, 2]) > 0.1, name


def test_fast_and_slow_t1_follow_the_same_path_at_different_speeds(trajectories):
    slow, fast = trajectories["T1-slow"], trajectories["T1-fast"]
    th_s, thd_s, _ = sample(slow, grid(slow))
    th_f, thd_f, _ = sample(fast, grid(fast))
    np.testing.assert_allclose(th_s.max(axis=0), th_f.max(axis=0), atol=1e-9)
    np.testing.assert_allclose(th_s.min(axis=0), th_f.min(axis=0), atol=1e-9)
    tr = P.trajectories
    ratio = np.abs(thd_f[:, 1:3]).max(axis=0) / np.abs(thd_s[:, 1:3]).max(axis=0)
    np.testing.assert_allclose(ratio, tr.t1_slow_move_time / tr.t1_fast_move_time, rtol=1e-3)
    assert fast.motion_time < slow.motion_time


def test_t2_end_effector_follows_a_closed_circle_from_the_rest_position(trajectories):
    traj = trajectories["T2"]
    t = grid(traj, 200.0)
    theta, theta_dot, _ = sample(traj, t)
    p = np.array([end_effector_position(MODEL, q) for q in theta])
    rest = end_effector_position(MODEL, P.arm.rest_pose)
    tr = P.trajectories
    centre = rest[[0, 2]] + tr.t2_radius * np.array([math.cos(tr.t2_centre_direction),
                                                     math.sin(tr.t2_centre_direction)])
    # forward kinematics of the joint trajectory is on the desired contour to 1e-9 m
    np.testing.assert_allclose(p[:, [0, 2]], traj.desired_xz(t), atol=1e-9)
    np.testing.assert_allclose(np.hypot(*(p[:, [0, 2]] - centre).T), tr.t2_radius, atol=1e-9)
    np.testing.assert_allclose(p[:, 1], rest[1], atol=1e-12)  # in a plane parallel to X-Z
    np.testing.assert_allclose(p[0], rest, atol=1e-12)
    np.testing.assert_allclose(p[-1], rest, atol=1e-12)
    # it goes all the way round: the angle about the centre covers 2 pi
    ang = np.unwrap(np.arctan2(p[:, 2] - centre[1], p[:, 0] - centre[0]))
    assert abs(ang[-1] - ang[0] - tr.t2_sweep) < 1e-9
    # joint rates give the contour's velocity through the arm's Jacobian
    k = len(t) // 3
    v = jacobian(MODEL, theta[k])[:3] @ theta_dot[k]
    s = t[k] / tr.t2_duration
    sdot = time_law(tr.profile, tr.trapezoid_blend)(s)[1] / tr.t2_duration
    speed = tr.t2_radius * abs(tr.t2_sweep) * sdot
    assert abs(np.linalg.norm(v) - speed) < 1e-9
    assert abs(v[1]) < 1e-12


def test_t2_rejects_open_or_unreachable_contours():
    with pytest.raises(ValueError, match="does not close"):
        make_trajectory(P.replace(**{"trajectories.t2_sweep": 3.0}), "T2")
    with pytest.raises(ValueError, match="out of reach"):
        make_trajectory(P.replace(**{"trajectories.t2_radius": 0.5,
                                     "trajectories.t2_centre_direction": 0.0}), "T2")
    with pytest.raises(ValueError, match="joint 2 leaves its limits"):
        make_trajectory(P.replace(**{"trajectories.t1_move": [0, -1.0, 0, 0, 0, 0]}), "T1-fast")


def test_ik_forward_kinematics_round_trip():
    rng = np.random.default_rng(5)
    lower, upper = P.arm.joint_lower, P.arm.joint_upper
    a3, d4 = MODEL.dh_a[2], MODEL.dh_d[3]
    phi = math.atan2(d4, a3)
    checked = 0
    for _ in range(300):
        q = rng.uniform(lower, upper)
        q[0] = 0.0
        s = math.sin(q[2] + phi)
        if abs(s) < 1e-3:  # too near the stretched/folded singularity to pick a branch
            continue
        p = end_effector_position(MODEL, q)
        t2, t3 = inverse_kinematics_xz(MODEL, p[0], p[2], elbow=1.0 if s > 0 else -1.0)
        q2 = q.copy()
        q2[1], q2[2] = t2, t3
        np.testing.assert_allclose(end_effector_position(MODEL, q2), p, atol=1e-9)
        # the same angles, up to whole turns
        np.testing.assert_allclose(np.angle(np.exp(1j * (q2[1:3] - q[1:3]))), 0.0, atol=1e-7)
        checked += 1
    assert checked > 250
    # vectorised form and the planar forward map agree with the full forward kinematics
    q = np.array([0.0, 0.3, -0.4, 0.5, 0.6, 0.7])
    x, z = planar_position(MODEL, np.array([q[1]]), np.array([q[2]]))
    p = end_effector_position(MODEL, q)
    assert abs(x[0] - p[0]) < 1e-12 and abs(z[0] - p[2]) < 1e-12


def test_ik_rates_invert_the_planar_jacobian():
    q = np.array([0.0, 0.3, -0.4, 0.0, 0.0, 0.0])
    qd = np.array([0.0, 0.7, -1.1, 0.0, 0.0, 0.0])
    qdd = np.array([0.0, -2.0, 3.0, 0.0, 0.0, 0.0])
    # end-effector velocity and acceleration by finite differences of forward kinematics
    h = 1e-5

    def pos(t):
        return end_effector_position(MODEL, q + qd * t + 0.5 * qdd * t * t)[[0, 2]]

    v = (pos(h) - pos(-h)) / (2 * h)
    a = (pos(h) - 2 * pos(0.0) + pos(-h)) / h**2
    rates, accels = inverse_kinematics_xz_rates(MODEL, q[1], q[2], v, a)
    np.testing.assert_allclose(rates, qd[1:3], atol=1e-8)
    np.testing.assert_allclose(accels, qdd[1:3], atol=1e-4)


def test_ik_errors():
    with pytest.raises(ValueError, match="out of reach"):
        inverse_kinematics_xz(MODEL, 2.0, 0.0)
    with pytest.raises(ValueError, match="singular"):
        phi = math.atan2(MODEL.dh_d[3], MODEL.dh_a[2])
        inverse_kinematics_xz_rates(MODEL, 0.2, -phi, [0.1, 0.0], [0.0, 0.0])
    other = ArmModel(dh_a=MODEL.dh_a, dh_d=MODEL.dh_d, dh_alpha=np.zeros(6), mass=MODEL.mass,
                     com=MODEL.com, inertia=MODEL.inertia, g=MODEL.g)
    with pytest.raises(ValueError, match="PUMA 560's structure"):
        inverse_kinematics_xz(other, 0.5, 1.0)


def test_existing_motions_unchanged():
    bench = bench_motion(P)
    assert isinstance(bench, MinimumJerkMoves)
    assert bench.motion_time == P.bench.moves * P.bench.move_time
    np.testing.assert_allclose(bench(0.5 * P.bench.move_time).theta,
                               P.arm.rest_pose + 0.5 * P.bench.move)
    assert Hold(np.zeros(6))(3.0).theta.tolist() == [0.0] * 6
