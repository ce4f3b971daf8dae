"""The platform's modes from sampled signals, and the model's modes at a pose (issue 26 item 1).

What a user would do on the real rig: record the rope sensors while the platform rings (after a
short torque pulse on joints 2 and 3 with the servo holding a pose, or after a rigid-only move)
and fit the record with a sum of damped sinusoids.

Method: the **matrix pencil** (Hua & Sarkar, "Matrix pencil method for estimating parameters of
exponentially damped/undamped sinusoids in noise", IEEE Trans. ASSP 38(5), 1990), on the three
sensors at once (their Hankel matrices stacked, so the channels share the poles: every sensor
sees the same modes with different amplitudes). Why this and not a PSD peak plus a decay fit:
a 4-6 s record at 64 Hz has FFT bins of 0.17-0.25 Hz, while the platform's modes lie
0.7 Hz apart at 2.7-4 Hz and must be found to 1 %; a peak-picking estimate cannot resolve that
within a bin without a model of the leakage, and a decay fit per peak fails where two modes'
skirts overlap. The pencil fits frequency and damping of all modes jointly from the samples,
needs no initial guess (non-iterative: one SVD and one small eigenproblem) and its accuracy is
not tied to the record's length by the bin width; ESPRIT is its close relative (same
shift-invariance, a different pencil), so either would do. The model order is chosen from the
singular values (those above ``rank_tol`` times the largest, at most ``max_order``): on a
noise-free record that is the number of poles in the signal, with noise the noise floor cuts it.
The fitted poles include the servo's heavily damped arm modes and a pole near z = 1 (the
readings' offset and slow drift); the *dominant* modes are the lightly damped oscillating ones
ranked by their energy in the record.

The model's modes (:func:`model_modes`): the sampled closed loop linearised at the pose
(:func:`repro.identify.lqr_design.linearise`: plant, eq. 2, zero-order hold at 64 Hz), its
eigenvalues z mapped to s = ln(z) / Ts; frequency |Im s| / 2 pi (damped) and |s| / 2 pi
(natural), damping ratio -Re s / |s|; each mode's share of its eigenvector in the deflection
coordinates tells platform modes from the servo's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from repro.model.params import Params

#: Singular values above this fraction of the largest count as signal (model-order selection).
RANK_TOL = 1e-6
#: Most poles fitted: three platform modes, three to six arm modes, offset and drift, with room.
MAX_ORDER = 30
#: A fitted pole with a damping ratio above this is not a vibration mode (servo, drift).
MAX_MODE_DAMPING = 0.3
#: Modes below this frequency (Hz) are drift, not vibration.
MIN_MODE_FREQUENCY = 0.5


@dataclass(frozen=True)
class Mode:
    """One damped mode: damped frequency (Hz), damping ratio, the natural frequency (Hz), its
    energy in the fitted record (sum over channels and samples of the component squared, in the
    signal's unit squared; 0 for model modes) and its share in the platform (model modes)."""

    frequency: float          # Hz, damped: |Im s| / 2 pi
    damping: float            # -, -Re s / |s|
    natural_frequency: float  # Hz, |s| / 2 pi
    energy: float = 0.0
    platform_share: float = 1.0


def _mode_from_pole(s: complex, energy: float = 0.0, share: float = 1.0) -> Mode:
    wn = abs(s)
    return Mode(frequency=abs(s.imag) / (2 * math.pi), damping=-s.real / wn if wn > 0 else 0.0,
                natural_frequency=wn / (2 * math.pi), energy=energy, platform_share=share)


@dataclass(frozen=True)
class PencilFit:
    """All poles the pencil fitted (continuous time, rad/s), their complex amplitudes per
    channel, the singular values and the order chosen, the record's relative fit residual."""

    poles: np.ndarray       # (M,) complex, s = ln(z) / ts
    amplitudes: np.ndarray  # (channels, M) complex
    singular_values: np.ndarray
    order: int
    ts: float
    residual: float         # ||y - fit|| / ||y||

    def modes(self, n_samples: int) -> list[Mode]:
        """Every oscillating pole once (the positive-frequency one of each conjugate pair), with
        its energy over ``n_samples`` samples, strongest first."""
        out = []
        k = np.arange(n_samples)
        for i, s in enumerate(self.poles):
            if s.imag <= 0.0:
                continue
            z = np.exp(s * self.ts)
            # a conjugate pair contributes 2 Re(c z^k) per channel
            comp = 2.0 * np.real(self.amplitudes[:, i][:, None] * z ** k[None, :])
            out.append(_mode_from_pole(complex(s), float(np.sum(comp * comp))))
        return sorted(out, key=lambda m: -m.energy)


def matrix_pencil(signals: np.ndarray, ts: float, order: int | None = None,
                  rank_tol: float = RANK_TOL, max_order: int = MAX_ORDER,
                  pencil: float = 1.0 / 3.0) -> PencilFit:
    """Fit ``signals`` ((N,) or (channels, N), equally spaced at ``ts`` s) with a sum of
    damped complex exponentials sharing their poles: the matrix pencil of Hua & Sarkar 1990
    (total-least-squares form), the channels' Hankel matrices stacked. ``order``: the number of
    poles, else chosen from the singular values (> ``rank_tol`` x the largest, at most
    ``max_order``). ``pencil``: the pencil parameter L as a fraction of N (N/3 is the
    noise-optimal choice of Hua & Sarkar). Raises ``ValueError`` on a record too short."""
    y = np.atleast_2d(np.asarray(signals, dtype=float))
    channels, n = y.shape
    length = int(round(pencil * n))
    if length < 2 or n - length < 2:
        raise ValueError(f"matrix pencil: a record of {n} samples is too short")
    rows = n - length
    hankel = np.vstack([np.lib.stride_tricks.sliding_window_view(ch, length + 1)[:rows]
                        for ch in y])
    _, sv, vh = np.linalg.svd(hankel, full_matrices=False)
    if order is None:
        order = int(np.sum(sv > rank_tol * sv[0]))
        order = max(1, min(order, max_order, length))
    v = vh[:order].conj().T  # (L+1, M)
    v1, v2 = v[:-1], v[1:]
    z = np.linalg.eigvals(np.linalg.pinv(v1) @ v2)
    z = z[np.abs(z) > 1e-12]
    poles = np.log(z.astype(complex)) / ts
    # amplitudes: least squares on the Vandermonde matrix, per channel
    vander = z[None, :] ** np.arange(n)[:, None]
    amps, *_ = np.linalg.lstsq(vander, y.T.astype(complex), rcond=None)
    fit = np.real(vander @ amps).T
    residual = float(np.linalg.norm(y - fit) / max(np.linalg.norm(y), 1e-300))
    return PencilFit(poles=poles, amplitudes=amps.T, singular_values=sv, order=order, ts=ts,
                     residual=residual)


def dominant_modes(fit: PencilFit, n_samples: int, count: int = 3,
                   max_damping: float = MAX_MODE_DAMPING,
                   min_frequency: float = MIN_MODE_FREQUENCY) -> list[Mode]:
    """The ``count`` strongest lightly damped oscillating modes of a fit (decaying, damping
    ratio below ``max_damping``, damped frequency above ``min_frequency`` Hz; a growing pole is
    the noise's), ascending in frequency."""
    modes = [m for m in fit.modes(n_samples)
             if 0.0 < m.damping < max_damping and m.frequency > min_frequency]
    return sorted(modes[:count], key=lambda m: m.frequency)


def match_modes(found: list[Mode], model: list[Mode], rel: float = 0.05
                ) -> list[Mode | None]:
    """For each model mode the identified mode nearest in natural frequency, if within ``rel``
    of it and not taken by a nearer model mode; None where the record does not show it."""
    out: list[Mode | None] = [None] * len(model)
    pairs = sorted((abs(f.natural_frequency / m.natural_frequency - 1), i, j)
                   for i, m in enumerate(model) for j, f in enumerate(found))
    used: set[int] = set()
    for gap, i, j in pairs:
        if gap <= rel and out[i] is None and j not in used:
            out[i] = found[j]
            used.add(j)
    return out


def identify_modes(signals: np.ndarray, ts: float, count: int = 3, **kwargs: float
                   ) -> list[Mode]:
    """:func:`matrix_pencil` then :func:`dominant_modes`; the record's mean is removed first
    (the readings' static level; a pole at z = 1 would fit it too, at the cost of one order)."""
    y = np.atleast_2d(np.asarray(signals, dtype=float))
    y = y - y.mean(axis=1, keepdims=True)
    fit = matrix_pencil(y, ts, **kwargs)
    return dominant_modes(fit, y.shape[1], count)


# ---------------------------------------------------------------------------------------------
# The model's modes at a pose
# ---------------------------------------------------------------------------------------------

#: How the joints' Coulomb friction enters the model's modes: "zone", its regularised law's
#: slope at rest (Tc |G| / zone, about 380 N m s/rad on joint 2), right for the small free
#: vibration of an identification record, whose joint rates stay inside the zone; "off", none
#: (viscous friction only, the LQR design's model), right when the joints slide.
FRICTION = "zone"


def model_modes(params: Params, pose: np.ndarray | None = None, count: int = 3,
                friction: str = FRICTION) -> list[Mode]:
    """The ``count`` modes of the sampled closed loop (computed torque holding ``pose``, rad;
    default the rest pose) with the largest share of their eigenvector's kinetic part in the
    platform's coordinates, ascending in frequency: the platform modes the rope sensors see.
    The share weighs the rates by the plant's mass matrix at the equilibrium. ``friction``:
    see :data:`FRICTION`."""
    from repro.identify.lqr_design import linearise
    from repro.model.plant import N_BASE, build_tree

    loop = linearise(params.replace(**{"lqr.coulomb": friction}), pose)
    tree = build_tree(params)
    mass = tree.mass_matrix(loop.q0)
    n = tree.n
    z, vecs = np.linalg.eig(loop.a)
    out = []
    for i, zi in enumerate(z):
        s = complex(np.log(complex(zi))) / loop.ts
        if s.imag <= 1e-9:
            continue
        rate = vecs[n:, i]  # z = [delta, e, delta_dot, e_dot]: the signs do not change the share
        total = float(np.real(rate.conj() @ mass @ rate))
        base = float(np.real(rate[:N_BASE].conj() @ mass[:N_BASE, :N_BASE] @ rate[:N_BASE]))
        out.append(_mode_from_pole(s, share=base / total if total > 0 else 0.0))
    out.sort(key=lambda m: -m.platform_share)
    return sorted(out[:count], key=lambda m: m.frequency)


def pulse_record(params: Params, pose: np.ndarray, duration: float,
                 pulse_time: float | None = None, noise: bool = True
                 ) -> tuple[np.ndarray, np.ndarray, float]:
    """A dedicated excitation at ``pose`` (rad): the computed-torque servo holds it (rigid-body
    control only), joints 2 and 3 get a torque pulse of ``damper.identify_pulse_acceleration``
    times their controller-model inertia (the sign identification's pulse, both joints at
    once, joint 3 opposite to joint 2 so both links' reactions tilt the platform) for
    ``pulse_time`` s (default ``damper.identify_pulse_time``), and the rope sensors read the
    platform for ``duration`` s. Returns (t (N,) s, readings (3, N) m after the pulse ends,
    the pulse's end time in s). ``noise=False`` reads the sensors noise-free and unquantised."""
    from repro.loop.simulate import simulate
    from repro.loop.trajectories import Hold
    from repro.model.params import identification_pulses

    d = params.damper
    pulse_time = d.identify_pulse_time if pulse_time is None else float(pulse_time)
    if not noise:
        params = params.replace(**{"sensors.position_noise_std": 0.0,
                                   "sensors.velocity_noise_std": 0.0, "sensors.adc_bits": 0})
    pulses = identification_pulses(params)
    torque = np.zeros(6)
    torque[1], torque[2] = pulses[1], -pulses[2]

    def disturbance(time: float) -> np.ndarray:
        return torque if time < pulse_time - 1e-12 else np.zeros(6)

    r = simulate(params, Hold(np.asarray(pose, dtype=float)), pulse_time + duration,
                 disturbance=disturbance)
    if r.status != "ok":
        raise RuntimeError(f"pulse record: {r.reason}")
    keep = r.t >= pulse_time - 1e-9
    return r.t[keep], r.m[keep].T, pulse_time
