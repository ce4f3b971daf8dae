"""The metric registry (issue 24 item 1): one name per number.

- Commands that show the same metric of the same stored runs print the same number beside
  the same name (sweep, frontier, contest, excitation, the run table, the claims), on a tiny
  store of synthetic runs with sensor noise (so that removing the noise floor or not changes
  the number).
- Every metric word a command prints (vibration, residual, error, RMS) belongs to a registered
  name: no number is printed under an unregistered name.
- README.md's glossary block is the registry's glossary; REPORT.md has it too.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import synthetic_runs as syn

from repro.analysis import metric_registry as reg
from repro.analysis import metrics as mt
from repro.analysis.claims import Claim, Window, evaluate_claim
from repro.analysis.grid import point_metrics, sweep_result
from repro.runs.store import StoredRun

README = Path(__file__).resolve().parents[1] / "README.md"
NOISE = 4e-5  # m, the synthetic runs' reading noise std (no A/D quantisation)
MOTION = 2.6  # s


def noisy_run(label: str, damper: str = "none", amp: float = 3e-4, seed: int = 0,
              kdp: float = 0.0, kdv: float = 0.0) -> StoredRun:
    """A synthetic run (:mod:`synthetic_runs`) with Gaussian noise of std :data:`NOISE` on
    the rope readings and that noise in its config, so the noise floor is known."""
    cols = syn.columns(motion_time=MOTION, amp=amp, nn=damper == "nn")
    rng = np.random.default_rng(seed)
    for c in ("m1", "m2", "m3"):
        cols[c] = cols[c] + rng.normal(0.0, NOISE, len(cols[c]))
    config = syn.config(label, damper, kdp, kdv, motion_time=MOTION)
    config["params"]["sensors"]["position_noise_std"] = NOISE
    return StoredRun.from_frame(label=label, frame=pd.DataFrame(cols), status="ok",
                                reason="", motion_time=MOTION, duration=8.0, config=config)


@pytest.fixture(scope="module")
def runs() -> dict[str, StoredRun]:
    out = {"none": noisy_run("none", seed=1), "nn": noisy_run("nn", "nn", 2e-4, seed=2)}
    for p in (0.0, 10.0):
        out[f"pd{p:g}"] = noisy_run(f"pd{p:g}", "pd", 1.5e-4 if p else 3e-4, seed=3 + int(p),
                                    kdp=p)
    return out


def _values(lines: list[str], key: str) -> list[float]:
    """The numbers printed right after metric ``key``'s name in ``lines`` (its shown unit)."""
    name = re.escape(reg.name(key))
    return [float(x) for line in lines
            for x in re.findall(name + r"(?: \([^)]*seeds?\))? (-?\d+\.\d+)", line)]


def test_every_key_is_one_name_and_names_are_distinct():
    names = [m.name for m in reg.REGISTRY.values()]
    assert len(set(names)) == len(names)
    for m in reg.REGISTRY.values():
        assert "," not in m.name and ";" not in m.name, m.name
        assert m.formula and m.window and m.signals and m.noise and m.unit, m.key
    with pytest.raises(KeyError, match="unknown metric"):
        reg.metric("vibration")


def test_residual_vibration_of_one_run_is_one_number_everywhere(runs):
    """The frontier's, the contest's, the sweep's and the Monte Carlo's residual vibration of
    the same stored run are one number: the registry's, noise floor removed."""
    from repro.studies.contest import measure as contest_measure
    from repro.studies.frontier import point_row

    run = runs["none"]
    v = reg.measure("residual_vibration", run)
    combined, r2, r3 = mt.residual_vibration(run, MOTION, math.inf)
    assert v == combined
    # the noise removed: well below the raw combined RMS, which noise alone keeps above NOISE
    raw = math.sqrt((r2**2 + r3**2) / 2)
    assert v < raw and raw > NOISE
    assert point_row(run, "none", "none")["vibration_m"] == v
    assert contest_measure(run).vibration == v
    assert point_metrics(run).vibration == v
    # and the joint errors likewise
    e = reg.measure("joint_error", run)
    assert point_metrics(run).joint_error == pytest.approx(e, rel=1e-12)
    assert point_row(run, "none", "none")["joint_error_rad"] == pytest.approx(e, rel=1e-12)
    d = reg.measure("dynamic_error", run)
    assert contest_measure(run).error == d == point_row(run, "none", "none")["dynamic_error_rad"]


