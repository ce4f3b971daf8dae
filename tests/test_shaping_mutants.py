"""Tests that kill the surviving mutants of ``repro/loop/shaping.py`` (issue 35 item 2).

They pin what ``tests/test_shaping.py`` leaves loose: the argument checks and their messages,
the defaults and names, the residual formula for every shaper against the simulated step, the
convolution's merging of coincident impulses (ZV convolved with itself is ZVD), the undamped EI
band in closed form, the design by kind on the first of several modes, and the shaped
trajectory against a base whose sum is known at every time. The equivalent mutants left are
listed in README.md ("Mutation testing").
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from repro.loop import shaping as sh
from repro.model.signals import Reference

F0 = 2.52  # Hz, about the platform's lowest mode


def step_residual(shaper: sh.Shaper, f: float, zeta: float) -> float:
    """Residual vibration of one damped mode (f Hz, damping zeta) after the shaped unit step
    against the unshaped step's, from the step response 1 - exp(-zeta w t)(cos wd t +
    zeta w / wd sin wd t) superposed over the impulses (as tests/test_shaping.py)."""
    w = 2 * math.pi * f
    wd = w * math.sqrt(1 - zeta * zeta)
    c = complex(1.0, -zeta * w / wd)
    total = sum(a * -c * np.exp((zeta * w - 1j * wd) * t)
                for t, a in zip(shaper.times, shaper.amplitudes, strict=True))
    return float(abs(total) * math.exp(-zeta * w * shaper.duration) / abs(c))


# ---------------------------------------------------------------------------------------------
# Arguments, defaults, names
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("frequency, zeta", [(0.0, 0.0), (-1.0, 0.1), (math.nan, 0.0),
                                             (F0, -0.01), (F0, 1.0), (F0, 1.5), (F0, math.nan)])
def test_a_mode_outside_its_domain_is_refused_by_every_shaper(frequency, zeta):
    """A frequency > 0 Hz and a damping ratio in [0, 1): anything else is a ValueError that
    says so (not a division by zero or a math domain error)."""
    for make in (sh.zv, sh.zvd, sh.ei):
        with pytest.raises(ValueError, match=r"need a frequency > 0 and a damping ratio in "
                                             r"\[0, 1\)"):
            make(frequency, zeta)


def test_the_domains_edges_are_accepted():
    """A frequency below 1 Hz, zeta = 0 and zeta just below 1 are valid modes."""
    assert sh.zv(0.5, 0.0).duration == pytest.approx(1.0)           # half of a 2 s period
    s = sh.zv(F0, 0.999)
    assert s.duration == pytest.approx(0.5 / (F0 * math.sqrt(1 - 0.999**2)))


def test_the_defaults_are_an_undamped_mode_and_a_5_percent_ei():
    for make in (sh.zv, sh.zvd, sh.ei):
        a, b = make(F0), make(F0, 0.0)
        np.testing.assert_array_equal(a.times, b.times)
        np.testing.assert_array_equal(a.amplitudes, b.amplitudes)
    np.testing.assert_array_equal(sh.ei(F0, 0.03).amplitudes, sh.ei(F0, 0.03, 0.05).amplitudes)
    s = sh.zvd(F0, 0.04)
    assert sh.residual(s, 2.0) == sh.residual(s, 2.0, 0.0)
    assert sh.design_shaper("ei", [F0], [0.03]).amplitudes.tolist() == \
        sh.ei(F0, 0.03, 0.05).amplitudes.tolist()


def test_each_shaper_is_named_by_its_kind():
    assert [sh.zv(F0).name, sh.zvd(F0).name, sh.ei(F0).name, sh.ei(F0, 0.05).name] == \
        ["zv", "zvd", "ei", "ei"]
    assert sh.multi_mode(np.array([F0, 3.9]), np.array([0.02, 0.03])).name == "multi"
    assert sh.convolve(sh.zv(F0)).name == "multi"
    assert sh.convolve(sh.zv(F0), name="two").name == "two"


@pytest.mark.parametrize("zeta", [0.0, 0.1])
def test_zv_and_zvd_in_closed_form(zeta):
    """K = exp(-zeta pi / sqrt(1 - zeta^2)), Td = 1 / (f sqrt(1 - zeta^2)) (Singer & Seering
    1990): ZV [1, K] / (1 + K) at [0, Td / 2]; ZVD [1, 2K, K^2] / (1 + K)^2 at [0, Td/2, Td]."""
    k = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    td = 1 / (F0 * math.sqrt(1 - zeta**2))
    np.testing.assert_allclose(sh.zv(F0, zeta).times, [0, td / 2], rtol=1e-15)
    np.testing.assert_allclose(sh.zv(F0, zeta).amplitudes, [1 / (1 + k), k / (1 + k)],
                               rtol=1e-15)
    np.testing.assert_allclose(sh.zvd(F0, zeta).times, [0, td / 2, td], rtol=1e-15)
    np.testing.assert_allclose(sh.zvd(F0, zeta).amplitudes,
                               np.array([1, 2 * k, k * k]) / (1 + k) ** 2, rtol=1e-15)


# ---------------------------------------------------------------------------------------------
# The residual, for every shaper, against the simulated step
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("zeta", [0.0, 0.05])
def test_the_residual_is_the_simulated_steps_for_every_shaper(zeta):
    """V at frequencies off the design, for ZV, ZVD, EI and a two-mode shaper (three and four
    impulses: the exponential weights each impulse by its time to the last), equals the
    simulated step's; a scalar frequency reads what the array reads at it."""
    shapers = [sh.zv(F0, zeta), sh.zvd(F0, zeta), sh.ei(F0, zeta),
               sh.multi_mode(np.array([F0, 3.9]), np.array([zeta, zeta]))]
    freqs = np.array([1.7, 2.3, 3.1, 5.0])
    for s in shapers:
        got = sh.residual(s, freqs, zeta)
        assert got.shape == (4,)
        for f, g in zip(freqs, got, strict=True):
            assert g == pytest.approx(step_residual(s, f, zeta), rel=1e-10)
            assert float(sh.residual(s, float(f), zeta)) == g
            assert float(sh.residual(s, int(f) if f == int(f) else f, zeta)) == g


