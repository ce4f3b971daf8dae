"""Mode identification one function at a time (issue 35 items 1-2, :mod:`repro.identify.modes`):
the fitted poles, amplitudes, singular values, order and residual of the matrix pencil against
a synthetic sum of damped sinusoids with known natural frequency f_n and damping ratio zeta (so
known damped frequency f_n sqrt(1 - zeta^2) and pole s = -zeta w_n +- i w_n sqrt(1 - zeta^2)),
each mode's energy against the record's sum of squares, the dominant modes' limits exactly at
their thresholds, the matching of identified to model modes on dyadic frequencies, the pulse
record's request to the simulator, and the model's modes by their platform share.

Records are noise-free and sampled at the rope sensors' 64 Hz (Ts = 1/64 s), so the pencil is
exact to ~1e-10 and a relative tolerance of 1e-8 tells a changed constant from round-off."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.linalg import hankel

from repro.identify import modes as md
from repro.identify.modes import Mode, dominant_modes, identify_modes, match_modes, matrix_pencil
from repro.model.params import identification_pulses, load_params

TS = 1.0 / 64.0   # s, the rope sensors' sample time
N = 256           # samples, a 4 s record


def _mode(fn: float, zeta: float, amp: float = 1.0, phase: float = 0.3, n: int = N
          ) -> np.ndarray:
    """amp exp(-zeta w_n t) cos(w_n sqrt(1 - zeta^2) t + phase) at t = k Ts, w_n = 2 pi fn."""
    t = np.arange(n) * TS
    w = 2 * math.pi * fn
    return amp * np.exp(-zeta * w * t) * np.cos(w * math.sqrt(1 - zeta * zeta) * t + phase)


# ---------------------------------------------------------------------------------------------
# A pole's mode


def test_a_pole_gives_its_damped_and_natural_frequency_and_damping():
    """s = -zeta wn + i wn sqrt(1 - zeta^2) with wn = 2 pi 4 rad/s, zeta = 0.6: |s| = wn, so
    natural 4 Hz, damped 4 x 0.8 = 3.2 Hz, damping 0.6; its conjugate reads the same
    frequency (|Im s|); energy and share are carried as given."""
    wn, zeta = 2 * math.pi * 4.0, 0.6
    for sign in (1, -1):
        m = md._mode_from_pole(complex(-zeta * wn, sign * wn * 0.8), energy=2.5, share=0.25)
        assert m.natural_frequency == pytest.approx(4.0, rel=1e-14)
        assert m.frequency == pytest.approx(3.2, rel=1e-14)
        assert m.damping == pytest.approx(0.6, rel=1e-14)
        assert (m.energy, m.platform_share) == (2.5, 0.25)
    assert md._mode_from_pole(1j).energy == 0.0 and md._mode_from_pole(1j).platform_share == 1.0


def test_a_slow_or_growing_or_zero_pole():
    """|s| below 1 rad/s: s = -0.3 + 0.4 i, |s| = 0.5, damping 0.6 (not 0); a growing pole
    +0.3 + 0.4 i: damping -0.6; s = 0 (no motion): damping 0, not a division by zero."""
    slow = md._mode_from_pole(complex(-0.3, 0.4))
    assert slow.damping == pytest.approx(0.6, rel=1e-14)
    assert slow.natural_frequency == pytest.approx(0.5 / (2 * math.pi), rel=1e-14)
    assert slow.frequency == pytest.approx(0.4 / (2 * math.pi), rel=1e-14)
    assert md._mode_from_pole(complex(0.3, 0.4)).damping == pytest.approx(-0.6, rel=1e-14)
    zero = md._mode_from_pole(0j)
    assert (zero.damping, zero.frequency, zero.natural_frequency) == (0.0, 0.0, 0.0)


# ---------------------------------------------------------------------------------------------
# The pencil's fit


def test_the_poles_and_amplitudes_of_one_mode():
    """One mode f_n = 3 Hz, zeta = 0.05 on two channels (amplitudes 1 and 0.5, phase 0.3):
    poles s = -zeta w_n +- i w_n sqrt(1 - zeta^2) = -0.9425 +- 18.826 i rad/s, and each
    channel's complex amplitude on the positive-frequency pole (amp / 2) e^(i 0.3), since
    amp e^(-a t) cos(w t + p) = Re(amp e^(i p) z^k) = (amp / 2)(e^(i p) z^k + conj)."""
    fn, zeta = 3.0, 0.05
    y = _mode(fn, zeta)
    fit = matrix_pencil(np.vstack([y, 0.5 * y]), TS)
    wn = 2 * math.pi * fn
    s = complex(-zeta * wn, wn * math.sqrt(1 - zeta**2))
    assert fit.order == 2 and fit.ts == TS and fit.residual < 1e-10
    i = int(np.argmax(fit.poles.imag))
    j = 1 - i
    assert abs(fit.poles[i] - s) < 1e-9 * abs(s) and abs(fit.poles[j] - s.conjugate()) < 1e-9 * wn
    assert fit.amplitudes.shape == (2, 2)
    for ch, amp in enumerate((1.0, 0.5)):
        c = amp / 2 * np.exp(0.3j)
        assert abs(fit.amplitudes[ch, i] - c) < 1e-9 and abs(fit.amplitudes[ch, j] - np.conj(c)) \
            < 1e-9


def test_the_singular_values_are_the_stacked_hankel_matrices():
    """99 samples, two channels, pencil N/3: L = 33, so each channel's Hankel matrix is
    (99 - 33) x 34 and the stack's 34 singular values are numpy's of the two built by
    scipy.linalg.hankel; a pencil of N/2 (L = 50 of 100): 51 of them."""
    a, b = _mode(3.0, 0.05, n=99), _mode(5.0, 0.02, 0.3, 1.0, n=99)
    ref = np.linalg.svd(np.vstack([hankel(a[:66], a[65:]), hankel(b[:66], b[65:])]),
                        compute_uv=False)
    fit = matrix_pencil(np.vstack([a, b]), TS)
    assert len(fit.singular_values) == 34
    np.testing.assert_allclose(fit.singular_values, ref, rtol=1e-10, atol=1e-12 * ref[0])
    c = _mode(3.0, 0.05, n=100)
    assert len(matrix_pencil(np.vstack([c, c]), TS, pencil=0.5).singular_values) == 51


def test_the_order_is_the_number_of_poles_up_to_its_caps():
    """Two modes: 4 poles (the singular values beyond the 4th are round-off, 1e-14 of the
    largest); a decaying exponential: 1; ``max_order`` = 3 caps it; an explicit order is kept;
    a record of 6 samples (L = 2) cannot fit more than 2; a weak mode 1e-5 of the strong one is
    below ``rank_tol`` = 1e-3 x the largest singular value: 2 poles."""
    two = _mode(3.0, 0.02) + _mode(5.0, 0.02, 2.0)
    assert matrix_pencil(two, TS).order == 4
    assert matrix_pencil(np.exp(-3.0 * np.arange(N) * TS), TS).order == 1
    assert matrix_pencil(two, TS, max_order=3).order == 3
    assert matrix_pencil(two, TS, order=2).order == 2
    assert matrix_pencil(two[:6], TS).order == 2
    weak = _mode(3.0, 0.02) + _mode(5.0, 0.02, 1e-5)
    assert matrix_pencil(weak, TS).order == 4
    assert matrix_pencil(weak, TS, rank_tol=1e-3).order == 2


def test_the_residual_is_what_the_fitted_order_leaves_out():
    """Modes of amplitude 1 at 3 Hz and 0.1 at 6 Hz fitted with 2 poles: the fit is the 3 Hz
    mode, so the residual ||y - fit|| / ||y|| is the 6 Hz mode's share, 0.0721 (the two are
    nearly orthogonal over 4 s: within 1 %); fitted with all 4 poles: below 1e-10."""
    strong, weak = _mode(3.0, 0.02), _mode(6.0, 0.02, 0.1, 1.0)
    y = strong + weak
    share = np.linalg.norm(weak) / np.linalg.norm(y)
    assert share == pytest.approx(0.0721, abs=1e-4)
    assert matrix_pencil(y, TS, order=2).residual == pytest.approx(share, rel=0.01)
    assert matrix_pencil(y, TS).residual < 1e-10
    # relative, whatever the unit: the rope readings' 1e-4 m scale reads the same share
    assert matrix_pencil(1e-4 * y, TS, order=2).residual == pytest.approx(share, rel=0.01)


def test_a_record_too_short_for_the_pencil_at_exactly_its_limits():
    """L = round(pencil N) must be at least 2 and N - L at least 2: N = 5 at N/3 (L = 2,
    3 rows) fits, N = 4 (L = 1) does not; N = 10 at 0.8 (L = 8, 2 rows) fits, at 0.9 (L = 9,
    1 row) does not; the message names the record's length."""
    y = _mode(3.0, 0.05, n=10)
    assert matrix_pencil(y[:5], TS).order >= 1
    with pytest.raises(ValueError, match=r"^matrix pencil: a record of 4 samples is too short$"):
        matrix_pencil(y[:4], TS)
    assert matrix_pencil(y, TS, pencil=0.8).order >= 1
    with pytest.raises(ValueError, match=r"^matrix pencil: a record of 10 samples is too short$"):
        matrix_pencil(y, TS, pencil=0.9)


