"""The dampers of sections III.A and V: PD (eq. 13), the online NN, the sign matrix (eq. 14)."""

from __future__ import annotations

import numpy as np
import pytest

from repro.control.deflection import DeflectionReference
from repro.control.nn_damper import DAMPED_JOINTS, Network, NNDamper
from repro.control.pd_damper import PDDamper
from repro.control.registry import make_damper
from repro.identify.signs import identify_signs, sign_matrix
from repro.loop.simulate import simulate
from repro.loop.trajectories import Hold, bench_motion
from repro.model.params import load_params
from repro.model.plant import N_BASE, ExudynPlant
from repro.model.signals import Reference, SampledMeasurement

TS = 1.0 / 64.0
REF = Reference(np.zeros(6), np.zeros(6), np.zeros(6))


@pytest.fixture(scope="module")
def params():
    return load_params()


def meas(delta, delta_dot, t=0.0):
    return SampledMeasurement(t, np.zeros(6), np.zeros(6), np.asarray(delta, float),
                              np.asarray(delta_dot, float))


def test_backprop_gradient_matches_finite_differences():
    rng = np.random.default_rng(0)
    for activation in ("tanh", "logistic"):
        net = Network(6, 6, 2, activation, 0.7, seed=3)
        net.b1 = rng.normal(size=6)
        net.b2 = rng.normal(size=2)
        x, e = rng.normal(size=6), rng.normal(size=2)
        grad = net.output_gradient(x, e)
        w0 = net.weights()
        fd = np.empty_like(w0)
        h = 1e-6
        for i in range(len(w0)):
            for sign, store in ((1, "p"), (-1, "m")):
                w = w0.copy()
                w[i] += sign * h
                net.set_weights(w)
                y = net.forward(x)[0]
                if store == "p":
                    yp = y
                else:
                    ym = y
            fd[i] = e @ (yp - ym) / (2 * h)
        net.set_weights(w0)
        assert np.allclose(grad, fd, rtol=1e-7, atol=1e-9)


def test_train_step_is_gradient_descent_then_forward_to_the_bit():
    """The damper's fused per-sample update gives exactly the numbers of its three steps
    (output_gradient, descend, forward), for both activations, over many updates."""
    rng = np.random.default_rng(5)
    for activation in ("tanh", "logistic"):
        fused = Network(6, 6, 2, activation, 0.7, seed=4)
        plain = Network(6, 6, 2, activation, 0.7, seed=4)
        for _ in range(50):
            x, e, rate = rng.normal(size=6), rng.normal(size=2), float(rng.uniform(0, 0.1))
            y = fused.train_step(x, e, rate)
            plain.descend(rate * plain.output_gradient(x, e))
            assert np.array_equal(y, plain.forward(x)[0])
            assert np.array_equal(fused.weights(), plain.weights())


def test_one_update_lowers_j_on_a_frozen_linear_plant(params):
    """delta = delta0 + B u_d with B of known signs: one sign-based step lowers J."""
    b = np.array([[-2.0, 1.0], [-1.0, -3.0], [-0.5, 2.0]])  # d delta / d(u2, u3), 3 x 2
    signs = np.zeros((6, 6))
    signs[list(DAMPED_JOINTS), :3] = np.sign(b).T
    signs[list(DAMPED_JOINTS), 3:] = np.sign(b).T  # delta_dot has the same signs here
    nn = params.nn
    damper = NNDamper(nn, signs, DeflectionReference("initial-rest", 1.0, TS, "SI"), TS)
    x_delta = np.array([2e-3, 1e-3, -1e-3])

    def cost(net):
        x = nn.input_scale * np.concatenate([x_delta, np.zeros(3)])
        u = net.forward(x)[0]
        d = x_delta + b @ u * 1e-4
        return 0.5 * d @ (nn.k1 * d), d

    # the damper regulates delta from its first sample; start it at zero
    damper.step(meas(np.zeros(3), np.zeros(3)), REF)
    j0, d0 = cost(damper.net)
    # train on the deflection the frozen plant produces with the current weights
    damper.step(meas(d0, np.zeros(3)), REF)
    j1, _ = cost(damper.net)
    assert j1 < j0


