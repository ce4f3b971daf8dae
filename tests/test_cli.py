"""The command line: help, version, and the commands of the foundation."""

from __future__ import annotations

import re

import pandas as pd
import pytest
from click.testing import CliRunner

from repro import __version__
from repro.cli import main
from repro.model.params import load_params


def run(*args):
    return CliRunner().invoke(main, list(args))


def test_help_lists_the_commands():
    r = run("--help")
    assert r.exit_code == 0
    commands = ("params", "plant", "bench", "reproduce", "run", "runs", "fig6", "placement",
                "identify-signs", "calibrate-nn", "simulate")
    for cmd in commands:
        assert re.search(rf"^\s+{cmd}\s", r.output, re.M), cmd
        assert run(cmd, "--help").exit_code == 0


def test_version():
    r = run("--version")
    assert r.exit_code == 0 and __version__ in r.output


def test_unknown_command_and_option_exit_2():
    assert run("fly").exit_code == 2
    assert run("bench", "--runs", "1").exit_code == 2  # a median needs >= 3 runs


def test_plant_reports_the_analytic_sag():
    r = run("plant")
    assert r.exit_code == 0
    sag = re.search(r"gamma (-?\d+\.\d+) mm", r.output).group(1)
    analytic = re.search(r"-m g / K_gamma\s+(-?\d+\.\d+) mm", r.output).group(1)
    assert sag == analytic
    assert "Hz" in r.output


def test_bench_prints_real_time_factor_and_error():
    r = run("bench", "--runs", "3", "-d", "rigid", "-d", "nn")
    assert r.exit_code == 0, r.output
    rtf = [float(v) for v in re.findall(r"real-time factor\s+([\d.]+)x wall, ([\d.]+)x CPU",
                                        r.output)[0]]
    errs = [float(v) for v in re.findall(r"max joint-angle error\s+([\d.e+-]+) rad", r.output)]
    assert "rigid-only" in r.output and "NN damper" in r.output
    assert len(errs) == 2 and min(rtf) > 0
    # each loop's factor is the simulated duration over its printed median wall time (both
    # printed rounded), and the loops run faster than real time even on a loaded machine
    duration = load_params().bench.duration
    walls = [float(v) for v in re.findall(r"wall time per run\s+([\d.]+) s \(median", r.output)]
    factors = [float(v) for v in re.findall(r"real-time factor\s+([\d.]+)x wall", r.output)]
    assert len(walls) == len(factors) == 2
    for wall, factor in zip(walls, factors, strict=True):
        # the factor is printed to 0.1 (off by up to 0.05) and comes from the wall time before
        # it was printed to 1 ms (off by up to 0.5 ms, which moves duration / wall by up to
        # duration * 0.5 ms / (wall (wall - 0.5 ms))): the two roundings add up
        bound = 0.05 + duration * 0.0005 / (wall * (wall - 0.0005))
        assert abs(factor - duration / wall) <= bound + 1e-9, (factor, wall, bound)
        assert factor > 1.0
    # real time (section IV.B): the controller's median time per sample is within the sample
    ctrl = [float(v) for v in re.findall(r"controller per sample\s+([\d.]+) us median",
                                         r.output)]
    assert len(ctrl) == 2
    assert all(0 < c < 1e6 / load_params().simulation.sample_rate for c in ctrl)
    # accuracy is deterministic, unlike speed: it is asserted for the rigid-only loop at the
    # base file's step (issue 14's target; tests/test_motors.py); the NN loop's difference from a
    # finer step is printed (its 12-bit readings make the loop's map discontinuous)
    assert errs[0] <= 1e-6


@pytest.fixture
def light_contest(monkeypatch):
    """The shipped contest with its search cut short (one condition, the paper's two dampers
    and the static-gain bound, one refinement round, no convergence check) and the Monte
    Carlo on 2 of its plants: the pipeline's mechanics are what the reproduce test checks;
    `make reproduce` runs the whole studies, and the contest's and the Monte Carlo's own
    tests check their numbers."""
    import functools

    import repro.studies.contest as ct
    import repro.studies.contest.run as ct_run
    import repro.studies.montecarlo as mc

    light = functools.partial(ct.load_contest_spec, conditions=("T1-fast, Kp 100",),
                              dampers=("pd", "nn", "sof"), refine_rounds=1, check=False,
                              holdout=5)
    monkeypatch.setattr(ct, "load_contest_spec", light)
    monkeypatch.setattr(ct_run, "load_contest_spec", light)
    monkeypatch.setattr(mc, "load_montecarlo_spec",
                        functools.partial(mc.load_montecarlo_spec, samples=2))