# ---------------------------------------------------------------------------------------------
# A fit's modes and their energies


def test_each_modes_energy_is_its_components_sum_of_squares():
    """Modes of amplitude 1 at 3 Hz and 2 at 5 Hz on one channel, and 0.5 x that on a second:
    each fitted mode's energy is sum over channels and samples of its component squared,
    1.25 x sum(mode^2) (the fit is exact); strongest first: 5 Hz, then 3 Hz. A decaying
    exponential beside them is a real pole: not a mode. A 0.1 Hz undamped cosine (Im s =
    0.63 rad/s) is one."""
    a, b = _mode(3.0, 0.02, 1.0), _mode(5.0, 0.02, 2.0, 1.0)
    y = a + b + 0.5 * np.exp(-6.0 * np.arange(N) * TS)
    fit = matrix_pencil(np.vstack([y, 0.5 * y]), TS)
    assert fit.order == 5
    found = fit.modes(N)
    assert [round(m.natural_frequency, 9) for m in found] == [5.0, 3.0]
    for m, comp in zip(found, (b, a), strict=True):
        assert m.energy == pytest.approx(1.25 * float(np.sum(comp**2)), rel=1e-9)
        assert m.damping == pytest.approx(0.02, rel=1e-8)
    # over a shorter span, the same components' energy over those samples only
    assert fit.modes(64)[1].energy == pytest.approx(1.25 * float(np.sum(a[:64] ** 2)), rel=1e-9)
    slow = matrix_pencil(_mode(0.1, 0.0, phase=0.0), TS).modes(N)
    assert len(slow) == 1 and slow[0].frequency == pytest.approx(0.1, rel=1e-8)