def test_pd_torque_has_the_direction_the_sign_matrix_gives(params):
    s = np.array(params.damper.paper_sign_matrix)
    pd = PDDamper(8.0, 0.5, s, DeflectionReference("initial-rest", 1.0, TS, "SI"))
    pd.step(meas(np.zeros(3), np.zeros(3)), REF)  # zero of the sensors
    for col in range(6):
        x = np.zeros(6)
        x[col] = 1e-3
        u = pd.step(meas(x[:3], x[3:]), REF)
        gain = 8.0 if col < 3 else 0.5
        assert np.allclose(u, -gain * 1e-3 * s[:, col])
        assert np.all(u[[0, 3, 4, 5]] == 0)  # only joints 2 and 3 move (eq. 15)


def test_units_switch_scales_the_gains_by_1000(params):
    s = np.array(params.damper.paper_sign_matrix)
    a = PDDamper(4.0, 0.25, s, DeflectionReference("initial-rest", 1.0, TS, "SI"))
    b = PDDamper(4.0, 0.25, s, DeflectionReference("initial-rest", 1.0, TS, "mm-mrad"))
    for d in (a, b):
        d.step(meas(np.zeros(3), np.zeros(3)), REF)
    x = meas([1e-4, 2e-4, -3e-4], [1e-3, -2e-3, 5e-3])
    assert np.allclose(b.step(x, REF), 1000.0 * a.step(x, REF))


def test_quasi_static_treatment():
    """initial-rest regulates delta - delta(0); high-pass lets a constant offset fade and passes
    a vibration at the platform's frequency nearly unchanged."""
    rest = DeflectionReference("initial-rest", 1.0, TS, "SI")
    hp = DeflectionReference("high-pass", 1.0, TS, "SI")
    sag = np.array([-0.0166, -0.0065, -0.0084])
    offset = np.array([1e-3, 2e-3, -1e-3])
    assert np.allclose(rest(sag, np.zeros(3))[0], 0.0)
    assert np.allclose(rest(sag + offset, np.zeros(3))[0], offset)
    hp(sag, np.zeros(3))
    for _ in range(640):  # 10 s of a constant quasi-static offset
        y, _ = hp(sag + offset, np.zeros(3))
    assert np.max(np.abs(y)) < 1e-6 * np.max(np.abs(offset)) * 1e3
    # a 2.5 Hz vibration keeps most of its amplitude: the discrete first-order high-pass
    # H(z) = a (1 - 1/z) / (1 - a/z), a = tau / (tau + Ts), has |H| = 0.89 there
    tau = 1.0 / (2 * np.pi * 1.0)
    a = tau / (tau + TS)
    z = np.exp(1j * 2 * np.pi * 2.5 * TS)
    gain = abs(a * (1 - 1 / z) / (1 - a / z))
    assert 0.85 < gain < 0.95
    hp.reset()
    t = np.arange(0, 10, TS)
    out = np.array([hp(sag + 1e-3 * np.sin(2 * np.pi * 2.5 * ti) * np.ones(3),
                       np.zeros(3))[0][0] for ti in t])
    amplitude = np.max(np.abs(out[t > 5]))
    assert amplitude == pytest.approx(1e-3 * gain, rel=0.01)


def test_zero_order_hold_torques_change_only_at_samples(params):
    plant = ExudynPlant(params)
    seen = []
    q0 = np.concatenate([np.zeros(N_BASE), params.arm.rest_pose])
    rng = np.random.default_rng(1)
    plant.run(q0, np.zeros(plant.n), 8, lambda k, t, q, qd: rng.uniform(-1, 1, 6),
              on_step=lambda t, f: seen.append((t, f[N_BASE:].copy())))
    assert len(seen) == 8 * params.simulation.substeps
    for i in range(1, len(seen)):
        at_sample = abs(seen[i][0] / TS - round(seen[i][0] / TS)) < 1e-9
        same = np.array_equal(seen[i][1], seen[i - 1][1])
        assert same != at_sample  # constant within a sample, new at every sample


