"""The same-information bound (an LQG damper on the deflection estimate alone): the Kalman filter
against the scalar Riccati equation solved by hand, the damper's current-estimator convention,
the design model's measurement against the damper's own high-pass filter, the closed loop's
stability over the weight, its cost against every static PD feedback of eq. 13's form on the
linear model, and a short closed-loop run."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from repro.control.lqg_damper import MEASURED_STATES, LQGDamper
from repro.control.registry import damper_kind, make_damper
from repro.identify.lqg_design import (
    LinearController,
    closed_loop_radius,
    design_lqg,
    design_model,
    estimate_noise_covariance,
    expected_cost,
    highpass_coefficient,
    highpass_noise_gain,
    kalman,
    resolve_lqg,
)
from repro.identify.lqr_design import design_lqr, linearise
from repro.model.params import load_params
from repro.model.signals import Reference, SampledMeasurement


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def loop(params):
    return linearise(params)


# ---------------------------------------------------------------------------------------------
# The Kalman filter on a known case


def scalar_riccati(a: float, q: float, r: float) -> tuple[float, float]:
    """x+ = a x + w, y = x + v (E w^2 = q, E v^2 = r): the a-priori P solves
    P = a^2 P r / (P + r) + q, i.e. P^2 + (r (1 - a^2) - q) P - q r = 0 (positive root); the
    current estimator's gain is M = P / (P + r), its a-posteriori variance (1 - M) P."""
    b = r * (1 - a * a) - q
    p = (-b + math.sqrt(b * b + 4 * q * r)) / 2
    return p, p / (p + r)


@pytest.mark.parametrize("a, q, r", [(0.9, 1.0, 1.0), (0.5, 0.1, 2.0), (1.0, 1.0, 1.0)])
def test_scalar_kalman_closed_form(a: float, q: float, r: float) -> None:
    p, m = scalar_riccati(a, q, r)
    pk, mk, lk = kalman(np.array([[a]]), np.eye(1), np.eye(1), np.array([[q]]), np.array([[r]]))
    assert pk[0, 0] == pytest.approx(p, rel=1e-10)
    assert mk[0, 0] == pytest.approx(m, rel=1e-10)
    assert lk[0, 0] == pytest.approx(a * m, rel=1e-10)  # dlqe's gain is the predictor's


class _Identity:
    """A deflection reference that passes [delta; delta_dot] through (for the filter test)."""

    mode = "initial-rest"

    def reset(self) -> None: ...

    def vector(self, delta: np.ndarray, delta_dot: np.ndarray) -> np.ndarray:
        return np.concatenate([delta, delta_dot])


def test_damper_is_a_current_estimator_with_the_control_in_its_prediction() -> None:
    """Six copies of x+ = a x + b u + w, y = x + v, closed by the damper itself (u = its own
    output on joints 2, 3): its estimate's error variance is the a-posteriori (1 - M) P, not the
    a-priori P (a predictor), and its torque is -K times that estimate; an estimator that left
    b u out of its prediction would be off by the control's effect."""
    a, q, r = 0.9, 1.0, 1.0
    p, m = scalar_riccati(a, q, r)
    n = 6
    b = np.zeros((n, 2))
    b[0, 0], b[4, 1] = 1.0, 0.5
    gain = np.zeros((2, n))
    gain[0, 0], gain[1, 4] = 0.6, 0.8
    _, mk, _ = kalman(a * np.eye(n), np.eye(n), np.eye(n), q * np.eye(n), r * np.eye(n))
    damper = LQGDamper(a * np.eye(n), b, np.eye(n), gain, mk, _Identity())
    rng = np.random.default_rng(1)
    steps = 20000
    x = np.zeros(n)
    err = np.empty((steps, n))
    ref = Reference(np.zeros(6), np.zeros(6), np.zeros(6))
    zero6 = np.zeros(6)
    for k in range(steps):
        y = x + math.sqrt(r) * rng.standard_normal(n)
        u = damper.step(SampledMeasurement(0.0, zero6, zero6, y[:3], y[3:]), ref)
        x_hat = damper.estimate
        np.testing.assert_allclose(u[[1, 2]], -gain @ x_hat, rtol=1e-12, atol=1e-12)
        assert u[[0, 3, 4, 5]].tolist() == [0.0] * 4
        err[k] = x - x_hat
        x = a * x + b @ u[[1, 2]] + math.sqrt(q) * rng.standard_normal(n)
    var = np.mean(err[100:] ** 2, axis=0)
    np.testing.assert_allclose(var, (1 - m) * p, rtol=0.05)
    assert np.all(np.abs(var - p) > 0.2 * p)