# ---------------------------------------------------------------------------------------------
# The dominant modes


def _four() -> np.ndarray:
    """Four modes (Hz, zeta, amplitude): 2 (0.02, 1), 3 (0.03, 3), 4 (0.02, 2), 6 (0.01, 0.5)
    on two channels."""
    y = (_mode(2.0, 0.02, 1.0) + _mode(3.0, 0.03, 3.0, 1.0) + _mode(4.0, 0.02, 2.0, 2.0)
         + _mode(6.0, 0.01, 0.5, 0.5))
    return np.vstack([y, -0.5 * y])


def test_the_dominant_modes_are_the_strongest_ascending_in_frequency():
    """Of the four, the three strongest (3, 4 and 2 Hz by energy; 6 Hz is weakest), by
    default and with count = 3, read in ascending frequency 2, 3, 4; count = 2: 3 and 4."""
    y = _four()
    fit = matrix_pencil(y, TS)
    assert [round(m.natural_frequency, 9) for m in fit.modes(N)] == [3.0, 4.0, 2.0, 6.0]
    assert [round(m.natural_frequency, 9) for m in dominant_modes(fit, N)] == [2.0, 3.0, 4.0]
    assert [round(m.natural_frequency, 9) for m in dominant_modes(fit, N, 2)] == [3.0, 4.0]
    assert [round(m.natural_frequency, 9) for m in identify_modes(y, TS)] == [2.0, 3.0, 4.0]
    assert [round(m.natural_frequency, 9) for m in identify_modes(y, TS, 4)] == [2.0, 3.0, 4.0,
                                                                                6.0]


