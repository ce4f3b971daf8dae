"""repro.analysis.claims at its edges (issue 35 item 2: the mutants the other claims tests left
alive). Worked examples whose numbers are derived by hand in each test, exact thresholds and
ties on purpose."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

import tests.synthetic_runs as syn
from repro.analysis import claims as cl
from repro.analysis import metrics as mt
from repro.analysis.grid import PointMetrics, SweepResult
from repro.analysis.metric_registry import name as metric_name
from repro.runs.store import StoredRun


def test_a_ratio_of_two_vibrations_and_its_limits():
    """a / b for b > 0 (3/4 = 0.75); 0 / 0 = 1 (nothing against nothing: no change); a / 0 =
    inf for a > 0."""
    assert cl._ratio(3.0, 4.0) == 0.75 and isinstance(cl._ratio(3, 4), float)
    assert cl._ratio(0.0, 0.0) == 1.0
    assert cl._ratio(2.0 ** -20, 0.0) == math.inf


def test_a_length_in_mm_has_four_decimals():
    """1.23456e-3 m = 1.2346 mm (rounded half-even at the fifth: 1.23456 -> 1.2346); 0 m =
    0.0000 mm; NaN prints "nan"."""
    assert cl.fmt_mm(1.23456e-3) == "1.2346"
    assert cl.fmt_mm(0.0) == "0.0000"
    assert cl.fmt_mm(math.nan) == "nan"


# ---------------------------------------------------------------------------------------------
# A grid claim's file entry

GRID_ENTRY = """
[[claims]]
id = "g1"
kind = "nn-vs-rigid"
figure = 8
section = "V"
sentence = "damped out"
criterion = "NN / rigid at most max_ratio"
{extra}
max_ratio = {{ value = {value}, unit = "-", reason = "{reason}" }}
"""


def _grid_file(tmp_path, extra: str = 'trajectory = "T2"', value: str = "0.5",
               reason: str = "halving") -> str:
    p = tmp_path / "claims.toml"
    p.write_text(GRID_ENTRY.format(extra=extra, value=value, reason=reason))
    return str(p)


def test_a_grid_claims_entry_is_read_field_by_field(tmp_path):
    (c,) = cl.load_claims(_grid_file(tmp_path))
    assert c == cl.GridClaim(id="g1", kind="nn-vs-rigid", figure=8, section="V",
                             sentence="damped out", criterion_text="NN / rigid at most max_ratio",
                             trajectory="T2", thresholds={"max_ratio": 0.5},
                             reasons={"max_ratio": "halving"})
    assert isinstance(c.figure, int) and c.why == "max_ratio: halving"
    # the trajectory may be left out: none named
    (c,) = cl.load_claims(_grid_file(tmp_path, extra=""))
    assert c.trajectory == ""


def _error(path: str) -> str:
    with pytest.raises(cl.ClaimsError) as e:
        cl.load_claims(path)
    return str(e.value)


def test_a_grid_claims_bad_entry_is_one_line_naming_the_key(tmp_path):
    p = _grid_file(tmp_path)
    text = open(p).read()
    (tmp_path / "claims.toml").write_text(text.replace("figure = 8\n", ""))
    assert _error(p) == f"{p}: claims[0].figure: missing"
    (tmp_path / "claims.toml").write_text(text.replace('section = "V"', 'zz = 1\naa = 2'))
    assert _error(p) == f"{p}: claims[0].section: missing"
    (tmp_path / "claims.toml").write_text(text.replace('section = "V"', 'section = "V"\nzz = 1\n'
                                                       'aa = 2'))
    assert _error(p) == f"{p}: claims[0].aa: unknown key"


@pytest.mark.parametrize("entry", ['0.5', '{ value = 0.5, unit = "-" }',
                                   '{ value = 0.5, unit = "-", reason = "" }',
                                   '{ value = 0.5, unit = "-", reason = 3 }'])
def test_a_threshold_needs_a_table_with_a_reason(tmp_path, entry):
    p = _grid_file(tmp_path)
    text = open(p).read().replace('{ value = 0.5, unit = "-", reason = "halving" }', entry)
    (tmp_path / "claims.toml").write_text(text)
    assert _error(p) == f"{p}: claims[0] (g1).max_ratio: expected {{ value, unit, reason }}"


@pytest.mark.parametrize("value", ["inf", "nan", "true", '"0.5"', "[0.5]"])
def test_a_thresholds_value_must_be_a_finite_number(tmp_path, value):
    p = _grid_file(tmp_path, value=value)
    assert _error(p) == f"{p}: claims[0] (g1).max_ratio.value: expected a number"


# ---------------------------------------------------------------------------------------------
# The grid claims' measurements in words (the numbers worked by hand from each grid)

GRID = {c.id: c for c in cl.load_claims(evidence="grid")}
V = 2.0 ** -13        # m (0.1220703125 mm)
E = 2.0 ** -6         # rad


def _pm(vib: float, err: float, status: str = "ok", noise: float = 0.0) -> PointMetrics:
    return PointMetrics(status, "" if status == "ok" else "synthetic", math.nan, math.nan, vib,
                        noise, err, 8.0, 0.1, "k")


def _sweep(grid: dict[tuple[float, float], tuple[str, float, float]],
           nn: PointMetrics | None = None, rigid: PointMetrics | None = None) -> SweepResult:
    rows = [{"kdp": p, "kdv": v, "status": s, "reason": "", "vibration_m": vib,
             "residual_m2_m": math.nan, "residual_m3_m": math.nan, "joint_error_rad": err,
             "stop_time_s": 8.0, "wall_time_s": 0.1, "key": "k"}
            for (p, v), (s, vib, err) in grid.items()]
    return SweepResult("T9", np.array(sorted({p for p, _ in grid})),
                       np.array(sorted({v for _, v in grid})), pd.DataFrame(rows),
                       nn or _pm(V / 4, E), rigid or _pm(V, E), 1.5)


U = ("unstable", math.nan, 1.0)
UNSTABLE_THRESHOLD = ("unstable points exist, monotone >= 0.9, growth >= 1.5x, one unstable "
                      "within 10x the paper's gains")


def test_the_instability_claims_words_on_a_three_by_three_grid():
    """K_dp, K_dv in {0, 1, 2}; unstable at (2, 0), (0, 2), (2, 2) with (2, 1) and (1, 2)
    stable. Above (2, 0) (K_dp >= 2, K_dv >= 0) lies the stable (2, 1); above (0, 2) the stable
    (1, 2); above (2, 2) only itself: 1 of 3 monotone (0.33; counting only strictly larger
    K_dp, or only strictly larger K_dv, would give 2 of 3). The largest stable joint error is
    3 E at (1, 1), 3x the zero-gain E; all three unstable points lie within 10 x (8, 0.25) =
    (80, 2.5); the smallest unstable K_dp and K_dv are both 0 and 0."""
    grid = {(p, v): ("ok", V, E) for p in (0.0, 1.0, 2.0) for v in (0.0, 1.0, 2.0)}
    grid.update({(2.0, 0.0): U, (0.0, 2.0): U, (2.0, 2.0): U, (1.0, 1.0): ("ok", V, 3 * E)})
    res = cl.evaluate_claim(GRID["pd-gains-unstable"], _sweep(grid))
    assert res.measured() == (
        "3 unstable of 9; 0.33 of them monotone; joint error up to 3.00x the K_d = 0 value at "
        "K_dp = 1, K_dv = 1; 3 unstable within K_dp <= 80, K_dv <= 2.5; unstable from "
        "K_dp = 0 / K_dv = 0")
    assert res.threshold() == UNSTABLE_THRESHOLD
    assert (res.verdict, res.value, res.trajectory) == ("fail", 3.0, "T9")


def test_the_instability_claim_without_unstable_or_without_stable_points():
    """No unstable point: 0 of 4, the fraction undefined (nan), no "unstable from"; growth
    2 E / E = 2 at (1, 1). Every point unstable: the growth undefined, no worst point, the
    verdict n/a."""
    calm = {(p, v): ("ok", V, E) for p in (0.0, 1.0) for v in (0.0, 1.0)}
    calm[(1.0, 1.0)] = ("ok", V, 2 * E)
    res = cl.evaluate_claim(GRID["pd-gains-unstable"], _sweep(calm))
    assert res.measured() == (
        "0 unstable of 4; nan of them monotone; joint error up to 2.00x the K_d = 0 value at "
        "K_dp = 1, K_dv = 1; 0 unstable within K_dp <= 80, K_dv <= 2.5")
    assert res.verdict == "fail"
    wild = {(p, v): U for p in (0.0, 1.0) for v in (0.0, 1.0)}
    res = cl.evaluate_claim(GRID["pd-gains-unstable"], _sweep(wild))
    assert res.measured() == (
        "4 unstable of 4; 1.00 of them monotone; joint error up to nanx the K_d = 0 value; "
        "4 unstable within K_dp <= 80, K_dv <= 2.5; unstable from K_dp = 0 / K_dv = 0")
    assert res.verdict == "n/a" and math.isnan(res.value)


def test_a_zero_joint_error_at_zero_gain_leaves_the_growth_undefined():
    """E = 0 at K_dp = K_dv = 0: growth = max / 0 is not a number (not inf, which would pass
    "growth >= 1.5"), so a grid that passes (a) and (c) fails."""
    grid = {(p, v): ("ok", V, E) for p in (0.0, 1.0) for v in (0.0, 1.0)}
    grid.update({(0.0, 0.0): ("ok", V, 0.0), (1.0, 1.0): U})
    res = cl.evaluate_claim(GRID["pd-gains-unstable"], _sweep(grid))
    assert math.isnan(res.value) and res.verdict == "fail"
    assert "joint error up to nanx" in res.measured()


def test_the_nn_against_the_best_pd_in_words():
    """Best PD: (1, 1) at V with joint error 1.25 E (within 1.5 x rigid's E; (0, 1) vibrates
    less but tracks 2 E, beyond). NN V / 4 = 0.0305 mm (0.030517578125) against V = 0.1221 mm
    (0.1220703125): ratio 0.25; its joint error 1.25 E / E = 1.25x rigid's."""
    grid = {(p, v): ("ok", 2 * V, E) for p in (0.0, 1.0) for v in (0.0, 1.0)}
    grid.update({(1.0, 1.0): ("ok", V, 1.25 * E), (0.0, 1.0): ("ok", V / 8, 2 * E)})
    res = cl.evaluate_claim(GRID["nn-beats-best-pd"], _sweep(grid, nn=_pm(V / 4, 1.25 * E)))
    assert res.measured() == (
        f"{metric_name('residual_vibration')}: NN (1 seed) 0.0305 vs best PD 0.1221 mm at "
        f"K_dp = 1, K_dv = 1 (ratio 0.25); NN {metric_name('joint_error')} 1.25x rigid's")
    assert res.threshold() == "NN stable, NN joint error <= 1.5x rigid, NN / best PD < 1"
    assert (res.verdict, res.value, res.trajectory) == ("pass", 0.25, "T9")
    none = {(0.0, 0.0): U}
    res = cl.evaluate_claim(GRID["nn-beats-best-pd"], _sweep(none))
    assert res.measured() == "no stable PD point within the tracking tolerance"
    assert res.verdict == "n/a" and res.threshold().startswith("NN stable, NN joint error")