def test_commands_print_the_same_number_beside_the_same_name(runs):
    """The sweep's and the frontier's lines print rigid-body control's residual vibration under
    one name and one value; the run table's and the claims' per-sensor residual RMS to the run's
    end are one number (noise included), and differ from the noise-removed one."""
    from repro.cli import _run_row
    from repro.studies.frontier import point_row, summary_lines
    from repro.studies.sweep import SweepStudy
    from repro.studies.sweep import summary_lines as sweep_lines

    stored = {"T1-fast/none": runs["none"], "T1-fast/nn": runs["nn"],
              **{f"T1-fast/kdp{p:g}-kdv0": runs[f"pd{p:g}"] for p in (0.0, 10.0)}}
    sweep = sweep_result("T1-fast", [0.0, 10.0], [0.0], stored, 1.5)
    sweep_text = sweep_lines(SweepStudy(spec=None, results={"T1-fast": sweep}, report=None))
    rows = [point_row(runs["none"], "none", "none"),
            *(point_row(runs["nn"], "nn", f"nn-seed{s}", seed=s) for s in range(3)),
            point_row(runs["pd10"], "pd", "kdp10-kdv0", kdp=10.0, kdv=0.0)]
    frontier_text = summary_lines(pd.DataFrame(rows))
    rigid = 1e3 * reg.measure("residual_vibration", runs["none"])
    sweep_rigid = [ln for ln in sweep_text if "rigid only" in ln]
    frontier_rigid = [ln for ln in frontier_text if ln.startswith("rigid-body control")]
    assert _values([sweep_rigid[0].split("rigid only")[1]], "residual_vibration") == \
        _values(frontier_rigid, "residual_vibration") == [round(rigid, 4)]
    # the NN's values say how many seeds they stand for
    assert reg.seeds_text(1) in " ".join(sweep_text)
    assert reg.seeds_text(3) in " ".join(frontier_text)
    # per sensor, noise included, motion end to run end: the run table and a claim agree
    row = _run_row("fig7:kd0", runs["none"])
    table_m2 = float(row[f"m2 {reg.label('sensor_residual')}"])
    claim = Claim(id="t", figure=7, section="V", sentence="s", experiment="e",
                  metric="residual_rms", signals=("m2",), run="none", statistic="value",
                  window=Window(0.0, True, None), op="<=", threshold=1.0, why="w")
    result = evaluate_claim(claim, {"e": {"none": runs["none"]}})
    assert round(result.values["m2"], 4) == table_m2  # a value claim's, in mm
    assert 1e3 * point_metrics(runs["none"]).residual_m2 == pytest.approx(result.values["m2"])
    assert table_m2 > round(rigid, 4)  # a different number: a different name
    assert reg.name("sensor_residual") != reg.name("residual_vibration")


def test_excitation_keeps_noise_removed_and_noise_included_apart(runs):
    """The excitation study's undamped rows and its table name their residual by what it is:
    the noise-included RMS is not stored under the noise-removed value's column."""
    from repro.studies.excitation import UNDAMPED_RUNS, undamped_excitation, vibration_to_noise

    by_exp: dict[str, dict[str, StoredRun]] = {}
    for exp, label, _ in UNDAMPED_RUNS:
        by_exp.setdefault(exp, {})[label] = runs["none"]
    rows = undamped_excitation(by_exp, window=2.0)
    v = vibration_to_noise(runs["none"], 2.0)
    for row in rows:
        assert "residual_mm" not in row  # main's name for the noise-included value
        assert row["residual_raw_mm"] == pytest.approx(1e3 * v["residual_raw_m"])
        assert row["residual_to_noise"] == pytest.approx(v["residual_raw_m"] / NOISE)
    assert v["residual_m"] < v["residual_raw_m"]
    # over a window to the run's end the excitation's noise-removed value is the registry's
    whole = vibration_to_noise(runs["none"], runs["none"].end_time - MOTION)
    assert whole["residual_m"] == pytest.approx(reg.measure("residual_vibration", runs["none"]))


#: Words that name a metric; printed outside a registered name they would be a number without
#: its definition.
METRIC_WORDS = re.compile(r"\b(vibration|residual|error|RMS)\b", re.IGNORECASE)
#: Phrases that use those words for no number: the frontier's share sentence (a percentage of
#: the LQR's reduction, stated in full) and the criterion's "rigid's" comparisons.
ALLOWED = ("vibration reduction", "vibrates")


def unregistered(lines: list[str]) -> list[str]:
    """The lines that still carry a metric word once every registered name is removed."""
    names = sorted((m.name for m in reg.REGISTRY.values()), key=len, reverse=True)
    bad = []
    for line in lines:
        rest = line
        for n in names:
            rest = rest.replace(n, "")
        for a in ALLOWED:
            rest = rest.replace(a, "")
        if METRIC_WORDS.search(rest):
            bad.append(line)
    return bad


