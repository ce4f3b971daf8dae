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
        return math.sqrt(float(self._w @ self._w))

    def train_step(self, x: np.ndarray, e: np.ndarray, rate: float) -> np.ndarray:
        """One steepest-descent step w <- w - rate (e' dPhi/dw)' at the input x, then the
        output Phi(x) of the updated net: the numbers of :meth:`output_gradient`,
        :meth:`descend` and :meth:`forward` in turn, computed into preallocated buffers (this
        runs at every sample of a damped run)."""
        w1, b1, w2, b2 = self._views
        g1, gb1, g2, gb2 = self._grad_views
        z = w1 @ x
        z += b1
        h, dh = self._sigma(z)
        dz = (w2.T @ e) * dh
        np.multiply(dz[:, None], x, out=g1)
        gb1[...] = dz
        np.multiply(e[:, None], h, out=g2)
        gb2[...] = e
        grad = self._grad
        np.multiply(rate, grad, out=grad)
        np.subtract(self._w, grad, out=self._w)
        z = w1 @ x
        z += b1
        y = w2 @ self._sigma(z)[0]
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
        self.reset()

    def reset(self) -> None:
        nn = self.params
        self.net = Network(6, nn.hidden, len(DAMPED_JOINTS), nn.activation, nn.init_std,
                           nn.seed, nn.output_init)
        self.reference.reset()
        self._last_cost = 0.0

    def cost_gradient_signal(self, delta: np.ndarray, delta_dot: np.ndarray) -> np.ndarray:
        """delta' K1 SGN(d delta/du) + delta_dot' K2 SGN(d delta_dot/du): (2,)."""
        return ((self.params.k1 * delta) @ self.sgn_delta
                + (self.params.k2 * delta_dot) @ self.sgn_delta_dot)

    def step(self, measurement: SampledMeasurement, reference: Reference) -> np.ndarray:
        regulated = self.reference.vector(measurement.delta, measurement.delta_dot)
        delta, delta_dot = regulated[:3], regulated[3:]
        x = self.params.input_scale * regulated
        e = self.cost_gradient_signal(delta, delta_dot)
        y = self.net.train_step(x, e, self.params.eta * self.sample_time)
        self._last_cost = 0.5 * float(delta @ (self.params.k1 * delta)
                                      + delta_dot @ (self.params.k2 * delta_dot))
        u = np.zeros(6)
        u[_DAMPED] = y
        return u

    def state(self) -> dict[str, float]:
        return {"nn_weight_norm": self.net.weight_norm(),
                "nn_cost": self._last_cost}