def test_the_strongest_is_by_energy_over_the_whole_record():
    """3 Hz at amplitude 2 and zeta 0.2 against 5 Hz at amplitude 1 and zeta 0.01: the first is
    larger at the start, the second rings longer; energies ~ amp^2 / (4 zeta w_n Ts), 4 /
    (4 x 0.2 x 18.85) x 64 = 17 against 1 / (4 x 0.01 x 31.4) x 64 = 51 (to the record's end
    at 4 s): the strongest single mode is 5 Hz, and with 2 poles allowed only it is fitted."""
    y = _mode(3.0, 0.2, 2.0) + _mode(5.0, 0.01, 1.0, 1.0)
    assert abs(y[0]) > 1.5
    (m,) = identify_modes(y, TS, count=1)
    assert m.natural_frequency == pytest.approx(5.0, rel=1e-8)
    assert [round(x.natural_frequency, 9) for x in identify_modes(y, TS, count=2)] == [3.0, 5.0]
    (only,) = identify_modes(y, TS, max_order=2)
    assert only.natural_frequency == pytest.approx(5.0, rel=0.05)


def test_a_mode_exactly_at_a_limit_is_left_out():
    """The limits are strict: a mode whose damping is exactly ``max_damping`` or whose damped
    frequency is exactly ``min_frequency`` is left out, one an ulp inside is kept."""
    fit = matrix_pencil(_mode(3.0, 0.05), TS)
    (m,) = fit.modes(N)
    assert dominant_modes(fit, N, max_damping=m.damping) == []
    assert dominant_modes(fit, N, max_damping=math.nextafter(m.damping, 1.0)) == [m]
    assert dominant_modes(fit, N, min_frequency=m.frequency) == []
    assert dominant_modes(fit, N, min_frequency=math.nextafter(m.frequency, 0.0)) == [m]


def test_an_undamped_pole_is_not_a_decaying_mode():
    """A fit whose pole pair lies exactly on the unit circle, s = +-i 2 pi 3 (zeta = 0 to the
    bit, which a noisy record never gives but a fit may be built with): not decaying, left out;
    the same pair at s = -0.1 +- i 2 pi 3 (zeta = 0.0053) is kept."""
    w = 2 * math.pi * 3.0
    for re_s, kept in ((0.0, 0), (-0.1, 1)):
        poles = np.array([complex(re_s, w), complex(re_s, -w)])
        fit = md.PencilFit(poles=poles, amplitudes=np.array([[0.5, 0.5]], dtype=complex),
                           singular_values=np.ones(2), order=2, ts=TS, residual=0.0)
        assert len(fit.modes(N)) == 1
        assert len(dominant_modes(fit, N)) == kept


def test_heavily_damped_growing_and_slow_modes_are_not_vibration():
    """Default limits: damping ratio below 0.3 and damped frequency above 0.5 Hz. zeta = 0.35
    at 3 Hz: out; zeta = 0.25: in; a growing mode (zeta = -0.01, the noise's): out; 0.45 Hz at
    zeta 0.02: out; 0.55 Hz: in."""
    def kept(fn: float, zeta: float) -> bool:
        fit = matrix_pencil(_mode(fn, zeta, n=640), TS)
        return len(dominant_modes(fit, 640)) == 1

    assert not kept(3.0, 0.35) and kept(3.0, 0.25)
    assert not kept(3.0, -0.01) and kept(3.0, 0.01)
    assert not kept(0.45, 0.02) and kept(0.55, 0.02)


