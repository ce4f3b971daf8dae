"""The dampers' two learned or identified ingredients against independent oracles.

1. The sign matrix of eq. 14, identified by pulsing each joint of the simulated (Exudyn) plant,
   against the sign of the linearised response of the numpy model: from rest at the static
   equilibrium, a torque u_j on joint j accelerates the coordinates by M(q)^-1 e_j u_j, so the
   immediate d(delta)/du_j and d(delta_dot)/du_j have the signs of the deflection rows of
   column j of M^-1 (gravity and springs balance at the equilibrium; the controller has not
   reacted yet at the read time of one sample).
2. One update of the online NN (section III.A) through ``NNDamper.step`` against
   w - eta Ts dJ/dw, with dJ/dw taken by central finite differences of the paper's cost
   J = 1/2 (delta' K1 delta + delta_dot' K2 delta_dot) through the plant model the paper's
   rule assumes (delta moving with u by SGN(d delta/du)), and the network written out here
   from its definition (two layers, sigmoidal hidden units, linear outputs), not the
   implementation's backpropagation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

# The one place naming the implementation (re-point here if the package moves).
from repro.control.deflection import DeflectionReference
from repro.control.nn_damper import NNDamper
from repro.control.registry import make_damper
from repro.identify.signs import identify_signs
from repro.model.params import load_params
from repro.model.plant import build_tree, static_deflection
from repro.model.signals import Reference, SampledMeasurement

DAMPED = (1, 2)          # joints 2 and 3 (section V), 0-based
REF = Reference(np.zeros(6), np.zeros(6), np.zeros(6))


# ---------------------------------------------------------------------------------------------
# 1. sign matrix
# ---------------------------------------------------------------------------------------------

def linearised_response(params) -> np.ndarray:
    """(6, 3): d(delta_ddot)/du_j at the rest pose's static equilibrium, from M^-1."""
    tree = build_tree(params)
    theta = np.array(params.arm.rest_pose)
    q = np.concatenate([static_deflection(tree, theta), theta])
    minv = np.linalg.inv(tree.mass_matrix(q))
    return minv[:3, 3:].T


@pytest.mark.parametrize("pose", [None, [0.0, 0.5, -0.4, 0.0, 0.3, 0.0]])
def test_identified_signs_are_the_linearised_plants(pose):
    params = load_params()
    if pose is not None:
        params = params.replace(**{"arm.rest_pose": pose})
    b = linearised_response(params)
    ident = identify_signs(params)
    # entries that are structurally zero (joint 6 turns a symmetric wrist) have no sign, and
    # entries below 1e-3 of the largest (the wrist's, e.g. 9e-5 for joint 6 on the velocity
    # of tilt beta at the second pose) are within what the closed loop's own reaction during
    # the read window changes; the damped joints' rows, the ones the dampers use, are all far
    # above it (checked below)
    significant = np.abs(b) > 1e-3 * np.max(np.abs(b))
    expected = np.sign(b)
    for cols in (slice(0, 3), slice(3, 6)):       # delta, then delta_dot: the same signs
        got = ident.matrix[:, cols]
        assert np.array_equal(got[significant], expected[significant]), (got, expected)
    # the damped joints respond on every deflection, and the used matrix is their rows
    assert significant[list(DAMPED)].all()
    used = np.zeros((6, 6))
    used[list(DAMPED)] = np.concatenate([expected, expected], axis=1)[list(DAMPED)]
    assert np.array_equal(ident.used, used)


# ---------------------------------------------------------------------------------------------
# 2. one NN update
# ---------------------------------------------------------------------------------------------

def phi(net: dict[str, np.ndarray], x: np.ndarray, activation: str) -> np.ndarray:
    """The network's output W2 sigma(W1 x + b1) + b2, written out."""
    z = net["w1"] @ x + net["b1"]
    h = np.tanh(z) if activation == "tanh" else 1.0 / (1.0 + np.exp(-z))
    return net["w2"] @ h + net["b2"]


