"""Input shapers against their defining properties (issue 26 item 2) and the ruckig profile
against the arm's limits (item 3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from repro.loop import shaping as sh
from repro.loop.trajectories import _check_joint_limits, make_trajectory, ruckig_limits, sample
from repro.model.params import load_params
from repro.studies.trajectory_design import peak_torque

F0 = 2.52  # Hz, about the platform's lowest mode
ZETAS = (0.0, 0.03, 0.1)


def _step_residual(shaper: sh.Shaper, f: float, zeta: float) -> float:
    """Residual vibration of a single damped mode (natural frequency f, damping zeta) after a
    shaped unit step, simulated exactly (the step response of x'' + 2 zeta w x' + w^2 x = w^2 u
    superposed over the impulses), against the unshaped step's: amplitude of the oscillation
    about the final value after the last impulse, relative."""
    w = 2 * math.pi * f
    wd = w * math.sqrt(1 - zeta * zeta)

    def phasor(t0: float) -> complex:  # the step's oscillation -exp(-zeta w t) cos(..) as a phasor
        # step response x(t) = 1 - exp(-zeta w t) (cos wd t + zeta w / wd sin wd t)
        c = complex(1.0, -zeta * w / wd)
        return -c * np.exp((zeta * w - 1j * wd) * t0)

    total = sum(a * phasor(t) for t, a in zip(shaper.times, shaper.amplitudes, strict=True))
    return float(abs(total) * math.exp(-zeta * w * shaper.duration) / abs(phasor(0.0)))


@pytest.mark.parametrize("zeta", ZETAS)
def test_zv_zvd_leave_no_residual_at_the_design_frequency(zeta: float) -> None:
    for shaper in (sh.zv(F0, zeta), sh.zvd(F0, zeta)):
        assert shaper.amplitudes.sum() == pytest.approx(1.0, abs=1e-14)
        assert np.all(shaper.amplitudes > 0)
        assert _step_residual(shaper, F0, zeta) < 1e-12
        assert sh.residual(shaper, F0, zeta) < 1e-12
    td = 1.0 / (F0 * math.sqrt(1 - zeta * zeta))
    assert sh.zv(F0, zeta).duration == pytest.approx(0.5 * td, rel=1e-14)  # half a period
    assert sh.zvd(F0, zeta).duration == pytest.approx(td, rel=1e-14)       # one period
    # ZVD's notch is flat: its derivative vanishes too, so 5 % off it leaves less than ZV
    for df in (0.95, 1.05):
        assert sh.residual(sh.zvd(F0, zeta), df * F0, zeta) < sh.residual(sh.zv(F0, zeta),
                                                                         df * F0, zeta)


def test_residual_formula_matches_the_simulated_step() -> None:
    shaper = sh.zv(F0, 0.03)
    for f in (2.0, 2.3, 3.0, 4.0):
        assert sh.residual(shaper, f, 0.03) == pytest.approx(_step_residual(shaper, f, 0.03),
                                                              rel=1e-10)


@pytest.mark.parametrize("zeta", ZETAS)
def test_ei_stays_within_its_tolerance_across_its_band(zeta: float) -> None:
    v = 0.05
    shaper = sh.ei(F0, zeta, v)
    assert shaper.amplitudes.sum() == pytest.approx(1.0, abs=1e-12)
    assert _step_residual(shaper, F0, zeta) == pytest.approx(v, abs=1e-9)
    lo, hi = sh.ei_band(shaper, F0, zeta)
    assert lo < F0 < hi
    assert sh.residual(shaper, np.array([lo, hi]), zeta).max() < 1e-6  # its two zeros
    band = np.linspace(lo, hi, 4001)
    assert sh.residual(shaper, band, zeta).max() <= v + 1e-9
    # about one damped period long, as ZVD, but more insensitive: the band where V <= 5 % is
    # wider (Singhose et al. 1994: 0.40 against 0.29 of the design frequency, undamped)
    assert shaper.duration == pytest.approx(1.0 / (F0 * math.sqrt(1 - zeta**2)), rel=0.02)
    grid = np.linspace(0.5 * F0, 1.5 * F0, 20001)

    def width(s: sh.Shaper) -> float:
        ok = grid[sh.residual(s, grid, zeta) <= v]
        return float(ok.max() - ok.min()) / F0

    assert width(shaper) > 1.3 * width(sh.zvd(F0, zeta))
    if zeta == 0.0:
        assert width(shaper) == pytest.approx(0.40, abs=0.01)
        assert width(sh.zvd(F0, zeta)) == pytest.approx(0.29, abs=0.01)
    if zeta == 0.0:  # the closed form
        np.testing.assert_allclose(shaper.amplitudes, [(1 + v) / 4, (1 - v) / 2, (1 + v) / 4])


def test_multi_mode_shaper_nulls_every_design_mode() -> None:
    f = np.array([2.52, 2.62, 3.95])
    z = np.array([0.028, 0.037, 0.023])
    shaper = sh.multi_mode(f, z)
    assert shaper.amplitudes.sum() == pytest.approx(1.0, abs=1e-14)
    assert len(shaper.times) == 8
    assert shaper.duration == pytest.approx(sum(sh.zv(a, b).duration for a, b in zip(f, z,
                                                                                     strict=True)))
    for fi, zi in zip(f, z, strict=True):
        assert _step_residual(shaper, fi, zi) < 1e-12


def test_shaped_trajectory_is_the_convolution() -> None:
    params = load_params().replace(**{"trajectories.shaper": "zv"})
    plain = make_trajectory(params.replace(**{"trajectories.shaper": "none"}), "T1-fast")
    shaped = make_trajectory(params, "T1-fast")
    s = sh.zv(*(float(params.trajectories.shaper_frequencies[0]),
                float(params.trajectories.shaper_damping[0])))
    assert shaped.motion_time == pytest.approx(plain.motion_time + s.duration)
    times = np.linspace(0.0, shaped.motion_time + 0.5, 701)
    q, qd, qdd = sample(shaped, times)
    q0, qd0, qdd0 = (s.amplitudes[0] * x for x in sample(plain, times))
    q1, qd1, qdd1 = (s.amplitudes[1] * x for x in sample(plain, np.maximum(times - s.times[1],
                                                                            0.0)))
    np.testing.assert_allclose(q, q0 + q1, atol=1e-14)
    np.testing.assert_allclose(qd, qd0 + qd1, atol=1e-12)
    np.testing.assert_allclose(qdd, qdd0 + qdd1, atol=1e-10)
    # starts and ends where the designed motion does, at rest; the scalar call agrees
    np.testing.assert_allclose(q[0], plain(0.0).theta)
    np.testing.assert_allclose(q[-1], plain(plain.motion_time).theta, atol=1e-14)
    assert np.all(qd[-1] == 0.0)
    r = shaped(1.234)
    np.testing.assert_allclose(r.theta, sample(shaped, np.array([1.234]))[0][0], atol=1e-14)


@pytest.mark.parametrize("kind", ["zv", "zvd", "ei", "multi"])
def test_shaped_motions_pass_the_limit_checks(kind: str) -> None:
    params = load_params().replace(**{"trajectories.shaper": kind})
    frac = params.trajectories.design_torque_fraction
    for name in ("T1-fast", "T2"):
        motion = make_trajectory(params, name)
        _check_joint_limits(params, motion, name)
        _, fraction = peak_torque(params, name)
        assert np.max(fraction[1:3]) <= frac + 1e-3


def test_ruckig_motions_within_their_limits_and_the_torque_rule() -> None:
    base = load_params()
    params = base.replace(**{"trajectories.profile": "ruckig"})
    frac = params.trajectories.design_torque_fraction
    jt = params.trajectories.ruckig_jerk_time
    for name in ("T1-fast", "T1-slow"):
        motion = make_trajectory(params, name)
        _check_joint_limits(params, motion, name)
        lim = ruckig_limits(params, name)
        t = np.linspace(0.0, motion.motion_time, 20001)
        q, qd, qdd = sample(motion, t)
        jerk = np.diff(qdd, axis=0) / np.diff(t)[:, None]
        for j in (1, 2):
            assert np.max(np.abs(qd[:, j])) <= lim["velocity"][j] * (1 + 1e-9)
            assert np.max(np.abs(qdd[:, j])) <= lim["acceleration"][j] * (1 + 1e-9)
            assert np.max(np.abs(jerk[:, j])) <= lim["jerk"][j] * (1 + 1e-6)
        # continuous acceleration (the trapezoid's steps): no jump beyond one grid step's worth
        assert np.max(np.abs(np.diff(qdd[:, 1]))) <= lim["jerk"][1] * (t[1] - t[0]) * 1.001
        # each move lasts the trapezoid's plus about the ramp time (time-optimal: no more)
        trap = make_trajectory(base, name)
        assert 0.0 < motion.motion_time - trap.motion_time <= 2 * jt * 1.05
    for name in ("T1-fast", "T1-slow", "T2"):
        _, fraction = peak_torque(params, name)
        assert np.max(fraction[1:3]) <= frac + 1e-9