def test_an_offset_costs_no_order():
    """identify_modes removes the record's mean first: a 3 Hz mode on offsets of 10 and 1
    (10 x its amplitude) is found with only 2 poles allowed, to 1e-4 (the mean of the mode
    itself, 1e-3 of its amplitude, is left); the pencil on the raw record spends them on the
    offset and finds no mode."""
    y = _mode(3.0, 0.05)
    raw = np.vstack([y + 10.0, 0.5 * y + 1.0])
    (m,) = identify_modes(raw, TS, count=1, max_order=2)
    assert m.natural_frequency == pytest.approx(3.0, rel=1e-4)
    assert m.damping == pytest.approx(0.05, rel=1e-3)
    assert dominant_modes(matrix_pencil(raw, TS, max_order=2), N, 1) == []


# ---------------------------------------------------------------------------------------------
# Matching identified to model modes


def _at(fn: float) -> Mode:
    return Mode(frequency=fn, damping=0.0, natural_frequency=fn)


def test_matching_within_exactly_its_tolerance():
    """Relative gap |f / f_model - 1|: 1.25 against 1 is exactly 0.25, matched at rel = 0.25,
    not at 0.25 - 2^-20; at the default 5 %: 1.03125 and 0.96875 (3.125 %) match, 1.0625
    (6.25 %) does not; no identified modes: nothing matched."""
    assert match_modes([_at(1.25)], [_at(1.0)], rel=0.25) == [_at(1.25)]
    assert match_modes([_at(1.25)], [_at(1.0)], rel=0.25 - 2**-20) == [None]
    assert match_modes([_at(1.03125)], [_at(1.0)]) == [_at(1.03125)]
    assert match_modes([_at(0.96875)], [_at(1.0)]) == [_at(0.96875)]
    assert match_modes([_at(1.0625)], [_at(1.0)]) == [None]
    assert match_modes([], [_at(1.0), _at(2.0)]) == [None, None]


def test_an_identified_mode_goes_to_its_nearest_model_mode_once():
    """Model modes at 1 and 1.125, identified 1.0625 and 2: 1.0625 is 6.25 % from 1 and
    5.6 % from 1.125, so at rel = 0.125 the 1.125 mode takes it and the 1 mode is left with
    nothing (2 is 100 % away); identified 1 and 1.0625 each go to their own, in the model's
    order whatever the identified order."""
    model = [_at(1.0), _at(1.125)]
    assert match_modes([_at(2.0), _at(1.0625)], model, rel=0.125) == [None, _at(1.0625)]
    assert match_modes([_at(1.0625), _at(1.0)], model, rel=0.125) == [_at(1.0), _at(1.0625)]
    assert match_modes([_at(1.0), _at(1.0625)], model, rel=0.125) == [_at(1.0), _at(1.0625)]


# ---------------------------------------------------------------------------------------------
# The pulse record and the model's modes


def _fake_simulate(seen: dict, status: str = "ok"):
    """A stand-in for repro.loop.simulate.simulate: records what it was asked and returns
    samples at k Ts, k = 0..19, readings m[k] = (k, 10 k, 100 k)."""
    def simulate(params, trajectory, duration, disturbance=None):
        seen.update(params=params, trajectory=trajectory, duration=duration,
                    disturbance=disturbance)
        k = np.arange(20, dtype=float)
        return SimpleNamespace(status=status, reason="diverged at 0.2 s", t=k * TS,
                               m=np.column_stack([k, 10 * k, 100 * k]))
    return simulate