def test_the_nn_against_rigid_in_words():
    """NN V / 4 = 0.0305 mm against rigid V = 0.1221 mm: 0.25 <= 0.5."""
    res = cl.evaluate_claim(GRID["nn-damps-vs-rigid"], _sweep({(0.0, 0.0): ("ok", V, E)}))
    assert res.measured() == (f"{metric_name('residual_vibration')}: NN (1 seed) 0.0305 vs "
                              f"rigid 0.1221 mm (ratio 0.25)")
    assert res.threshold() == "NN stable, NN / rigid <= 0.5"
    assert (res.verdict, res.value) == ("pass", 0.25)


def test_a_grid_comparison_exactly_at_the_noise_multiple_is_decided():
    """Noise floor f = 2^-14 m, rigid at sqrt(8) f (noise removed): its raw RMS
    hypot(sqrt(8) f, f) = 3 f, exactly NOISE_MULTIPLE (3) x the floor (checked below in
    floating point), and the NN below it: decided (pass), not inconclusive; a hair lower
    rigid: inconclusive."""
    f = 2.0 ** -14
    rigid_v = math.sqrt(8.0) * f
    assert cl.grid_noise_level((rigid_v / 4, rigid_v), f) == cl.NOISE_MULTIPLE
    nn = _pm(rigid_v / 4, E, noise=f)
    res = cl.evaluate_claim(GRID["nn-damps-vs-rigid"], _sweep({(0.0, 0.0): ("ok", V, E)}, nn=nn,
                                                              rigid=_pm(rigid_v, E, noise=f)))
    assert res.verdict == "pass" and "within the noise" not in res.measured()
    low = rigid_v * (1 - 2 ** -20)
    res = cl.evaluate_claim(GRID["nn-damps-vs-rigid"], _sweep({(0.0, 0.0): ("ok", V, E)},
                                                              nn=_pm(low / 4, E, noise=f),
                                                              rigid=_pm(low, E, noise=f)))
    assert res.verdict == "inconclusive"
    assert res.measured().endswith("(within the noise: larger run 3.00 x noise floor < 3)")


