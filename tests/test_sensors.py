"""Rope sensors and deflection estimation (paper section IV.A, eq. 4-12)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from repro.model.params import ParamsError, load_params
from repro.model.sensors import (
    Adc,
    EstimationError,
    Layout,
    LayoutError,
    Readings,
    RopeSensors,
    corrupt,
    design_matrix,
    estimate,
    estimate_eq12,
    estimate_linear,
    estimate_newton,
    exact_reading_rates,
    exact_readings,
    linear_readings,
    rates_exact,
    rates_linear,
    readings_jacobian,
    sensor_positions,
)

PAPER = Layout.paper(0.6, 0.6)
# A layout of no special form, non-collinear, with sensors on both sides of the centre.
GENERAL = Layout([0.1, 0.45, -0.3], [0.55, -0.2, -0.35])


def rot_x(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def world_point(sx: float, sz: float, delta: np.ndarray) -> np.ndarray:
    """Eq. 6 computed independently: frame-{3} point (Sx, 0, Sz) sits at world (-Sz, Sx, 0) at
    rest; the platform turns by R_y(-alpha) R_x(-beta) and rises by gamma."""
    gamma, alpha, beta = delta
    return rot_y(-alpha) @ rot_x(-beta) @ np.array([-sz, sx, 0.0]) + np.array([0, 0, gamma])


@pytest.mark.parametrize("layout", [PAPER, GENERAL])
@pytest.mark.parametrize("delta", [[0.012, 0.03, -0.02], [-0.2, 0.7, -1.1]])
def test_readings_match_eq6_to_1e12(layout, delta):
    delta = np.array(delta)
    expected = np.array([world_point(layout.sx[i], layout.sz[i], delta) for i in range(3)])
    assert np.max(np.abs(sensor_positions(layout, delta) - expected)) < 1e-12
    assert np.max(np.abs(exact_readings(layout, delta) - expected[:, 2])) < 1e-12


def test_readings_broadcast_over_samples():
    deltas = np.array([[0.01, 0.02, 0.03], [0.0, 0.0, 0.0], [-0.01, 0.05, -0.02]])
    batch = exact_readings(GENERAL, deltas)
    assert batch.shape == (3, 3)
    for k in range(3):
        assert np.array_equal(batch[k], exact_readings(GENERAL, deltas[k]))


def test_linear_readings_are_eq8_and_eq9():
    delta = np.array([0.004, -0.01, 0.02])  # [gamma, alpha, beta]
    a = design_matrix(GENERAL)
    assert np.allclose(linear_readings(GENERAL, delta), a @ delta[[1, 2, 0]], atol=1e-15)
    # eq. 10 entries: rows [-Sz_i, -Sx_i, 1]
    assert np.array_equal(a[:, 0], -GENERAL.sz) and np.array_equal(a[:, 1], -GENERAL.sx)


def test_jacobian_is_the_derivative_of_eq6_and_equals_A_at_rest():
    delta = np.array([0.01, 0.2, -0.3])
    h = 1e-6
    fd = np.column_stack([(exact_readings(GENERAL, delta + h * e)
                           - exact_readings(GENERAL, delta - h * e)) / (2 * h)
                          for e in np.eye(3)])
    assert np.allclose(readings_jacobian(GENERAL, delta), fd, atol=1e-9)
    assert np.allclose(readings_jacobian(GENERAL, np.zeros(3)),
                       design_matrix(GENERAL)[:, [2, 0, 1]], atol=0)


def random_deflections(n: int, amplitude: tuple[float, float, float], seed: int = 0):
    return np.random.default_rng(seed).uniform(-1, 1, (n, 3)) * np.array(amplitude)


def test_eq12_round_trips_exactly():
    delta = random_deflections(500, (0.05, 0.5, 0.5))
    assert np.max(np.abs(estimate_eq12(PAPER, exact_readings(PAPER, delta)) - delta)) < 1e-12


@pytest.mark.parametrize("layout", [PAPER, GENERAL])
def test_newton_round_trips_exactly_for_any_layout(layout):
    delta = random_deflections(500, (0.05, 0.4, 0.4), seed=1)
    assert np.max(np.abs(estimate_newton(layout, exact_readings(layout, delta)) - delta)) < 1e-12


def linear_error_bound(layout: Layout, delta: np.ndarray) -> np.ndarray:
    """Bound on |eq. 9 estimate - delta|, [gamma, alpha, beta], for exact readings.

    m = A x + r with r_i = Sx_i (beta - cos(alpha) sin(beta)) + Sz_i (alpha - sin(alpha)), and
    |alpha - sin alpha| <= |alpha|^3/6, |beta - cos(alpha) sin(beta)| <= |beta - sin beta| +
    |sin beta| (1 - cos alpha) <= |beta|^3/6 + |beta| alpha^2/2. The error is A^-1 r, so
    |e_j| <= sum_i |A^-1_ji| |r_i|_max.
    """
    a, b = np.abs(delta[..., 1:2]), np.abs(delta[..., 2:3])
    r = np.abs(layout.sx) * (b**3 / 6 + b * a**2 / 2) + np.abs(layout.sz) * a**3 / 6
    inv = np.abs(np.linalg.inv(design_matrix(layout)))
    return (r @ inv.T)[..., [2, 0, 1]]


@pytest.mark.parametrize("layout", [PAPER, GENERAL])
def test_linear_estimate_is_within_the_small_angle_bound(layout):
    delta = random_deflections(2000, (0.02, 0.08, 0.08), seed=2)
    err = np.abs(estimate_linear(layout, exact_readings(layout, delta)) - delta)
    bound = linear_error_bound(layout, delta)
    assert np.all(err <= bound * (1 + 1e-9) + 1e-16)
    # The bound is not vacuous: the error reaches a good part of it ...
    assert np.max(err[:, 1:] / bound[:, 1:]) > 0.2
    # ... and the error is third order, as the bound says: halving the deflections divides it
    # by about 8 (a wrong A or a wrong order of the unknowns would give a first-order error).
    half = np.abs(estimate_linear(layout, exact_readings(layout, delta / 2)) - delta / 2)
    assert 7.0 < np.max(err) / np.max(half) < 9.0


def test_rate_estimates():
    delta = np.array([0.003, 0.2, -0.15])
    delta_dot = np.array([0.05, -0.4, 0.3])
    m, m_dot = exact_readings(GENERAL, delta), exact_reading_rates(GENERAL, delta, delta_dot)
    # dm/dt of eq. 6 by finite differences along the motion
    h = 1e-6
    fd = (exact_readings(GENERAL, delta + h * delta_dot)
          - exact_readings(GENERAL, delta - h * delta_dot)) / (2 * h)
    assert np.allclose(m_dot, fd, atol=1e-9)
    est = estimate_newton(GENERAL, m)
    assert np.max(np.abs(rates_exact(GENERAL, est, m_dot) - delta_dot)) < 1e-12
    # A^-1 is exact for the rates at rest
    rest = exact_reading_rates(GENERAL, np.zeros(3), delta_dot)
    assert np.max(np.abs(rates_linear(GENERAL, rest) - delta_dot)) < 1e-12


# --------------------------------------------------------------------------------- noise model


def sensors_config(**changes):
    return load_params().replace(**{f"sensors.{k}": v for k, v in changes.items()})


def test_noise_offset_and_quantisation_statistics():
    std, fs, bits = 4e-5, 0.05, 12
    adc = Adc(bits, fs)
    assert adc.step == pytest.approx(0.1 / 4096, rel=1e-15)
    offset = np.array([1e-4, -2e-4, 0.0])
    z = np.array([0.0123, -0.00456, 0.0007])
    n = 200_000
    m = corrupt(np.broadcast_to(z, (n, 3)), np.random.default_rng(5), std, adc, offset)
    # every reading is a code of the converter
    codes = m / adc.step
    assert np.max(np.abs(codes - np.round(codes))) < 1e-6
    # mean = true + offset; std = sqrt(noise^2 + LSB^2/12) (uniform quantisation error)
    err = m - z
    assert np.all(np.abs(err.mean(axis=0) - offset) < 5 * std / math.sqrt(n))
    expected_std = math.sqrt(std**2 + adc.step**2 / 12)
    assert np.allclose(err.std(axis=0), expected_std, rtol=0.01)


def test_quantisation_without_noise_and_clipping():
    adc = Adc(12, 0.05)
    z = np.linspace(-0.049, 0.049, 1001)
    m = corrupt(z, np.random.default_rng(0), 0.0, adc)
    assert np.max(np.abs(m - z)) <= adc.step / 2 + 1e-15
    assert np.max(np.abs(m - z)) > 0.45 * adc.step  # it does quantise
    assert corrupt(np.array([0.0]), np.random.default_rng(0), 0.0, adc)[0] == 0.0
    sat = corrupt(np.array([0.2, -0.2]), np.random.default_rng(0), 0.0, adc)
    assert sat[0] == pytest.approx(0.05 - adc.step) and sat[1] == pytest.approx(-0.05)
    ideal = Adc(0, 0.05)
    assert np.array_equal(corrupt(z, np.random.default_rng(0), 0.0, ideal), z)


def test_rope_sensors_noise_matches_the_configuration():
    p = sensors_config(position_noise_std=1e-4, velocity_noise_std=1e-3,
                       offset=[5e-4, 0.0, -5e-4])
    sensors = RopeSensors.from_params(p)
    delta, delta_dot = np.array([0.002, 0.004, -0.003]), np.array([0.01, 0.05, -0.02])
    reads = [sensors.read(delta, delta_dot) for _ in range(3000)]
    m = np.array([r.m for r in reads]) - exact_readings(sensors.layout, delta)
    v = np.array([r.m_dot for r in reads]) - exact_reading_rates(sensors.layout, delta,
                                                                  delta_dot)
    q, qv = sensors.position_adc.step, sensors.velocity_adc.step
    assert np.allclose(m.mean(axis=0), p.sensors.offset, atol=5 * 1e-4 / math.sqrt(3000))
    assert np.allclose(m.std(axis=0), math.sqrt(1e-4**2 + q**2 / 12), rtol=0.06)
    assert np.allclose(v.mean(axis=0), 0.0, atol=5 * 1e-3 / math.sqrt(3000))
    assert np.allclose(v.std(axis=0), math.sqrt(1e-3**2 + qv**2 / 12), rtol=0.06)


def test_the_readings_noise_is_the_generators_stream_six_normals_a_sample():
    # ideal converter, no deflection: each reading is offset + std * the sample's normal,
    # the 6 normals of a sample drawn in turn, whatever the loop reads ahead (issue 25: the
    # loop draws them a block at a time), through reads and measure_run mixed
    p = sensors_config(position_noise_std=1.0, velocity_noise_std=1.0, adc_bits=0,
                       offset=[0.0, 0.0, 0.0], estimator="true")
    s = RopeSensors.from_params(p)
    zeros = np.zeros(3)
    first = [s.read(zeros, zeros) for _ in range(100)]
    middle = s.measure_run(np.zeros((50, 3)), np.zeros((50, 3)))
    last = [s.read(zeros, zeros) for _ in range(80)]
    got = np.vstack([np.array([np.concatenate([r.m, r.m_dot]) for r in first]),
                     np.hstack([middle[0], middle[1]]),
                     np.array([np.concatenate([r.m, r.m_dot]) for r in last])])
    stream = np.random.default_rng(p.sensors.seed).standard_normal((230, 6))
    assert np.array_equal(got, stream)


def test_noise_off_and_ideal_adc_reads_eq6_exactly():
    p = sensors_config(position_noise_std=0.0, velocity_noise_std=0.0, adc_bits=0)
    s = RopeSensors.from_params(p)
    delta, delta_dot = np.array([0.01, -0.02, 0.03]), np.array([0.1, 0.2, -0.3])
    r = s.read(delta, delta_dot)
    assert np.allclose(r.m, exact_readings(s.layout, delta), rtol=0, atol=1e-16)
    assert np.allclose(r.m_dot, exact_reading_rates(s.layout, delta, delta_dot), rtol=0,
                       atol=1e-16)
    d, dd = s.estimate(r)
    assert np.max(np.abs(d - delta)) < 1e-12 and np.max(np.abs(dd - delta_dot)) < 1e-12


@pytest.mark.parametrize("method, layout", [("exact", PAPER), ("newton", GENERAL),
                                            ("linear", GENERAL)])
def test_sampled_path_computes_the_vectorised_equations(method, layout):
    # RopeSensors runs per-sample kernels on floats (speed); they must agree with the
    # vectorised functions, noise draws included (6 normals per sample, positions first).
    p = sensors_config(estimator=method, sx=layout.sx.tolist(), sz=layout.sz.tolist(),
                       offset=[1e-4, -1e-4, 2e-4])
    c = p.sensors
    s = RopeSensors.from_params(p)
    rng = np.random.default_rng(c.seed)
    padc, vadc = Adc(c.adc_bits, c.position_full_scale), Adc(c.adc_bits, c.velocity_full_scale)
    for delta, delta_dot in zip(random_deflections(50, (0.02, 0.05, 0.05), seed=3),
                                random_deflections(50, (0.1, 0.3, 0.3), seed=4), strict=True):
        r = s.read(delta, delta_dot)
        noise = rng.standard_normal(6)
        m = padc.convert(exact_readings(layout, delta) + c.offset
                         + c.position_noise_std * noise[:3])
        m_dot = vadc.convert(exact_reading_rates(layout, delta, delta_dot)
                             + c.velocity_noise_std * noise[3:])
        assert np.allclose(r.m, m, rtol=0, atol=1e-15)
        assert np.allclose(r.m_dot, m_dot, rtol=0, atol=1e-15)
        d, dd = s.estimate(r)
        d_ref, dd_ref = estimate(layout, r.m, r.m_dot, method)
        assert np.allclose(d, d_ref, rtol=0, atol=1e-13)
        assert np.allclose(dd, dd_ref, rtol=0, atol=1e-12)


def sequence(sensors: RopeSensors, n: int = 20) -> np.ndarray:
    t = np.arange(n) / 64.0
    return np.array([np.concatenate([r.m, r.m_dot]) for r in (
        sensors.read([0.003 * np.sin(7 * k), 0.004 * np.cos(5 * k), 0.002], [0.02, -0.01, 0.0])
        for k in t)])


def test_same_seed_same_readings_and_reset_restarts():
    p = load_params()
    a, b = RopeSensors.from_params(p), RopeSensors.from_params(p)
    first = sequence(a)
    assert np.array_equal(first, sequence(b))
    a.reset()
    assert np.array_equal(first, sequence(a))
    assert not np.array_equal(first, sequence(RopeSensors.from_params(p, seed=p.sensors.seed + 1)))


def test_differentiated_velocity_is_a_filtered_backward_difference():
    p = sensors_config(velocity_source="differentiated", position_noise_std=0.0, adc_bits=0)
    s = RopeSensors.from_params(p)
    ts, v = 1.0 / 64.0, 0.02
    lag = 1.0 - math.exp(-2 * math.pi * p.sensors.velocity_filter_cutoff * ts)
    out = [s.read([v * k * ts, 0.0, 0.0], [v, 0.0, 0.0]).m_dot[2] for k in range(40)]
    # a ramp from rest: the difference is v from the second sample on; the lag follows it
    expected = [0.0] + [v * (1.0 - (1.0 - lag) ** k) for k in range(1, 40)]
    assert np.allclose(out, expected, rtol=1e-12, atol=1e-15)
    assert out[-1] == pytest.approx(v, rel=1e-6)


def test_estimator_switch():
    delta, delta_dot = np.array([0.004, 0.01, -0.02]), np.array([0.03, -0.1, 0.2])
    quiet = {"position_noise_std": 0.0, "velocity_noise_std": 0.0, "adc_bits": 0}
    out = {}
    for name in ("exact", "newton", "linear", "true"):
        s = RopeSensors.from_params(sensors_config(estimator=name, **quiet))
        out[name] = s.measure(delta, delta_dot)
    assert np.array_equal(out["true"][1], delta) and np.array_equal(out["true"][2], delta_dot)
    for name in ("exact", "newton"):
        assert np.max(np.abs(out[name][1] - delta)) < 1e-12
        assert np.max(np.abs(out[name][2] - delta_dot)) < 1e-12
    assert np.allclose(out["linear"][1], estimate_linear(PAPER, out["linear"][0].m), atol=0)
    assert 1e-9 < np.max(np.abs(out["linear"][1] - delta)) < 1e-5  # small-angle error


# --------------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("sx, sz", [
    ([0.0, 0.0, 0.0], [0.6, 0.0, -0.3]),     # all on the z arm
    ([0.1, 0.2, 0.3], [0.1, 0.2, 0.3]),      # on a diagonal
    ([0.2, 0.2, 0.2], [0.1, 0.1, 0.1]),      # coincident
])
def test_collinear_layouts_give_a_clear_error(sx, sz):
    layout = Layout(sx, sz)
    for call in (layout.check, lambda: estimate_linear(layout, np.zeros(3)),
                 lambda: estimate_newton(layout, np.zeros(3))):
        with pytest.raises(LayoutError, match="collinear") as e:
            call()
        assert "\n" not in str(e.value)


def test_eq12_needs_the_paper_form_and_in_range_readings():
    with pytest.raises(LayoutError, match="paper's layout form"):
        estimate_eq12(GENERAL, np.zeros(3))
    # |(m3 - m1)/Sz1| > 1: no tilt can give it
    with pytest.raises(EstimationError, match=r"outside \[-1, 1\]"):
        estimate_eq12(PAPER, np.array([-0.7, 0.0, 0.0]))
    with pytest.raises(EstimationError, match=r"outside \[-1, 1\]"):
        estimate_eq12(PAPER, np.array([0.0, 0.9, 0.0]))
    with pytest.raises(EstimationError):
        estimate_newton(PAPER, np.array([-0.7, 0.0, 0.0]))
    with pytest.raises(EstimationError, match="not finite"):
        estimate_linear(PAPER, np.array([np.nan, 0.0, 0.0]))
    # the per-sample path of the closed loop raises the same errors
    z = np.zeros(3)
    for method, m, words in (("exact", [-0.7, 0.0, 0.0], r"outside \[-1, 1\]"),
                             ("newton", [-0.7, 0.0, 0.0], "did not converge"),
                             ("linear", [np.nan, 0.0, 0.0], "not finite")):
        s = RopeSensors.from_params(sensors_config(estimator=method))
        with pytest.raises(EstimationError, match=words):
            s.estimate(Readings(np.array(m), z, z, z))


def test_bad_layout_in_a_parameter_file_is_a_params_error(tmp_path):
    from repro.model.params import BASE_FILE

    f = tmp_path / "bad.toml"
    f.write_text(f'inherits = "{BASE_FILE}"\n[sensors]\nsx = [0.0, 0.0, 0.0]\n'
                 'sz = [0.6, 0.0, -0.6]\n')
    with pytest.raises(ParamsError, match="collinear"):
        RopeSensors.from_params(load_params(f))
    f.write_text(f'inherits = "{BASE_FILE}"\n[sensors]\nsx = [0.1, 0.6, 0.0]\n')
    with pytest.raises(ParamsError, match="eq. 12 needs"):
        RopeSensors.from_params(load_params(f))  # estimator "exact" with a general layout
    assert RopeSensors.from_params(load_params(f).replace(**{"sensors.estimator": "newton"}))


def test_every_sensor_parameter_has_an_explicit_source():
    p = load_params()
    rows = [r for r in p.rows() if r["name"].startswith("sensors.")]
    assert len(rows) == 16
    for r in rows:
        assert r["source"].startswith(("paper", "assumed")), r["name"]


# ------------------------------------------------------------ a whole run's readings at once


def platform_vibration(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` samples (64 Hz) of deflections (m, rad, rad) and rates of the platform's size:
    the static sag plus three sines."""
    t = np.arange(n) / 64.0
    delta = np.column_stack([-0.016 + 0.004 * np.sin(15 * t), 0.01 * np.sin(17 * t + 0.3),
                             -0.008 * np.cos(21 * t)])
    delta_dot = np.column_stack([0.06 * np.cos(15 * t), 0.17 * np.cos(17 * t + 0.3),
                                 0.17 * np.sin(21 * t)])
    return delta, delta_dot