def weights_of(damper) -> dict[str, np.ndarray]:
    return {k: np.array(getattr(damper.net, k), dtype=float) for k in ("w1", "b1", "w2", "b2")}


def cost(net, x, delta, delta_dot, u0, signs, k1, k2, activation) -> float:
    """J of section III.A with delta and delta_dot moved by the output's change through the
    sign matrix (d delta_k / d u_j = S[j, k], d delta_dot_k / d u_j = S[j, 3 + k])."""
    du = phi(net, x, activation) - u0
    rows = signs[list(DAMPED)]
    d = delta + du @ rows[:, :3]
    dd = delta_dot + du @ rows[:, 3:]
    return 0.5 * float(d @ (k1 * d) + dd @ (k2 * dd))


def fd_gradient(net, x, delta, delta_dot, signs, k1, k2, activation, h=1e-6):
    u0 = phi(net, x, activation)
    grad = {}
    for name, w in net.items():
        g = np.zeros_like(w)
        for idx in np.ndindex(w.shape):
            plus = {k: v.copy() for k, v in net.items()}
            minus = {k: v.copy() for k, v in net.items()}
            plus[name][idx] += h
            minus[name][idx] -= h
            g[idx] = (cost(plus, x, delta, delta_dot, u0, signs, k1, k2, activation)
                      - cost(minus, x, delta, delta_dot, u0, signs, k1, k2, activation)
                      ) / (2 * h)
        grad[name] = g
    return grad


def meas(delta, delta_dot, t=0.0) -> SampledMeasurement:
    return SampledMeasurement(t, np.zeros(6), np.zeros(6), np.asarray(delta, float),
                              np.asarray(delta_dot, float))


def check_one_update(damper, nn, signs, ts, delta, delta_dot, x_scale):
    # the first sample zeroes the sensors (initial rest): nothing to learn yet
    before = weights_of(damper)
    damper.step(meas(np.zeros(3), np.zeros(3)), REF)
    after_zero = weights_of(damper)
    for k in before:
        np.testing.assert_array_equal(after_zero[k], before[k])
    w0 = weights_of(damper)
    x = x_scale * np.concatenate([delta, delta_dot])
    grad = fd_gradient(w0, x, delta, delta_dot, signs, np.asarray(nn.k1), np.asarray(nn.k2),
                       nn.activation)
    u = damper.step(meas(delta, delta_dot, ts), REF)
    w1 = weights_of(damper)
    for k in w0:
        expected = w0[k] - nn.eta * ts * grad[k]
        np.testing.assert_allclose(w1[k], expected, rtol=1e-6, atol=1e-9 * np.abs(w0[k]).max()
                                   + 1e-12, err_msg=k)
        # what has a gradient learns (with zero output weights, nn.output_init = "zero", the
        # hidden layer's gradient is zero on the first update, and so is its change)
        if np.any(np.abs(grad[k]) > 1e-9):
            assert np.max(np.abs(w1[k] - w0[k])) > 0, f"{k} did not learn"
    assert np.max(np.abs(w1["w2"] - w0["w2"])) > 0, "the output layer did not learn"
    # the output is the updated network's, on joints 2 and 3 only
    np.testing.assert_allclose(u[list(DAMPED)], phi(w1, x, nn.activation), rtol=1e-12,
                               atol=1e-15)
    assert np.all(u[[0, 3, 4, 5]] == 0)


def test_one_nn_update_through_the_factory_is_the_papers_gradient_step():
    """The damper of a run (``make_damper``), with the paper's eq. 15 signs and the
    initial-rest reference so that the regulated deflection is the measured one."""
    params = load_params().replace(**{"damper.sign_source": "paper",
                                      "damper.deflection_reference": "initial-rest",
                                      "nn.eta": 50.0})
    damper = make_damper(params, "nn", np.array(params.damper.paper_sign_matrix))
    ts = 1.0 / params.simulation.sample_rate
    check_one_update(damper, params.nn, np.array(params.damper.paper_sign_matrix), ts,
                     np.array([1.5e-3, -2e-3, 1e-3]), np.array([2e-2, 1e-2, -3e-2]),
                     np.asarray(params.nn.input_scale))


