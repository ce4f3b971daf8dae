"""Tests of repro.analysis.metrics (analytic signals) and repro.analysis.claims (the claims file,
verdicts from the
data, unstable and failed runs, the table)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import synthetic_runs as syn

from repro.analysis import metrics as mt
from repro.analysis.claims import (
    TABLE_COLUMNS,
    VERDICTS,
    ClaimsError,
    check_claims,
    evaluate_claim,
    evaluate_claims,
    load_claims,
)
from repro.model.params import load_params
from repro.model.sensors import Adc, effective_noise_std
from repro.runs.experiment import load_experiment
from repro.runs.store import RunStore, StoredRun

CLAIMS = {c.id: c for c in load_claims(evidence="runs")}


def frame_run(t, **cols) -> StoredRun:
    return StoredRun.from_frame("x", pd.DataFrame({"t": t, **cols}), motion_time=0.0)


# ---------------------------------------------------------------------------------------------
# metrics
# ---------------------------------------------------------------------------------------------

T = np.arange(0, 8 * 64 + 1) / 64.0


def test_residual_rms_of_a_sinusoid_is_amplitude_over_root_two():
    run = frame_run(T, m2=0.02 + 1e-3 * np.sin(2 * math.pi * 2.5 * T))
    # over 2 s = 5 whole periods the offset is removed exactly
    assert mt.residual_rms(run, "m2", 2.0, 4.0 - 1 / 64) == pytest.approx(1e-3 / math.sqrt(2),
                                                                          rel=1e-9)


def test_oscillation_rms_removes_the_slow_sag():
    slow = 5e-3 * np.sin(2 * math.pi * 0.1 * T)
    fast = 1e-4 * np.sin(2 * math.pi * 3.0 * T)
    run = frame_run(T, m2=slow + fast)
    rms = mt.oscillation_rms(run, "m2", 2.0, 6.0)
    assert rms == pytest.approx(1e-4 / math.sqrt(2), rel=0.05)
    assert mt.residual_rms(run, "m2", 2.0, 6.0) > 10 * rms  # the sag dominates without it


def test_settling_time_of_an_exponential_decay():
    sigma, amp, band = 2.0, 1e-3, 1e-4
    x = amp * np.exp(-sigma * T) * np.sin(2 * math.pi * 4.0 * T)
    run = frame_run(T, m2=x)
    ts = mt.settling_time(run, "m2", 0.0, band)
    # moving RMS ~ amp e^{-sigma t} / sqrt(2): below the band after ln(amp/(sqrt2 band))/sigma
    expected = math.log(amp / (math.sqrt(2) * band)) / sigma
    assert ts == pytest.approx(expected, abs=0.1)
    assert mt.settling_time(run, "m2", 0.0, 1.0) == 0.0           # never above the band
    growing = frame_run(T, m2=1e-6 * np.exp(T) * np.sin(2 * math.pi * 4.0 * T))
    assert mt.settling_time(growing, "m2", 0.0, 1e-4) == math.inf  # not settled in the run


def test_moving_rms_windows():
    x = np.arange(10.0)
    out = mt.moving_rms(x, 4)
    assert np.isnan(out[:2]).all() and np.isnan(out[-1])
    assert out[2] == pytest.approx(math.sqrt(np.mean(x[0:4] ** 2)))


def test_joint_and_end_point_errors():
    runs = syn.figure_runs(10)
    r = runs["kdp4-kdv0.25"]
    # synthetic end-point deviation 2 mm * sin on x only; static offset removed
    err = mt.endpoint_error(r)
    assert err[0] == 0.0
    assert np.max(err) == pytest.approx(2e-3, rel=0.01)
    assert mt.joint_error_rms(r, 2, 0.0, 2.0) == pytest.approx(0.01 / math.sqrt(2), rel=0.1)


def test_dominant_frequency_and_decay_rate():
    x = np.exp(-0.8 * T) * np.sin(2 * math.pi * 3.2 * T)
    assert mt.dominant_frequency(T, x) == pytest.approx(3.2, abs=0.02)
    assert mt.decay_rate(T, x) == pytest.approx(0.8, rel=0.05)
    assert math.isnan(mt.decay_rate(T[:5], x[:5]))
    # with sensor-like noise after the decay the fit stops where the peaks sink into it
    noisy = x + 0.03 * np.random.default_rng(0).standard_normal(len(T))
    assert mt.decay_rate(T, noisy) == pytest.approx(0.8, rel=0.15)


def test_start_value_is_the_noise_free_reading_of_the_start_pose(tmp_path):
    """The simulation stores the noise-free readings of its start pose with the run (the
    plotting never recomputes eq. 6); they are eq. 6 at the stored true start deflection."""
    from repro.loop.execute import execute_run
    from repro.model.sensors import Layout, exact_readings
    from repro.runs.experiment import experiment_configs, load_experiment
    from repro.runs.store import RunStore

    config = experiment_configs(load_experiment("fig7"))["kd0"]
    config["run"] = dict(config["run"], duration=0.25)
    outcome = execute_run(config)
    store = RunStore(tmp_path)
    store.put(config, outcome.columns, facts=outcome.facts)
    run = store.get(config)
    p = load_params()
    delta0 = [float(run.column(n)[0]) for n in ("gamma", "alpha", "beta")]
    true = exact_readings(Layout(p.sensors.sx, p.sensors.sz), np.array(delta0))
    noisy = {f"m{i + 1}": run.column(f"m{i + 1}") for i in range(3)}
    assert any(noisy[f"m{i + 1}"][0] != true[i] for i in range(3))  # noise and ADC at t = 0
    for i in range(3):
        assert mt.start_value(run, f"m{i + 1}") == pytest.approx(true[i], abs=1e-15)
        np.testing.assert_allclose(mt.relative_reading(run, f"m{i + 1}"),
                                   noisy[f"m{i + 1}"] - true[i], atol=1e-15)
    frame = run.to_pandas()
    bare = StoredRun.from_frame("x", frame)  # no stored start readings: the first sample
    assert mt.start_value(bare, "m2") == frame["m2"].iloc[0]


def test_reading_noise_matches_the_sensor_model():
    p = load_params()
    adc = Adc(p.sensors.adc_bits, p.sensors.position_full_scale)
    config = {"params": p.to_dict()}
    assert mt.reading_noise_rms(config) == pytest.approx(
        effective_noise_std(p.sensors.position_noise_std, adc))
    assert mt.reading_noise_rms({}) == 0.0


# ---------------------------------------------------------------------------------------------
# the claims file
# ---------------------------------------------------------------------------------------------

def test_the_claims_cover_the_issue():
    for needed in ("fig7-negligible", "fig8-damped-rms", "fig8-damped-quickly",
                   "fig8-joint-tracking", "fig9-reduced-after", "fig10-endpoint",
                   "pd-unsatisfactory"):
        assert needed in CLAIMS
    assert {c.section for c in CLAIMS.values()} == {"V", "III.A"}
    for c in CLAIMS.values():
        assert len(c.why) > 80, c.id
        assert c.criterion()


def test_experiments_and_runs_of_the_claims_exist():
    for c in CLAIMS.values():
        labels = {r.label for r in load_experiment(c.experiment).runs}
        assert set(c.runs_needed()) <= labels, c.id


@pytest.mark.parametrize("mutation, message", [
    ({"metric": "peak"}, "unknown metric"),
    ({"op": "=="}, "op: must be one of"),
    ({"why": None}, "why: missing"),
    ({"statistic": "ratio", "reference": None}, "needs a reference"),
    ({"window": {"start": "later"}}, "window.start"),
    ({"colour": "red"}, "colour: unknown key"),
])
def test_bad_claims_file_is_one_line(tmp_path, mutation, message):
    claim = {"id": "x", "figure": 7, "section": "V", "sentence": "s", "experiment": "fig7",
             "metric": "residual_rms", "signals": ["m2"], "run": "kdp8", "reference": "kd0",
             "statistic": "ratio", "window": {"start": "motion_end", "length": 2.0},
             "op": ">=", "threshold": 0.8, "why": "w"}
    claim.update(mutation)
    claim = {k: v for k, v in claim.items() if v is not None}

    def toml_value(v):
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
        if isinstance(v, list):
            return "[" + ", ".join(toml_value(x) for x in v) + "]"
        return f'"{v}"' if isinstance(v, str) else str(v)

    path = tmp_path / "claims.toml"
    path.write_text("[[claims]]\n" + "\n".join(f"{k} = {toml_value(v)}"
                                               for k, v in claim.items()))
    with pytest.raises(ClaimsError, match=message) as e:
        load_claims(path)
    assert "\n" not in str(e.value)


# ---------------------------------------------------------------------------------------------
# verdicts from the data
# ---------------------------------------------------------------------------------------------

def runs_all(overrides=None):
    """Synthetic runs of every experiment; ``overrides[figure][label]`` = run kwargs."""
    overrides = overrides or {}
    return {f"fig{n}": syn.figure_runs(n, **overrides.get(n, {})) for n in (7, 8, 9, 10)}


def test_verdicts_follow_the_data():
    results = {r.claim.id: r for r in evaluate_claims(CLAIMS.values(), runs_all())}
    # synthetic fig7: kdp8 is the same run as kd0 -> suppression negligible
    assert results["fig7-negligible"].verdict == "pass"
    assert results["fig7-negligible"].values == {"m2": pytest.approx(1.0),
                                                 "m3": pytest.approx(1.0)}
    # synthetic NN decays 4/s against 1/s -> damped out, quickly
    assert results["fig8-damped-rms"].verdict == "pass"
    assert results["fig8-damped-quickly"].verdict == "pass"
    assert results["speed-degrades"].verdict == "pass"   # slow run vibrates 6x less
    assert results["fig10-endpoint"].verdict == "pass"   # NN deviation 0.5 mm vs 2 mm
    # the same NN run with the undamped decay: not damped out
    slow_nn = {8: {"nn": {"decay": 1.0}}}
    again = {r.claim.id: r for r in evaluate_claims(CLAIMS.values(), runs_all(slow_nn))}
    assert again["fig8-damped-rms"].verdict == "fail"
    assert again["fig8-damped-quickly"].verdict == "fail"
    assert again["fig8-damped-rms"].values["m2"] == pytest.approx(1.0)


def test_joint_tracking_not_affected_threshold():
    worse = runs_all({8: {"nn": {"joint_err": 0.012}}})
    r = evaluate_claim(CLAIMS["fig8-joint-tracking"], worse)
    assert r.verdict == "fail"   # 20 % larger errors are "affected"
    same = evaluate_claim(CLAIMS["fig8-joint-tracking"], runs_all())
    assert same.verdict == "pass"


def test_unstable_run_is_judged_by_the_claim():
    unstable_nn = runs_all({8: {"nn": {"status": "unstable", "stop": 4.0}},
                            9: {"kdp4-kdv0.25": {"status": "unstable", "stop": 3.0}}})
    r = evaluate_claim(CLAIMS["fig8-damped-quickly"], unstable_nn)
    assert r.verdict == "fail" and "unstable at t = 4.00 s" in r.measured()
    # an unstable best-PD run is unsatisfactory performance: the claim's if_unstable = pass
    r = evaluate_claim(CLAIMS["pd-unsatisfactory"], unstable_nn)
    assert r.verdict == "pass" and "unstable" in r.measured()
    # an unstable reference fails whatever the claim
    r = evaluate_claim(CLAIMS["fig9-reduced-after"], unstable_nn)
    assert r.verdict == "fail" and "reference kdp4-kdv0.25 unstable" in r.measured()


def test_failed_or_missing_or_short_runs():
    runs = runs_all()
    nn = runs["fig8"]["nn"]
    runs["fig8"]["nn"] = nn.replaced(frame=nn.to_pandas().iloc[:0], status="failed",
                                             reason="RuntimeError: x")
    assert evaluate_claim(CLAIMS["fig8-damped-rms"], runs).verdict == "fail"
    del runs["fig9"]["nn"]
    assert evaluate_claim(CLAIMS["fig9-reduced-after"], runs).verdict == "n/a"
    short = runs_all({7: {"kdp8": {"duration": 3.0}}})
    r = evaluate_claim(CLAIMS["fig7-negligible"], short)
    assert r.verdict == "n/a" and "window ends" in r.note


def test_check_claims_reads_the_store_and_returns_table_rows(tmp_path):
    store = RunStore(tmp_path / "data", code="test")
    syn.store_figure_runs(store)
    results, rows = check_claims(store)
    assert len(rows) == len(CLAIMS)
    for row in rows:
        assert set(TABLE_COLUMNS) <= set(row)
        assert row["verdict"] in VERDICTS
    # the stored runs give the verdicts the same runs give in memory, with the stored runs'
    # configs (the real sensor noise sets the settling band's floor and the noise levels)
    from repro.runs.experiment import run_config, stored_signs

    memory = {}
    for n in (7, 8, 9, 10):
        exp = load_experiment(f"fig{n}")
        configs = {spec.label: run_config(exp, spec, stored_signs(store)) for spec in exp.runs}
        timing = {lb: {"motion_time": c["run"]["motion_time"],
                       "duration": c["run"]["duration"]} for lb, c in configs.items()}
        runs = syn.figure_runs(n, **timing)
        memory[f"fig{n}"] = {lb: runs[lb.split(".s")[0]].replaced(config=c)
                             for lb, c in configs.items()}
    expected = {r.claim.id: r.verdict for r in evaluate_claims(CLAIMS.values(), memory)}
    assert {row["claim"]: row["verdict"] for row in rows} == expected
    assert {r.claim.id: r.verdict for r in results} == expected
    # the synthetic NN run deviates 0.5 mm against 2 mm at the end point (stored with the real
    # sensors' noise floor, the vibration claims on these small synthetic signals may be
    # inconclusive)
    assert expected["fig10-endpoint"] == "pass"
    with pytest.raises(LookupError, match="not stored"):
        check_claims(RunStore(tmp_path / "empty", code="test"))


def _seeded(amps, status=None):
    """Fig. 8's runs with the NN run over seeds: nn, nn.s1, ... of residual amplitudes
    ``amps`` (the reference kd0 has amplitude 3e-4); ``status[i]`` for an unstable seed."""
    runs = syn.figure_runs(8)
    status = status or {}
    for i, amp in enumerate(amps):
        label = "nn" if i == 0 else f"nn.s{i}"
        stop = 4.0 if status.get(i) == "unstable" else None
        runs[label] = syn.run(label, damper="nn", amp=amp, status=status.get(i, "ok"),
                              stop=stop)
    return {"fig8": runs}


def test_nn_claims_are_judged_on_the_median_of_their_seeds():
    claim = CLAIMS["fig8-damped-rms"]  # nn / kd0 <= 0.5
    # 10 seeds, 8 clearly pass (ratio 0.2), 2 clearly fail (ratio 1): median passes
    r = evaluate_claim(claim, _seeded([0.6e-4] * 8 + [3e-4] * 2))
    assert r.verdict == "pass", r.measured()
    assert "median of 10 seeds" in r.note and "8/10 seeds pass" in r.note
    assert r.values["m2"] == pytest.approx(0.2, rel=1e-6)
    # the raw values behind the median are the seeds' medians, said to be
    one_seed = evaluate_claim(claim, _seeded([0.6e-4]))
    assert r.raw["m2"] == pytest.approx(one_seed.raw["m2"])
    assert r.details().startswith("m2: nn ") and "(medians over the 10 seeds measured)" in \
        r.details()
    # the median fails where most seeds fail, whatever the first seed (the one drawn) says
    r = evaluate_claim(claim, _seeded([0.6e-4] + [3e-4] * 9))
    assert r.verdict == "fail" and "1/10 seeds pass" in r.note
    # seeds that disagree (6 pass, 4 fail): the median passes but only 60 % agree
    r = evaluate_claim(claim, _seeded([0.6e-4] * 6 + [3e-4] * 4))
    assert r.verdict == "inconclusive" and "60 %" in r.note.replace("60%", "60 %")
    # unstable seeds count on the failing side of an if_unstable = fail claim
    r = evaluate_claim(claim, _seeded([0.6e-4] * 10, {i: "unstable" for i in range(8)}))
    assert r.verdict == "fail" and "2/10 seeds pass" in r.note
    # one seed only: the claim is judged on it, as before
    one = evaluate_claim(claim, _seeded([0.6e-4]))
    assert one.verdict == "pass" and "seeds" not in one.note