def test_reproduce_runs_everything_then_reuses_the_store(tmp_path, light_contest):
    data, figs = tmp_path / "data", tmp_path / "figures"
    report = tmp_path / "REPORT.md"
    r = run("reproduce", "--data-dir", str(data), "--fig-dir", str(figs), "--report", str(report),
            "-j", "2")
    assert r.exit_code == 0, r.output
    assert report.exists() and "claims" in report.read_text()
    # the points known up front went to the workers at once, and every one was asked for
    assert re.search(r"\d+ points of this and later studies handed to the workers", r.output)
    assert "not asked for" not in r.output
    for section in ("== plant ==", "== sign matrix", "== sensor placement", "== experiments ==",
                    "== figures ==", "== the paper's claims ==", "PD gain sweep",
                    "robustness Monte Carlo", "fair contest between dampers",
                    "units of the PD gains", "platform's modes from the sensors",
                    "excitation: residual vibration", "undamped runs", "== report =="):
        assert section in r.output
    assert (data / "sign_matrix.json").exists() and (data / "placement.csv").exists()
    assert (figs / "fig6.png").exists() and (figs / "placement.png").exists()
    assert (figs / "animation-fig8.mp4").stat().st_size > 0
    assert (data / "contest_readings.csv").exists() and (figs / "contest.png").exists()
    text = report.read_text()
    # the report opens with the contest's verdict in words, before any table
    opening = text.split("\n\n")[1]
    assert opening.startswith("**In plain words.**") and "|" not in opening
    assert "## One fair contest between dampers" in text
    assert "## The platform's modes from the sensors" in text and "| pulse | rest | 1 |" in text
    assert (data / "resonance.csv").exists() and (figs / "shapers.png").exists()
    poster = "](figures/animation-fig8.png)" if figs.parent == report.parent else "animation"
    assert poster in report.read_text()
    runs = sorted(data.glob("*.parquet"))
    assert len(runs) >= 5
    mtimes = [p.stat().st_mtime_ns for p in runs]
    first = r.output
    r = run("reproduce", "--data-dir", str(data), "--fig-dir", str(figs), "--report", str(report))
    assert r.exit_code == 0
    # signs, placement, resonance, figures, animation, excitation, claims, sweep, Monte
    # Carlo, contest, units, report
    assert r.output.count("up to date, nothing computed:") == 12
    # a reused study prints what it printed when it ran: the same claims table and verdicts
    claims_section = first.split("== the paper's claims ==")[1].split("\n== ")[0]
    assert claims_section.split("\nwrote ")[0] in r.output
    assert re.search(r"\d of 9 claims pass", r.output)
    assert (data / "excitation.csv").exists() and (figs / "excitation.png").exists()
    assert "## How strongly the experiments excite the platform" in report.read_text()
    assert [p.stat().st_mtime_ns for p in sorted(data.glob("*.parquet"))] == mtimes
    # the same pipeline from Python, as a library call: nothing to do, every study reused
    from repro.pipeline import reproduce

    lines: list[str] = []
    done = reproduce(data, figs, report, echo=lines.append)
    assert sorted(done.reused) == ["animation", "claims", "contest", "excitation", "figures",
                                   "montecarlo", "placement", "report", "resonance",
                                   "sign_matrix", "sweep_pd", "units"]
    assert done.claims_total == 9
    assert any(x.startswith(f"{done.claims_passed} of 9 claims pass") for x in lines)
    assert [p.stat().st_mtime_ns for p in sorted(data.glob("*.parquet"))] == mtimes
    # repro status: nothing to do, then one stage stale with its reason, nothing written
    where = ["--data-dir", str(data), "--fig-dir", str(figs), "--report", str(report)]
    r = run("status", *where)
    assert r.exit_code == 0, r.output
    assert "0 stages stale: nothing to do" in r.output and "stale  " not in r.output
    # a file a study wrote goes missing: that study runs again, the others are reused
    (figs / "fig7.png").unlink()
    before = sorted(p.name for p in data.iterdir())
    r = run("status", *where)
    assert r.exit_code == 0, r.output
    assert re.search(r"stale +figures: output missing: .*fig7\.png", r.output), r.output
    # and the report, which reads the figures' stamp
    assert re.search(r"stale +report: changed since it ran: the studies it reads", r.output)
    assert "2 stages stale (figures, report)" in r.output
    assert sorted(p.name for p in data.iterdir()) == before and not (figs / "fig7.png").exists()
    done = reproduce(data, figs, report, echo=lines.append)
    assert "figures" not in done.reused and (figs / "fig7.png").exists()
    assert "claims" in done.reused and "sweep_pd" in done.reused
    # issue 23: one flipped digit in the sweep's table: the sweep is recomputed with a warning
    # naming the file, never replayed over other numbers
    table = data / "sweep_pd_T1-fast.csv"
    good = table.read_bytes()
    at = next(k for k in range(good.index(b"\n"), len(good)) if chr(good[k]).isdigit())
    table.write_bytes(good[:at] + (b"7" if good[at:at + 1] != b"7" else b"3") + good[at + 1:])
    with pytest.warns(UserWarning, match="recomputing the study: .*sweep_pd_T1-fast.csv"):
        done = reproduce(data, figs, report, echo=lines.append)
    assert "sweep_pd" not in done.reused and "claims" in done.reused
    assert table.read_bytes() == good
    # a command that writes a variant of a study under its names (one scale of the units
    # study) marks the study's stamp stale: the next reproduce recomputes the full study
    units_table = data / "units_study.csv"
    full = units_table.read_text()
    scales = pd.read_csv(units_table)
    scale = str(scales[scales["best_verdict"] != "not run"]["delta_units"].iloc[0])
    r = run("units", "--scale", scale, "--data-dir", str(data), "--fig-dir", str(figs),
            "-j", "1")
    assert r.exit_code == 0, r.output
    assert "units.key marked stale" in r.output and units_table.read_text() != full
    done = reproduce(data, figs, report, echo=lines.append)
    assert "units" not in done.reused and units_table.read_text() == full