def test_the_median_of_no_raw_values_is_empty():
    assert cl._median_raw([]) == {}
    assert cl._median_raw([cl.ClaimResult(GRID["nn-damps-vs-rigid"])]) == {}


# ---------------------------------------------------------------------------------------------
# The table

def _claim(**kw) -> cl.Claim:
    base = dict(id="c1", figure=8, section="V", sentence="damped", experiment="fig8",
                metric="residual_rms", signals=("m2",), run="kdp8", statistic="ratio",
                window=cl.Window(0.0, True, 2.0), op="<=", threshold=0.5, why="halving",
                reference="kd0")
    return cl.Claim(**{**base, **kw})


def test_a_claims_row_carries_every_field_by_name():
    res = cl.ClaimResult(_claim(), {"m2": 0.25}, {"m2": (1e-4, 4e-4)}, "pass")
    row = res.row()
    assert set(row) == {"claim", "figure", "section", "sentence", "criterion", "measured",
                        "threshold", "verdict", "details", "why"}
    assert (row["claim"], row["figure"], row["section"], row["sentence"], row["verdict"],
            row["why"], row["threshold"]) == ("c1", "8", "V", "damped", "pass", "halving",
                                              "<= 0.5")
    assert row["measured"] == "m2 0.25"


def test_the_claims_table_wraps_long_cells_at_44_characters():
    """A criterion of 10 words of 4 letters (49 characters) does not fit 44: wrapped, on two
    lines (9 words = 44 characters, then 1), nothing cut; a 44-character cell fits on one."""
    words = ["word"] * 10
    row = {"claim": "c1", "criterion": " ".join(words), "measured": "m", "threshold": "t",
           "verdict": "pass"}
    lines = cl.claims_table([row]).splitlines()
    assert len(lines) == 4 and "..." not in "\n".join(lines)
    assert lines[2].split() == ["c1", *words[:9], "m", "t", "pass"]
    assert lines[3].split() == ["word"]
    fits = {**row, "criterion": "x" * 44}
    assert len(cl.claims_table([fits]).splitlines()) == 3


# ---------------------------------------------------------------------------------------------
# A metric claim in words: its window, criterion, threshold, measurement and details

@pytest.mark.parametrize("window, text", [
    (cl.Window(0.0, True, 2.0), "[motion end, +2 s]"),
    (cl.Window(0.5, True, None), "[motion end + 0.5 s, run end]"),
    (cl.Window(1.0, False, 3.0), "[0 + 1 s, +3 s]"),
    (cl.Window(0.0, False, None), "[0, run end]"),
])
def test_a_windows_text(window, text):
    assert window.text() == text


def test_a_ratio_claims_criterion_on_two_signals_and_on_one():
    name = metric_name("residual_rms")
    assert _claim(signals=("m2", "m3")).criterion() == (
        f"{name} of m2, m3 over [motion end, +2 s]: kdp8 / kd0 <= 0.5 on each")
    assert _claim(signals=("m2", "m3"), combine="any").criterion().endswith(
        "kdp8 / kd0 <= 0.5 on at least one")
    assert _claim().criterion() == f"{name} of m2 over [motion end, +2 s]: kdp8 / kd0 <= 0.5"


def test_the_criterion_of_each_metrics_form():
    osc = _claim(metric="oscillation_rms", cutoff=1.5)
    assert osc.criterion() == (f"{metric_name('oscillation_rms')} high-passed at 1.5 Hz of m2 "
                               f"over [motion end, +2 s]: kdp8 / kd0 <= 0.5")
    settle = _claim(metric="settling_time", statistic="value", reference=None, run="nn",
                    band_reference="kd0", band_fraction=0.25, band_noise_factor=3.0,
                    threshold=1.5, signals=("m2", "m3"), combine="any")
    assert settle.criterion() == (
        f"{metric_name('settling_time')} of m2, m3 (band max(0.25 x peak envelope of kd0, "
        f"3 x reading noise)): nn <= 1.5 s on at least one")
    end = _claim(metric="endpoint_error_rms", signals=("xz",), window=cl.Window(0.0, False))
    assert end.criterion() == (f"{metric_name('endpoint_error_rms')} over [0, run end]: "
                               f"kdp8 / kd0 <= 0.5")
    joints = _claim(metric="dynamic_joint_error_rms", signals=(2, 3), op=">", threshold=1.1)
    assert joints.criterion() == (f"{metric_name('dynamic_joint_error_rms')} of joint 2, joint 3 "
                                  f"over [motion end, +2 s]: kdp8 / kd0 > 1.1 on each")
    # a ratio has no unit, a value its metric's display unit
    assert (_claim().threshold_text(), settle.threshold_text()) == ("0.5", "1.5 s")
    assert (_claim().unit, settle.unit) == ("-", "s")