def test_identified_signs_are_stable_under_halving_the_pulse(params):
    full = identify_signs(params)
    half = identify_signs(params, pulse_scale=0.5)
    assert np.array_equal(full.matrix, half.matrix)
    assert np.array_equal(full.quasi_static, half.quasi_static)
    # joints 2 and 3 respond; the used matrix keeps only their rows (section V)
    assert np.all(full.used[[0, 3, 4, 5]] == 0)
    assert np.all(np.abs(full.used[list(DAMPED_JOINTS)]) == 1)
    # the vertical deflection does not change quasi-statically: the weight is the same
    assert np.all(full.quasi_static[:, 0] == 0)


def test_sign_source_switch(params):
    paper = params.replace(**{"damper.sign_source": "paper"})
    assert np.array_equal(sign_matrix(paper), params.damper.paper_sign_matrix)
    assert np.array_equal(sign_matrix(params), identify_signs(params).used)


def test_an_unstable_gain_gives_status_unstable_not_an_exception(params):
    hot = params.replace(**{"damper.delta_units": "mm-mrad", "damper.kdp": 20.0})
    r = simulate(hot, bench_motion(hot), 4.0, damper=make_damper(hot, "pd", sign_matrix(hot)))
    assert r.status == "unstable"
    assert "beyond" in r.reason and r.stop_time < 4.0
    assert len(r.t) == len(r.u_d) == len(r.delta_hat)


def test_nn_runs_are_deterministic_and_seeded(params):
    def run(p):
        d = make_damper(p, "nn", sign_matrix(p))
        r = simulate(p, Hold(np.array(p.arm.rest_pose)), 1.0, damper=d,
                     disturbance=lambda t: np.array([0, 20.0 if t < 0.1 else 0, 0, 0, 0, 0]))
        return r, d.net.weights()

    (r1, w1), (r2, w2) = run(params), run(params)
    assert np.array_equal(w1, w2) and np.array_equal(r1.q, r2.q)
    r3, w3 = run(params.replace(**{"nn.seed": params.nn.seed + 1}))
    assert not np.array_equal(w1, w3)
    assert np.all(np.diff(r1.damper_state["nn_weight_norm"][1:]) != 0)  # it learns


def test_dampers_see_the_sensor_estimate_not_the_truth(params):
    """With sensor noise the damper's input differs from the true deflection; with the
    'true' switch it is the truth."""
    dist = lambda t: np.array([0, 20.0 if t < 0.1 else 0, 0, 0, 0, 0])  # noqa: E731
    hold = Hold(np.array(params.arm.rest_pose))
    r = simulate(params, hold, 1.0, damper=make_damper(params, "pd", sign_matrix(params)),
                 disturbance=dist)
    assert not np.allclose(r.delta_hat, r.delta, rtol=0, atol=1e-9)
    assert np.allclose(r.delta_hat, r.delta, rtol=0, atol=5e-4)
    truth = params.replace(**{"sensors.estimator": "true"})
    r = simulate(truth, hold, 1.0, damper=make_damper(truth, "pd", sign_matrix(truth)),
                 disturbance=dist)
    assert np.array_equal(r.delta_hat, r.delta)


def test_the_untrained_network_outputs_no_torque_and_learns_it(params):
    """nn.output_init = zero: no torque for any input before learning, and one update gives
    the output weights a non-zero gradient (the hidden weights are random)."""
    net = Network(6, 6, 2, "tanh", 0.41, seed=7, output_init="zero")
    rng = np.random.default_rng(0)
    for _ in range(5):
        assert np.array_equal(net.forward(rng.normal(0, 10, 6))[0], np.zeros(2))
    random = Network(6, 6, 2, "tanh", 0.41, seed=7, output_init="random")
    assert np.array_equal(net.w1, random.w1)  # the same hidden weights for a seed
    assert np.any(random.forward(np.ones(6))[0] != 0)
    damper = make_damper(params, "nn", sign_matrix(params))
    damper.reset()
    hold = Reference(np.zeros(6), np.zeros(6), np.zeros(6))
    u = []
    for k, delta in enumerate(([0.0, 0.0, 0.0], [1e-3, 2e-3, -1e-3], [2e-3, 1e-3, -2e-3])):
        u.append(damper.step(SampledMeasurement(t=k / 64, theta=np.zeros(6),
                                                theta_dot=np.zeros(6), delta=np.array(delta),
                                                delta_dot=np.array([0.05, -0.02, 0.03])), hold))
    assert np.array_equal(u[0], np.zeros(6))  # nothing learnt yet: no torque
    assert np.any(damper.net.w2 != 0) and np.any(u[-1] != 0)  # then it learns


