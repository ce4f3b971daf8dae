"""Claim map over the assumptions (issue 7): the factors change the intended parameters (and
their nominal values reproduce the base set), the settings are one at a time plus pairs, the
summary says robust or hinges (checked on a synthetic table), and a tiny study runs."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from repro.analysis.claims import NOISE_MULTIPLE, grid_noise_level
from repro.model.params import BASE_FILE, ParamsError, load_params
from repro.runs.executors import SerialExecutor
from repro.runs.store import RunStore
from repro.studies.sensitivity import (
    FACTORS,
    SensitivityResult,
    apply_factor,
    load_sensitivity_spec,
    nominal_value,
    run_sensitivity,
    sensitivity_configs,
    settings,
    summarise,
    write_sensitivity_tables,
)


def test_factors_change_the_intended_parameters():
    p = load_params()
    q = apply_factor(p, "platform_frequency", 1.2, "T1-fast")
    assert np.allclose(q.platform.stiffness, 1.44 * np.asarray(p.platform.stiffness))
    q = apply_factor(p, "damping_ratio", 0.05, "T1-fast")
    assert np.allclose(q.platform.damping_ratio, 0.05)
    q = apply_factor(p, "servo_bandwidth", 20.0, "T1-fast")
    assert np.allclose(q.controller.kp, 400.0) and np.allclose(q.controller.kv, 40.0)
    q = apply_factor(p, "servo_damping", 0.5, "T1-fast")
    assert np.allclose(q.controller.kv, 10.0) and np.allclose(q.controller.kp, p.controller.kp)
    q = apply_factor(p, "move_time_scale", 1.25, "T1-fast")
    assert q.trajectories.t1_fast_move_time == pytest.approx(1.25 * p.trajectories
                                                             .t1_fast_move_time)
    q = apply_factor(p, "move_time_scale", 0.5, "T2")
    assert q.trajectories.t2_duration == pytest.approx(0.5 * p.trajectories.t2_duration)
    for f in FACTORS:  # the nominal value reproduces the base parameters
        same = apply_factor(p, f, nominal_value(p, f, "T1-fast"), "T1-fast")
        assert same.to_dict() == p.to_dict(), f
    with pytest.raises(ParamsError):
        apply_factor(p, "gravity", 1.0, "T1-fast")


def test_default_study_settings():
    spec = load_sensitivity_spec()
    assert set(spec.factors) == set(FACTORS) and len(spec.pairs) == 1
    s = settings(spec)
    kinds = [x.kind for x in s]
    assert kinds.count("nominal") == 1 and kinds.count("one-at-a-time") == 5 * 4
    assert kinds.count("pair") == 4 * 4
    assert len({x.id for x in s}) == len(s)
    assert all(not x.grid for x in s if x.kind == "pair")
    only = load_sensitivity_spec(factors=["damping_ratio"], pairs=False)
    assert list(only.factors) == ["damping_ratio"] and only.pairs == ()
    with pytest.raises(ParamsError):
        load_sensitivity_spec(factors=["nope"])


def _table(rows):
    base = {"platform_frequency": math.nan, "damping_ratio": math.nan}
    return pd.DataFrame([dict(base, **r) for r in rows])


def test_summary_says_robust_or_hinges():
    spec = load_sensitivity_spec(factors=["platform_frequency", "damping_ratio"], pairs=False)
    rows = [{"setting": "nominal", "kind": "nominal", "claim": "nn-damps-vs-rigid",
             "verdict": "pass"},
            {"setting": "f=0.7", "kind": "one-at-a-time", "platform_frequency": 0.7,
             "claim": "nn-damps-vs-rigid", "verdict": "pass"},
            {"setting": "z=0.1", "kind": "one-at-a-time", "damping_ratio": 0.1,
             "claim": "nn-damps-vs-rigid", "verdict": "fail"},
            {"setting": "nominal", "kind": "nominal", "claim": "pd-gains-unstable",
             "verdict": "pass"},
            {"setting": "f=0.7", "kind": "one-at-a-time", "platform_frequency": 0.7,
             "claim": "pd-gains-unstable", "verdict": "pass"}]
    result = SensitivityResult(spec=spec, table=_table(rows), results={})
    lines = {line.split(":")[0]: line for line in summarise(result)}
    assert "hinges on damping_ratio" in lines["nn-damps-vs-rigid"]
    assert "0.1 (fail)" in lines["nn-damps-vs-rigid"]
    assert "robust" in lines["pd-gains-unstable"]


def test_tiny_study_end_to_end(tmp_path):
    from repro.figures.sensitivity import draw_sensitivity

    params = tmp_path / "fast.toml"
    params.write_text(f'inherits = "{BASE_FILE}"\n[trajectories]\nt1_fast_move_time = 0.4\n'
                      't1_dwell = 0.2\n')
    study = tmp_path / "sens.toml"
    study.write_text(f'''params = "{params}"
[sensitivity]
trajectory = "T1-fast"
duration = 2.0
kdp = [0.0, 100000.0]
kdv = [0.0]
claims = ["pd-gains-unstable", "nn-beats-best-pd", "nn-damps-vs-rigid"]
[[sensitivity.factors]]
name = "damping_ratio"
values = [0.02, 0.1]
[[sensitivity.factors]]
name = "servo_damping"
values = [1.0, 2.0]
[[sensitivity.pairs]]
x = "damping_ratio"
y = "servo_damping"
claims = ["nn-damps-vs-rigid"]
''')
    spec = load_sensitivity_spec(study)
    assert len(sensitivity_configs(spec)) == 3 * 4 + 2
    result = run_sensitivity(spec, RunStore(tmp_path / "data"), SerialExecutor())
    t = result.table
    assert set(t.kind) == {"nominal", "one-at-a-time", "pair"}
    assert len(t[t.kind == "nominal"]) == 3 and len(t[t.kind == "pair"]) == 1
    # every setting's runs ran: rigid and NN stable, K_dp = 0 stable, K_dp = 1e5 N m/m
    # unstable (as in the tiny sweep); a crash would store them as "failed"
    for sid, r in result.results.items():
        assert r.rigid.status == "ok" and r.nn.status == "ok", sid
        assert r.rigid.vibration > 0 and r.nn.vibration > 0, sid
        if len(r.table):
            status = {row.kdp: row.status for row in r.table.itertuples()}
            assert status == {0.0: "ok", 100000.0: "unstable"}, (sid, status)
    assert "n/a" not in set(t.verdict)
    noise = NOISE_MULTIPLE
    for row in t.itertuples():
        r = result.results[row.setting]
        quiet = grid_noise_level((r.nn.vibration, r.rigid.vibration), r.nn.noise_floor) < noise
        if row.claim == "nn-damps-vs-rigid":
            ratio = r.nn.vibration / r.rigid.vibration
            assert row.value == pytest.approx(ratio, rel=1e-12)
            assert row.verdict == ("inconclusive" if quiet else
                                   "pass" if ratio <= 0.5 else "fail"), row
        elif row.claim == "nn-beats-best-pd":
            # the only stable PD point is K = 0, which is rigid control: the same ratio
            same = t[(t.setting == row.setting) & (t.claim == "nn-damps-vs-rigid")]
            assert row.value == pytest.approx(float(same.value.iloc[0]), rel=1e-12)
        else:
            # one stable point: the joint error cannot grow, so "increase significantly" fails
            assert row.claim == "pd-gains-unstable"
            assert (row.value, row.verdict) == (1.0, "fail")
    assert len(result.summary) == 3
    grid = result.pair_grid(spec.pairs[0], "nn-damps-vs-rigid")
    pairs = t[t.claim == "nn-damps-vs-rigid"].set_index("setting").verdict
    assert grid.shape == (2, 2) and set(grid.ravel()) <= set(pairs)
    paths = write_sensitivity_tables(result, tmp_path / "out")
    assert paths[1].read_text().count("\n") == 3
    figs = draw_sensitivity(result, tmp_path / "figs")
    assert {p.stem for p in figs} == {"sensitivity", "sensitivity_pairs"}
