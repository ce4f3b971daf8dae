"""Tests of repro.report: the [Re] / [~Re] / [¬Re] mark from the verdicts, the report's
sections (figures linked relatively, claims table, assumed parameters, deviations computed from
the data, environment, how to rerun), and writing it from a store without simulating."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import synthetic_runs as syn

import repro.loop.simulate
from repro.analysis.claims import ClaimResult, evaluate_claims, load_claims
from repro.model.params import load_params
from repro.report import (
    ReportInputs,
    environment,
    known_deviations,
    model_statements,
    render_report,
    reproduction_mark,
    write_report,
)
from repro.runs.store import RunStore

CLAIMS = load_claims(evidence="runs")
P = load_params()


def runs_all(overrides=None):
    overrides = overrides or {}
    return {f"fig{n}": syn.figure_runs(n, **overrides.get(n, {})) for n in (7, 8, 9, 10)}


def inputs(tmp_path: Path, runs=None, figures=True) -> ReportInputs:
    runs = runs if runs is not None else runs_all()
    figs = tmp_path / "figures"
    figs.mkdir(exist_ok=True)
    if figures:
        for n in (7, 8, 9, 10):
            (figs / f"fig{n}.png").write_bytes(b"png")
    return ReportInputs(runs=runs, results=evaluate_claims(CLAIMS, runs), params=P,
                        figures_dir=figs, report_dir=tmp_path,
                        environment={"numpy": "9.9", "git commit": "abc123"})


def test_mark_is_decided_by_the_verdicts():
    c = CLAIMS[0]
    assert reproduction_mark([ClaimResult(c, verdict="pass")] * 3) == "[Re]"
    assert reproduction_mark([ClaimResult(c, verdict="pass"),
                              ClaimResult(c, verdict="fail")]) == "[~Re]"
    assert reproduction_mark([ClaimResult(c, verdict="n/a"),
                              ClaimResult(c, verdict="pass")]) == "[~Re]"
    assert reproduction_mark([ClaimResult(c, verdict="fail")]) == "[¬Re]"


def test_report_sections(tmp_path):
    md = render_report(inputs(tmp_path))
    results = evaluate_claims(CLAIMS, runs_all())
    mark = reproduction_mark(results)
    assert md.startswith(f"# {mark} Real-Time Vibration Control")
    for heading in ("## What was reproduced and how", "## Figures",
                    "## The paper's claims, checked",
                    "## Deviations from the paper and their likely causes",
                    "## Beyond the paper",
                    "## Assumed and calibrated parameters", "## Environment",
                    "## How to rerun"):
        assert heading in md
    # figures linked relative to the report; the missing fig6 is said to be missing
    assert "](figures/fig7.png)" in md and "](figures/fig10.svg)" in md
    assert "`figures/fig6.png` is missing" in md
    # the claims table: every claim with its verdict
    for r in results:
        row = next(line for line in md.splitlines() if line.startswith(f"| `{r.claim.id}`"))
        assert row.rstrip().endswith(f"**{r.verdict}** |")
    # every assumed or calibrated parameter, with its reason
    for row in P.rows():
        if row["source"].startswith(("assumed", "calibrated")):
            assert f"| `{row['name']}` |" in md
    assert "| `gravity.g` |" not in md
    for d in known_deviations(P):
        assert d in md
    assert "| numpy | 9.9 |" in md and "abc123" in md
    assert "make reproduce" in md and "t_s,value_mm" in md and "x_m,z_m" in md
    # the studies beyond the paper: not run here (no data dir), each with its command
    for command in ("repro sweep pd-gains", "repro montecarlo", "repro sensitivity"):
        assert f"- Not run here: `{command}`" in md


def test_the_model_is_described_from_the_parameters(tmp_path):
    """What REPORT.md says about motors, friction, the integrator, sensing and units follows
    the parameters, so it cannot contradict `repro plant` or the README."""
    md = render_report(inputs(tmp_path))
    what = md.split("## What was reproduced and how")[1].split("## Figures")[0]
    s = model_statements(P)
    assert "armature Jm G^2" in s["motors"] and "Coulomb friction" in s["motors"]
    assert "2.32" in s["motors"]          # joint 2's link-side armature, 200e-6 x 107.8^2
    for key in ("motors", "integrator", "sensing", "units"):
        assert s[key] in what
    assert f"{P.simulation.integrator} at h = Ts/{P.simulation.substeps}" in what
    assert "No motor or armature inertia" not in md and "ideal torques" not in md
    # without motors the same text says so, and the deviations name what is missing
    bare = P.replace(**{f"arm.motor_{k}": [0.0] * 6
                        for k in ("inertia", "viscous", "coulomb_positive",
                                  "coulomb_negative")})
    assert model_statements(bare)["motors"].startswith("No motors")
    assert "no motor armature, viscous friction, Coulomb friction" in known_deviations(bare)[0]
    other = P.replace(**{"simulation.integrator": "RK67", "simulation.substeps": 2,
                         "damper.delta_units": "mm-mrad"})
    assert "RK67 at h = Ts/2" in model_statements(other)["integrator"]
    assert model_statements(other)["units"].startswith("mm and mrad")


def test_deviations_are_computed_from_the_data(tmp_path):
    # the NN run vibrating longer than the undamped one: reported, with its numbers
    bad = runs_all({8: {"nn": {"decay": 0.5, "amp": 6e-4}}})
    md = render_report(inputs(tmp_path, bad))
    dev = md.split("## Deviations")[1].split("## Assumed")[0]
    line = next(x for x in dev.splitlines() if x.startswith("- `fig8-damped-rms` (fail)"))
    measured = evaluate_claims([c for c in CLAIMS if c.id == "fig8-damped-rms"], bad)[0]
    assert f"measured {measured.measured()}" in line
    assert "vibrates more than `kd0`" in line
    good = render_report(inputs(tmp_path, runs_all()))
    assert "- `fig8-damped-rms` (fail)" not in good
    # an unstable run is reported as a result
    unstable = runs_all({8: {"nn": {"status": "unstable", "stop": 4.0}}})
    md = render_report(inputs(tmp_path, unstable))
    assert "Run `nn` is unstable at t = 4.00 s: the instability itself is the result" in md
    # damper torque numbers come from the runs' u_d columns
    assert re.search(r"- `nn` \(fig8, T1-fast\): joint 2 RMS u_d 0\.\d+ N m", md)


def test_environment_has_versions_and_commit():
    env = environment()
    for key in ("python", "numpy", "exudyn", "matplotlib", "git commit"):
        assert env[key]


def test_write_report_from_the_store_without_simulating(tmp_path, monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("the report must not simulate")

    monkeypatch.setattr(repro.loop.simulate, "simulate", forbidden)
    store = RunStore(tmp_path / "data", code="test")
    syn.store_figure_runs(store)
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "fig8.png").write_bytes(b"png")
    out = write_report(tmp_path / "docs" / "REPORT.md", store, tmp_path / "figures")
    text = out.read_text()
    assert out.name == "REPORT.md" and text.startswith("# [")
    assert "](../figures/fig8.png)" in text  # relative to the report's own folder
    assert not list(out.parent.glob(".*"))  # atomic write, no temporary file left
    with pytest.raises(LookupError, match="not stored"):
        write_report(tmp_path / "R.md", RunStore(tmp_path / "none", code="test"))


def test_endpoint_errors_are_compared_in_words_that_match_the_numbers():
    from repro.report import _compare_errors

    text = _compare_errors("nn", "kdp4", (20.2, 20.1), (3.0, 4.0))
    assert "during the motion about equal (20.2 against 20.1 mm)" in text
    assert "after it smaller (3 against 4 mm)" in text
    assert "larger" not in text and "too" not in text
    text = _compare_errors("nn", "kdp4", (25.0, 20.0), (5.0, 4.0))
    assert "during the motion larger (25 against 20 mm)" in text
    assert "after it larger" in text and "disturbs the computed-torque tracking" in text