# ---------------------------------------------------------------------------------------------
# The design model


def test_model_measurement_is_the_dampers_high_passed_signal(params, loop) -> None:
    """An arbitrary z sequence: the augmented model's y (noise-free) equals the damper's own
    deflection reference (high-pass, SI) applied to delta and delta_dot, sample by sample."""
    from repro.control.deflection import DeflectionReference

    md = design_model(params, loop=loop)
    assert md.mode == "high-pass" and md.n == 24
    ref = DeflectionReference("high-pass", params.damper.highpass_cutoff, loop.ts, "SI")
    assert md.highpass == pytest.approx(ref._a, rel=1e-15)
    rng = np.random.default_rng(0)
    x = np.zeros(md.n)
    x[:18] = 1e-3 * rng.standard_normal(18)
    # the filter's first output is 0: s_0 = -a C z_0 (= 0 for a run starting at rest, z_0 = 0)
    x[18:] = -md.highpass * x[list(MEASURED_STATES)]
    for _ in range(50):
        z = x[:18]
        y_model = md.c @ x
        y_ref = ref.vector(z[list(MEASURED_STATES[:3])], z[list(MEASURED_STATES[3:])])
        np.testing.assert_allclose(y_model, y_ref, rtol=1e-10, atol=1e-15)
        x = md.a @ x + md.b @ rng.standard_normal(2)


def test_noise_and_gain_shapes(params, loop) -> None:
    """The measurement noise: 1 LSB-ish per reading through A^-1 (gamma is read by sensor 3
    alone: its std is the reading's); through the high-pass 2 a^2 / (1 + a) of it. The LQR
    gain on the augmented model is the LQR's, with nothing on the filter's states."""
    from repro.model.sensors import Adc, effective_noise_std

    s = params.sensors
    cov = estimate_noise_covariance(params)
    pos = effective_noise_std(s.position_noise_std, Adc(s.adc_bits, s.position_full_scale))
    assert math.sqrt(cov[0, 0]) == pytest.approx(pos, rel=1e-12)
    md = design_model(params, loop=loop)
    a = highpass_coefficient(params.damper.highpass_cutoff, loop.ts)
    np.testing.assert_allclose(md.v_cov, highpass_noise_gain(a) * cov, rtol=1e-12)
    # the filter's squared impulse response a, a (a - 1), a^2 (a - 1), ... summed
    h = np.concatenate([[a], a ** np.arange(1, 2000) * (a - 1)])
    assert np.sum(h**2) == pytest.approx(highpass_noise_gain(a), rel=1e-12)
    d = design_lqg(params, loop=loop)
    np.testing.assert_allclose(d.gain[:, :18], design_lqr(params).gain, rtol=1e-6, atol=1e-6)
    assert np.max(np.abs(d.gain[:, 18:])) < 1e-9 * np.max(np.abs(d.gain))


