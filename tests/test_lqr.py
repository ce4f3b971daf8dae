"""The optimal linear damper (issue 13): the discrete design against textbook cases, the
linearised plant against the simulation, its closed-loop poles, its effect on a free decay,
and the frontier study end to end on a tiny grid."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg

from repro.control.lqr_damper import INPUT_JOINTS, N_STATE, LQRDamper
from repro.control.registry import damper_kind, make_damper
from repro.identify.lqr_design import (
    design_lqr,
    dlqr,
    linearise,
    resolve_lqr,
    spectral_radius,
    weights,
)
from repro.model.params import load_params
from repro.model.plant import N_BASE


@pytest.fixture(scope="module")
def params():
    return load_params()


# ---------------------------------------------------------------------------------------------
# Textbook cases


def test_scalar_dlqr_is_the_golden_ratio() -> None:
    """x+ = x + u, Q = R = 1: the DARE P = 1 + P - P^2 / (1 + P) gives P^2 = P + 1, so
    P = (1 + sqrt 5) / 2 and K = P / (1 + P) = 1 / P."""
    k, s = dlqr(np.array([[1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[1.0]]))
    golden = (1 + math.sqrt(5)) / 2
    assert s[0, 0] == pytest.approx(golden, rel=1e-10)
    assert k[0, 0] == pytest.approx(1 / golden, rel=1e-10)


def test_double_integrator_zoh_and_dare() -> None:
    """The sampled double integrator: c2d's zoh is [[1, T], [0, 1]], [T^2/2, T]; the gain
    satisfies the DARE (residual computed here) and matches scipy's independent solver."""
    ts = 1.0 / 64.0
    sys_d = control.c2d(control.ss([[0, 1], [0, 0]], [[0], [1]], np.eye(2), 0), ts, "zoh")
    a, b = np.asarray(sys_d.A), np.asarray(sys_d.B)
    np.testing.assert_allclose(a, [[1, ts], [0, 1]], atol=1e-14)
    np.testing.assert_allclose(b, [[ts**2 / 2], [ts]], atol=1e-14)
    q, r = np.diag([1.0, 0.1]), np.array([[0.01]])
    k, s = dlqr(a, b, q, r)
    residual = a.T @ s @ a - s - a.T @ s @ b @ np.linalg.solve(r + b.T @ s @ b, b.T @ s @ a) + q
    assert np.max(np.abs(residual)) < 1e-9 * np.max(np.abs(s))
    np.testing.assert_allclose(s, scipy.linalg.solve_discrete_are(a, b, q, r), rtol=1e-8)
    np.testing.assert_allclose(k, np.linalg.solve(r + b.T @ s @ b, b.T @ s @ a), rtol=1e-8)
    assert np.max(np.abs(np.linalg.eigvals(a - b @ k))) < 1.0


# ---------------------------------------------------------------------------------------------
# The linearised plant


def test_closed_loop_poles_inside_unit_circle(params) -> None:
    for rho in (0.01, 1.0, 1000.0):
        d = design_lqr(params, rho=rho)
        assert d.gain.shape == (len(INPUT_JOINTS), N_STATE)
        assert d.spectral_radius < 1.0
        if rho >= 1.0:
            # weighing vibration at least as Bryson's rule does, the slowest decay is faster
            # than computed torque's alone (at rho = 0.01 the design is a tracking servo that
            # slows the platform's mode: repro frontier measures more vibration there)
            assert d.spectral_radius < np.max(np.abs(d.open_poles))


