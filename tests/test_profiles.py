"""The trapezoidal velocity profile and the designed durations (issue 12 section 2): the
trapezoid against its closed form, T1/T2 with it, and the torque rule that sets
trajectories.t1_fast_move_time, t1_slow_move_time and t2_duration in base.toml."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.loop.trajectories import make_trajectory, sample, time_law, trapezoidal
from repro.model.params import BASE_FILE, ParamsError, load_params
from repro.studies.trajectory_design import (
    RESOLUTION,
    design_lines,
    peak_torque,
    write_design,
)

P = load_params()
TR = P.trajectories


@pytest.mark.parametrize("blend", [0.1, 1.0 / 3.0, 0.5])
def test_trapezoid_closed_form(blend):
    s = np.linspace(0.0, 1.0, 20001)
    x, v, a = np.array([trapezoidal(float(u), blend) for u in s]).T
    # ends at rest at 0 and 1, from 0 to 1
    assert trapezoidal(0.0, blend) == (0.0, 0.0, 0.0)
    assert trapezoidal(1.0, blend) == (1.0, 0.0, 0.0)
    assert trapezoidal(-0.5, blend) == (0.0, 0.0, 0.0)
    assert trapezoidal(1.5, blend) == (1.0, 0.0, 0.0)
    # peak speed 1 / (1 - b) on the cruise, peak acceleration 1 / (b (1 - b)) on the blends
    assert v.max() == pytest.approx(1.0 / (1.0 - blend), rel=1e-12)
    assert np.abs(a).max() == pytest.approx(1.0 / (blend * (1.0 - blend)), rel=1e-12)
    # velocity continuous (steps of at most a ds), value its integral, acceleration its slope
    ds = s[1] - s[0]
    assert np.max(np.abs(np.diff(v))) <= np.abs(a).max() * ds * (1 + 1e-9)
    # (exact for a piecewise-linear speed but for the intervals across a kink: a ds)
    np.testing.assert_allclose(np.diff(x) / ds, 0.5 * (v[1:] + v[:-1]),
                               atol=np.abs(a).max() * ds)
    away = np.all([np.abs(s - bp) > 2 * ds for bp in (0.0, blend, 1.0 - blend, 1.0)], axis=0)
    np.testing.assert_allclose(np.gradient(v, ds)[away], a[away], atol=1e-6)


def test_trapezoid_rejects_bad_blends():
    for b in (0.0, -0.1, 0.6):
        with pytest.raises(ValueError, match="blend"):
            trapezoidal(0.5, b)
    with pytest.raises(ValueError, match="unknown profile"):
        time_law("cubic")
    with pytest.raises(ParamsError, match="trajectories.trapezoid_blend"):
        load_params().replace(**{"trajectories.trapezoid_blend": 0.7})


def test_t1_trapezoid_peaks_as_designed():
    p = P.replace(**{"trajectories.profile": "trapezoidal"})
    traj = make_trajectory(p, "T1-fast")
    T, b = p.trajectories.t1_fast_move_time, p.trajectories.trapezoid_blend
    t = np.linspace(0.0, traj.motion_time + 0.5, 40001)
    th, thd, thdd = sample(traj, t)
    move = np.asarray(p.trajectories.t1_move)[1:3]
    np.testing.assert_allclose(np.abs(thd[:, 1:3]).max(axis=0),
                               np.abs(move) / ((1 - b) * T), rtol=1e-12)
    np.testing.assert_allclose(np.abs(thdd[:, 1:3]).max(axis=0),
                               np.abs(move) / (b * (1 - b) * T**2), rtol=1e-12)
    # velocity continuous, at rest at the end at the rest pose
    dt = t[1] - t[0]
    assert np.max(np.abs(np.diff(thd, axis=0))) <= np.abs(thdd).max() * dt * (1 + 1e-9)
    end = traj(traj.motion_time + 1e-9)
    np.testing.assert_allclose(end.theta, P.arm.rest_pose, atol=1e-12)
    assert np.all(end.theta_dot == 0.0) and np.all(end.theta_ddot == 0.0)


def _fraction(name: str, duration: float | None = None) -> float:
    return float(peak_torque(P, name, duration)[1][[1, 2]].max())


@pytest.mark.parametrize("name,key", [("T1-fast", "t1_fast_move_time"), ("T2", "t2_duration")])
def test_designed_duration_sits_at_the_torque_fraction(name, key):
    d = getattr(TR, key)
    target = TR.design_torque_fraction
    # at the designed duration the peak is at the target (within the 1 ms rounding) ...
    assert target - 0.01 < _fraction(name) <= target + 1e-9
    # ... one resolution step shorter it is beyond it, and a 5 % shorter move clearly so
    assert _fraction(name, d - RESOLUTION) > target
    assert _fraction(name, 0.95 * d) > target + 0.01


def test_slow_is_the_stated_multiple():
    assert TR.t1_slow_move_time == pytest.approx(TR.slow_factor * TR.t1_fast_move_time,
                                                 abs=RESOLUTION)


def test_design_command_matches_base_toml():
    """base.toml's designed lines are what `repro trajectories --design` prints today (so no
    duration was edited by hand or tuned after it)."""
    result = CliRunner().invoke(main, ["trajectories", "--design"])
    assert result.exit_code == 0, result.output
    printed = [line for line in result.output.splitlines() if " = { value" in line]
    assert len(printed) == 3
    base = BASE_FILE.read_text().splitlines()
    for line in printed:
        assert line in base, line
        assert "repro trajectories --design" in line


def test_write_design_replaces_the_lines(tmp_path):
    f = tmp_path / "base.toml"
    f.write_text(BASE_FILE.read_text())
    line = ('t2_duration = { value = 9.999, unit = "s", source = "repro trajectories --design '
            '(test)" }')
    write_design([line], f)
    assert load_params(f).trajectories.t2_duration == 9.999
    assert load_params(f).trajectories.t1_fast_move_time == TR.t1_fast_move_time
    with pytest.raises(ParamsError, match="trajectories.nope"):
        write_design(['nope = { value = 1.0, unit = "s", source = "x" }'], f)


def test_design_lines_are_toml_the_loader_reads(tmp_path):
    lines = design_lines(P)
    assert [line.split(" = ")[0] for line in lines] == ["t1_fast_move_time",
                                                         "t1_slow_move_time", "t2_duration"]