@pytest.mark.parametrize("estimator, velocity_source", [
    ("exact", "measured"), ("linear", "measured"), ("true", "measured"), ("newton", "measured"),
    ("exact", "differentiated")])
def test_measure_run_is_bit_identical_to_sample_by_sample(estimator, velocity_source):
    # vibration of the platform's size, with noise and quantisation on (the defaults)
    delta, delta_dot = platform_vibration(400)
    s = RopeSensors.from_params(sensors_config(estimator=estimator,
                                               velocity_source=velocity_source))
    rows = [s.measure(d, dd) for d, dd in zip(delta, delta_dot, strict=True)]
    one_by_one = [np.array([r[0].m for r in rows]), np.array([r[0].m_dot for r in rows]),
                  np.array([r[1] for r in rows]), np.array([r[2] for r in rows])]
    s.reset()
    at_once = s.measure_run(delta, delta_dot)
    for a, b in zip(one_by_one, at_once, strict=True):
        assert a.shape == b.shape == (400, 3)
        # bit for bit (signed zeros too): same noise draws, same operations
        assert a.tobytes() == b.tobytes()
    # the readings do vary (quantised vibration, not a constant)
    assert len(np.unique(at_once[0][:, 0])) > 20
    # and the generator is left where the per-sample reads leave it
    s.reset()
    s.measure_run(delta[:10], delta_dot[:10])
    after_run = s.measure(delta[10], delta_dot[10])
    s.reset()
    for d, dd in zip(delta[:10], delta_dot[:10], strict=True):
        s.measure(d, dd)
    assert np.array_equal(s.measure(delta[10], delta_dot[10])[0].m, after_run[0].m)