def test_brysons_weights_on_a_worked_example(params) -> None:
    """Q = diag(rho / s_delta^2, 1 / s_e^2, rho / s_delta_dot^2, 1 / s_e_dot^2), R =
    diag(1 / s_u^2) (the module's docstring), on scales chosen here: s_delta 0.5 (all three),
    s_e 0.1, s_delta_dot 2, s_e_dot 4, s_u 10 N m, rho 8: Q's diagonal 32 (x3), 100 (x6),
    2 (x3), 1/16 (x6); R's 1/100. rho weighs the deflections only, and R not at all."""
    p = params.replace(**{"lqr.deflection_scale": [0.5] * 3, "lqr.error_scale": [0.1] * 6,
                          "lqr.deflection_rate_scale": [2.0] * 3,
                          "lqr.error_rate_scale": [4.0] * 6, "lqr.torque_scale": [10.0] * 2})
    q, r = weights(p, rho=8.0)
    np.testing.assert_allclose(np.diag(q), [32.0] * 3 + [100.0] * 6 + [2.0] * 3 + [0.0625] * 6,
                               rtol=1e-12)
    assert np.count_nonzero(q - np.diag(np.diag(q))) == 0
    np.testing.assert_allclose(r, np.diag([0.01, 0.01]), rtol=1e-12)
    q1, r1 = weights(p, rho=1.0)
    np.testing.assert_allclose(np.diag(q)[[0, 1, 2, 9, 10, 11]],
                               8.0 * np.diag(q1)[[0, 1, 2, 9, 10, 11]], rtol=1e-12)
    np.testing.assert_array_equal(np.diag(q)[3:9], np.diag(q1)[3:9])
    np.testing.assert_array_equal(r, r1)


def test_the_designs_closed_poles_are_those_of_its_gain(params) -> None:
    """The poles a design reports are eig(A - B K) of its own gain (u_d = -K z): their
    largest modulus is :func:`spectral_radius` of the gain on the loop, computed apart, and
    the open poles are A's alone."""
    d = design_lqr(params, rho=10.0)
    assert d.spectral_radius == pytest.approx(spectral_radius(d.loop, d.gain), rel=1e-12)
    expected = np.linalg.eigvals(d.loop.a - d.loop.b @ d.gain)
    np.testing.assert_allclose(np.sort_complex(d.closed_poles), np.sort_complex(expected),
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.max(np.abs(d.open_poles)),
                               np.max(np.abs(np.linalg.eigvals(d.loop.a))), rtol=1e-12)


def test_a_design_written_into_leaves_the_next_design_as_it_was(params) -> None:
    """Two designs of the same loop and weights share one Riccati solution (kept by
    kept_by_arrays) but not its arrays: zeroing the first design's gain in place leaves the
    second's gain the first one's numbers, and the closed loop it gives stable."""
    first = design_lqr(params, rho=3.0)
    numbers = first.gain.copy()
    first.gain[:] = 0.0
    second = design_lqr(params, rho=3.0)
    np.testing.assert_array_equal(second.gain, numbers)
    assert spectral_radius(second.loop, second.gain) < 1.0


def test_rest_pose_gain_holds_at_t1_far_pose(params) -> None:
    gain = design_lqr(params, rho=1000.0).gain
    far = np.asarray(params.arm.rest_pose) + np.asarray(params.trajectories.t1_move)
    assert spectral_radius(linearise(params, far), gain) < 1.0


def test_linear_model_predicts_the_simulated_pulse_response(params) -> None:
    """A 2 N m pulse on joint 2 for one sample from rest: the discrete linear model's deflections
    match the Exudyn closed loop's (Coulomb friction off in both, its slope being outside the
    linear model) to within 1 % of the peak."""
    from repro.loop.simulate import simulate
    from repro.loop.trajectories import Hold

    p = params.replace(**{"arm.motor_coulomb_positive": [0.0] * 6,
                          "arm.motor_coulomb_negative": [0.0] * 6,
                          "sensors.estimator": "true"})
    loop = linearise(p)
    ts, n = loop.ts, 48

    def pulse(t: float) -> np.ndarray:
        u = np.zeros(6)
        u[1] = 2.0 if t < 0.5 * ts else 0.0
        return u

    r = simulate(p, Hold(np.array(p.arm.rest_pose)), n * ts, disturbance=pulse)
    z = np.zeros(N_STATE)
    predicted = []
    for k in range(n + 1):
        predicted.append(z[:N_BASE].copy())
        z = loop.a @ z + loop.b @ (np.array([2.0, 0.0]) if k == 0 else np.zeros(2))
    sim = r.delta - r.delta[0]
    peak = np.max(np.abs(sim), axis=0)
    err = np.max(np.abs(sim - np.array(predicted)), axis=0)
    assert np.all(peak > 0)
    assert np.all(err < 0.01 * peak), (err / peak)  # measured: 0.2 % of the peak


# ---------------------------------------------------------------------------------------------
# The damper in the loop