@pytest.mark.parametrize("output_init", ["zero", "random"])
@pytest.mark.parametrize("activation", ["tanh", "logistic"])
def test_one_nn_update_with_an_arbitrary_sign_matrix(activation, output_init):
    """Every entry of the sign matrix matters: a random +-1 matrix on joints 2 and 3, random
    gains, both activations; random output weights so that the hidden layer's step is
    checked too."""
    rng = np.random.default_rng(11)
    base = load_params()
    params = base.replace(**{"nn.activation": activation, "nn.eta": 20.0,
                             "nn.output_init": output_init,
                             "nn.k1": rng.uniform(50, 500, 3).tolist(),
                             "nn.k2": rng.uniform(1, 20, 3).tolist()})
    signs = np.zeros((6, 6))
    signs[list(DAMPED)] = rng.choice([-1.0, 1.0], size=(2, 6))
    ts = 1.0 / 64.0
    damper = NNDamper(params.nn, signs, DeflectionReference("initial-rest", 1.0, ts, "SI"), ts)
    check_one_update(damper, params.nn, signs, ts, rng.normal(0, 1e-3, 3),
                     rng.normal(0, 1e-2, 3), np.asarray(params.nn.input_scale))
    assert math.isfinite(damper.state()["nn_weight_norm"])


def test_the_nn_learns_at_eta_times_its_sample_time():
    """The update's rate is eta Ts (eq. 16 sampled): eta = 20 at Ts = 1/64 s and eta = 40 at
    Ts = 1/128 s make the same weights over five samples of the same measurements; eta = 20 at
    1/128 s moves them half as far on the first update (the output layer's step)."""
    params = load_params().replace(**{"nn.output_init": "random"})
    signs = np.zeros((6, 6))
    signs[list(DAMPED)] = [[1.0, -1.0, 1.0, 1.0, -1.0, 1.0], [-1.0, 1.0, 1.0, -1.0, 1.0, 1.0]]
    ref = DeflectionReference("initial-rest", 1.0, 1 / 64, "SI")

    def trained(eta: float, ts: float, steps: int) -> dict[str, np.ndarray]:
        nn = params.replace(**{"nn.eta": eta}).nn
        d = NNDamper(nn, signs, ref, ts)
        rng = np.random.default_rng(5)
        d.step(meas(np.zeros(3), np.zeros(3)), REF)
        for k in range(steps):
            d.step(meas(rng.normal(0, 1e-3, 3), rng.normal(0, 1e-2, 3), (k + 1) / 64), REF)
        return weights_of(d)

    a, b = trained(20.0, 1 / 64, 5), trained(40.0, 1 / 128, 5)
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=1e-12, atol=1e-15, err_msg=k)
    w0 = trained(20.0, 1 / 64, 0)["w2"]
    full, half = trained(20.0, 1 / 64, 1)["w2"], trained(20.0, 1 / 128, 1)["w2"]
    np.testing.assert_allclose(half - w0, 0.5 * (full - w0), rtol=1e-9, atol=1e-18)
    assert np.max(np.abs(full - w0)) > 0


def test_one_nn_update_at_another_sample_rate_is_the_gradient_step_there():
    """The paper's gradient step (finite differences) at 128 Hz through the factory: the
    update is eta x (1/128 s) x the gradient; the run's sample time reaches the damper."""
    params = load_params().replace(**{"damper.sign_source": "paper",
                                      "damper.deflection_reference": "initial-rest",
                                      "nn.eta": 50.0, "simulation.sample_rate": 128.0})
    damper = make_damper(params, "nn", np.array(params.damper.paper_sign_matrix))
    check_one_update(damper, params.nn, np.array(params.damper.paper_sign_matrix), 1 / 128,
                     np.array([1.5e-3, -2e-3, 1e-3]), np.array([2e-2, 1e-2, -3e-2]),
                     np.asarray(params.nn.input_scale))