def test_the_noise_gain_is_the_loops_own_high_pass_filter_s(params, loop) -> None:
    """White noise through the loop's own deflection reference (the high-pass the dampers
    read, repro.control.deflection, compiled) has 2 a^2 / (1 + a) of its variance: the sum of
    the squares of the filter's impulse response, fed through it sample by sample here, at
    the design's a (the same coefficient as the filter's)."""
    from repro.control.deflection import DeflectionReference

    cutoff = params.damper.highpass_cutoff
    a = highpass_coefficient(cutoff, loop.ts)
    ref = DeflectionReference("high-pass", cutoff, loop.ts, "SI")
    zero = np.zeros(3)
    ref(zero, zero)  # the first sample sets the zero
    response = []
    for k in range(4000):
        x = np.array([1.0, 0.0, 0.0]) if k == 0 else zero
        response.append(ref(x, zero)[0][0])
    h = np.array(response)
    assert h[0] == pytest.approx(a, rel=1e-12)
    assert np.sum(h**2) == pytest.approx(highpass_noise_gain(a), rel=1e-9)


def test_process_noise_is_the_joints_coulomb_friction(params) -> None:
    """lqg.joint_torque_noise_std is the link-side Coulomb level Tc |G| its source says."""
    arm = params.arm
    tc = (np.abs(arm.motor_coulomb_positive) + np.abs(arm.motor_coulomb_negative)) / 2
    np.testing.assert_allclose(params.lqg.joint_torque_noise_std, tc * np.abs(arm.gear_ratio),
                               rtol=5e-3)


def test_the_noise_ratio_scales_the_joint_torque_noise_and_nothing_else(params, loop) -> None:
    """lqg.noise_ratio multiplies the joints' torque std (its variance by the square), leaves the
    motion's base forces and the measurement noise as they are, and the filter's a-priori
    variance of every joint error and rate falls with it (the Riccati solution is monotone in
    the process noise)."""
    from repro.control.lqr_damper import STATE
    from repro.identify.lqg_design import motion_excitation

    assert params.lqg.noise_ratio == 1.0  # base.toml's prior: the Coulomb torque at full size
    excitation = motion_excitation(params, "T1-fast")
    std = np.asarray(params.lqg.joint_torque_noise_std)
    joints = [i for i, n in enumerate(STATE) if n.startswith("e")]
    assert len(joints) == 12
    previous = None
    for ratio in (1.0, 0.3, 0.1):
        p = params.replace(**{"lqg.noise_ratio": ratio})
        md = design_model(p, loop=loop, excitation=excitation)
        np.testing.assert_allclose(np.diag(md.w_cov)[:6], (ratio * std) ** 2, rtol=1e-12)
        np.testing.assert_array_equal(np.diag(md.w_cov)[6:], excitation**2)
        np.testing.assert_array_equal(md.v_cov, design_model(params, loop=loop).v_cov)
        var = np.diag(kalman(md.a, md.g, md.c, md.w_cov, md.v_cov)[0])[joints]
        if previous is not None:
            assert np.all(var < previous), ratio
        previous = var
    assert "joint-torque noise x 0.1" in resolve_lqg(
        params.replace(**{"lqg.noise_ratio": 0.1}))["lqg_source"]


# ---------------------------------------------------------------------------------------------
# The closed loop on the linear model


@pytest.mark.parametrize("mode", ["high-pass", "initial-rest"])
def test_lqg_closed_loop_is_stable_over_rho(params, loop, mode) -> None:
    p = params.replace(**{"damper.deflection_reference": mode})
    for rho in np.logspace(-2, 3, 6):
        d = design_lqg(p, rho=rho, loop=loop)
        assert d.closed_poles.size == 2 * d.model.n
        assert d.spectral_radius < 1.0, (rho, d.spectral_radius)
        assert closed_loop_radius(d.model, d.controller) == pytest.approx(d.spectral_radius)


def _pd_costs(params, model) -> list[float]:
    """Expected cost of u_d = -S (K_dp delta + K_dv delta_dot) on joints 2, 3 (S: rows 2 and 3
    of eq. 15, both signs), K_dp, K_dv on log grids with 0, fed the model's measurement."""
    rows = np.asarray(params.damper.paper_sign_matrix, dtype=float)[1:3]
    costs = []
    for sign in (1.0, -1.0):
        for kdp in [0.0, *np.logspace(-1, 4, 11)]:       # N m / m or N m / rad
            for kdv in [0.0, *np.logspace(-2, 3, 11)]:   # N m s / m or N m s / rad
                gain = sign * rows * np.array([kdp] * 3 + [kdv] * 3)
                costs.append(expected_cost(model, LinearController.static(gain)))
    return costs


