"""The linearised plant as python-control systems (repro.identify.linear_model, repro linearize):
its modes are repro resonance's model column, a small pulse through it is the nonlinear loop's,
its names, shapes and output rows, and the command's file round trip and one-line errors."""

from __future__ import annotations

import importlib.util
import math
import os
from pathlib import Path

import control
import numpy as np
import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.identify.linear_model import (
    INPUTS,
    OUTPUTS,
    RATE_OUTPUTS,
    STATES,
    linear_plant,
    load_plant,
    pulse_match,
    resolve_pose,
    save_plant,
)
from repro.identify.lqr_design import linearise
from repro.identify.modes import model_modes
from repro.model.params import ParamsError, load_params
from repro.model.sensors import Layout, exact_readings

P = load_params()

#: Relative tolerance between the StateSpace's modes and model_modes': both are eigenvalues of
#: the same sampled loop, the StateSpace's A only conjugated by the diagonal +-1 of e =
#: theta_des - theta (a similarity), so they differ by the eigensolver's rounding (~1e-13 on
#: |z| ~ 1, amplified by 1 / (1 - |z|) ~ 100 in the damping ratio); 1e-9 leaves room for that
#: and nothing else.
MODE_TOL = 1e-9

#: Relative RMS error allowed between the linear model's pulse response and the nonlinear
#: loop's at 1 % of the resonance study's pulse: measured 0.009-0.049 % on the six outputs at
#: the three named poses (the integrator's error at Ts/3 and the Coulomb law's curvature inside
#: its zone); 0.5 % is ten times that, and far below the 38-44 % of the full-size pulse, whose
#: joint rates leave the friction's zone (test_a_large_pulse_is_not_linear).
PULSE_TOL = 5e-3


@pytest.mark.parametrize("pose", ["rest", "T1-far"])
def test_modes_are_resonances_model_column(pose):
    """The discrete poles, mapped by python-control's own control.damp (wn, zeta of
    s = ln(z) / dt), hold every mode repro resonance's model column gives at the pose."""
    angles = resolve_pose(P, pose)
    plant = linear_plant(P, angles)
    model = model_modes(P, angles)
    wn, zeta, _ = control.damp(plant.system, doprint=False)
    for m in model:
        gap = np.abs(wn / (2 * math.pi) / m.natural_frequency - 1)
        k = int(np.argmin(gap))
        assert gap[k] < MODE_TOL, (pose, m)
        assert abs(zeta[k] - m.damping) < MODE_TOL * 100, (pose, m, zeta[k])
    mine = plant.platform_modes()
    assert [round(m.natural_frequency, 9) for m in mine] == \
        [round(m.natural_frequency, 9) for m in model]
    # the platform modes are the lightly damped 2.5-4 Hz ones (base.toml's platform; repro plant)
    assert all(2.0 < m.natural_frequency < 4.5 and 0 < m.damping < 0.1 for m in mine)


def test_closed_servo_is_the_lqr_designs_loop():
    """With friction off the closed system is linearise()'s loop (the LQR's design model)."""
    plant = linear_plant(P, servo="closed", friction="off")
    loop = linearise(P)
    np.testing.assert_allclose(plant.system.A, loop.a, atol=1e-12)
    np.testing.assert_allclose(plant.system.B, loop.b, atol=1e-15)


def test_names_shapes_and_units():
    plant = linear_plant(P, rates=True)
    s = plant.system
    assert s.dt == pytest.approx(1.0 / 64.0)
    assert s.A.shape == (18, 18) and s.B.shape == (18, 2) and s.C.shape == (12, 18)
    assert plant.states == list(STATES) and plant.inputs == ["u_d2", "u_d3"] == list(INPUTS)
    assert plant.outputs == [*OUTPUTS, *RATE_OUTPUTS]
    assert plant.outputs[:6] == ["gamma", "alpha", "beta", "m1", "m2", "m3"]
    assert plant.units["gamma"] == "m" and plant.units["alpha"] == "rad"
    assert plant.units["m2_dot"] == "m/s" and plant.units["u_d3"] == "N m"
    assert plant.units["e4_dot"] == "rad/s"
    assert set(plant.units) == {*plant.states, *plant.inputs, *plant.outputs}
    assert not np.any(s.D)
    assert linear_plant(P).system.C.shape == (6, 18)


def test_reading_rows_are_eq6s_derivative():
    """The rope readings' rows: a central difference of eq. 6 (exact_readings) at the
    equilibrium's sag, on the deflection states (and the same on their rates)."""
    plant = linear_plant(P, resolve_pose(P, "T2-half"), rates=True)
    layout = Layout.from_config(P.sensors)
    d0, h = plant.q0[:3], 1e-6
    jac = np.column_stack([(exact_readings(layout, d0 + h * e) - exact_readings(layout, d0 - h * e))
                           / (2 * h) for e in np.eye(3)])
    c = np.asarray(plant.system.C)
    np.testing.assert_allclose(c[3:6, :3], jac, atol=1e-8)
    np.testing.assert_allclose(c[9:12, 9:12], jac, atol=1e-8)
    assert not np.any(c[3:6, 3:]) and not np.any(c[9:12, :9])