# ---------------------------------------------------------------------------------------------
# Convolution
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("zeta", [0.0, 0.05])
def test_zv_convolved_with_itself_is_zvd(zeta):
    """The two middle impulses (both at Td / 2) merge into one of amplitude 2K / (1 + K)^2:
    ZV * ZV = ZVD (Singer & Seering 1990)."""
    c = sh.convolve(sh.zv(F0, zeta), sh.zv(F0, zeta))
    d = sh.zvd(F0, zeta)
    assert len(c.times) == 3
    np.testing.assert_allclose(c.times, d.times, rtol=1e-15, atol=0)
    np.testing.assert_allclose(c.amplitudes, d.amplitudes, rtol=1e-15, atol=0)


def test_impulses_merge_closer_than_a_picosecond():
    """Exact threshold on purpose: impulse times less than 1e-12 s apart merge (amplitudes
    summed); 1e-12 s apart they stay two."""
    def train(dt: float) -> sh.Shaper:
        return sh.Shaper("a", np.array([0.0, dt]), np.array([0.25, 0.75]))

    one = sh.Shaper("b", np.array([0.0]), np.array([1.0]))
    apart = sh.convolve(train(1e-12), one)
    assert apart.times.tolist() == [0.0, 1e-12] and apart.amplitudes.tolist() == [0.25, 0.75]
    merged = sh.convolve(train(0.5e-12), one)
    assert merged.times.tolist() == [0.0] and merged.amplitudes.tolist() == [1.0]


def test_a_convolution_of_one_train_is_that_train_and_mismatched_modes_are_refused():
    s = sh.zvd(F0, 0.02)
    c = sh.convolve(s)
    np.testing.assert_array_equal(c.times, s.times)
    np.testing.assert_array_equal(c.amplitudes, s.amplitudes)
    with pytest.raises(ValueError):
        sh.multi_mode(np.array([F0, 3.9]), np.array([0.02]))


# ---------------------------------------------------------------------------------------------
# EI: its tolerance's range, its band in closed form, a failed design
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("tolerance", [0.0, -0.01, 0.3 + 1e-12, 1.0, math.nan])
def test_an_ei_tolerance_outside_its_range_is_refused(tolerance):
    with pytest.raises(ValueError, match=r"EI shaper: tolerance must be in \(0, 0.3\]"):
        sh.ei(F0, 0.0, tolerance)


def test_the_ei_tolerances_upper_edge_is_accepted():
    """V = 0.3 at the design (the closed form for zeta = 0), damped too."""
    for zeta in (0.0, 0.02):
        s = sh.ei(F0, zeta, 0.3)
        assert step_residual(s, F0, zeta) == pytest.approx(0.3, abs=1e-9)