def test_registry_entry_needs_its_gain(params) -> None:
    assert damper_kind("lqr").design == ("lqr_gain",)
    with pytest.raises(ValueError, match="lqr_gain"):
        make_damper(params, "lqr")
    damper = make_damper(params, "lqr", design=resolve_lqr(params))
    assert isinstance(damper, LQRDamper)
    with pytest.raises(ValueError, match="2x18"):
        LQRDamper(np.zeros((2, 3)), damper.reference)


def test_run_config_resolves_the_gain(params) -> None:
    from pathlib import Path

    from repro.runs.experiment import Experiment, RunSpec, run_config

    exp = Experiment("t", Path(__file__), 0, "t", params, ())
    run = RunSpec("l", "lqr", 0.0, 0.0, "T1-fast", 1.0, 3, "test")
    config = run_config(exp, run)
    gain = np.array(config["design"]["lqr_gain"])
    np.testing.assert_allclose(gain, design_lqr(params).gain)
    assert "sign_matrix" not in config["design"]


def test_lqr_reduces_free_decay_vibration(params) -> None:
    """A free decay (a 40 N m, 0.125 s pulse on joint 2 at rest, the NN calibration's former
    scenario): the LQR leaves less than half the residual vibration of no damper on every
    deflection."""
    from repro.loop.simulate import simulate
    from repro.loop.trajectories import Hold
    from repro.model.plant import ExudynPlant

    window = (1.0, 6.0)  # s: after the pulse, several platform periods

    def pulse(t: float) -> np.ndarray:
        return np.array([0.0, 40.0 if t < 0.125 - 1e-12 else 0.0, 0.0, 0.0, 0.0, 0.0])

    def residual_rms(t: np.ndarray, delta: np.ndarray) -> np.ndarray:
        w = (t >= window[0]) & (t <= window[1])
        return np.sqrt(np.mean((delta[w] - delta[0]) ** 2, axis=0))

    plant = ExudynPlant(params)
    hold = Hold(np.array(params.arm.rest_pose))
    base = simulate(params, hold, window[1], plant=plant, disturbance=pulse)
    damper = make_damper(params, "lqr", design=resolve_lqr(params))
    r = simulate(params, hold, window[1], plant=plant, damper=damper, disturbance=pulse)
    assert base.status == r.status == "ok"
    ratio = residual_rms(r.t, r.delta) / residual_rms(base.t, base.delta)
    assert np.all(ratio < 0.5), ratio
    assert np.all(r.u_d[:, [0, 3, 4, 5]] == 0.0)  # joints 2 and 3 only


# ---------------------------------------------------------------------------------------------
# The frontier study


def test_frontier_end_to_end_tiny(tmp_path) -> None:
    from repro.figures.frontier import draw_frontier
    from repro.runs.store import RunStore
    from repro.studies.frontier import (
        frontier_summary,
        load_frontier_spec,
        read_frontier_table,
        run_frontier,
        share_sentence,
        summary_lines,
        write_frontier_table,
    )
    from repro.studies.sweep import load_sweep_spec

    spec = load_frontier_spec(points=2, seeds=2, duration=3.0, rho_range=(0.3, 30.0))
    assert spec.rhos == (0.3, 30.0)
    sweep = load_sweep_spec(per_decade=1, kdp_range=(1.0, 1.0), kdv_range=(1.0, 1.0),
                            duration=3.0, trajectories=["T1-fast"])
    result = run_frontier(spec, RunStore(tmp_path), sweep_spec=sweep)
    t = result.table
    assert list(t.damper).count("lqr") == 2 and list(t.damper).count("nn") == 2
    assert list(t.damper).count("pd") == 4 and list(t.damper).count("none") == 1
    write_frontier_table(result, tmp_path)
    back = read_frontier_table(tmp_path)
    assert len(back) == len(t)
    ok = back[back.status == "ok"]
    assert np.all(np.isfinite(ok.vibration_m)) and np.all(ok.dynamic_error_rad >= 0)
    assert np.all(back.radius_worst_pose[back.damper == "lqr"] < 1.0)
    s = frontier_summary(back)
    assert s.nn_seeds == 2 and math.isfinite(s.rigid_vibration)
    assert summary_lines(back)
    paths = draw_frontier(back, tmp_path / "fig", formats=("png",))
    assert paths[0].is_file()
    # the sentence repro frontier prints (REPORT.md now reads the contest instead)
    assert "vibration reduction the optimal linear damper" in share_sentence(s)
    # a second call only reads the stored runs
    again = run_frontier(spec, RunStore(tmp_path), sweep_spec=sweep)
    assert not again.report.computed and not again.sweep_report.computed