def test_the_measured_text_of_a_ratio_a_value_and_the_noise():
    ratio = _claim(signals=("m2", "m3"))
    assert cl.ClaimResult(ratio, {"m2": 0.25, "m3": 0.5}, verdict="pass").measured() == (
        "m2 0.25, m3 0.5")
    # infinite and undefined statistics print as such; 3 significant digits otherwise
    assert cl.ClaimResult(ratio, {"m2": math.inf, "m3": -math.inf}).measured() == (
        "m2 inf, m3 -inf")
    assert cl.ClaimResult(ratio, {"m2": math.nan, "m3": 1.23456e-4}).measured() == (
        "m2 nan, m3 0.000123")
    value = _claim(metric="settling_time", statistic="value", reference=None,
                   band_reference="kd0")
    assert cl.ClaimResult(value, {"m2": 1.25}, verdict="fail").measured() == "m2 1.25 s"
    # inconclusive: the sensors below NOISE_MULTIPLE (3; exactly 3 is above it), in order
    res = cl.ClaimResult(ratio, {"m2": 0.25, "m3": 0.5}, verdict="inconclusive",
                         noise={"m2": 2.5, "m3": 1.25, "m1": 3.0})
    assert res.measured() == ("m2 0.25, m3 0.5 (within the noise: larger run m2 2.50, m3 1.25 "
                              "x noise floor < 3)")
    # a note follows the values, or stands alone without them
    assert cl.ClaimResult(ratio, {"m2": 0.25}, note="why").measured() == "m2 0.25 (why)"
    assert cl.ClaimResult(ratio, note="no run 'kd0' in fig8").measured() == (
        "no run 'kd0' in fig8")


def test_the_details_are_the_raw_values_in_display_units():
    ratio = _claim(signals=("m2", "m3"))
    res = cl.ClaimResult(ratio, raw={"m2": (0.125, 0.5), "m3": (1.5, 3.0)})
    assert res.details() == "m2: kdp8 0.125 mm, kd0 0.5 mm; m3: kdp8 1.5 mm, kd0 3 mm"
    res = cl.ClaimResult(ratio, raw={"m2": (0.125, 0.5)}, raw_note="medians over the 3 seeds")
    assert res.details() == "m2: kdp8 0.125 mm, kd0 0.5 mm (medians over the 3 seeds)"
    assert cl.ClaimResult(ratio, raw_note="medians over the 3 seeds").details() == ""
    settle = _claim(metric="settling_time", statistic="value", reference=None,
                    band_reference="kd0")
    assert cl.ClaimResult(settle, raw={"m2": (0.75, 1.5)}).details() == (
        "m2: t_s 0.75 s (band 1.5 mm)")
    assert cl.ClaimResult(settle, raw={"m2": (0.75,)}).details() == "m2: t_s 0.75 s"
    joint = _claim(metric="joint_error_rms", statistic="value", reference=None, signals=(2,))
    assert cl.ClaimResult(joint, raw={"joint 2": (2.5,)}).details() == "joint 2: 2.5 mrad"
    assert cl.ClaimResult(GRID["nn-damps-vs-rigid"]).details() == ""


def test_a_row_names_its_details_and_why():
    res = cl.ClaimResult(_claim(), {"m2": 0.25}, {"m2": (0.125, 0.5)}, "pass")
    row = res.row()
    assert row["details"] == "m2: kdp8 0.125 mm, kd0 0.5 mm" and row["why"] == "halving"
    assert row["criterion"] == _claim().criterion()


# ---------------------------------------------------------------------------------------------
# The metrics a claim measures, against an independent RMS of the synthetic run's columns

def _rms_of(err: np.ndarray, t: np.ndarray, start: float, stop: float) -> float:
    keep = (t >= start - 1e-9) & (t <= stop + 1e-9)
    return float(np.sqrt(np.mean(err[keep] ** 2)))


@pytest.mark.parametrize("metric", ["joint_error_rms", "dynamic_joint_error_rms"])
def test_a_joint_claim_measures_its_joint_over_its_window(metric):
    """Joint 3 of a synthetic run (error 0.01 rad x envelope x sin(2 pi 1.3 t + 3)) over
    [motion end + 0.5 s, +1 s] = [3.1, 4.1] s: the RMS of theta_des3 - theta3 there (minus
    its value at t = 0 for the dynamic error), computed here from the columns."""
    run = syn.run("nn", joint_err=0.01)
    claim = _claim(metric=metric, statistic="value", reference=None, run="nn", signals=(3,),
                   window=cl.Window(0.5, True, 1.0), threshold=1.0)
    t = run.t
    err = run.column("theta_des3") - run.column("theta3")
    if metric == "dynamic_joint_error_rms":
        err = err - err[0]
    expected = _rms_of(err, t, 3.1, 4.1)
    res = cl.evaluate_claim(claim, {"fig8": {"nn": run}})
    # a value claim's number is in the metric's display unit (mrad): 1e3 x the SI RMS
    assert res.values["joint 3"] == pytest.approx(1e3 * expected, rel=1e-12)
    # not the whole run's, nor from the window's start to the run's end
    assert abs(expected - _rms_of(err, t, 0.0, 8.0)) > 1e-3 * expected
    assert abs(expected - _rms_of(err, t, 3.1, 8.0)) > 1e-3 * expected


def test_an_oscillation_claim_is_high_passed_at_its_own_cutoff():
    """The claim's value is the metric at the claim's cutoff (2 Hz here), which differs from
    the default 1 Hz's on this run (a 2.5 Hz oscillation on slow joint motion)."""
    run = syn.run("nn")
    claim = _claim(metric="oscillation_rms", statistic="value", reference=None, run="nn",
                   cutoff=2.0, window=cl.Window(0.0, False, 2.0), threshold=1.0)
    value = cl.evaluate_claim(claim, {"fig8": {"nn": run}}).values["m2"]
    assert value == pytest.approx(1e3 * mt.oscillation_rms(run, "m2", 0.0, 2.0, 2.0),
                                  rel=1e-12)  # mm
    assert value != pytest.approx(1e3 * mt.oscillation_rms(run, "m2", 0.0, 2.0, 1.0),
                                  rel=1e-6)


def test_an_unknown_metric_is_an_assertion_naming_it():
    with pytest.raises(AssertionError, match="no_such_metric"):
        cl._metric(_claim(metric="no_such_metric"), syn.run("nn"), "m2")