@pytest.mark.parametrize("v", [0.05, 0.2])
def test_the_undamped_ei_in_closed_form_and_its_band(v):
    """zeta = 0: A = [(1 + V)/4, (1 - V)/2, (1 + V)/4] at [0, T/2, T] (Singhose et al. 1994);
    V(f) = |(1 + V)/2 cos(pi f / f0) + (1 - V)/2|, zero where cos(pi f / f0) = -(1 - V)/(1 +
    V): at f0 x / pi and f0 (2 pi - x) / pi, x = acos(-(1 - V)/(1 + V)), the band."""
    s = sh.ei(F0, 0.0, v)
    t = 1 / F0
    np.testing.assert_allclose(s.times, [0, t / 2, t], rtol=1e-15, atol=0)
    # the closed form itself, not a solve started from it (that leaves 1 - A_1 - A_3 in the
    # middle, a rounding off (1 - V) / 2): equal to the last bit for these V
    np.testing.assert_array_equal(s.amplitudes, [(1 + v) / 4, (1 - v) / 2, (1 + v) / 4])
    x = math.acos(-(1 - v) / (1 + v))
    lo, hi = sh.ei_band(s, F0)
    assert lo == pytest.approx(F0 * x / math.pi, rel=1e-8)
    assert hi == pytest.approx(F0 * (2 * math.pi - x) / math.pi, rel=1e-8)


@pytest.mark.parametrize("zeta", [0.03, 0.1])
def test_the_damped_eis_band_is_its_two_zeros(zeta):
    """Damped: the band's ends are zeros of V to 1e-8 (the minimiser's 1e-12 Hz), one below
    and one above the design, and V there is a minimum of the fine grid."""
    s = sh.ei(F0, zeta)
    lo, hi = sh.ei_band(s, F0, zeta)
    assert 0.5 * F0 < lo < F0 < hi < 1.5 * F0
    assert sh.residual(s, np.array([lo, hi]), zeta).max() < 1e-8


@pytest.mark.parametrize("zeta", [0.03, 0.1, 0.2])
def test_a_damped_ei_meets_its_tolerance_to_rounding(zeta):
    """The solver runs to xtol = 1e-13: V at the design is the tolerance to 1e-12 (fsolve's
    default 1.5e-8 leaves up to 4e-10), below the 1e-9 the design's acceptance asks."""
    s = sh.ei(F0, zeta, 0.05)
    assert abs(float(sh.residual(s, F0, zeta)) - 0.05) < 1e-12


def test_an_ei_the_solver_cannot_meet_is_refused():
    """zeta = 0.5 with V = 0.3: the solver stops without progress; zeta = 0.58 with V = 0.25:
    it reports convergence, but off a root (its conditions met to 0.24). Either way a
    ValueError names the mode and how far its conditions are from met."""
    with pytest.raises(ValueError, match=r"EI shaper at 2.52 Hz, zeta 0.5: its conditions "
                                         r"met to .* only \(need 1e-9; the solver: The "
                                         r"iteration is not making good progress"):
        sh.ei(F0, 0.5, 0.3)
    with pytest.raises(ValueError, match=r"EI shaper at 2.52 Hz, zeta 0.58: its conditions "
                                         r"met to 2.4e-01 only \(need 1e-9; the solver: The "
                                         r"solution converged"):
        sh.ei(F0, 0.58, 0.25)


def test_a_damped_ei_without_a_positive_solution_is_refused():
    """zeta = 0.4 with V = 0.2: the solver meets the four conditions with an impulse train
    that is not positive or not ordered in time; a ValueError says so."""
    with pytest.raises(ValueError, match=r"EI shaper at 2.52 Hz, zeta 0.4: no positive "
                                         r"solution"):
        sh.ei(F0, 0.4, 0.2)


# ---------------------------------------------------------------------------------------------
# Design by kind
# ---------------------------------------------------------------------------------------------

def test_the_design_uses_the_first_mode_but_multi_uses_all():
    f, z = [F0, 3.9], [0.03, 0.05]
    assert sh.design_shaper("none", f, z) is None
    for kind, direct in (("zv", sh.zv(F0, 0.03)), ("zvd", sh.zvd(F0, 0.03)),
                         ("ei", sh.ei(F0, 0.03, 0.1))):
        got = sh.design_shaper(kind, f, z, tolerance=0.1)
        assert got.name == kind
        np.testing.assert_array_equal(got.times, direct.times)
        np.testing.assert_array_equal(got.amplitudes, direct.amplitudes)
    multi = sh.design_shaper("multi", f, z)
    want = sh.multi_mode(np.array(f), np.array(z))
    np.testing.assert_array_equal(multi.times, want.times)
    np.testing.assert_array_equal(multi.amplitudes, want.amplitudes)
    with pytest.raises(ValueError, match=r"unknown shaper 'ZV' \(known: none, zv, zvd, ei, "
                                         r"multi\)"):
        sh.design_shaper("ZV", f, z)


