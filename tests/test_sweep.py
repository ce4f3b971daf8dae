"""PD gain sweep (issue 7): grid, configs shared with the experiments' cache, measures, the best
point, the stability boundary, the claims (on synthetic tables, so they can fail), a tiny real
sweep with its maps and tables, and the CLI."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from repro.analysis.claims import NOISE_MULTIPLE, evaluate_claims, grid_noise_level, load_claims
from repro.analysis.grid import PointMetrics, SweepResult, gain_label
from repro.cli_studies import sweep_group
from repro.model.params import BASE_FILE, ParamsError, load_params
from repro.runs.executors import SerialExecutor
from repro.runs.experiment import experiment_configs, load_experiment
from repro.runs.store import RunStore
from repro.studies.sweep import (
    grid_configs,
    load_sweep_spec,
    log_grid,
    pd_gain_sweep,
    summary_lines,
    write_sweep_tables,
)

FAST = '''[trajectories]
t1_fast_move_time = 0.4
t1_dwell = 0.2
'''


@pytest.fixture()
def tiny_study(tmp_path):
    """A 3 x 2 sweep on a short T1-fast (motion ends at 1 s) of 2 s runs."""
    params = tmp_path / "fast.toml"
    params.write_text(f'inherits = "{BASE_FILE}"\n' + FAST)
    study = tmp_path / "sweep.toml"
    study.write_text(f'''params = "{params}"
[sweep]
trajectories = ["T1-fast"]
kdp_min = 10000.0
kdp_max = 100000.0
kdv_min = 10.0
kdv_max = 10.0
per_decade = 1
include_zero = true
tracking_tolerance = {{ value = 1.5, unit = "-", source = "test" }}
[sweep.duration]
T1-fast = {{ value = 2.0, unit = "s", source = "test" }}
''')
    return study


def test_log_grid():
    assert log_grid(0.1, 1e4, 1).tolist() == [0.0, 0.1, 1.0, 10.0, 100.0, 1000.0, 10000.0]
    assert log_grid(1.0, 100.0, 2, include_zero=False).tolist() == [1.0, 3.16, 10.0, 31.6,
                                                                     100.0]
    with pytest.raises(ParamsError):
        log_grid(0.0, 10.0, 1)
    with pytest.raises(ParamsError):
        log_grid(10.0, 1.0, 1)


def test_default_sweep_reaches_past_the_papers_gains():
    spec = load_sweep_spec()
    assert spec.trajectories == ("T1-fast",) and spec.durations["T1-fast"] == 8.0
    assert spec.kdp[0] == 0.0 and max(spec.kdp) == 1e4 and len(spec.kdp) == 7
    assert spec.points == 7 * 7 + 2
    more = load_sweep_spec(per_decade=2, trajectories=["T1-fast", "T2"], duration=3.0)
    assert len(more.kdp) == 12 and more.points == 2 * (12 * 12 + 2)
    assert more.durations == {"T1-fast": 3.0, "T2": 3.0}
    with pytest.raises(ParamsError, match="trajectories"):
        load_sweep_spec(trajectories=["T9"])


def test_sweep_points_are_the_experiments_runs():
    """A grid point with the paper's gains is the same config as the experiment's run, so the
    sweep and `repro run fig9` share one stored run."""
    fig9 = load_experiment("fig9")
    configs = grid_configs(fig9.params, "T2", 6.0, [4.0], [0.25])
    assert configs["T2/kdp4-kdv0.25"] == experiment_configs(fig9)["kdp4-kdv0.25"]
    assert configs["T2/nn"] == experiment_configs(fig9)["nn"]
    pd_cfg = configs["T2/kdp4-kdv0.25"]
    assert pd_cfg["params"]["damper"]["kdp"] == 4.0 and pd_cfg["run"]["damper"] == "pd"
    assert configs["T2/none"]["run"]["damper"] == "none"
    assert gain_label(1000.0, 0.1) == "kdp1000-kdv0.1"


def _result(rows, nn=(0.5e-4, 0.011, "ok"), rigid=(1.0e-4, 0.010, "ok"), tol=1.5,
            floor=2.6e-5):
    kdp = sorted({r[0] for r in rows})
    kdv = sorted({r[1] for r in rows})
    table = pd.DataFrame([{"kdp": p, "kdv": v, "status": s, "reason": "", "vibration_m": vib,
                           "residual_m2_m": math.nan, "residual_m3_m": math.nan,
                           "joint_error_rad": err, "stop_time_s": 8.0, "wall_time_s": 0.1,
                           "key": "k"} for p, v, s, vib, err in rows])

    def pm(v):
        return PointMetrics(v[2], "", math.nan, math.nan, v[0], floor, v[1], 8.0, 0.1, "k")

    return SweepResult("T1-fast", np.array(kdp), np.array(kdv), table, pm(nn), pm(rigid), tol)


GRID = [  # kdp, kdv, status, vibration (m), joint error (rad)
    (0.0, 0.0, "ok", 1.0e-4, 0.010), (10.0, 0.0, "ok", 0.8e-4, 0.011),
    (100.0, 0.0, "ok", 0.6e-4, 0.030), (1000.0, 0.0, "unstable", math.nan, 0.2),
    (0.0, 10.0, "ok", 0.9e-4, 0.010), (10.0, 10.0, "ok", 0.7e-4, 0.012),
    (100.0, 10.0, "unstable", math.nan, 0.2), (1000.0, 10.0, "unstable", math.nan, 0.3),
]


def test_best_point_and_boundary():
    r = _result(GRID)
    best = r.best()
    # (100, 0) vibrates least but its joint error is 3x rigid's: excluded by the tolerance
    assert (best.kdp, best.kdv) == (10.0, 10.0)
    free = r.best(constrained=False)
    assert (free.kdp, free.kdv) == (100.0, 0.0)
    b = r.boundary()
    assert dict(b["kdp_at_kdv"]) == {0.0: 1000.0, 10.0: 100.0}
    assert dict(b["kdv_at_kdp"])[0.0] is None
    assert "unstable from K_dp = 1000" in r.boundary_text()
    assert r.grid("status").shape == (2, 4) and r.grid("status")[1, 2] == "unstable"


def _verdicts(r):
    return {v.id: v for v in evaluate_claims(load_claims(evidence="grid"), r)}


#: GRID with its instability on the paper's gain scale (K_dp <= 80, K_dv <= 2.5: (10, 1))
GRID_PAPER_SCALE = [(p, 1.0 if v else 0.0, "unstable" if (p, v) == (10.0, 10.0) else s, vib, e)
                    for p, v, s, vib, e in GRID]


def test_claims_pass_on_a_grid_that_shows_them():
    v = _verdicts(_result(GRID_PAPER_SCALE))
    assert v["pd-gains-unstable"].verdict == "pass"       # growth 3x, monotone boundary
    assert v["pd-gains-unstable"].value == pytest.approx(3.0)
    # revised (issue 13): an instability only beyond 10x the paper's gains does not count
    far = _verdicts(_result(GRID))["pd-gains-unstable"]
    assert far.verdict == "fail" and "0 unstable within K_dp <= 80, K_dv <= 2.5" in far.measured()
    v = _verdicts(_result(GRID))
    # NN 0.05 mm < best PD 0.07 mm, but both within 3x the 0.026 mm noise floor
    assert v["nn-beats-best-pd"].verdict == "inconclusive"
    assert "within the noise" in v["nn-beats-best-pd"].measured_text
    assert v["nn-beats-best-pd"].value == pytest.approx(0.5e-4 / 0.7e-4)
    assert v["nn-damps-vs-rigid"].verdict == "pass"       # 0.5 <= 0.5; rigid 3.97x the noise
    # the same grid on quieter sensors: the comparison is resolved, and passes
    quiet = _verdicts(_result(GRID, floor=1.0e-5))
    assert quiet["nn-beats-best-pd"].verdict == "pass"    # 0.5 < 0.7 (best PD)


def test_claims_fail_where_the_data_contradict_them():
    # no instability anywhere, and errors that barely grow
    calm = [(p, v, "ok", 1e-4, 0.0101 if p else 0.010) for p in (0.0, 10.0) for v in (0.0, 1.0)]
    assert _verdicts(_result(calm))["pd-gains-unstable"].verdict == "fail"
    # unstable islands below stable gains: not "as the gains are increased"
    islands = [(0.0, 0.0, "ok", 1e-4, 0.01), (10.0, 0.0, "unstable", math.nan, 0.2),
               (100.0, 0.0, "ok", 1e-4, 0.03), (0.0, 10.0, "unstable", math.nan, 0.2),
               (10.0, 10.0, "ok", 1e-4, 0.03), (100.0, 10.0, "ok", 1e-4, 0.03)]
    assert _verdicts(_result(islands))["pd-gains-unstable"].verdict == "fail"
    # NN worse than the best PD, and barely better than rigid
    v = _verdicts(_result(GRID, nn=(0.9e-4, 0.011, "ok")))
    assert v["nn-beats-best-pd"].verdict == "fail"
    assert v["nn-damps-vs-rigid"].verdict == "fail"
    # an NN that goes unstable fails both, an NN that ruins tracking fails the first
    v = _verdicts(_result(GRID, nn=(math.nan, 0.3, "unstable")))
    assert v["nn-beats-best-pd"].verdict == v["nn-damps-vs-rigid"].verdict == "fail"
    assert _verdicts(_result(GRID, nn=(0.1e-4, 0.05, "ok")))["nn-beats-best-pd"].verdict \
        == "fail"


def test_claims_file_names_its_claims():
    """(The quotes are checked against the paper in test_paper_quotes.py.)"""
    claims = {c.id: c for c in load_claims(evidence="grid")}
    assert set(claims) == {"pd-gains-unstable", "nn-beats-best-pd", "nn-damps-vs-rigid"}
    for c in claims.values():
        assert c.sentence and c.criterion() and c.section


def test_tiny_sweep_end_to_end(tiny_study, tmp_path):
    from repro.figures.sweep_maps import draw_sweep_maps

    spec = load_sweep_spec(tiny_study)
    assert spec.kdp == (0.0, 10000.0, 100000.0) and spec.kdv == (0.0, 10.0)
    store = RunStore(tmp_path / "data")
    study = pd_gain_sweep(spec, store, SerialExecutor())
    r = study.results["T1-fast"]
    status = {(row.kdp, row.kdv): row.status for row in r.table.itertuples()}
    assert status[(0.0, 0.0)] == "ok" and status[(100000.0, 0.0)] == "unstable"
    unstable = r.table[r.table.status == "unstable"]
    assert unstable.vibration_m.isna().all() and (unstable.stop_time_s < 2.0).all()
    ok = r.table[r.table.status == "ok"]
    assert (ok.vibration_m > 0).all() and (ok.joint_error_rad > 0).all()
    assert r.nn.stable and r.rigid.stable and r.rigid.vibration > 0
    v = {c.id: c for c in r.claims}
    assert len(r.claims) == 3 and "n/a" not in {c.verdict for c in r.claims}
    ratio = r.nn.vibration / r.rigid.vibration
    quiet = grid_noise_level((r.nn.vibration, r.rigid.vibration),
                             r.nn.noise_floor) < NOISE_MULTIPLE
    assert v["nn-damps-vs-rigid"].value == pytest.approx(ratio, rel=1e-12)
    assert v["nn-damps-vs-rigid"].verdict == ("inconclusive" if quiet else
                                              "pass" if ratio <= 0.5 else "fail")
    best = r.best()
    assert best is not None and best.status == "ok"
    assert v["nn-beats-best-pd"].value == pytest.approx(r.nn.vibration / best.vibration_m)
    growth = ok.joint_error_rad.max() / r.table.set_index(["kdp", "kdv"]).joint_error_rad[
        (0.0, 0.0)]
    assert v["pd-gains-unstable"].value == pytest.approx(growth, rel=1e-12)
    # no unstable point within 10 x the paper's gains (K_dp <= 80, K_dv <= 2.5) in this grid
    assert v["pd-gains-unstable"].verdict == "fail"
    lines = summary_lines(study)
    assert any("best PD" in line for line in lines)
    paths = write_sweep_tables(study, tmp_path / "out")
    table = pd.read_csv(paths[0])
    assert len(table) == 6 + 2 and table.best.sum() == 1
    figs = draw_sweep_maps(list(study.results.values()), tmp_path / "figs")
    assert all(p.stat().st_size > 0 for p in figs)
    # a second sweep reads every point from the store
    again = pd_gain_sweep(spec, store, SerialExecutor())
    assert again.report.computed == [] and len(again.report.cached) == spec.points


def test_cli_sweep_and_bad_input(tiny_study, tmp_path):
    runner = CliRunner()
    args = ["pd-gains", "--study", str(tiny_study), "--jobs", "1", "--data-dir",
            str(tmp_path / "data"), "--fig-dir", str(tmp_path / "figs")]
    res = runner.invoke(sweep_group, args)
    assert res.exit_code == 0, res.output
    assert "best PD" in res.output and "pd-gains-unstable" in res.output
    assert (tmp_path / "figs" / "sweep_pd_T1-fast.png").exists()
    assert (tmp_path / "data" / "sweep_pd_T1-fast.csv").exists()
    res = runner.invoke(sweep_group, args + ["--tag", "again"])
    assert res.exit_code == 0 and (tmp_path / "figs" / "sweep_pd_T1-fast_again.png").exists()
    assert "0 computed" in res.output  # every point read from the store
    res = runner.invoke(sweep_group, args + ["--kdp-range", "0", "10"])  # rejected by click
    assert res.exit_code == 2 and "error:" in res.output.lower() and "Traceback" not in res.output
    res = runner.invoke(sweep_group, ["pd-gains", "--study", str(tmp_path / "missing.toml")])
    assert res.exit_code == 2 and "file not found" in res.output


def test_sweep_options_on_the_default_study():
    params = load_params()
    spec = load_sweep_spec(kdp_range=(1.0, 10.0), kdv_range=(1.0, 1.0), per_decade=1,
                           params=params)
    assert spec.kdp == (0.0, 1.0, 10.0) and spec.kdv == (0.0, 1.0)


def test_sweep_bench_times_the_closed_loop_alone_and_the_overhead():
    from repro.identify.signs import SignMatrices
    from repro.studies.sweep import SweepBench, _loop_time, grid_configs

    p = load_params()
    configs = grid_configs(p, "T1-fast", 0.25, [0.5], [0.0], signs=SignMatrices())
    config = next(c for k, c in configs.items() if not k.endswith(("/nn", "/none")))
    loop = _loop_time(config, repeats=3)
    assert 0.0 < loop < 30.0
    # each repeat pairs its points' loops alone with the points: 0.5, 0.25 and 0.4 s a point
    b = SweepBench(points=4, repeats=3, duration=8.0, rates={1: (2.0, 2.5, 3.0)},
                   serial_rates=(2.0, 4.0, 2.5), startup={1: 1.0}, loop_times=(0.3, 0.2, 0.35))
    assert b.point_time == pytest.approx(0.4) and b.loop_time == pytest.approx(0.3)
    # medians of the pairs (shares 0.6, 0.8, 0.875; overheads 0.2, 0.05, 0.05), not of each
    assert b.loop_share == pytest.approx(0.8) and b.overhead == pytest.approx(0.05)
    # the speed-up pairs each repeat of 2 workers with the 1-worker repeat timed beside it
    # (1.95, 2.05, 1.8: median 1.95), where the ratio of the medians would say 4.5 / 2.5
    paired = SweepBench(points=4, repeats=3, duration=8.0,
                        rates={1: (2.0, 4.0, 2.5), 2: (3.9, 8.2, 4.5)},
                        serial_rates=(2.0, 4.0, 2.5), startup={1: 1.0, 2: 1.0},
                        loop_times=(0.3, 0.2, 0.35))
    assert paired.speedup == pytest.approx(1.95)