def test_frontier_reading_on_a_synthetic_table() -> None:
    """Pareto set, interpolation and the NN's share on hand-made numbers."""
    import pandas as pd

    from repro.studies.frontier import COLUMNS, frontier_summary, frontier_vibration

    def row(damper: str, vib: float, err: float, **kw: float) -> dict:
        r = dict.fromkeys(COLUMNS, math.nan)
        r.update(damper=damper, label=damper, status="ok", reason="", key="k",
                 vibration_m=vib, dynamic_error_rad=err, **kw)
        return r

    table = pd.DataFrame([row("lqr", 0.5, 1.0, rho=1), row("lqr", 0.7, 2.0, rho=2),
                          row("lqr", 0.2, 3.0, rho=3), row("none", 1.0, 4.0),
                          row("nn", 0.8, 2.0, seed=1), row("nn", 0.6, 2.0, seed=2),
                          row("pd", 0.9, 4.0, kdp=1, kdv=0)])
    assert math.isnan(frontier_vibration(table, 0.5))  # tracks better than any LQR point
    assert frontier_vibration(table, 2.0) == pytest.approx(0.35)  # (1, .5)-(3, .2); .7 dominated
    assert frontier_vibration(table, 10.0) == pytest.approx(0.2)
    s = frontier_summary(table)
    assert s.nn_vibration[0] == pytest.approx(0.7)
    assert s.nn_share == pytest.approx((1.0 - 0.7) / (1.0 - 0.35))
    assert s.pd_share == pytest.approx((1.0 - 0.9) / (1.0 - 0.2))


def test_the_frontier_share_at_its_ends() -> None:
    """A damper's share (V_rigid - V) / (V_rigid - V*): 1 on the frontier, 0 at rigid-body
    control's vibration, 1/2 half-way (exact in binary); negative above rigid's; NaN where the
    frontier gains nothing over rigid (no reduction to share) or the damper has no value."""
    from repro.studies.frontier import _share

    assert _share(1.0, 0.25, 0.25) == 1.0
    assert _share(1.0, 1.0, 0.25) == 0.0
    assert _share(1.0, 0.625, 0.25) == 0.5
    assert _share(1.0, 1.375, 0.25) == -0.5
    assert math.isnan(_share(1.0, 0.5, 1.0)) and math.isnan(_share(1.0, 0.5, 1.25))
    assert math.isnan(_share(1.0, math.nan, 0.25))
    # a property: linear in the damper's vibration between rigid's and the frontier's
    xs = [1.0 - 0.75 * k / 8 for k in range(9)]
    assert [_share(1.0, x, 0.25) for x in xs] == [k / 8 for k in range(9)]


def test_the_zero_order_hold_is_taken_at_the_loops_sample_time() -> None:
    """A property of the exact (zero-order-hold) discretisation: one sample at Ts is two at
    Ts / 2, A(Ts) = A(Ts/2)^2 and B(Ts) = (A(Ts/2) + I) B(Ts/2); and Ts is the loop's
    1 / simulation.sample_rate (64 Hz: 1/64 s; 128 Hz: 1/128 s)."""
    from repro.identify.lqr_design import sampled_plant

    base = load_params()
    assert base.simulation.sample_rate == 64.0
    one = sampled_plant(base)
    half = sampled_plant(base.replace(**{"simulation.sample_rate": 128.0}))
    assert (one.ts, half.ts) == (1 / 64, 1 / 128)
    scale = np.abs(one.ad).max()
    np.testing.assert_allclose(half.ad @ half.ad, one.ad, rtol=0, atol=1e-9 * scale)
    two_b = (half.ad + np.eye(len(half.ad))) @ half.bd
    np.testing.assert_allclose(two_b, one.bd, rtol=0, atol=1e-9 * np.abs(one.bd).max())
    assert np.abs(half.ad - one.ad).max() > 1e-3 * scale   # the step matters