# ---------------------------------------------------------------------------------------------
# The shaped trajectory against a base known at every time
# ---------------------------------------------------------------------------------------------

SCALE = np.array([1.0, -2.0, 0.5, 3.0, 0.0, 1.5])   # rad / s^2, one per joint


class Parabola:
    """theta = SCALE t^2 / 2 for t >= 0 (at rest at t = 0, accelerating at SCALE), held at
    t = 0 before it; scalar calls only (no ``samples``)."""

    motion_time = 1.0

    def __call__(self, t: float) -> Reference:
        t = max(t, 0.0)
        return Reference(SCALE * t * t / 2, SCALE * t, SCALE.copy())


class VectorParabola(Parabola):
    """The same with a vectorised ``samples`` (which the shaped trajectory must use)."""

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, t: float) -> Reference:
        raise AssertionError("the vectorised samples should have been used")

    def samples(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self.calls += 1
        t = np.maximum(np.asarray(times, float), 0.0)[:, None]
        return SCALE * t * t / 2, SCALE * t * np.ones_like(t), SCALE * np.ones_like(t)


def shaped_parabola(shaper: sh.Shaper, t: float) -> tuple[np.ndarray, ...]:
    """sum_i A_i base(max(t - t_i, 0)): only the impulses already past act, each a parabola
    started at t_i; the acceleration is SCALE throughout (the base's, held before it)."""
    d = np.array([max(t - ti, 0.0) for ti in shaper.times])
    a = shaper.amplitudes
    return (SCALE * float(np.sum(a * d * d)) / 2, SCALE * float(np.sum(a * d)), SCALE * 1.0)


def test_a_shaped_parabola_sums_the_started_impulses_at_every_time():
    """ZV (zeta = 0.05, impulses at 0 and about 0.2 s): before the second impulse the shaped
    motion is A_1 of the parabola; after it the sum; rates and accelerations alike. The scalar
    call and the vectorised samples agree, with a base with and without ``samples``; the
    motion lasts the base's plus the shaper's duration."""
    s = sh.zv(F0, 0.05)
    times = np.array([0.0, 0.05, 0.1, s.times[1], 0.3, 0.9, 1.7])
    for base in (Parabola(), VectorParabola()):
        traj = sh.ShapedTrajectory(base, s)
        q, qd, qdd = traj.samples(times)
        assert q.shape == (len(times), 6)
        for i, t in enumerate(times):
            want = shaped_parabola(s, float(t))
            for got, w in zip((q[i], qd[i], qdd[i]), want, strict=True):
                np.testing.assert_allclose(got, w, rtol=1e-13, atol=1e-15)
            if isinstance(base, Parabola) and not isinstance(base, VectorParabola):
                r = traj(float(t))
                for got, w in zip((r.theta, r.theta_dot, r.theta_ddot), want, strict=True):
                    np.testing.assert_allclose(got, w, rtol=1e-13, atol=1e-15)
        assert traj.motion_time == pytest.approx(1.0 + s.duration, rel=1e-15)
    # before the second impulse: exactly A_1 of the parabola
    q, _, _ = sh.ShapedTrajectory(Parabola(), s).samples(np.array([0.1]))
    np.testing.assert_allclose(q[0], s.amplitudes[0] * SCALE * 0.01 / 2, rtol=1e-14)
    # a scalar time and a list of times are read as arrays of times
    one = sh.ShapedTrajectory(Parabola(), s).samples(0.3)
    np.testing.assert_allclose(one[0][0], shaped_parabola(s, 0.3)[0], rtol=1e-13)
    vec = VectorParabola()
    sh.ShapedTrajectory(vec, s).samples([0.1, 0.2])
    assert vec.calls == len(s.times)                       # once per impulse, vectorised


def test_an_impulse_train_of_unequal_lengths_is_refused_by_the_shaped_trajectory():
    """Two times and one amplitude: a ValueError (zip strict), not a silently dropped
    impulse, from the scalar call and the vectorised samples."""
    bad = sh.Shaper("bad", np.array([0.0, 0.2]), np.array([1.0]))
    for base in (Parabola(), VectorParabola()):
        traj = sh.ShapedTrajectory(base, bad)
        with pytest.raises(ValueError):
            traj.samples(np.array([0.5]))
    with pytest.raises(ValueError):
        sh.ShapedTrajectory(Parabola(), bad)(0.5)
