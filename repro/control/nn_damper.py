"""The online neural-network damper of section III.A.

A two-layer network Phi: 6 inputs (delta, delta_dot, scaled), ``hidden`` sigmoidal neurons and
2 linear outputs, u_d on joints 2 and 3. It is trained at every sample by steepest descent,
w_dot = -eta (dJ/dw)', on J = 1/2 (delta' K1 delta + delta_dot' K2 delta_dot) with the plant's
Jacobian replaced by its sign (Saerens & Soquet):

    dJ/dw = (delta' K1 SGN(d delta/du) + delta_dot' K2 SGN(d delta_dot/du)) dPhi/dw.

Where the paper is silent (documented in experiments/base.toml, group nn): the update is the
Euler step w <- w - eta Ts (dJ/dw)' at each sample, taken with the current sample's delta and
the current input's dPhi/dw before the output is computed; hidden and output biases start at
zero and the hidden weights are seeded Gaussians; the output weights start at zero
(``nn.output_init``), so the untrained net outputs no torque for any input and what damps is
the learning.
"""

from __future__ import annotations

import math

import numpy as np

from repro.control.deflection import DeflectionReference
from repro.model.params import NeuralNet as NNParams
from repro.model.signals import Reference, SampledMeasurement

#: The joints the dampers drive: 2 and 3 (section V), as 0-based indices.
DAMPED_JOINTS = (1, 2)
# the same joints as a slice: writing a slice costs less than a fancy index at every sample
_DAMPED = slice(DAMPED_JOINTS[0], DAMPED_JOINTS[-1] + 1)
assert tuple(range(6)[_DAMPED]) == DAMPED_JOINTS