def test_every_printed_metric_name_is_registered(runs):
    from repro.cli import _run_row
    from repro.studies import contest as ct
    from repro.studies.excitation import UNDAMPED_RUNS, undamped_lines
    from repro.studies.frontier import point_row, summary_lines
    from repro.studies.sweep import SweepStudy
    from repro.studies.sweep import summary_lines as sweep_lines

    stored = {"T1-fast/none": runs["none"], "T1-fast/nn": runs["nn"],
              **{f"T1-fast/kdp{p:g}-kdv0": runs[f"pd{p:g}"] for p in (0.0, 10.0)}}
    sweep = sweep_result("T1-fast", [0.0, 10.0], [0.0], stored, 1.5)
    lines = [ln for ln in sweep_lines(SweepStudy(spec=None, results={"T1-fast": sweep},
                                                 report=None))
             if "stability:" not in ln and "claim " not in ln]
    lines += summary_lines(pd.DataFrame([point_row(runs["none"], "none", "none"),
                                         point_row(runs["nn"], "nn", "nn-seed0", seed=0)]))
    by_exp: dict[str, dict[str, StoredRun]] = {}
    for exp, label, _ in UNDAMPED_RUNS:
        by_exp.setdefault(exp, {})[label] = runs["none"]
    lines += undamped_lines(by_exp)[1:]
    lines += list(_run_row("fig7:kd0", runs["none"]))
    readings = pd.DataFrame([{"condition": "c", "budget": 1.5, "rigid_error_rad": 1e-3,
                              "rigid_vibration_m": 2e-4, "damper": d, "point": "p",
                              "vibration_ratio": 0.8, "vibration_ratio_lo": 0.7,
                              "vibration_ratio_hi": 0.9, "error_ratio": 1.1,
                              "error_ratio_lo": 1.0, "error_ratio_hi": 1.2, "realisations": n,
                              "within_budget": True, "at_edge": False, "converged": True}
                             for d, n in (("pd", 5), ("nn", 5))])
    contest = ct.summary_lines(readings, pd.DataFrame(), pd.DataFrame())
    assert "0.80 [0.70-0.90]" in contest[-1]
    lines += contest[2:]
    lines += ct.placed_lines(pd.DataFrame([{"run": "fig8:nn", "condition": "c",
                                            "status": "ok", "vibration_ratio": 0.9,
                                            "error_ratio": 1.0, "within_1.5x": True}]))
    assert lines and unregistered(lines) == []
    # the test can fail: main's wording names no metric
    assert unregistered(["rigid-body control: vibration 0.3320 mm, dynamic error 1.20 mrad",
                         "m2 residual RMS (mm)"]) == [
        "rigid-body control: vibration 0.3320 mm, dynamic error 1.20 mrad",
        "m2 residual RMS (mm)"]


def test_simulate_prints_registered_names():
    from click.testing import CliRunner

    from repro.cli import main

    r = CliRunner().invoke(main, ["simulate", "--trajectory", "hold", "--duration", "0.25"])
    assert r.exit_code == 0, r.output
    lines = r.output.splitlines()
    assert any(ln.startswith(reg.name("residual_deflection")) for ln in lines)
    assert any(ln.startswith(reg.label("joint_error_each")) for ln in lines)
    assert unregistered(lines) == []


def test_table_columns_holding_metrics_are_in_the_glossary(runs):
    """The sweep's and the frontier's table columns with a length or angle unit are listed
    under a registered metric (the glossary's "table columns")."""
    from repro.analysis.grid import TABLE_COLUMNS as SWEEP_COLUMNS
    from repro.studies.frontier import point_row

    assert set(reg.TABLE_COLUMNS) <= set(reg.REGISTRY)
    listed = " ".join(reg.TABLE_COLUMNS.values())
    frontier = list(point_row(runs["none"], "none", "none"))
    for col in [*SWEEP_COLUMNS, *frontier]:
        if col.endswith(("_m", "_rad", "_mm", "_Nm")) and col != "stop_time_s":
            assert re.search(rf"\b{col}\b", listed), col


def test_contest_names_are_the_registrys():
    from repro.studies.contest import ERROR_METRIC, VIBRATION_METRIC

    assert VIBRATION_METRIC == reg.metric("residual_vibration").describe()
    assert ERROR_METRIC == reg.metric("dynamic_error").describe()
    assert VIBRATION_METRIC.startswith(reg.name("residual_vibration"))