@pytest.mark.parametrize("mode, rho", [("high-pass", 1.0), ("high-pass", 1000.0),
                                       ("initial-rest", 1.0)])
def test_lqg_beats_every_static_pd(params, loop, mode, rho) -> None:
    p = params.replace(**{"damper.deflection_reference": mode})
    d = design_lqg(p, rho=rho, loop=loop)
    lqg = expected_cost(d.model, d.controller)
    pd = [c for c in _pd_costs(p, d.model) if math.isfinite(c)]
    assert len(pd) > 100  # most of the grid is stable: the comparison is not vacuous
    assert lqg <= min(pd) * (1 + 1e-9), (lqg, min(pd))
    # and it is a real gain: below the undamped loop's cost
    assert lqg < expected_cost(d.model, LinearController.static(np.zeros((2, 6))))


# ---------------------------------------------------------------------------------------------
# The damper in the loop


def test_registry_and_run_config(params) -> None:
    from pathlib import Path

    from repro.runs.experiment import Experiment, RunSpec, run_config

    kind = damper_kind("lqg")
    assert kind.design == ("lqg_controller",) and not kind.uses_sign_matrix
    with pytest.raises(ValueError, match="lqg_controller"):
        make_damper(params, "lqg")
    exp = Experiment("t", Path(__file__), 0, "t", params, ())
    config = run_config(exp, RunSpec("l", "lqg", 0.0, 0.0, "T1-fast", 1.0, 3, "test"))
    design = config["design"]
    json.dumps(design)  # plain lists: the store hashes and keeps it
    assert "sign_matrix" not in design and "LQG" in design["lqg_source"]
    assert isinstance(make_damper(params, "lqg", design=design), LQGDamper)
    other = params.replace(**{"damper.deflection_reference": "initial-rest"})
    with pytest.raises(ValueError, match="deflection reference"):
        make_damper(other, "lqg", design=design)


def test_short_t1_fast_run(params) -> None:
    """3 s of T1-fast with the LQG: "ok", u_d on joints 2 and 3 only and not zero."""
    from repro.loop.simulate import simulate
    from repro.loop.trajectories import make_trajectory

    damper = make_damper(params, "lqg", design=resolve_lqg(params))
    r = simulate(params, make_trajectory(params, "T1-fast"), 3.0, damper=damper)
    assert r.status == "ok", r.reason
    assert np.all(r.u_d[:, [0, 3, 4, 5]] == 0.0)
    assert np.all(np.max(np.abs(r.u_d[:, [1, 2]]), axis=0) > 1e-3)


# ---------------------------------------------------------------------------------------------
# The motion's excitation of the base (issue 32 item 3)


def test_the_motions_excitation_is_the_base_rows_of_inverse_dynamics(params):
    """An independent implementation: Pinocchio's recursive Newton-Euler algorithm (RNEA) gives
    M q_dd + C q_d - gravity in one pass; its base rows along the reference, the base held at
    rest, have the standard deviation motion_excitation computes from CRBA and the Coriolis
    and gravity terms separately. A run at rest has none."""
    import pinocchio as pin

    from repro.identify.lqg_design import motion_excitation
    from repro.loop.trajectories import make_trajectory, sample
    from repro.model.plant import N_BASE, build_tree

    for name in ("T1-fast", "T2"):
        got = motion_excitation(params, name)
        motion = make_trajectory(params, name)
        ts = 1.0 / params.simulation.sample_rate
        t = np.arange(0.0, motion.motion_time + ts / 2, ts)
        th, thd, thdd = sample(motion, t)
        tree = build_tree(params)
        z = np.zeros((len(t), N_BASE))
        f = np.array([pin.rnea(tree._pin, tree._data, q, qd, qdd)[:N_BASE] for q, qd, qdd in
                      zip(np.hstack([z, th]), np.hstack([z, thd]), np.hstack([z, thdd]),
                          strict=True)])
        np.testing.assert_allclose(got, f.std(axis=0), rtol=1e-9)
        # the vertical force is the arm's weight shifting and accelerating: newtons, not zero
        assert got[0] > 1.0 and np.all(got > 0)
    assert np.array_equal(motion_excitation(params, "hold"), np.zeros(3))
    assert np.array_equal(motion_excitation(params, None), np.zeros(3))