@pytest.mark.parametrize("rate", [32.0, 128.0, 200.0])
def test_the_design_models_step_is_the_loops(rate) -> None:
    """The LQR's design model is sampled at the loop's rate: Ts = 1 / simulation.sample_rate
    in the sampled plant and the closed loop, and the sampled plant's poles mapped back,
    ln(z) / Ts, are the same continuous poles at every rate (the rate changes the sampling,
    not the plant)."""
    from repro.identify.lqr_design import sampled_plant

    base = load_params()
    p = base.replace(**{"simulation.sample_rate": rate})
    sp = sampled_plant(p)
    assert sp.ts == 1 / rate and linearise(p).ts == 1 / rate

    def poles(plant) -> np.ndarray:
        s = np.log(np.linalg.eigvals(plant.ad).astype(complex)) / plant.ts
        s = s[np.abs(s.imag) < math.pi / plant.ts * 0.5]   # well inside Nyquist
        return np.sort_complex(s[np.abs(s) > 1.0])         # the oscillating and damped ones

    ref = poles(sampled_plant(base))
    mine = poles(sp)
    assert len(ref) == len(mine) > 0
    np.testing.assert_allclose(mine, ref, rtol=1e-6)


def test_the_linearised_loop_is_kept_by_what_it_is_built_from():
    """linearise is kept by the plant's groups, eq. 2's, lqr.coulomb and the pose: a design
    weight does not rebuild it, a plant parameter does (and gives other numbers)."""
    from repro.identify.lqr_design import linearise
    from repro.model.params import load_params

    p = load_params()
    loop = linearise(p)
    assert linearise(p.replace(**{"lqr.rho": 7.0, "lqg.noise_ratio": 0.3})) is loop
    heavier = linearise(p.replace(**{"platform.mass": 31.0}))
    assert heavier is not loop and not np.allclose(heavier.a, loop.a)
    other_law = "zone" if p.lqr.coulomb == "off" else "off"
    assert linearise(p.replace(**{"lqr.coulomb": other_law})) is not loop


def test_each_config_gets_its_own_copy_of_a_kept_design():
    from repro.model.params import load_params
    from repro.runs.experiment import resolve_designs

    p = load_params()
    first = resolve_designs(p, ("lqr_gain",))
    second = resolve_designs(p.replace(**{"sensors.seed": 3}), ("lqr_gain",))
    assert first == second and first["lqr_gain"] is not second["lqr_gain"]
    first["lqr_gain"][0][0] = 1e9  # a caller's change reaches no other config
    assert resolve_designs(p, ("lqr_gain",))["lqr_gain"][0][0] != 1e9
    other = resolve_designs(p.replace(**{"lqr.rho": 10.0}), ("lqr_gain",))
    assert other["lqr_gain"] != second["lqr_gain"]


def test_a_design_kept_in_a_folder_is_read_back_in_a_new_process(tmp_path, monkeypatch):
    """A resumed study designs nothing twice: a design made within designs_kept_in is read
    from its folder once the process's memory of it is gone; a file cut short is designed
    again; outside the block nothing is written."""
    from repro.model import memo
    from repro.model.params import load_params
    from repro.runs import experiment

    p = load_params().replace(**{"lqr.rho": 3.0})
    with memo.disabled():  # nothing from this process's memory
        with experiment.designs_kept_in(tmp_path):
            made = experiment.resolve_designs(p, ("lqr_gain",))
        files = list(tmp_path.glob("*.pkl"))
        assert len(files) == 1
        experiment.resolve_designs(p.replace(**{"lqr.rho": 4.0}), ("lqr_gain",))
        assert len(list(tmp_path.glob("*.pkl"))) == 1  # outside the block: not kept

        def no_design(*a, **k):
            raise AssertionError("designed again")

        real = experiment._designs
        monkeypatch.setattr(experiment, "_designs", no_design)
        with experiment.designs_kept_in(tmp_path):
            assert experiment.resolve_designs(p, ("lqr_gain",)) == made
        files[0].write_bytes(files[0].read_bytes()[:20])  # cut short by a kill
        monkeypatch.setattr(experiment, "_designs", real)
        with experiment.designs_kept_in(tmp_path):
            assert experiment.resolve_designs(p, ("lqr_gain",)) == made