def test_check_claims_reads_the_claims_file_it_is_given(tmp_path, monkeypatch):
    """A file of one metric claim and one grid claim: only the metric claim is checked on the
    runs (the experiments' runs here stand in for the store)."""
    p = tmp_path / "claims.toml"
    text = cl.CLAIMS_FILE.read_text()
    one = text[text.index("[[claims]]\nid = \"fig8-damped-rms\""):]
    one = one[:one.index("[[claims]]", 5)]
    p.write_text(one + GRID_ENTRY.format(extra="", value="0.5", reason="halving"))
    runs = {"fig8": {"nn": syn.run("nn", amp=1e-4), "kd0": syn.run("kd0", amp=4e-4)}}
    asked = []
    monkeypatch.setattr(cl, "experiments_runs",
                        lambda names, store: asked.append(list(names)) or runs)
    results, rows = cl.check_claims(None, p)
    assert asked == [["fig8"]] and [r.id for r in results] == ["fig8-damped-rms"]
    assert [row["claim"] for row in rows] == ["fig8-damped-rms"]
    # ratio 1e-4 / 4e-4 = 0.25 on both sensors (their gains cancel): <= 0.5 passes
    assert results[0].values == pytest.approx({"m2": 0.25, "m3": 0.25}, rel=1e-9)
    assert rows[0]["verdict"] == "pass"


# ---------------------------------------------------------------------------------------------
# A metric claim's file entry: every field, every default, every error in full

def _toml(v) -> str:
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    return f'"{v}"' if isinstance(v, str) else str(v)


ENTRY = {"id": "x", "figure": 7, "section": "V", "sentence": "s", "experiment": "fig7",
         "metric": "residual_rms", "signals": ["m2", 3], "run": "kdp8", "reference": "kd0",
         "statistic": "ratio", "window": {"start": "motion_end", "length": 2},
         "op": ">=", "threshold": 1, "why": "w"}


def _write(tmp_path, entry: dict | None = None, **changes) -> str:
    e = {**(entry or ENTRY), **changes}
    e = {k: v for k, v in e.items() if v is not None}
    p = tmp_path / "claims.toml"
    p.write_text("[[claims]]\n" + "\n".join(f"{k} = {_toml(v)}" for k, v in e.items()) + "\n")
    return str(p)


def test_a_metric_claims_entry_and_its_defaults(tmp_path):
    (c,) = cl.load_claims(_write(tmp_path))
    assert c == cl.Claim(id="x", figure=7, section="V", sentence="s", experiment="fig7",
                         metric="residual_rms", signals=("m2", 3), run="kdp8",
                         statistic="ratio", window=cl.Window(0.0, True, 2.0), op=">=",
                         threshold=1.0, why="w", reference="kd0")
    assert (c.combine, c.if_unstable, c.cutoff, c.band_reference, c.band_fraction,
            c.band_noise_factor) == ("all", "fail", 1.0, None, 0.1, 2.0)
    assert isinstance(c.threshold, float) and isinstance(c.window.length, float)
    (c,) = cl.load_claims(_write(tmp_path, combine="any", if_unstable="pass", cutoff=2,
                                 metric="settling_time", band_reference="kd0",
                                 band_fraction=0.25, band_noise_factor=3, statistic="value",
                                 reference=None))
    assert (c.combine, c.if_unstable, c.cutoff, c.band_reference, c.band_fraction,
            c.band_noise_factor, c.statistic, c.reference) == (
        "any", "pass", 2.0, "kd0", 0.25, 3.0, "value", None)
    # evidence: a file of one metric claim has one "runs" claim and no "grid" one
    assert len(cl.load_claims(_write(tmp_path), evidence="runs")) == 1
    assert cl.load_claims(_write(tmp_path), evidence="grid") == []


METRIC_KEYS = ("residual_rms, oscillation_rms, settling_time, joint_error_rms, "
               "dynamic_joint_error_rms, endpoint_error_rms")


@pytest.mark.parametrize("changes, message", [
    ({"colour": "red", "brightness": 1}, "claims[0].brightness: unknown key"),
    ({"figure": None, "why": None}, "claims[0].figure: missing"),
    ({"why": None}, "claims[0].why: missing"),
    ({"metric": "peak"}, f"claims[0] (x).metric: unknown metric 'peak' (known: {METRIC_KEYS})"),
    ({"statistic": "mean"}, "claims[0] (x).statistic: must be 'ratio' or 'value'"),
    ({"reference": None}, "claims[0] (x).reference: a ratio needs a reference run"),
    ({"reference": ""}, "claims[0] (x).reference: a ratio needs a reference run"),
    ({"op": "=="}, "claims[0] (x).op: must be one of <=, <, >=, >"),
    ({"combine": "most"}, "claims[0] (x).combine: must be 'all' or 'any'"),
    ({"if_unstable": "n/a"}, "claims[0] (x).if_unstable: must be 'pass' or 'fail'"),
    ({"signals": []}, "claims[0] (x).signals: expected a non-empty list"),
    ({"signals": "m2"}, "claims[0] (x).signals: expected a non-empty list"),
    ({"threshold": True}, "claims[0] (x).threshold: expected a number"),
    ({"threshold": "0.8"}, "claims[0] (x).threshold: expected a number"),
    ({"cutoff": "inf"}, "claims[0] (x).cutoff: expected a number"),
    ({"band_fraction": False}, "claims[0] (x).band_fraction: expected a number"),
    ({"band_noise_factor": "nan"}, "claims[0] (x).band_noise_factor: expected a number"),
    ({"metric": "settling_time", "statistic": "value"},
     "claims[0] (x).band_reference: a settling time needs the run that sets its band"),
    ({"window": "motion_end"},
     "claims[0] (x).window: expected { start = ..., length = ... | stop = 'run_end' }"),
    ({"window": {"length": 2}},
     "claims[0] (x).window: expected { start = ..., length = ... | stop = 'run_end' }"),
    ({"window": {"start": True, "length": 2}},
     "claims[0] (x).window.start: 'motion_end' or a time in s"),
    ({"window": {"start": 0, "length": 0}}, "claims[0] (x).window.length: a positive time in s"),
    ({"window": {"start": 0, "length": True}},
     "claims[0] (x).window.length: a positive time in s"),
    ({"window": {"start": 0, "length": "2"}},
     "claims[0] (x).window.length: a positive time in s"),
    ({"window": {"start": 0, "stop": "end"}},
     "claims[0] (x).window: needs length (s) or stop = 'run_end'"),
])
def test_a_bad_metric_claim_is_one_line_naming_its_key(tmp_path, changes, message):
    p = _write(tmp_path, **changes)
    # TOML's own inf/nan where asked: "inf" and "nan" strings are written bare
    text = open(p).read().replace('"inf"', "inf").replace('"nan"', "nan")
    open(p, "w").write(text)
    assert _error(p) == f"{p}: {message}"