@pytest.mark.parametrize("changes", [{}, {"adc_bits": 0}, {"offset": [1e-3, -2e-3, 5e-4]}])
def test_measure_run_compiled_is_the_vectorised_numpy_to_the_bit(changes):
    """The default configuration's measure_run (the loop's compiled kernel row by row) and
    the numpy path it replaced (still the path of the other estimators and of a failure),
    fed the same noise rows: the same bits, and the same sensor state after."""
    delta, delta_dot = platform_vibration(700)
    s = RopeSensors.from_params(sensors_config(**changes))
    assert s._measure_run_kernel is not None
    compiled = s.measure_run(delta, delta_dot)
    after = s.measure(delta[0], delta[0] * 0.0)[0].m
    s.reset()
    numpy_path = s._measure_run_numpy(delta, delta_dot, s._noise_rows(len(delta)))
    assert np.array_equal(s.measure(delta[0], delta[0] * 0.0)[0].m, after)
    for a, b in zip(compiled, numpy_path, strict=True):
        assert a.shape == b.shape == (700, 3)
        assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("estimator", ["exact", "linear"])
def test_measure_run_reads_a_zero_code_as_plus_zero_as_the_loop(estimator):
    """Readings that round to code 0 from below (noise off, tiny negative positions and
    rates): +0.0 in measure_run, as in the per-sample kernels (Python's int 0), on the compiled
    path (exact) and the numpy path (linear), not numpy's rint's -0.0."""
    s = RopeSensors.from_params(sensors_config(estimator=estimator, position_noise_std=0.0,
                                               velocity_noise_std=0.0))
    n = 20
    delta = np.zeros((n, 3))
    delta[:, 0] = -1e-12 * np.arange(1, n + 1)  # gamma: m_i = gamma exactly (alpha = beta = 0)
    delta_dot = np.zeros((n, 3))
    delta_dot[:, 0] = -1e-12
    rows = [s.measure(d, dd) for d, dd in zip(delta, delta_dot, strict=True)]
    s.reset()
    at_once = s.measure_run(delta, delta_dot)
    one_by_one = [np.array([r[0].m for r in rows]), np.array([r[0].m_dot for r in rows])]
    for a, b in zip(one_by_one, at_once[:2], strict=True):
        assert np.all(a == 0.0) and not np.any(np.signbit(a))
        assert a.tobytes() == b.tobytes()


def test_measure_run_rejects_what_measure_rejects():
    # an offset of sensor 1 beyond Sz1 leaves eq. 12's arcsin no pose to return
    s = RopeSensors.from_params(sensors_config(adc_bits=0, offset=[0.7, 0.0, 0.0]))
    with pytest.raises(EstimationError, match="outside") as one:
        s.measure(np.zeros(3), np.zeros(3))
    s.reset()
    with pytest.raises(EstimationError, match="outside") as run:
        s.measure_run(np.zeros((2, 3)), np.zeros((2, 3)))
    assert str(one.value) == str(run.value)