def test_a_pulse_record_asks_for_the_pulse_and_returns_the_free_decay(monkeypatch):
    """The pulse: the sign identification's torques on joints 2 and 3, joint 3's opposite,
    for pulse_time = 6 Ts = 0.09375 s exactly (not the parameter set's 0.0625 s), none after;
    the run lasts pulse_time + duration; the record starts at the sample exactly at
    pulse_time (k = 6), readings (3, N)."""
    import repro.loop.simulate as sim

    params = load_params()
    seen: dict = {}
    monkeypatch.setattr(sim, "simulate", _fake_simulate(seen))
    pose = [0.0, 0.5, -0.25, 0.0, 0.0, 0.0]
    assert params.damper.identify_pulse_time != 6 * TS
    t, m, end = md.pulse_record(params, pose, 0.25, pulse_time=6 * TS)
    assert end == 0.09375 and seen["duration"] == 0.34375
    assert t[0] == 0.09375 and len(t) == 14
    k = np.arange(6, 20.0)
    np.testing.assert_array_equal(m, np.vstack([k, 10 * k, 100 * k]))
    np.testing.assert_array_equal(seen["trajectory"].theta, pose)
    pulses = identification_pulses(params)
    d = seen["disturbance"]
    np.testing.assert_array_equal(d(0.0), [0.0, pulses[1], -pulses[2], 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(d(5 * TS), d(0.0))
    np.testing.assert_array_equal(d(6 * TS), np.zeros(6))
    assert pulses[1] > 0 and pulses[2] > 0
    assert seen["params"] is params   # noise kept: the parameter set as it is


def test_a_pulse_record_without_noise_and_a_failed_run(monkeypatch):
    """noise=False: the sensors read with no noise and an ideal A/D; the default pulse time is
    ``damper.identify_pulse_time``; a run that does not end ok raises with its reason."""
    import repro.loop.simulate as sim

    params = load_params()
    seen: dict = {}
    monkeypatch.setattr(sim, "simulate", _fake_simulate(seen))
    _, _, end = md.pulse_record(params, np.zeros(6), 0.25, noise=False)
    assert end == params.damper.identify_pulse_time
    s = seen["params"].sensors
    assert (s.position_noise_std, s.velocity_noise_std, s.adc_bits) == (0.0, 0.0, 0)
    assert params.sensors.position_noise_std > 0 and params.sensors.adc_bits > 0
    monkeypatch.setattr(sim, "simulate", _fake_simulate(seen, status="unstable"))
    with pytest.raises(RuntimeError, match=r"^pulse record: diverged at 0.2 s$"):
        md.pulse_record(params, np.zeros(6), 0.25)


def test_the_models_modes_are_those_most_in_the_platform():
    """At the rest pose the sampled loop has five oscillating modes: three platform modes at
    2.5-4 Hz with shares above 0.99, and two at the 32 Hz Nyquist line (the servo's, shares
    0.15 and 5e-6: every mode moves the platform a little, the arm and platform being coupled;
    the share is a ratio of kinetic parts, so it holds for an eigenvector whose own kinetic
    part is below 1, as one of these is). count = 3: the platform's, ascending; count = 2: the
    two largest shares; every mode's damped frequency is its natural one x sqrt(1 - zeta^2).
    Friction "off" moves them (the zone's slope at rest stiffens and damps the joints)."""
    params = load_params()
    every = md.model_modes(params, count=10)
    assert len(every) == 5
    shares = sorted((m.platform_share for m in every), reverse=True)
    assert shares[2] > 0.99 and shares[3] < 0.2 and all(0.0 < s <= 1.0 for s in shares)
    three = md.model_modes(params)
    assert sorted(m.platform_share for m in three) == sorted(shares[:3])
    assert [m.frequency for m in three] == sorted(m.frequency for m in three)
    assert all(2.0 < m.frequency < 4.5 for m in three)
    top2 = sorted(every, key=lambda m: -m.platform_share)[:2]
    assert md.model_modes(params, count=2) == sorted(top2, key=lambda m: m.frequency)
    for m in every:
        assert m.frequency == pytest.approx(m.natural_frequency * math.sqrt(1 - m.damping**2),
                                            rel=1e-12)
        assert m.energy == 0.0
    off = md.model_modes(params, friction="off")
    assert all(abs(a.natural_frequency / b.natural_frequency - 1) > 1e-3
               for a, b in zip(off, three, strict=True))