def test_a_window_from_t_zero_or_the_motions_end_with_an_offset(tmp_path):
    (c,) = cl.load_claims(_write(tmp_path, window={"start": 1, "stop": "run_end"}))
    assert c.window == cl.Window(1.0, False, None) and isinstance(c.window.start, float)
    (c,) = cl.load_claims(_write(tmp_path, window={"start": "motion_end", "offset": 0.5,
                                                    "stop": "run_end"}))
    assert c.window == cl.Window(0.5, True, None)
    (c,) = cl.load_claims(_write(tmp_path, window={"start": "motion_end", "length": 1}))
    assert c.window == cl.Window(0.0, True, 1.0)


def test_a_bad_claims_file_is_one_line(tmp_path):
    p = tmp_path / "claims.toml"
    assert _error(str(tmp_path / "none.toml")) == f"{tmp_path / 'none.toml'}: file not found"
    p.write_text("claims = [")
    assert _error(str(p)).startswith(f"{p}: invalid TOML (")
    for body in ("", "claims = []", "claims = 3"):
        p.write_text(body)
        assert _error(str(p)) == f"{p}: claims: expected at least one [[claims]] table"
    p.write_text("claims = [1]")
    assert _error(str(p)) == f"{p}: claims[0]: expected a table"
    p.write_text('[[claims]]\nkind = "poll"\n')
    assert _error(str(p)) == (f"{p}: claims[0].kind: unknown kind 'poll' (known: metric, "
                              f"gain-instability, nn-vs-best-pd, nn-vs-rigid)")
    text = open(_write(tmp_path)).read()
    p.write_text(text + text.replace('id = "x"', 'id = "y"') + text)
    assert _error(str(p)) == f"{p}: claims: duplicate id 'x'"


# ---------------------------------------------------------------------------------------------
# A claim over the NN's network seeds

KD0_AMP = 4e-4   # m: the reference's amplitude; an NN seed at amplitude a reads ratio a / 4e-4


def _seeds(amps: dict[str, float | None], duration: float = 8.0) -> dict:
    """fig8's kd0 and NN seeds ``{label: amplitude}`` (None: the seed's run is unstable)."""
    runs = {"kd0": syn.run("kd0", amp=KD0_AMP)}
    for lb, a in amps.items():
        runs[lb] = (syn.run(lb, damper="nn", status="unstable", stop=4.0) if a is None
                    else syn.run(lb, damper="nn", amp=a, duration=duration))
    return {"fig8": runs}


def _fig8(**kw) -> cl.Claim:
    return dataclasses.replace(CLAIMS_RUNS["fig8-damped-rms"], **kw)


CLAIMS_RUNS = {c.id: c for c in cl.load_claims(evidence="runs")}


def test_the_seeds_of_a_run_in_their_numeric_order():
    """s1, s2, s10 in that order (not "s10" before "s2"); neither another run whose name ends
    in digits nor a seed label without a number."""
    exp = {lb: None for lb in ("nn.s10", "kdp12", "nn.s2", "nn", "nn.s", "nn.sx", "nn.s1")}
    assert cl._seed_runs(_fig8(), exp) == ["nn", "nn.s1", "nn.s2", "nn.s10"]


def test_one_nn_seed_says_so_and_another_damper_does_not():
    res = cl.evaluate_claim(_fig8(), _seeds({"nn": 1e-4}))
    assert (res.verdict, res.note) == ("pass", "1 seed")
    res = cl.evaluate_claim(_fig8(), _seeds({"nn": None}))
    assert res.verdict == "fail" and res.note.endswith("; an unstable run fails this claim; 1 seed")
    pd_run = {"fig8": {"kd0": syn.run("kd0", amp=KD0_AMP), "nn": syn.run("nn", amp=1e-4)}}
    assert cl.evaluate_claim(_fig8(), pd_run).note == ""
    assert not cl._seeded(syn.run("nn").replaced(config={}))


def test_seeds_without_their_first_run_are_not_measured():
    """nn.s1 stored but not nn itself: the claim's run is missing (n/a), its seeds unused."""
    res = cl.evaluate_claim(_fig8(), _seeds({"nn.s1": 1e-4}))
    assert (res.verdict, res.note) == ("n/a", "no run 'nn' in fig8")


def test_half_the_seeds_unmeasurable_is_not_applicable_and_fewer_is_judged():
    """Four seeds, two too short for the window (8 s runs against 3 s ones: the window ends at
    2.6 + 2 = 4.6 s): 2 of 4 decided is not more than half, n/a; three seeds with one too
    short: judged (both decided seeds at 0.25: pass, 2/2)."""
    data = _seeds({"nn": 1e-4, "nn.s1": 1e-4})
    short = _seeds({"nn.s2": 1e-4, "nn.s3": 1e-4}, duration=3.0)["fig8"]
    data["fig8"].update({k: v for k, v in short.items() if k != "kd0"})
    res = cl.evaluate_claim(_fig8(), data)
    assert (res.verdict, res.note) == ("n/a", "2 of 4 seeds cannot be measured")
    del data["fig8"]["nn.s3"]
    res = cl.evaluate_claim(_fig8(), data)
    assert res.verdict == "pass" and res.values == pytest.approx({"m2": 0.25, "m3": 0.25})


@pytest.mark.parametrize("op, threshold, worst", [("<", 0.5, math.inf), ("<=", 0.5, math.inf),
                                                  (">=", 0.125, -math.inf),
                                                  (">", 0.125, -math.inf)])
def test_an_unstable_seed_counts_as_the_worst_value_in_the_median(op, threshold, worst):
    """Two seeds: one at ratio 0.25, one unstable (the claim fails on it): the median of 0.25
    and the worst value for the comparison (+inf where smaller is better, -inf where larger
    is) is that worst value; 1 of 2 seeds passes (0.25 against "< 0.5" or "> 0.125"), so
    only half agree with the median's fail: inconclusive."""
    res = cl.evaluate_claim(_fig8(op=op, threshold=threshold), _seeds({"nn": 1e-4,
                                                                        "nn.s1": None}))
    assert res.values == {"m2": worst, "m3": worst}
    assert res.verdict == "inconclusive" and "1/2 seeds pass" in res.note