def test_with_the_motions_excitation_the_lqg_beats_every_static_gain_on_its_model(params,
                                                                                  loop):
    """The LQG is the optimal linear controller of its model: with the motion's excitation in
    it, its expected cost is below the best static output feedback's (sof, itself below every
    PD of its start grid) and below every PD of eq. 13's form, at every weight."""
    from repro.identify.lqg_design import motion_excitation
    from repro.identify.sof_design import design_sof, pd_gain

    rows = np.asarray(params.damper.paper_sign_matrix, dtype=float)[1:3]
    for name in ("T1-fast", "T2"):
        excitation = motion_excitation(params, name)
        for rho in (0.1, 10.0, 100.0):
            d = design_lqg(params, rho=rho, loop=loop, excitation=excitation)
            md = d.model
            assert md.g.shape[1] == 9 and md.w_cov.shape == (9, 9)
            lqg = expected_cost(md, d.controller)
            sof = expected_cost(md, LinearController.static(
                design_sof(params, rho=rho, loop=loop, excitation=excitation).gain))
            pds = [expected_cost(md, LinearController.static(pd_gain(sign * rows, kp, kv)))
                   for sign in (1.0, -1.0) for kp in (0.0, 10.0, 100.0, 1e3, 1e4)
                   for kv in (0.0, 1.0, 10.0, 100.0)]
            assert lqg < sof <= min(pds) + 1e-9 * abs(min(pds)), (name, rho)
    # at the search's other noise ratio too: the LQG is the optimum of the model it is given
    p = params.replace(**{"lqg.noise_ratio": 0.1})
    excitation = motion_excitation(p, "T1-fast")
    for rho in (1.0, 10.0):
        d = design_lqg(p, rho=rho, loop=loop, excitation=excitation)
        sof = design_sof(p, rho=rho, loop=loop, excitation=excitation).gain
        assert expected_cost(d.model, d.controller) < expected_cost(
            d.model, LinearController.static(sof)), rho
    # the source says what the model holds
    text = resolve_lqg(params, "T1-fast")["lqg_source"]
    assert "excitation of the base (std" in text
    assert "none (no motion)" in resolve_lqg(params)["lqg_source"]


def test_riccati_solutions_are_kept_by_their_arguments_and_handed_out_as_copies():
    """dlqr and kalman keep their results by their arguments' bytes (lqr_design.
    kept_by_arrays): the same arguments give the same numbers as computed afresh, a caller
    writing into a result does not change the next, and other arguments are solved anew."""
    import numpy as np

    from repro.identify.lqr_design import dlqr

    a = np.array([[1.0, 0.1], [0.0, 0.95]])
    b = np.array([[0.0], [0.1]])
    q, r = np.eye(2), np.array([[0.5]])
    k1, s1 = dlqr(a, b, q, r)
    fresh_k, fresh_s = dlqr.__wrapped__(a, b, q, r)
    np.testing.assert_array_equal(k1, fresh_k)
    np.testing.assert_array_equal(s1, fresh_s)
    k1[:] = 0.0                                   # the caller's copy
    k2, _ = dlqr(a, b, q, r)
    np.testing.assert_array_equal(k2, fresh_k)
    k3, _ = dlqr(a, b, q, 2.0 * r)                # another weight: another gain
    assert not np.allclose(k3, fresh_k)
    np.testing.assert_array_equal(k3, dlqr.__wrapped__(a, b, q, 2.0 * r)[0])