def test_a_stamp_records_outputs_printed_lines_and_facts(tmp_path):
    """A reused study gives back what it printed and found; it is stale when a file it wrote
    is gone, when its inputs (e.g. the keys of the runs it read) differ, or when the stamp is
    unreadable."""
    from repro.studies.cache import current_record, mark_current

    out = tmp_path / "fig.png"
    out.write_text("x")
    stamp = tmp_path / "figures.key"
    inputs = {"runs": ["fig7/kd0=abc"]}
    mark_current(stamp, inputs, [out], ["3 of 9 claims pass"], {"passed": 3})
    record = current_record(stamp, inputs)
    assert record is not None
    assert record.outputs == (str(out),) and record.summary == ("3 of 9 claims pass",)
    assert record.facts == {"passed": 3}
    assert current_record(stamp, {"runs": ["fig7/kd0=abd"]}) is None
    out.unlink()
    assert current_record(stamp, inputs) is None
    out.write_text("x")
    stamp.write_text("not json\n")
    assert current_record(stamp, inputs) is None


def test_a_stale_stamp_says_which_input_changed(tmp_path):
    """repro status's reasons: no stamp, the part of the inputs that changed, an output
    missing or changed."""
    from repro.studies.cache import mark_current, stale_reason

    out = tmp_path / "table.csv"
    out.write_text("x\n")
    stamp = tmp_path / "s.key"
    inputs = {"params": {"a": 1}, "files": {"sweep.toml": "abc", "claims.toml": "def"},
              "code": "c1"}
    assert "never run" in stale_reason(stamp, inputs, [out])
    mark_current(stamp, inputs, [out])
    assert stale_reason(stamp, inputs, [out]) is None
    assert stale_reason(stamp, {**inputs, "params": {"a": 2}}) == \
        "changed since it ran: the parameters (a)"
    files = {**inputs["files"], "sweep.toml": "abd"}
    assert stale_reason(stamp, {**inputs, "files": files}) == "changed since it ran: sweep.toml"
    out.write_text("y\n")
    assert stale_reason(stamp, inputs).startswith("output changed since its stamp")
    out.unlink()
    assert stale_reason(stamp, inputs).startswith("output missing")


def test_a_study_is_stale_when_any_input_it_reads_changes(tmp_path):
    """The stamp covers the study's own file (e.g. the sweep's grid density), not only the
    parameters and the simulation code."""
    from repro.model.params import load_params
    from repro.pipeline import study_inputs
    from repro.studies.cache import is_current, mark_current

    study_file = tmp_path / "sweep.toml"
    study_file.write_text("per_decade = 1\n")
    out = tmp_path / "table.csv"
    out.write_text("x\n")
    stamp = tmp_path / "sweep.key"
    params = load_params()
    mark_current(stamp, study_inputs("sweep_pd", params, [study_file]))
    assert is_current(stamp, study_inputs("sweep_pd", params, [study_file]), [out])
    study_file.write_text("per_decade = 4\n")
    assert not is_current(stamp, study_inputs("sweep_pd", params, [study_file]), [out])
    changed = params.replace(**{"platform.mass": 31.0})
    assert not is_current(stamp, study_inputs("sweep_pd", changed, [study_file]), [out])