@pytest.mark.parametrize("pose, servo", [("rest", "closed"), ("T1-far", "open")])
def test_small_pulse_matches_the_nonlinear_loop(pose, servo):
    plant = linear_plant(P, resolve_pose(P, pose), servo=servo)
    match = pulse_match(P, plant)
    err = match.relative_rms_error()
    assert match.nonlinear.shape == match.linear.shape == (len(match.t), 6)
    assert np.all(np.max(np.abs(match.nonlinear), axis=0) > 1e-7)  # a response to compare
    assert np.all(err < PULSE_TOL), dict(zip(match.outputs, err, strict=True))


def test_a_large_pulse_is_not_linear():
    """The comparison can fail: the resonance study's full pulse runs the joints beyond the
    Coulomb law's zone, and the linear model (its slope at rest) overdamps them."""
    err = pulse_match(P, linear_plant(P), scale=1.0).relative_rms_error()
    assert np.all(err > 10 * PULSE_TOL)


def test_open_servo_is_unstable_and_keeps_the_equilibrium():
    closed, opened = linear_plant(P), linear_plant(P, servo="open")
    np.testing.assert_array_equal(closed.q0, opened.q0)
    assert np.max(np.abs(closed.system.poles())) < 1.0
    assert np.max(np.abs(opened.system.poles())) > 1.0  # gravity tips the free arm
    np.testing.assert_array_equal(closed.system.B, opened.system.B)  # u_d's own effect


def test_save_and_load_round_trip(tmp_path):
    plant = linear_plant(P, resolve_pose(P, "T1-far"), servo="open", rates=True)
    path = save_plant(plant, tmp_path / "m.npz")
    back = load_plant(path)
    for key in "ABCD":
        np.testing.assert_array_equal(getattr(back.system, key), getattr(plant.system, key))
    assert back.system.dt == plant.system.dt and back.servo == "open"
    assert (back.states, back.inputs, back.outputs) == (plant.states, plant.inputs,
                                                        plant.outputs)
    assert back.units == plant.units
    np.testing.assert_array_equal(back.pose, plant.pose)
    assert [m.natural_frequency for m in back.modes()] == \
        [m.natural_frequency for m in plant.modes()]
    assert not [p.name for p in tmp_path.iterdir() if p.name != "m.npz"]  # no temp file left


