"""The report's "Beyond the paper" section (issue 7): the PD gain sweep, the robustness Monte
Carlo and the claim sensitivity map, read from the tables the studies' own writers produce
(here on tiny synthetic results, with reference run files in a real run store) and never
simulated; a study not run is one line naming its command."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import synthetic_runs as syn

import repro.loop.simulate
from repro.analysis.claims import evaluate_claims, load_claims
from repro.analysis.grid import PointMetrics, SweepResult
from repro.analysis.metric_registry import name as metric_name
from repro.analysis.metrics import reading_noise_rms
from repro.report import render_report, studies_section, write_report
from repro.runs.executors import PointsReport
from repro.runs.store import RunStore
from repro.studies.montecarlo import (
    MonteCarloResult,
    load_montecarlo_spec,
    montecarlo_configs,
    paired,
    read_montecarlo_tables,
    summary_column,
    write_montecarlo_tables,
)
from repro.studies.montecarlo import summarise as mc_summarise
from repro.studies.sensitivity import (
    SensitivityResult,
    load_sensitivity_spec,
    read_sensitivity_tables,
    robustness,
    write_sensitivity_tables,
)
from repro.studies.sensitivity import summarise as sens_summarise
from repro.studies.sweep import (
    SweepStudy,
    grid_configs,
    load_sweep_spec,
    read_sweep_tables,
    write_sweep_tables,
)

GRID = [  # kdp, kdv, status, vibration (m), joint error (rad)
    (0.0, 0.0, "ok", 1.0e-4, 0.010), (10.0, 0.0, "ok", 0.8e-4, 0.011),
    (100.0, 0.0, "ok", 0.6e-4, 0.030), (1000.0, 0.0, "unstable", math.nan, 0.2),
    (0.0, 10.0, "ok", 0.9e-4, 0.010), (10.0, 10.0, "ok", 0.7e-4, 0.012),
    (100.0, 10.0, "unstable", math.nan, 0.2), (1000.0, 10.0, "unstable", math.nan, 0.3),
]
GOOD_NN = (0.5e-4, 0.011, "ok")   # beats the best PD point (10, 10) and halves rigid's
BAD_NN = (0.9e-4, 0.011, "ok")    # worse than the best PD point, barely better than rigid


def _store(data: Path) -> RunStore:
    return RunStore(data, code="test")


def _reference_keys(data: Path, trajectory: str = "T1-fast") -> dict[str, str]:
    """Store the NN and rigid reference runs of a sweep (only ``t``): their metadata gives the
    report the noise floor; returns their keys."""
    store = _store(data)
    configs = grid_configs(load_sweep_spec().params, trajectory, 8.0, [], [])
    keys = {}
    for name in ("nn", "none"):
        cfg = configs[f"{trajectory}/{name}"]
        store.put(cfg, {"t": np.linspace(0.0, 8.0, 9)}, label=name)
        keys[name] = store.key_for(cfg)
    return keys


def write_fake_sweep(data: Path, nn=GOOD_NN, trajectory: str = "T1-fast",
                     keys: dict[str, str] | None = None) -> SweepResult:
    """A synthetic 4 x 2 sweep written by :func:`repro.studies.sweep.write_sweep_tables`."""
    keys = keys or {"nn": "k", "none": "k"}
    table = pd.DataFrame([{"kdp": p, "kdv": v, "status": s,
                           "reason": "" if s == "ok" else "joint 2 error beyond bound",
                           "vibration_m": vib, "residual_m2_m": math.nan,
                           "residual_m3_m": math.nan, "joint_error_rad": err,
                           "stop_time_s": 8.0 if s == "ok" else 3.0, "wall_time_s": 0.1,
                           "key": "0"} for p, v, s, vib, err in GRID])

    def pm(values, key):
        return PointMetrics(values[2], "", math.nan, math.nan, values[0], 2.6e-5, values[1],
                            8.0, 0.1, key)

    r = SweepResult(trajectory, np.array([0.0, 10.0, 100.0, 1000.0]), np.array([0.0, 10.0]),
                    table, pm(nn, keys["nn"]), pm((1.0e-4, 0.010, "ok"), keys["none"]), 1.5)
    r.claims = evaluate_claims(load_claims(evidence="grid"), r)
    study = SweepStudy(spec=load_sweep_spec(), results={trajectory: r},
                       report=PointsReport(runs={}))
    write_sweep_tables(study, data)
    return r


def _mc_samples(keys: dict[tuple[int, str], str] | None = None) -> pd.DataFrame:
    rows = []
    # (vibration m, joint error rad, status) per sample and controller
    values = {"nn": [(0.9e-4, 0.011, "ok"), (1.1e-4, 0.012, "ok"), (math.nan, 0.4, "unstable")],
              "pd": [(0.7e-4, 0.012, "ok"), (0.8e-4, 0.013, "ok"), (0.9e-4, 0.014, "ok")],
              "none": [(1.0e-4, 0.010, "ok"), (1.0e-4, 0.010, "ok"), (1.2e-4, 0.011, "ok")]}
    for i in range(3):
        for ctrl in ("nn", "pd", "none"):
            vib, err, status = values[ctrl][i]
            rows.append({"sample": i, "controller": ctrl, "mass_scale": 1.0 + 0.1 * i,
                         "payload_kg": 0.5, "noise_scale": 1.0, "sensor_seed": i,
                         "nn_seed": i, "status": status,
                         "reason": "" if status == "ok" else
                         "joint 5 error 0.6 rad beyond bound at t = 2 s",
                         "vibration_m": vib, "joint_error_rad": err, "noise_floor_m": 2.6e-5,
                         "key": (keys or {}).get((i, ctrl), "0")})
    return pd.DataFrame(rows)


def write_fake_montecarlo(data: Path, gains=(10.0, 10.0), store_pd_run: bool = True
                          ) -> MonteCarloResult:
    """A synthetic 3-sample study written by
    :func:`repro.studies.montecarlo.write_montecarlo_tables`
    (with sample 0's PD run in the store, whose metadata gives the gains used)."""
    spec = load_montecarlo_spec(samples=1)
    keys = {}
    if store_pd_run:
        configs, _ = montecarlo_configs(spec, gains)
        cfg = configs["mc0/pd"]
        _store(data).put(cfg, {"t": np.linspace(0.0, 8.0, 9)}, label="mc0-pd")
        keys[(0, "pd")] = _store(data).key_for(cfg)
    samples = _mc_samples(keys)
    result = MonteCarloResult(spec=spec, pd_gains=gains, samples=samples,
                              summary=mc_summarise(samples),
                              paired=paired(samples, spec, gains),
                              report=PointsReport(runs={}))
    write_montecarlo_tables(result, data)
    return result


def write_fake_sensitivity(data: Path) -> SensitivityResult:
    """A synthetic claim map written by :func:`repro.studies.sensitivity.write_sensitivity_tables`:
    pd-gains-unstable the same everywhere, nn-damps-vs-rigid flipping at damping_ratio 0.1."""
    spec = load_sensitivity_spec(factors=["platform_frequency", "damping_ratio"], pairs=False)
    base = {f: math.nan for f in spec.factors}
    rows = []
    for claim, flip in (("pd-gains-unstable", None), ("nn-damps-vs-rigid", 0.1)):
        rows.append(dict(base, setting="nominal", kind="nominal", claim=claim, verdict="pass",
                         value=1.0, measured="m", threshold="t"))
        for f, x in (("platform_frequency", 0.7), ("damping_ratio", 0.1)):
            verdict = "fail" if x == flip and f == "damping_ratio" else "pass"
            rows.append(dict(base, **{f: x}, setting=f"{f}={x:g}", kind="one-at-a-time",
                             claim=claim, verdict=verdict, value=1.0, measured="m",
                             threshold="t"))
    result = SensitivityResult(spec=spec, table=pd.DataFrame(rows), results={})
    result.summary = sens_summarise(result)
    write_sensitivity_tables(result, data)
    return result


def _figures(figs: Path, *stems: str) -> Path:
    figs.mkdir(parents=True, exist_ok=True)
    for stem in stems:
        (figs / f"{stem}.png").write_bytes(b"png")
    return figs


def _section(tmp_path: Path, data: Path | None = None, figs: Path | None = None) -> str:
    figs = figs if figs is not None else _figures(tmp_path / "figures")
    return studies_section(data if data is not None else tmp_path / "data", figs, tmp_path)


# ---------------------------------------------------------------------------------------------
# Reading the studies' tables back


def test_sweep_tables_read_back_as_written(tmp_path):
    data = tmp_path / "data"
    keys = _reference_keys(data)
    written = write_fake_sweep(data, keys=keys)
    read = read_sweep_tables(data)
    assert list(read) == ["T1-fast"]
    r = read["T1-fast"]
    assert r.kdp.tolist() == [0.0, 10.0, 100.0, 1000.0] and r.kdv.tolist() == [0.0, 10.0]
    assert (r.best().kdp, r.best().kdv) == (written.best().kdp, written.best().kdv) == (10, 10)
    assert r.boundary_text() == written.boundary_text()
    assert [(c.id, c.verdict, c.measured(), c.threshold()) for c in r.claims] == \
        [(c.id, c.verdict, c.measured(), c.threshold()) for c in written.claims]
    assert all(c.claim.criterion() for c in r.claims)   # from the claims file
    # the noise floor comes from the stored reference run's config
    config = _store(data).get(grid_configs(load_sweep_spec().params, "T1-fast", 8.0, [],
                                           [])["T1-fast/none"]).metadata["config"]
    assert r.rigid.noise_floor == pytest.approx(reading_noise_rms(config))
    # the CSV's best flag agrees with the point read back
    csv = pd.read_csv(data / "sweep_pd_T1-fast.csv")
    flagged = csv[csv.best]
    assert (flagged.kdp.iloc[0], flagged.kdv.iloc[0]) == (10.0, 10.0)


def test_montecarlo_and_sensitivity_tables_read_back(tmp_path):
    data = tmp_path / "data"
    write_fake_montecarlo(data, gains=(100.0, 1.0))
    mc = read_montecarlo_tables(data)
    assert mc.n_samples == 3 and mc.pd_gains == (100.0, 1.0) and mc.trajectory == "T1-fast"
    assert list(mc.summary.controller) == ["NN damper", "best PD (eq. 13)", "rigid only"]
    write_fake_sensitivity(data)
    table, lines = read_sensitivity_tables(data)
    assert len(lines) == 2
    verdicts = {v["claim"]: v for v in robustness(table)}
    assert verdicts["pd-gains-unstable"]["robust"]
    assert verdicts["nn-damps-vs-rigid"]["differs"] == {"damping_ratio": [(0.1, "fail")]}


# ---------------------------------------------------------------------------------------------
# The section


def test_no_study_outputs_say_not_run_with_the_command(tmp_path):
    (tmp_path / "data").mkdir()
    for md in (_section(tmp_path), studies_section(None, tmp_path, tmp_path),
               _section(tmp_path, data=tmp_path / "nowhere")):
        for command in ("repro sweep pd-gains", "repro montecarlo", "repro sensitivity"):
            assert f"- Not run here: `{command}`" in md
        assert "![" not in md and "| claim |" not in md


def test_sweep_part_shows_best_point_boundary_nn_claims_and_map(tmp_path):
    data = tmp_path / "data"
    r = write_fake_sweep(data, keys=_reference_keys(data))
    md = _section(tmp_path, figs=_figures(tmp_path / "figures", "sweep_pd_T1-fast"))
    sweep = md.split("### PD gain sweep")[1].split("### Robustness")[0]
    assert "Not run here" not in sweep
    assert f"- Stability boundary: {r.boundary_text()}." in sweep
    vib, err = metric_name("residual_vibration"), metric_name("joint_error")
    assert (f"- Best PD point: K_dp = 10, K_dv = 10: {vib} 0.0700 mm, {err} 12.00 mrad"
            in sweep)
    # the criterion, with the tolerance and the noise floor of the stored reference run
    assert "at most 1.5x rigid-only control's 10.00 mrad" in sweep
    assert f"noise floor {1e3 * r.rigid.noise_floor:.4f} mm removed" in sweep
    assert f"0.71x the best PD point's {vib}: the NN vibrates less" in sweep
    # NN 0.05 mm against best PD 0.07 mm on a 0.026 mm noise floor: both below 3x the noise
    assert "(claim `nn-beats-best-pd`: **inconclusive**)" in sweep
    assert "](figures/sweep_pd_T1-fast.png)" in sweep and "`data/sweep_pd_T1-fast.csv`" in sweep
    # the claims table: every claim with its criterion and the verdict the data give
    for c in r.claims:
        row = next(x for x in sweep.splitlines() if x.startswith(f"| `{c.id}`"))
        assert c.claim.criterion().split(";")[0] in row and c.threshold() in row
        assert row.rstrip().endswith(f"**{c.verdict}** |")
    # GRID's instability sets in only beyond 10x the paper's gains (K_dp 100, K_dv 10): the
    # revised gain-instability claim (issue 13) fails on it
    assert {c.id: c.verdict for c in r.claims} == {
        "pd-gains-unstable": "fail", "nn-beats-best-pd": "inconclusive",
        "nn-damps-vs-rigid": "pass"}


def test_sweep_verdicts_follow_the_data(tmp_path):
    data = tmp_path / "data"
    r = write_fake_sweep(data, nn=BAD_NN)
    md = _section(tmp_path)
    verdicts = {c.id: c.verdict for c in r.claims}
    assert verdicts["nn-beats-best-pd"] == verdicts["nn-damps-vs-rigid"] == "fail"
    for cid, verdict in verdicts.items():
        row = next(x for x in md.splitlines() if x.startswith(f"| `{cid}`"))
        assert row.rstrip().endswith(f"**{verdict}** |")
    assert "the NN vibrates more than with the best PD gains" in md
    assert "(claim `nn-beats-best-pd`: **fail**)" in md
    # no run files: the noise floor is not known, and said so without a number
    assert "noise floor removed" in md
    # the map not drawn: one line with the command
    assert "`figures/sweep_pd_T1-fast.png` is missing (run `repro sweep pd-gains`)" in md


def test_a_tagged_sweep_and_another_trajectory(tmp_path):
    data = tmp_path / "data"
    write_fake_sweep(data, trajectory="T2")
    (data / "sweep_pd_T2.csv").rename(data / "sweep_pd_T2_fine.csv")
    (data / "sweep_pd_claims.csv").rename(data / "sweep_pd_claims_fine.csv")
    md = _section(tmp_path, figs=_figures(tmp_path / "figures", "sweep_pd_T2_fine"))
    assert "#### T2, tag `fine`" in md and "](figures/sweep_pd_T2_fine.png)" in md
    assert "`repro sweep pd-gains --tag fine`" in md
    assert "| T2 (stated for T1-fast) |" in md


def test_montecarlo_part_shows_summary_paired_and_figure(tmp_path):
    data = tmp_path / "data"
    write_fake_sweep(data)
    result = write_fake_montecarlo(data, gains=(10.0, 10.0))
    md = _section(tmp_path, figs=_figures(tmp_path / "figures", "montecarlo"))
    mc = md.split("### Robustness Monte Carlo")[1].split("### Claim sensitivity")[0]
    assert "Not run here" not in mc
    assert mc.startswith(" (`repro montecarlo`)\n\n3 perturbed plants x 3 controllers")
    assert "K_dp = 10, K_dv = 10 (the best point of the sweep above)" in mc
    s = result.summary.set_index("controller")
    nn = s.loc["NN damper"]
    assert (f"| NN damper | 3 | 2/3 | 1 x joint 5 error beyond bound | "
            f"{nn[summary_column('residual_vibration', 'median')]:.3g} |") in mc
    assert "| rigid only | 3 | 3/3 |  |" in mc
    row = next(x for x in mc.splitlines()
               if x.startswith(f"| {metric_name('residual_vibration')}: NN < best PD |"))
    assert "| 0/3 |" in row
    assert "](figures/montecarlo.png)" in mc
    # gains other than the sweep's best are said to be so
    write_fake_montecarlo(data, gains=(100.0, 1.0))
    assert "not the best point of the sweep above, K_dp = 10, K_dv = 10" in _section(tmp_path)


def test_sensitivity_part_says_robust_or_hinges(tmp_path):
    data = tmp_path / "data"
    result = write_fake_sensitivity(data)
    md = _section(tmp_path, figs=_figures(tmp_path / "figures", "sensitivity"))
    sens = md.split("### Claim sensitivity map")[1].split("\n### ")[0]
    assert "Not run here" not in sens
    assert ("robust over every one-at-a-time setting: `pd-gains-unstable` (pass at the "
            "nominal assumptions)") in sens
    assert ("hinging on an assumption: `nn-damps-vs-rigid` (pass at the nominal "
            "assumptions) on damping_ratio") in sens
    assert "| `nn-damps-vs-rigid` | **pass** | 2 | damping_ratio = 0.1 (fail) | hinges on " \
        "damping_ratio |" in sens
    for line in result.summary:
        assert f"- {line}" in sens
    assert "](figures/sensitivity.png)" in sens
    assert "sensitivity_pairs" not in sens   # no pairs in this study, none drawn


def test_unreadable_tables_are_reported_and_the_rest_renders(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    (data / "sweep_pd_T1-fast.csv").write_text("kdp,kdv\n0,0\n")
    write_fake_sensitivity(data)
    md = _section(tmp_path)
    assert "- Cannot read the sweep's tables" in md and "run `repro sweep pd-gains` again" in md
    assert "- Not run here: `repro montecarlo`" in md
    assert "hinging on an assumption" in md


def test_render_report_has_the_section_between_deviations_and_parameters(tmp_path):
    import test_report

    ins = test_report.inputs(tmp_path)
    md = render_report(ins)
    assert md.index("## Deviations") < md.index("## Beyond the paper") < md.index(
        "## Assumed and calibrated")
    assert "- Not run here: `repro sweep pd-gains`" in md   # no data dir given
    write_fake_sweep(tmp_path / "data")
    md = render_report(dataclasses.replace(ins, data_dir=tmp_path / "data"))
    assert "- Best PD point: K_dp = 10, K_dv = 10" in md


def test_write_report_reads_the_studies_from_the_store_root(tmp_path, monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("the report must not simulate")

    monkeypatch.setattr(repro.loop.simulate, "simulate", forbidden)
    store = RunStore(tmp_path / "data", code="test")
    syn.store_figure_runs(store)
    write_fake_sweep(store.root)
    write_fake_montecarlo(store.root)
    figs = _figures(tmp_path / "figures", "sweep_pd_T1-fast", "montecarlo")
    out = write_report(tmp_path / "docs" / "REPORT.md", store, figs)
    text = out.read_text()
    assert "## Beyond the paper" in text
    assert "](../figures/sweep_pd_T1-fast.png)" in text and "](../figures/montecarlo.png)" in text
    assert "`../data/sweep_pd_T1-fast.csv`" in text
    assert "- Not run here: `repro sensitivity`" in text
    # an explicit data_dir replaces the store's root
    other = tmp_path / "studies"
    write_fake_sensitivity(other)
    text = write_report(tmp_path / "R.md", store, figs, data_dir=other).read_text()
    assert "- Not run here: `repro sweep pd-gains`" in text
    assert "hinging on an assumption" in text