def test_every_seed_unstable_is_the_claims_own_rule_for_an_unstable_run():
    res = cl.evaluate_claim(_fig8(), _seeds({"nn": None, "nn.s1": None}))
    assert res.verdict == "fail" and res.values == {} and "0/2 seeds pass" in res.note
    res = cl.evaluate_claim(_fig8(if_unstable="pass"), _seeds({"nn": None, "nn.s1": None}))
    assert res.verdict == "pass" and "2/2 seeds pass" in res.note


def _two_sensor_run(label: str, s2: float, s3: float, damper: str = "nn") -> StoredRun:
    """A synthetic run whose m2 reads ``s2`` and m3 ``s3`` x kd0's decaying sinusoid (the
    synthetic m3 is 0.7 x m2; here both are scaled from m2's own oscillation)."""
    cols = syn.columns(nn=damper == "nn")
    osc = cols["m2"] - 0.02
    cols["m2"], cols["m3"] = 0.02 + s2 * osc, 0.03 + s3 * osc
    return StoredRun.from_frame(label, pd.DataFrame(cols), motion_time=2.6, duration=8.0,
                                config=syn.config(label, damper=damper))


def _kd0_and(seeds: dict[str, tuple[float, float]]) -> dict:
    runs = {"kd0": _two_sensor_run("kd0", 1.0, 1.0, damper="pd")}
    runs.update({lb: _two_sensor_run(lb, *s) for lb, s in seeds.items()})
    return {"fig8": runs}


def test_the_median_over_seeds_is_combined_over_the_sensors_as_the_claim_says():
    """Three seeds at m2 0.25, m3 1.0 of kd0 (ratios): "<= 0.5" on each fails (m3), on at
    least one passes (m2). The spread note: one p10-p90 per sensor, "; "-separated."""
    data = _kd0_and({"nn": (0.25, 1.0), "nn.s1": (0.25, 1.0), "nn.s2": (0.25, 1.0)})
    res = cl.evaluate_claim(_fig8(), data)
    assert res.values == pytest.approx({"m2": 0.25, "m3": 1.0})
    assert res.verdict == "fail"
    assert res.note == ("median of 3 seeds; m2 p10-p90 0.25-0.25; m3 p10-p90 1-1; "
                        "0/3 seeds pass")
    res = cl.evaluate_claim(_fig8(combine="any"), data)
    assert res.verdict == "pass" and res.note.endswith("; 3/3 seeds pass")


def test_the_seeds_spread_is_their_tenth_to_ninetieth_percentile():
    """Seeds at 0.25, 0.375, 1.0 (ratios, both sensors): linear interpolation between order
    statistics puts p10 at 0.2 of the way from 0.25 to 0.375 (0.275) and p90 at 0.8 of the
    way from 0.375 to 1.0 (0.875). The median 0.375 passes "<= 0.5"; so do 2 of the 3 seeds,
    fewer than SEED_AGREEMENT (0.8) of them: inconclusive, saying how many agree."""
    data = _kd0_and({"nn": (1.0, 1.0), "nn.s1": (0.25, 0.25), "nn.s2": (0.375, 0.375)})
    res = cl.evaluate_claim(_fig8(), data)
    assert res.values == pytest.approx({"m2": 0.375, "m3": 0.375})
    assert res.note.startswith("median of 3 seeds; m2 p10-p90 0.275-0.875; "
                               "m3 p10-p90 0.275-0.875; ")
    assert res.note.endswith("2/3 seeds pass; only 67% agree with the median's pass")
    assert res.verdict == "inconclusive"


def test_a_median_that_fails_with_a_third_of_the_seeds_passing_is_inconclusive():
    """Seeds at 0.25, 1.0, 1.0: the median 1.0 fails "<= 0.5"; 2 of 3 agree (0.67 < 0.8)."""
    data = _kd0_and({"nn": (0.25, 0.25), "nn.s1": (1.0, 1.0), "nn.s2": (1.0, 1.0)})
    res = cl.evaluate_claim(_fig8(), data)
    assert res.verdict == "inconclusive"
    assert res.note.endswith("1/3 seeds pass; only 67% agree with the median's fail")


def test_all_seeds_unstable_or_failed_note_no_spread_and_half_is_a_fail():
    """No seed has a value: no spread ("2 seeds; "), the verdict by the seeds' own verdicts:
    one unstable run the claim passes on and one failed run: 1 of 2, not more than half, so
    the verdict is fail, with only half agreeing: inconclusive."""
    res = cl.evaluate_claim(_fig8(), _seeds({"nn": None, "nn.s1": None}))
    assert res.note == "2 seeds; 0/2 seeds pass"
    data = _seeds({"nn": None})
    data["fig8"]["nn.s1"] = syn.run("nn.s1", damper="nn", status="failed")
    res = cl.evaluate_claim(_fig8(if_unstable="pass"), data)
    assert res.note == "2 seeds; 1/2 seeds pass; only 50% agree with the median's fail"
    assert res.verdict == "inconclusive"


# ---------------------------------------------------------------------------------------------
# One run: what is missing, failed or too short, and the raw values behind the statistic

def test_missing_runs_are_named_together():
    res = cl.evaluate_claim(_fig8(), {"fig8": {"kdp8": syn.run("kdp8")}})
    assert (res.verdict, res.note, res.claim) == ("n/a", "no run 'nn', 'kd0' in fig8", _fig8())


def test_a_failed_run_fails_the_claim_naming_it():
    run = syn.run("nn", damper="pd", status="failed")
    res = cl.evaluate_claim(_fig8(), {"fig8": {"nn": run, "kd0": syn.run("kd0")}})
    assert (res.verdict, res.note, res.claim) == ("fail", f"nn {run.stop_note}", _fig8())
    assert run.stop_note.startswith("failed")


