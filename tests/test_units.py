"""The units study (issue 13 section 3): the scales of damper.delta_units, the three PD
statements on synthetic runs with known answers, and the study end to end on a tiny subset."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import synthetic_runs as syn
from click.testing import CliRunner

from repro.analysis.claims import evaluate_claim
from repro.cli_studies import units_cmd
from repro.control.deflection import UNIT_SCALE, DeflectionReference
from repro.model.params import DELTA_UNITS, ParamsError, delta_unit_scale, load_params
from repro.runs.experiment import stored_signs
from repro.runs.store import RunStore
from repro.studies import units as us

# ---------------------------------------------------------------------------------------------
# The scales


def test_si_and_mm_mrad_scales_are_the_old_ones_bit_for_bit():
    # the two scales that existed before: [1, 1, 1] and [1e3, 1e3, 1e3], exactly
    assert UNIT_SCALE["SI"].tobytes() == np.array([1.0, 1.0, 1.0]).tobytes()
    assert UNIT_SCALE["mm-mrad"].tobytes() == np.array([1e3, 1e3, 1e3]).tobytes()
    assert UNIT_SCALE["m-rad"].tobytes() == UNIT_SCALE["SI"].tobytes()
    assert load_params().damper.delta_units == "SI"


def test_every_length_angle_pair_is_a_choice_with_its_factors():
    assert len(DELTA_UNITS) == 10 and "SI" in DELTA_UNITS
    length = {"m": 1.0, "cm": 1e2, "mm": 1e3}
    angle = {"rad": 1.0, "mrad": 1e3, "deg": float(np.degrees(1.0))}
    for lu, lf in length.items():
        for au, af in angle.items():
            assert delta_unit_scale(f"{lu}-{au}") == pytest.approx((lf, af, af), rel=1e-15)
    with pytest.raises(ValueError, match="unknown delta units"):
        delta_unit_scale("furlong-rad")
    with pytest.raises(ParamsError, match="delta_units"):
        load_params().replace(**{"damper.delta_units": "furlong-rad"})


def test_cm_deg_multiplies_delta_into_cm_and_degrees():
    ref = DeflectionReference("initial-rest", 1.0, 1 / 64, "cm-deg")
    zero = np.array([0.01, 0.002, -0.003, 0, 0, 0])
    ref(zero[:3], zero[3:])  # sets the zero
    delta = zero[:3] + np.array([0.002, 0.01, -0.02])       # +2 mm, +0.01 rad, -0.02 rad
    rate = np.array([0.05, -0.1, 0.3])                       # m/s, rad/s
    d, dd = ref(delta, rate)
    np.testing.assert_allclose(d, [0.2, np.degrees(0.01), np.degrees(-0.02)], rtol=1e-12)
    np.testing.assert_allclose(dd, [5.0, np.degrees(-0.1), np.degrees(0.3)], rtol=1e-12)


def test_point_configs_are_grid_configs_with_the_gains_in_the_units():
    from repro.identify.signs import SignMatrices
    from repro.studies.sweep import grid_configs

    params, signs = load_params(), SignMatrices()
    template = us.template_config(params, "T1-fast", 8.0, signs)
    points = us.point_configs(template, "cm-deg", [(8.0, 0.0), (0.0, 0.0), (4.0, 0.25)], "x/")
    for (p, v), (key, config) in points.items():
        units = "SI" if p == v == 0 else "cm-deg"
        ref = grid_configs(params.replace(**{"damper.delta_units": units}), "T1-fast", 8.0,
                           [p], [v], prefix="x/", signs=signs)
        assert key in ref and config == ref[key]
    assert template["params"]["damper"]["kdp"] == 0.0  # the template is not changed


# ---------------------------------------------------------------------------------------------
# The statements on synthetic runs (analytic sensor signals: the ratios are known)


def _claim():
    return us.load_units_spec().claim()


def test_negligible_uses_the_claims_file_criterion():
    claim = _claim()
    assert claim.id == "fig7-negligible" and claim.threshold == 0.8
    same = us.negligible_statement(claim, {"kdp8": syn.run("kdp8", kdp=8.0),
                                           "kd0": syn.run("kd0")})
    assert same.verdict == "pass" and same.value == pytest.approx(1.0)
    damped = us.negligible_statement(claim, {"kdp8": syn.run("kdp8", kdp=8.0, amp=1e-4),
                                             "kd0": syn.run("kd0", amp=3e-4)})
    assert damped.verdict == "fail" and damped.value == pytest.approx(1 / 3, rel=1e-6)
    unstable = us.negligible_statement(claim, {"kdp8": syn.run("kdp8", status="unstable",
                                                               stop=4.0),
                                               "kd0": syn.run("kd0")})
    assert unstable.verdict == "fail"  # the claim's if_unstable


def _grid(amps: dict[tuple[float, float], float], unstable: tuple = ()) -> dict:
    return {g: syn.run(f"p{g}", kdp=g[0], kdv=g[1], amp=a, trajectory="T2", duration=6.0,
                       motion_time=2.0, **({"status": "unstable", "stop": 3.0}
                                           if g in unstable else {}))
            for g, a in amps.items()}


def test_best_holds_within_the_tolerance_and_fails_beyond_it():
    best = (4.0, 0.25)
    close = _grid({(0.0, 0.0): 3e-4, best: 2e-4, (16.0, 1.0): 1.8e-4})
    s = us.best_statement(close, best, 0.8)
    assert s.verdict == "pass" and s.value == pytest.approx(0.9, rel=1e-6)
    assert "kdp16-kdv1" in s.text
    far = _grid({(0.0, 0.0): 3e-4, best: 2e-4, (16.0, 1.0): 1e-4})
    s = us.best_statement(far, best, 0.8)
    assert s.verdict == "fail" and s.value == pytest.approx(0.5, rel=1e-6)
    # an unstable point does not count, however small its (truncated) vibration
    ignored = _grid({(0.0, 0.0): 3e-4, best: 2e-4, (16.0, 1.0): 1e-6}, unstable=[(16.0, 1.0)])
    s = us.best_statement(ignored, best, 0.8)
    assert s.verdict == "pass" and s.value == pytest.approx(1.0) and "1 of 3" in s.text
    # the best itself unstable: fails
    s = us.best_statement(_grid({(0.0, 0.0): 3e-4, best: 2e-4}, unstable=[best]), best, 0.8)
    assert s.verdict == "fail"


def test_larger_needs_one_unstable_point():
    ok = {(16.0, 0.0): syn.run("a"), (32.0, 0.0): syn.run("b")}
    assert us.larger_statement(ok).verdict == "fail"
    one = {**ok, (16.0, 1.0): syn.run("c", status="unstable", stop=3.0)}
    s = us.larger_statement(one)
    assert s.verdict == "pass" and s.value == 1.0 and "kdp16-kdv1" in s.text
    failed = {(16.0, 0.0): syn.run("f", status="failed", stop=0.5)}
    assert us.larger_statement(failed).verdict == "n/a"


def test_all_three():
    p, f, n = us.Statement("pass"), us.Statement("fail"), us.Statement(us.NOT_RUN)
    assert us.all_three([p, p, p]) == "pass"
    assert us.all_three([p, f, n]) == "fail"
    assert us.all_three([p, n, p]) == us.NOT_RUN


# ---------------------------------------------------------------------------------------------
# The study end to end, on a tiny subset


def test_tiny_study_end_to_end(tmp_path):
    from repro.figures.units import draw_units_study
    from repro.report import units_part

    spec = us.load_units_spec(scales=["SI", "mm-mrad"], best_kdp=[0.0, 4.0],
                              best_kdv=[0.0, 0.25], larger=[(16.0, 1.0)],
                              durations={"T1-fast": 3.0, "T2": 3.0}, prune=True)
    store = RunStore(tmp_path / "data")
    study = us.units_study(spec, store)
    assert [s.units for s in study.scales] == ["SI", "mm-mrad"]
    # kd0 is one SI run for both scales: 1 kd0 + 2 kdp8 + 2 larger + the NN of Fig. 9, plus
    # the T2 grid where (1) and (3) hold
    gridded = [s.units for s in study.scales if s.best.verdict != us.NOT_RUN]
    assert study.points == 6 + (4 * len(gridded) - (len(gridded) > 1) if gridded else 0)
    assert study.computed == study.points and study.cached == 0
    # (1) is the claims file's verdict on the very same runs
    for s in study.scales:
        runs = study.runs[s.units]["fig7"]
        assert s.negligible.verdict == evaluate_claim(_claim(), {"fig7": runs}).verdict
        assert runs["kd0"].config["params"]["damper"]["delta_units"] == "SI"
        assert runs["kdp8"].config["params"]["damper"]["delta_units"] == s.units
    # pruned where (1) or (3) fails
    for s in study.scales:
        assert (s.best.verdict == us.NOT_RUN) == (not (s.negligible.holds and s.larger.holds))
    again = us.units_study(spec, store)
    assert again.computed == 0 and again.cached == study.points
    path = us.write_units_table(study, tmp_path / "out")
    table = us.read_units_table(tmp_path / "out")
    assert path.name == us.TABLE_NAME and list(table.scale) == ["m-rad", "mm-mrad"]
    assert list(table.all_three) == [s.verdict for s in study.scales]
    figs = draw_units_study(study, tmp_path / "figs")
    assert (tmp_path / "figs" / "units_study.png") in figs
    drawn = (tmp_path / "figs" / "fig7_units.png").exists()
    assert drawn == bool(study.passing()) == (tmp_path / "figs" / "fig9_units.png").exists()
    text = units_part(tmp_path / "out", tmp_path / "figs", tmp_path)
    assert "reading of the paper, not a measurement" in text and "| m-rad |" in text


def test_second_stage_handed_ahead_gives_the_same_study(tmp_path):
    """The pipeline hands the second stage to the workers before the study's turn
    (prefetch_second_stage): the study then claims those points, and its results are those of
    the study run in one go."""
    from repro.runs.executors import ProcessExecutor, SerialExecutor, prefetch_points

    spec = us.load_units_spec(scales=["SI", "mm-mrad"], best_kdp=[0.0, 4.0],
                              best_kdv=[0.0, 0.25], larger=[(16.0, 1.0)],
                              durations={"T1-fast": 3.0, "T2": 3.0}, prune=False)
    serial = us.units_study(spec, RunStore(tmp_path / "serial"))
    assert us.prefetch_second_stage(spec, RunStore(tmp_path / "x"), SerialExecutor()) == 0
    store = RunStore(tmp_path / "ahead")
    with ProcessExecutor(2) as pool:
        first = us.first_stage_configs(spec, stored_signs(store))
        assert prefetch_points(first, store, pool) == len({store.key_for(c)
                                                          for c in first.values()})
        handed = us.prefetch_second_stage(spec, store, pool)
        # unpruned: every grid point at both scales and the NN run of Fig. 9, none stored yet
        assert handed == 2 * 4 - 1 + 1  # the kd0 grid point is the one SI run of both scales
        ahead = us.units_study(spec, store, pool)
        assert pool.unclaimed() == 0
    assert ahead.points == serial.points and ahead.computed == handed
    for a, b in zip(ahead.scales, serial.scales, strict=True):
        assert (a.negligible, a.best, a.larger) == (b.negligible, b.best, b.larger)


def test_alternative_panels_and_report_when_a_scale_passes(tmp_path):
    from repro.figures.units import draw_alternative, draw_units
    from repro.report import units_part

    fig7 = {"kdp8": syn.run("kdp8", kdp=8.0), "kd0": syn.run("kd0")}
    fig9 = {"nn": syn.run("nn", damper="nn", trajectory="T2", duration=6.0, motion_time=2.0),
            "kdp4-kdv0.25": syn.run("kdp4-kdv0.25", kdp=4.0, kdv=0.25, trajectory="T2",
                                    duration=6.0, motion_time=2.0)}
    figs = tmp_path / "figs"
    paths = draw_alternative(7, fig7, "cm-deg", figs) + draw_alternative(9, fig9, "cm-deg", figs)
    assert {p.name for p in paths} >= {"fig7_units.png", "fig9_units.png"}
    row = {c: "" for c in us.TABLE_COLUMNS}
    row.update(scale="cm-deg", delta_units="cm-deg", length_factor=100.0,
               angle_factor=math.degrees(1.0), negligible_value=0.9, negligible_verdict="pass",
               best_value=0.95, best_verdict="pass", larger_value=2.0, larger_verdict="pass",
               holding=3, all_three="pass")
    data = tmp_path / "data"
    data.mkdir()
    pd.DataFrame([row], columns=us.TABLE_COLUMNS).to_csv(data / us.TABLE_NAME, index=False)
    draw_units(us.read_units_table(data), figs)
    text = units_part(data, figs, tmp_path)
    assert "All three hold at: cm-deg" in text
    assert "figs/fig7_units.png" in text and "figs/fig9_units.png" in text
    assert "Not run here" in units_part(tmp_path / "empty", figs, tmp_path)


def test_cli_bad_scale_is_one_line_exit_2(tmp_path):
    res = CliRunner().invoke(units_cmd, ["--scale", "furlong-rad", "--data-dir",
                                         str(tmp_path)])
    assert res.exit_code == 2 and "furlong-rad" in res.output
    assert len(res.output.strip().splitlines()) == 1