def test_claims_criteria_use_the_registered_names():
    from repro.analysis.claims import METRICS, load_claims

    for key, (unit, factor, name) in METRICS.items():
        m = reg.metric(key)
        assert (unit, factor, name) == (m.shown, m.factor, m.name)
    for c in load_claims(evidence="runs"):
        assert c.criterion().startswith(reg.name(c.metric)), c.id


def test_readme_glossary_is_the_registrys():
    text = README.read_text(encoding="utf-8")
    assert reg.GLOSSARY_START in text, "README.md has no generated glossary block"
    assert reg.with_glossary(text) == text, (
        "README.md's glossary is stale: run `repro glossary --write`")
    for m in reg.REGISTRY.values():
        assert f"| {m.name} | {m.key} |" in text


def test_report_has_the_glossary(tmp_path):
    from repro.analysis.claims import evaluate_claims, load_claims
    from repro.model.params import load_params
    from repro.report import ReportInputs, render_report

    runs_ = {f"fig{n}": syn.figure_runs(n) for n in (7, 8, 9, 10)}
    claims = load_claims(evidence="runs")
    md = render_report(ReportInputs(runs=runs_, results=evaluate_claims(claims, runs_),
                                    params=load_params(), figures_dir=tmp_path,
                                    report_dir=tmp_path, environment={"numpy": "9.9"}))
    assert "## Glossary of the numbers" in md and reg.glossary_markdown() in md


def test_glossary_command_writes_the_block(tmp_path):
    from click.testing import CliRunner

    from repro.cli import main

    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n\n{reg.GLOSSARY_START}\nold\n{reg.GLOSSARY_END}\n\nend\n")
    r = CliRunner().invoke(main, ["glossary", "--write", str(readme)])
    assert r.exit_code == 0, r.output
    text = readme.read_text()
    assert "old" not in text and reg.glossary_markdown() in text and text.endswith("end\n")
    r = CliRunner().invoke(main, ["glossary", "--write", str(tmp_path / "none.md")])
    assert r.exit_code == 2 and r.output.startswith("error:")
    r = CliRunner().invoke(main, ["glossary"])
    assert r.exit_code == 0 and reg.name("residual_vibration") in r.output


def test_an_nn_claim_says_how_many_seeds():
    """A claim on the NN's run says "1 seed" with one seed and "median of n seeds" with more."""
    from repro.analysis.claims import evaluate_claims, load_claims

    one = {"fig8": syn.figure_runs(8)}
    claims = [c for c in load_claims(evidence="runs")
              if c.experiment == "fig8" and c.run == "nn"]
    assert claims
    for r in evaluate_claims(claims, one):
        assert "1 seed" in r.measured(), r.id
    three = {"fig8": {**one["fig8"], "nn.s1": one["fig8"]["nn"], "nn.s2": one["fig8"]["nn"]}}
    for r in evaluate_claims(claims, three):
        assert "median of 3 seeds" in r.measured() or "3 seeds" in r.measured(), r.id


def test_paired_rows_put_two_runs_side_by_side(runs):
    """The real-time summary's table (issue 33): each metric of both runs in its shown unit and
    their difference second - first; a run itself gives 0; a failed run gives NaN, an
    unstable one too, and a degraded real-time run still has its numbers."""
    keys = ("residual_vibration", "dynamic_error")
    a, b = runs["none"], runs["nn"]
    rows = reg.paired_rows(keys, a, b)
    assert [r["metric"] for r in rows] == [reg.label(k) for k in keys]
    for key, row in zip(keys, rows, strict=True):
        m = reg.metric(key)
        assert row["first"] == pytest.approx(m.factor * reg.measure(key, a), rel=1e-12)
        assert row["second"] == pytest.approx(m.factor * reg.measure(key, b), rel=1e-12)
        assert row["difference"] == pytest.approx(row["second"] - row["first"], rel=1e-12)
    assert all(r["difference"] == 0.0 for r in reg.paired_rows(keys, a, a))
    assert reg.paired_rows(keys, a, b)[0]["difference"] < 0  # the NN's run vibrates less
    for status in ("failed", "unstable"):
        bad = b.replaced(status=status, reason="test")
        assert all(math.isnan(r["second"]) and math.isnan(r["difference"])
                   for r in reg.paired_rows(keys, a, bad))
    degraded = b.replaced(status="degraded", reason="test")
    assert reg.paired_rows(keys, a, degraded) == rows