def test_a_window_ending_within_a_nanosecond_after_the_last_sample_is_measured():
    """A run of 4.5 s (its last sample at 288 / 64 = 4.5 s exactly) and a window [0, 4.5 s +
    1 ns]: within the slack, measured; 2 ns: beyond the run (n/a, naming it)."""
    run, ref = (syn.run(lb, duration=4.5, amp=a) for lb, a in (("nn", 1e-4), ("kd0", 4e-4)))
    assert run.end_time == 4.5
    res = cl.evaluate_claim(_fig8(window=cl.Window(0.0, False, 4.5 + 1e-9)),
                            {"fig8": {"nn": run, "kd0": ref}})
    assert res.values == pytest.approx({"m2": 0.25, "m3": 0.25})
    beyond = _fig8(window=cl.Window(0.0, False, 4.5 + 2e-9))
    res = cl.evaluate_claim(beyond, {"fig8": {"nn": run, "kd0": ref}})
    assert res.verdict == "n/a" and res.claim is beyond
    assert res.note == "window ends at 4.5 s, after run nn (t_end = 4.5 s)"


def test_the_raw_values_are_each_runs_rms_in_mm():
    """fig8-damped-rms's window [motion end, +2 s] = [2.6, 4.6] s: each run's m2 RMS about its
    mean there, computed here from the columns, in mm (x 1000)."""
    run, ref = syn.run("nn", amp=1e-4), syn.run("kd0", amp=4e-4)
    res = cl.evaluate_claim(_fig8(), {"fig8": {"nn": run, "kd0": ref}})

    def rms_mm(r: StoredRun) -> float:
        t, x = r.t, r.column("m2")
        keep = (t >= 2.6 - 1e-9) & (t <= 4.6 + 1e-9)
        return 1e3 * float(np.sqrt(np.mean((x[keep] - x[keep].mean()) ** 2)))

    assert res.raw["m2"] == pytest.approx((rms_mm(run), rms_mm(ref)), rel=1e-9)
    assert res.raw["m2"][1] == pytest.approx(4 * res.raw["m2"][0], rel=1e-9)


def test_a_value_claims_raw_is_the_value_alone_and_a_settling_claims_adds_its_band():
    joint = _claim(metric="joint_error_rms", statistic="value", reference=None, run="nn",
                   signals=(2,), window=cl.Window(0.0, False, None), threshold=1.0)
    res = cl.evaluate_claim(joint, {"fig8": {"nn": syn.run("nn")}})
    assert res.raw["joint 2"] == (res.values["joint 2"],)
    settle = CLAIMS_RUNS["fig8-damped-quickly"]
    nn, kd0 = syn.run("nn", damper="nn", amp=1e-4), syn.run("kd0", amp=4e-4)
    res = cl.evaluate_claim(settle, {"fig8": {"nn": nn, "kd0": kd0}})
    band = cl.settling_band(settle, nn, kd0, "m2")
    assert band > 0 and res.raw["m2"] == (res.values["m2"], band * 1e3)


def test_a_ratio_over_a_reference_without_vibration_is_not_defined():
    """The reference reads a constant (amplitude 0): its RMS is 0, the ratio undefined: n/a,
    with the values and raw values kept."""
    run, ref = syn.run("nn", amp=1e-4), syn.run("kd0", amp=0.0)
    res = cl.evaluate_claim(_fig8(), {"fig8": {"nn": run, "kd0": ref}})
    assert (res.verdict, res.note, res.claim) == ("n/a", "metric not defined on this data",
                                                  _fig8())
    assert math.isnan(res.values["m2"]) and res.raw["m2"][1] == 0.0 and res.raw["m2"][0] > 0


def test_a_metric_claim_may_name_its_kind_and_its_parser_wants_a_table(tmp_path):
    (c,) = cl.load_claims(_write(tmp_path, kind="metric"))
    assert c.id == "x" and isinstance(c, cl.Claim)
    with pytest.raises(cl.ClaimsError) as e:
        cl.CRITERIA["metric"].parse(1, "f: claims[3]")
    assert str(e.value) == "f: claims[3]: expected a table"


@pytest.mark.parametrize("op, threshold, best", [("<=", 0.5, -math.inf), (">=", 1.5, math.inf)])
def test_an_unstable_seed_the_claim_passes_on_counts_as_the_best_value(op, threshold, best):
    """if_unstable = "pass": two seeds, one at ratio 1.0 (failing "<= 0.5", and ">= 1.5"), one
    unstable (passing): the median of 1.0 and the best value for the comparison (-inf where
    smaller is better, +inf where larger is) is that best value, a pass; 1 of 2 seeds passes:
    only half agree, inconclusive."""
    res = cl.evaluate_claim(_fig8(op=op, threshold=threshold, if_unstable="pass"),
                            _seeds({"nn": 4e-4, "nn.s1": None}))
    assert res.values == {"m2": best, "m3": best}
    assert res.note.endswith("1/2 seeds pass; only 50% agree with the median's pass")


@pytest.mark.parametrize(("metric", "signal", "factor"), [
    ("joint_error_rms", 2, 1e3), ("oscillation_rms", "m2", 1e3), ("residual_rms", "m2", 1e3)])
def test_a_value_claims_threshold_is_in_the_metrics_display_unit(metric, signal, factor):
    """A value claim's threshold is written in the metric's display unit (mrad, mm): the run's
    RMS x (display unit / SI) against it. Thresholds at half and twice the displayed value
    decide it both ways; the SI value against a display threshold would pass both."""
    run = syn.run("nn", joint_err=0.01)
    window = cl.Window(0.0, False, None)
    probe = _claim(metric=metric, statistic="value", reference=None, run="nn",
                   signals=(signal,), window=window, threshold=1.0)
    name = cl._signal_name(signal)
    si = cl._metric(probe, run, signal)
    assert si > 0
    shown = cl.evaluate_claim(probe, {"fig8": {"nn": run}}).values[name]
    assert shown == pytest.approx(factor * si, rel=1e-12)
    verdicts = []
    for threshold in (0.5 * factor * si, 2.0 * factor * si):
        claim = _claim(metric=metric, statistic="value", reference=None, run="nn",
                       signals=(signal,), window=window, threshold=threshold, op="<=")
        verdicts.append(cl.evaluate_claim(claim, {"fig8": {"nn": run}}).verdict)
    assert verdicts[1] == "pass"
    assert verdicts[0] == "fail"
