"""Mode identification from sampled signals (issue 26 item 1): the matrix pencil on a synthetic
record with known modes, and on a simulated free decay against the linearised model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from repro.identify.modes import identify_modes, matrix_pencil, model_modes, pulse_record
from repro.model.params import load_params

TS = 1.0 / 64.0
#: Known modes (Hz, damping ratio): the platform's close pair and its third mode.
MODES = ((2.52, 0.028), (2.62, 0.037), (3.95, 0.023))


def _synthetic(seconds: float, noise: float, seed: int = 1) -> np.ndarray:
    """Three channels, each a different mix of the damped modes, plus a heavily damped
    'servo' pole, an offset and white noise of ``noise`` (relative to the largest amplitude)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(seconds / TS))) * TS
    out = []
    for ch in range(3):
        y = 0.3 + 0.0 * t
        for i, (f, z) in enumerate(MODES):
            w = 2 * math.pi * f
            amp = (1.0, 0.6, 0.8)[(i + ch) % 3]
            y = y + amp * np.exp(-z * w * t) * np.cos(w * math.sqrt(1 - z * z) * t + ch + i)
        y = y + 0.5 * np.exp(-6.0 * t)  # an overdamped servo response
        out.append(y + noise * rng.standard_normal(len(t)))
    return np.array(out)


def test_pencil_recovers_noise_free_modes_exactly() -> None:
    fit = matrix_pencil(_synthetic(4.0, 0.0) - 0.3, TS)
    assert fit.residual < 1e-8
    modes = identify_modes(_synthetic(4.0, 0.0), TS)
    for m, (f, z) in zip(modes, MODES, strict=True):
        assert m.natural_frequency == pytest.approx(f, rel=1e-8)
        assert m.damping == pytest.approx(z, rel=1e-6)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_pencil_recovers_noisy_modes_within_one_percent(seed: int) -> None:
    """Noise of 2 % of the largest amplitude (the rope sensors' 25 um against a pulse's
    ~0.3 mm is 8 %, but over a record with 3 channels of 5 s): frequency within 1 %, damping
    ratio within 25 % (damping is the hard quantity: a decay over a few periods in noise)."""
    modes = identify_modes(_synthetic(5.0, 0.02, seed), TS)
    assert len(modes) == 3
    for m, (f, z) in zip(modes, MODES, strict=True):
        assert m.natural_frequency == pytest.approx(f, rel=0.01)
        assert m.damping == pytest.approx(z, rel=0.25)


def test_pencil_rejects_a_too_short_record() -> None:
    with pytest.raises(ValueError, match="too short"):
        matrix_pencil(np.zeros(3), TS)


def test_run_recovers_the_linearised_model_within_one_percent() -> None:
    """A simulated rigid-only run: the servo holds the rest pose, a pulse on joints 2 and 3,
    4 s of free decay read by the rope sensors (noise-free, to test the method, not the noise),
    identified to within 1 % of the sampled closed loop's linearised platform modes (and the
    damping ratios to 5 %)."""
    params = load_params()
    rest = np.array(params.arm.rest_pose)
    _, readings, _ = pulse_record(params, rest, 4.0, noise=False)
    found = identify_modes(readings, TS)
    model = model_modes(params, rest)
    assert len(found) == len(model) == 3
    for m, ref in zip(found, model, strict=True):
        assert m.natural_frequency == pytest.approx(ref.natural_frequency, rel=0.01)
        assert m.damping == pytest.approx(ref.damping, rel=0.05)
        assert ref.platform_share > 0.9


def test_the_identified_frequency_is_the_damped_one() -> None:
    """A mode's frequency is the damped one, f sqrt(1 - zeta^2), beside its natural frequency
    f: worked on a noise-free record of one mode at f = 3 Hz, zeta = 0.2 (damped 2.939 Hz,
    2 % below: far beyond the fit's 1e-8)."""
    f, zeta = 3.0, 0.2
    t = np.arange(256) * TS
    w = 2 * math.pi * f
    y = np.exp(-zeta * w * t) * np.cos(w * math.sqrt(1 - zeta**2) * t + 0.3)
    (m,) = identify_modes(np.vstack([y, 0.5 * y]), TS, count=1)
    assert m.natural_frequency == pytest.approx(f, rel=1e-8)
    assert m.frequency == pytest.approx(f * math.sqrt(1 - zeta**2), rel=1e-8)
    assert m.damping == pytest.approx(zeta, rel=1e-6)


def test_the_low_frequency_cut_reads_the_damped_frequency() -> None:
    """A property of every identified mode: frequency = natural frequency x sqrt(1 - zeta^2);
    and the drift cut (MIN_MODE_FREQUENCY, 0.5 Hz) is on the damped frequency: a mode of
    natural frequency 0.52 Hz at zeta = 0.29 rings at 0.498 Hz and is left out."""
    from repro.identify.modes import MIN_MODE_FREQUENCY

    for m in identify_modes(_synthetic(4.0, 0.0), TS):
        assert m.frequency == pytest.approx(m.natural_frequency * math.sqrt(1 - m.damping**2),
                                            rel=1e-12)
    fn, zeta = 0.52, 0.29
    assert fn * math.sqrt(1 - zeta**2) < MIN_MODE_FREQUENCY < fn
    t = np.arange(640) * TS
    w = 2 * math.pi * fn
    slow = np.exp(-zeta * w * t) * np.cos(w * math.sqrt(1 - zeta**2) * t)
    w3 = 2 * math.pi * 3.0
    fast = 0.1 * np.exp(-0.02 * w3 * t) * np.cos(w3 * math.sqrt(1 - 0.02**2) * t)
    found = identify_modes(np.vstack([slow + fast, slow - fast]), TS, count=3)
    assert [round(m.natural_frequency, 6) for m in found] == [3.0]


@pytest.mark.parametrize("zeta", [0.15, 0.25])
def test_a_mode_is_kept_by_its_damped_frequency_either_side_of_the_cut(zeta) -> None:
    """Two single-mode records at one damping ratio: natural frequencies 0.5 % either side
    of the one whose damped frequency is exactly the 0.5 Hz cut; the one ringing below the cut
    is left out, the one above is kept, its damped frequency above 0.5 Hz."""
    from repro.identify.modes import MIN_MODE_FREQUENCY

    edge = MIN_MODE_FREQUENCY / math.sqrt(1 - zeta**2)   # Hz, natural at the cut
    t = np.arange(768) * TS
    kept = []
    for fn in (0.995 * edge, 1.005 * edge):
        w = 2 * math.pi * fn
        y = np.exp(-zeta * w * t) * np.cos(w * math.sqrt(1 - zeta**2) * t + 0.2)
        kept.append(identify_modes(np.vstack([y, -0.7 * y]), TS, count=3))
    assert kept[0] == []
    (m,) = kept[1]
    assert m.frequency > MIN_MODE_FREQUENCY and m.natural_frequency == pytest.approx(
        1.005 * edge, rel=1e-6)