class Network:
    """Phi(x) = W2 sigma(W1 x + b1) + b2 and its gradients (backpropagation)."""

    def __init__(self, n_in: int, n_hidden: int, n_out: int, activation: str,
                 init_std: float, seed: int, output_init: str = "random") -> None:
        rng = np.random.default_rng(seed)
        self.activation = activation
        w1 = rng.normal(0.0, init_std, (n_hidden, n_in))
        w2 = rng.normal(0.0, init_std, (n_out, n_hidden))  # drawn either way: same w1 per seed
        if output_init == "zero":
            w2 = np.zeros_like(w2)
        # one weight vector w (the layout of :meth:`weights`); w1, b1, w2, b2 are views of it,
        # so that the per-sample update changes it in place
        self._w = np.concatenate([w1.ravel(), np.zeros(n_hidden), w2.ravel(), np.zeros(n_out)])
        # the gradient's buffer, laid out as w (written in place by train_step)
        self._grad = np.zeros_like(self._w)
        views, grad_views, i = [], [], 0
        for shape in ((n_hidden, n_in), (n_hidden,), (n_out, n_hidden), (n_out,)):
            size = int(np.prod(shape))
            views.append(self._w[i:i + size].reshape(shape))
            grad_views.append(self._grad[i:i + size].reshape(shape))
            i += size
        self._views = tuple(views)
        self._grad_views = tuple(grad_views)
        # train_step's constant views: w2' and the gradient's b1, b2 slots as columns
        self._w2t = views[2].T
        self._gb1_col = grad_views[1].reshape(n_hidden, 1)
        self._gb2_col = grad_views[3].reshape(n_out, 1)
        self._tanh = activation == "tanh"

    # the layers' parameters: views of w; assigning one writes into w
    def _get(i: int):  # noqa: ANN202, N805 - a property factory, used in the class body only
        def get(self: Network) -> np.ndarray:
            return self._views[i]

        def put(self: Network, value: np.ndarray) -> None:
            self._views[i][...] = value

        return property(get, put)

    w1, b1, w2, b2 = _get(0), _get(1), _get(2), _get(3)
    del _get

    def _sigma(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Activation and its derivative."""
        if self.activation == "tanh":
            h = np.tanh(z)
            return h, 1.0 - h * h
        h = 1.0 / (1.0 + np.exp(-z))
        return h, h * (1.0 - h)

    def forward(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Output y, hidden activations h and their derivatives dh/dz."""
        h, dh = self._sigma(self.w1 @ x + self.b1)
        return self.w2 @ h + self.b2, h, dh

    def weights(self) -> np.ndarray:
        """All weights and biases as one vector w (a copy)."""
        return self._w.copy()

    def set_weights(self, w: np.ndarray) -> None:
        self._w[:] = w

    def descend(self, step: np.ndarray) -> None:
        """w <- w - step, in place."""
        np.subtract(self._w, step, out=self._w)

    def weight_norm(self) -> float:
        """|w|, Euclidean: sqrt(w . w), what np.linalg.norm computes for a vector, without its
        argument handling (this is logged at every sample)."""
        return math.sqrt(float(self._w.dot(self._w)))

    def train_step(self, x: np.ndarray, e: np.ndarray, rate: float) -> np.ndarray:
        """One steepest-descent step w <- w - rate (e' dPhi/dw)' at the input x, then the
        output Phi(x) of the updated net: the numbers of :meth:`output_gradient`,
        :meth:`descend` and :meth:`forward` in turn, computed into preallocated buffers (this
        runs at every sample of a damped run: each numpy call costs about 1 us, so the
        gradient's pieces are written where they belong, e straight into b2's slot and dz
        into b1's, and the outer products read those slots as columns)."""
        w1, b1, w2, b2 = self._views
        g1, gb1, g2, gb2 = self._grad_views
        gb2[...] = e
        z = w1.dot(x)  # ndarray.dot: matmul's BLAS call and numbers at half its overhead
        z += b1
        if self._tanh:
            h = np.tanh(z)
            dh = 1.0 - h * h
        else:
            h, dh = self._sigma(z)
        np.multiply(self._w2t.dot(gb2), dh, out=gb1)  # dz = (w2' e) * dh
        np.multiply(self._gb1_col, x, out=g1)
        np.multiply(self._gb2_col, h, out=g2)
        grad = self._grad
        np.multiply(rate, grad, out=grad)
        np.subtract(self._w, grad, out=self._w)
        z = w1.dot(x)
        z += b1
        y = w2.dot(np.tanh(z) if self._tanh else self._sigma(z)[0])
        y += b2
        return y

    def output_gradient(self, x: np.ndarray, e: np.ndarray) -> np.ndarray:
        """e' dPhi/dw as a weight vector (backpropagation of the output error e)."""
        _, h, dh = self.forward(x)
        dz = (self.w2.T @ e) * dh
        # np.outer(a, b) is a[:, None] * b[None, :]: the same products without its overhead
        return np.concatenate([(dz[:, None] * x).ravel(), dz, (e[:, None] * h).ravel(), e])


class NNDamper:
    """The online neural damper: ``step`` trains once, then returns u_d (6,) in N m."""

    def __init__(self, nn: NNParams, sign_matrix: np.ndarray, reference: DeflectionReference,
                 sample_time: float) -> None:
        self.params = nn
        s = np.asarray(sign_matrix, dtype=float)
        rows = list(DAMPED_JOINTS)
        # SGN(d delta/du) and SGN(d delta_dot/du): 3 x 2 (deflections x damped joints)
        self.sgn_delta = s[rows, :3].T
        self.sgn_delta_dot = s[rows, 3:].T
        self.reference = reference
        self.sample_time = sample_time
        # per-run constants of step, as plain floats where step works on floats
        self._input_scale = np.array(nn.input_scale, dtype=float)
        self._k1 = tuple(float(v) for v in nn.k1)
        self._k2 = tuple(float(v) for v in nn.k2)
        self._sgn_delta = tuple(tuple(float(v) for v in row) for row in self.sgn_delta)
        self._sgn_delta_dot = tuple(tuple(float(v) for v in row) for row in self.sgn_delta_dot)
        self._rate = nn.eta * sample_time
        self._compiled = nn.kernel == "compiled"
        if self._compiled:
            from repro.control import nn_kernel as kernel

            self._kernel = kernel.sensed_step
            # the kernel's per-run constants in one vector (layout: nn_kernel.C_*)
            consts = np.zeros(kernel.C_SIZE)
            consts[kernel.C_SCALE:kernel.C_SCALE + 6] = self._input_scale
            consts[kernel.C_K1:kernel.C_K1 + 3] = self._k1
            consts[kernel.C_K2:kernel.C_K2 + 3] = self._k2
            consts[kernel.C_SGN_D:kernel.C_SGN_D + 6] = np.ravel(self._sgn_delta)
            consts[kernel.C_SGN_V:kernel.C_SGN_V + 6] = np.ravel(self._sgn_delta_dot)
            consts[kernel.C_RATE] = self._rate
            consts[kernel.C_HIDDEN] = nn.hidden
            consts[kernel.C_TANH] = nn.activation == "tanh"
            self._consts = consts
            self._damper_kernel = kernel.damper_step
        self._log = np.zeros(2)  # the compiled step's [|w|, J] of the last sample
        self.reset()

    def reset(self) -> None:
        nn = self.params
        self.net = Network(6, nn.hidden, len(DAMPED_JOINTS), nn.activation, nn.init_std,
                           nn.seed, nn.output_init)
        self.reference.reset()
        self._last_cost = 0.0
        self._log[:] = (self.net.weight_norm(), 0.0)

    def cost_gradient_signal(self, delta: np.ndarray, delta_dot: np.ndarray) -> np.ndarray:
        """delta' K1 SGN(d delta/du) + delta_dot' K2 SGN(d delta_dot/du): (2,)."""
        return ((self.params.k1 * delta) @ self.sgn_delta
                + (self.params.k2 * delta_dot) @ self.sgn_delta_dot)

    def step(self, measurement: SampledMeasurement, reference: Reference) -> np.ndarray:
        if self._compiled:
            # the numbers below and the deflection reference's in one compiled call
            # (repro.control.nn_kernel), for the loop's float arrays (3,)
            delta, rate, ref = measurement.delta, measurement.delta_dot, self.reference
            if ref.kernel_takes(delta, rate):
                u = np.empty(6)
                net = self.net
                self._kernel(delta, rate, ref._state, ref._consts, self._consts, net._w,
                             net._grad, u, self._log)
                return u
        regulated = self.reference.vector(measurement.delta, measurement.delta_dot)
        if self._compiled:  # the numbers below, in one compiled call (repro.control.nn_kernel)
            u = np.empty(6)
            net = self.net
            self._damper_kernel(regulated, self._consts, net._w, net._grad, u, self._log)
            return u
        x = self._input_scale * regulated
        # e (:meth:`cost_gradient_signal`) and the cost on plain floats: the same products
        # and sums in numpy's order (SGN's entries are 0 and +-1, so each product is exact)
        d0, d1, d2, v0, v1, v2 = regulated.tolist()
        (k10, k11, k12), (k20, k21, k22) = self._k1, self._k2
        a0, a1, a2, b0, b1, b2 = k10 * d0, k11 * d1, k12 * d2, k20 * v0, k21 * v1, k22 * v2
        (s00, s01), (s10, s11), (s20, s21) = self._sgn_delta
        (t00, t01), (t10, t11), (t20, t21) = self._sgn_delta_dot
        e = np.array([(a0 * s00 + a1 * s10 + a2 * s20) + (b0 * t00 + b1 * t10 + b2 * t20),
                      (a0 * s01 + a1 * s11 + a2 * s21) + (b0 * t01 + b1 * t11 + b2 * t21)])
        y = self.net.train_step(x, e, self._rate)
        self._last_cost = 0.5 * ((d0 * a0 + d1 * a1 + d2 * a2) + (v0 * b0 + v1 * b1 + v2 * b2))
        u = np.zeros(6)
        u[_DAMPED] = y
        return u

    def state(self) -> dict[str, float]:
        if self._compiled:
            norm, cost = self._log.tolist()
            return {"nn_weight_norm": norm, "nn_cost": cost}
        return {"nn_weight_norm": self.net.weight_norm(),
                "nn_cost": self._last_cost}