def test_command_writes_the_model(tmp_path):
    out = tmp_path / "model.npz"
    r = CliRunner().invoke(main, ["linearize", "--pose", "T2-half", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "3.9" in r.output and "platform" in r.output and "u_d2 (N m)" in r.output
    with np.load(out, allow_pickle=False) as d:
        assert list(d["outputs"]) == list(OUTPUTS) and float(d["dt"]) == 1.0 / 64.0
        expected = linear_plant(P, resolve_pose(P, "T2-half")).system
        np.testing.assert_array_equal(d["A"], expected.A)
        np.testing.assert_array_equal(d["pose"], resolve_pose(P, "T2-half"))
    angles = "0,-0.4,0.6,0,0.2,0"
    r = CliRunner().invoke(main, ["linearize", f"--pose={angles}", "--servo", "open"])
    assert r.exit_code == 0 and "servo open" in r.output and "unstable" in r.output


@pytest.mark.parametrize("argv, words", [
    (["--pose", "upright"], "expected one of rest, T1-far, T2-half"),
    (["--pose", "0,0,0"], "6 comma-separated"),
    (["--pose", "0,9,0,0,0,0"], "joint 2 at 9.0000 rad is outside its limits"),
    (["--pose", "0,nan,0,0,0,0"], "finite"),
])
def test_bad_pose_is_one_line(argv, words):
    r = CliRunner().invoke(main, ["linearize", *argv])
    lines = r.output.strip().splitlines()
    assert r.exit_code == 2 and len(lines) == 1 and lines[0].startswith("error:"), r.output
    assert words in lines[0]


def test_bad_target_is_refused_before_work(tmp_path):
    for target, words in ((tmp_path, "not a regular file"),
                          (tmp_path / "none" / "m.npz", "no folder"),
                          (tmp_path / "m.txt", "*.npz")):
        r = CliRunner().invoke(main, ["linearize", "--out", str(target)])
        lines = r.output.strip().splitlines()
        assert r.exit_code == 2 and len(lines) == 1 and words in lines[0], r.output
    locked = tmp_path / "ro.npz"
    locked.write_bytes(b"keep")
    os.chmod(locked, 0o444)  # read-only by its mode bits (refused for root too)
    r = CliRunner().invoke(main, ["linearize", "--out", str(locked)])
    assert r.exit_code == 2 and "read-only" in r.output and locked.read_bytes() == b"keep"


def test_bad_arguments_of_the_function():
    with pytest.raises(ParamsError, match="servo"):
        linear_plant(P, servo="half")
    with pytest.raises(ParamsError, match="friction"):
        linear_plant(P, friction="stiction")
    with pytest.raises(ParamsError, match="pose"):
        linear_plant(P, np.zeros(5))


# ---------------------------------------------------------------------------------------------
# The example: a damper designed with python-control from the linear model

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "linear_design" / "lqg_damper.py"
EXAMPLE_CLASS = f"{EXAMPLE}:LinearLqgDamper"


def _example():
    spec = importlib.util.spec_from_file_location("linear_design_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_example_design_damps_the_models_modes():
    ex = _example()
    model, ctrl = ex.design(P, "high-pass")
    assert model.nstates == 24 and ctrl.ninputs == 6 and ctrl.noutputs == 2
    closed = control.feedback(model, ctrl, sign=1)
    assert np.max(np.abs(closed.poles())) < 1.0

    def damping(sys_):  # the damping ratios of the three platform modes (2-4.5 Hz)
        wn, zeta, poles = control.damp(sys_, doprint=False)
        keep = (poles.imag > 0) & (wn / (2 * np.pi) > 2.0) & (wn / (2 * np.pi) < 4.5)
        return np.sort(zeta[keep])[:3]

    # the least damped platform mode: zeta 0.030 on the model (friction off), 0.129 closed
    assert damping(closed).min() > 2 * damping(model).min(), (damping(closed), damping(model))


def test_example_damper_reduces_the_vibration_after_t1_fast():
    """In the loop (the class itself, in this process): the residual vibration on m2 and m3
    in the 2 s after T1-fast falls below rigid-body control's (measured 0.70 and 0.53 of it at
    rho = 1 with the high-pass reference; 0.9 allows for a change of the plant's numbers)."""
    from repro.control.deflection import DeflectionReference
    from repro.loop.simulate import simulate
    from repro.loop.trajectories import make_trajectory

    ts = 1.0 / P.simulation.sample_rate
    motion = make_trajectory(P, "T1-fast")
    damper = _example().LinearLqgDamper(P, ts, None, DeflectionReference.from_params(P.damper,
                                                                                     ts))
    rms = []
    for d in (None, damper):
        r = simulate(P, motion, motion.motion_time + 2.0, damper=d)
        assert r.status == "ok", r.reason
        after = r.t >= motion.motion_time
        rms.append(np.std(r.m[after, 1:3], axis=0))
    ratio = rms[1] / rms[0]
    assert np.all(ratio < 0.9), ratio


def test_example_runs_as_a_user_damper():
    """Through the user-damper machinery the contest uses (its own process, rho a tunable)."""
    from repro.control.registry import damper_kind, make_damper
    from repro.loop.simulate import simulate
    from repro.loop.trajectories import Hold

    kind = damper_kind(EXAMPLE_CLASS)
    assert [t.key for t in kind.tunables] == ["damper_args.rho"] and not kind.uses_sign_matrix
    damper = make_damper(P, EXAMPLE_CLASS, duration=0.5, damper_args={"rho": 2.0})
    try:
        r = simulate(P, Hold(np.asarray(P.arm.rest_pose)), 0.5, damper=damper)
    finally:
        damper.close()
    assert r.status == "ok" and np.all(np.isfinite(r.u_d))
    assert not np.any(r.u_d[:, [0, 3, 4, 5]])


# ---------------------------------------------------------------------------------------------
# README.md's section "The linear model"

README = Path(__file__).resolve().parents[1] / "README.md"


def _section() -> str:
    text = README.read_text()
    start = text.index("## The linear model")
    return text[start:text.index("\n## ", start + 1)]


def test_readme_example_prints_what_it_says(capsys):
    section = _section()
    code = section.split("```python\n")[1].split("```")[0]
    assert len(code.strip().splitlines()) == 5
    exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out.strip()
    assert f"prints `{printed}`" in " ".join(section.split())


def test_readme_pulse_numbers_are_measured_now():
    """The section's range of the relative RMS error over the three poses and both servos."""
    errors = np.concatenate([pulse_match(P, linear_plant(P, resolve_pose(P, pose), servo=servo)
                                         ).relative_rms_error()
                             for pose in ("rest", "T1-far", "T2-half")
                             for servo in ("closed", "open")])
    quoted = f"{100 * errors.min():.3f}-{100 * errors.max():.3f} %"
    assert quoted in " ".join(_section().split()), quoted