def test_a_remembered_identification_is_resolved_without_pulsing_again(params, tmp_path,
                                                                       monkeypatch):
    """The pipeline's sign study hands its identification to the store's SignMatrices: the
    experiments then resolve that matrix (from memory, and a fresh object from signs/) and
    never pulse the joints a second time."""
    from repro.identify import signs as signs_module

    ident = identify_signs(params)
    matrices = signs_module.SignMatrices(tmp_path / "signs")
    matrices.remember(params, ident)

    def no_second_identification(*args, **kwargs):
        raise AssertionError("identified again")

    monkeypatch.setattr(signs_module, "identify_signs", no_second_identification)
    np.testing.assert_array_equal(matrices.matrix(params), ident.used)
    fresh = signs_module.SignMatrices(tmp_path / "signs")
    np.testing.assert_array_equal(fresh.matrix(params), ident.used)
    # another plant is not covered by it
    other = params.replace(**{"platform.mass": params.platform.mass * 1.1})
    with pytest.raises(AssertionError, match="identified again"):
        fresh.matrix(other)


@pytest.mark.parametrize("mode", ["initial-rest", "high-pass"])
@pytest.mark.parametrize("units", ["SI", "mm-mrad", "cm-deg"])
def test_deflection_reference_is_the_numpy_recursion_to_the_bit(mode, units):
    """The reference's plain-float arithmetic (issue 25) gives numpy's elementwise numbers:
    [delta; delta_dot] - zero times the scale, or the high-pass y = a ((y + x) - x_prev), for
    arrays and for lists alike."""
    from repro.control.deflection import UNIT_SCALE, DeflectionReference

    rng = np.random.default_rng(5)
    rows = rng.normal(0.0, 1e-3, (200, 6))
    rows[7] = -0.0
    ref = DeflectionReference(mode, 0.5, 1 / 64, units)
    listed = DeflectionReference(mode, 0.5, 1 / 64, units)
    scale = np.concatenate([UNIT_SCALE[units]] * 2)
    a = ref._a
    zero, prev, out = np.concatenate([rows[0, :3], np.zeros(3)]), rows[0], np.zeros(6)
    for x in rows:
        if mode == "initial-rest":
            want = (x - zero) * scale
        else:
            out = a * (out + x - prev)
            prev = x
            want = out * scale
        got = ref.vector(x[:3].copy(), x[3:].copy())
        assert got.tobytes() == want.tobytes()
        assert listed.vector(list(x[:3]), list(x[3:])).tobytes() == want.tobytes()


def test_the_identifications_code_version_reads_the_simulation_and_signs_py_only(tmp_path):
    """An edit of another module of repro.identify (the LQR design, say) identifies nothing
    again, so no PD or NN run is re-keyed; an edit of signs.py or of the simulation does."""
    import shutil

    import repro.provenance
    from repro.identify.signs import identification_code_version

    pkg = tmp_path / "repro"
    shutil.copytree(repro.provenance._PACKAGE_DIR, pkg,
                    ignore=shutil.ignore_patterns("__pycache__"))
    before = identification_code_version(pkg)
    assert before == identification_code_version()          # the copy is the package
    for name in ("identify/lqr_design.py", "identify/lqg_design.py", "studies/contest/run.py"):
        (pkg / name).write_text((pkg / name).read_text() + "\n# edited\n")
    assert identification_code_version(pkg) == before
    for name in ("identify/signs.py", "model/plant.py"):
        (pkg / name).write_text((pkg / name).read_text() + "\n# edited\n")
        assert identification_code_version(pkg) != before
        before = identification_code_version(pkg)
