"""The resonance study (issue 26 item 1): a short version end to end, and its bad input."""

from __future__ import annotations

import dataclasses
import math
import re
import stat
from pathlib import Path

import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.model.params import BASE_FILE, ParamsError, load_params
from repro.studies.resonance import (
    DESIGN_KEYS,
    design_check,
    design_lines,
    load_resonance_spec,
    resonance_lines,
    run_resonance,
    write_design,
    write_resonance_tables,
)


@pytest.fixture(scope="module")
def short_study():
    """The study at the rest pose only (its pulse and the free decay after T1-fast), with the
    study file's 5 s record and 2 spread points per motion."""
    # the study file's 5 s record (with 4 s the weak second mode, a tenth of the others'
    # energy, comes out 3.5 % off in the sensors' noise: the record length matters)
    spec = dataclasses.replace(load_resonance_spec(), poses=("rest",), spread_points=2)
    return run_resonance(spec)


def test_short_study_finds_the_model_modes(tmp_path, short_study):
    study = short_study
    pulse = study.modes[study.modes.record == "pulse"]
    assert len(pulse) == 3
    # with the sensors' noise on: every mode seen and within 1 % of the linearised model
    assert pulse.difference_pct.abs().max() < 1.0
    after = study.modes[study.modes.record == "after T1-fast"]
    assert after.difference_pct.abs().max() < 1.0
    assert set(study.shapers.shaper) == {"zv", "zvd", "ei", "multi"}
    assert study.shapers.set_index("shaper").loc["multi", "V_mode3"] < 1e-9
    assert len(write_resonance_tables(study, tmp_path)) == 3
    assert any("shaper_frequencies" in line for line in resonance_lines(study))
    assert all(math.isfinite(m.natural_frequency) for m in study.designed[0])
    # the shapers' design numbers in base.toml are this identification, as written there (a
    # changed model or study that moves them makes this test fail: nothing hand-copied goes
    # stale unseen)
    shaping = load_params().trajectories
    found = study.designed[0]
    assert [round(m.natural_frequency, 4) for m in found] == list(shaping.shaper_frequencies)
    assert [round(m.damping, 4) for m in found] == list(shaping.shaper_damping)


def test_bad_study_file_is_one_line_exit_2(tmp_path):
    f = tmp_path / "resonance.toml"
    f.write_text(f'params = "{BASE_FILE}"\n[resonance]\nrecord = 5.0\nposes = ["nowhere"]\n'
                 'spread_points = 3\nmax_order = 30\n')
    with pytest.raises(ParamsError, match="poses"):
        load_resonance_spec(f)
    result = CliRunner().invoke(main, ["resonance", "--study", str(f)])
    assert result.exit_code == 2 and "poses" in result.output


def _base_copy(tmp_path: Path, mode: int, frequencies: str | None = None,
               name: str = "base.toml") -> Path:
    """base.toml copied to ``tmp_path / name`` with ``mode``, its shaper_frequencies' value replaced
    by ``frequencies`` (a TOML list) if given."""
    text = BASE_FILE.read_text()
    if frequencies is not None:
        text, n = re.subn(r"^(shaper_frequencies = \{ value = )\[[^\]]*\]",
                          lambda m: m.group(1) + frequencies, text, flags=re.M)
        assert n == 1
    copy = tmp_path / name
    copy.write_text(text)
    copy.chmod(mode)
    return copy


def _with_params(study, path: Path):
    return dataclasses.replace(study, spec=dataclasses.replace(study.spec,
                                                               params=load_params(path)))


def test_write_round_trips_and_the_check_warns_when_off(tmp_path, short_study):
    found = short_study.designed[0]
    # base.toml's numbers 3 % off the identified first mode: the check warns, naming the key
    off = [round(m.natural_frequency * (1.03 if k == 0 else 1.0), 4)
           for k, m in enumerate(found)]
    copy = _base_copy(tmp_path, 0o640, "[" + ", ".join(f"{f:.4f}" for f in off) + "]")
    before = copy.read_text().splitlines()
    warnings = design_check(_with_params(short_study, copy))
    assert len(warnings) == 1 and warnings[0].startswith("warning: ")
    assert "shaper_frequencies[0]" in warnings[0] and "+3.00 %" in warnings[0]
    assert "repro resonance --write" in warnings[0]
    assert warnings[0] in resonance_lines(_with_params(short_study, copy))
    # within the study file's tolerance (0.5 % off with 1 % allowed): no warning
    near = [round(m.natural_frequency * 1.005, 4) for m in found]
    near_copy = _base_copy(tmp_path, 0o644, "[" + ", ".join(f"{f:.4f}" for f in near) + "]",
                           "near.toml")
    assert design_check(_with_params(short_study, near_copy)) == []
    # damping off by more than its tolerance: warned too
    spec = dataclasses.replace(short_study.spec, damping_tolerance=1e-6)
    tight = dataclasses.replace(short_study, spec=dataclasses.replace(
        spec, params=spec.params.replace(**{"trajectories.shaper_damping": [
            m.damping + 0.001 for m in found]})))
    assert sum("shaper_damping[" in w for w in design_check(tight)) == len(found)

    # --write: the identified numbers replace the two lines, every other line (comments,
    # sources, other keys) is kept, and so is the file's mode
    write_design(short_study, copy)
    after = copy.read_text().splitlines()
    assert stat.S_IMODE(copy.stat().st_mode) == 0o640
    assert len(after) == len(before)
    keys = tuple(f"{k} = " for k in DESIGN_KEYS)
    mine = [i for i, line in enumerate(after) if line.startswith(keys)]
    assert [after[i] for i in mine] == design_lines(short_study)
    assert all("repro resonance --write" in after[i] for i in mine)
    assert [x for i, x in enumerate(after) if i not in mine] == [
        x for i, x in enumerate(before) if i not in mine]
    assert before[mine[0]] != after[mine[0]]  # the 3 % off frequencies were replaced
    # ... and then the guard holds on the written file: its numbers are the identification
    shaping = load_params(copy).trajectories
    assert [round(m.natural_frequency, 4) for m in found] == list(shaping.shaper_frequencies)
    assert [round(m.damping, 4) for m in found] == list(shaping.shaper_damping)
    assert design_check(_with_params(short_study, copy)) == []


def test_resonance_write_command(tmp_path, monkeypatch, short_study):
    import repro.studies.resonance as resonance_module
    from repro.studies.resonance import RESONANCE_FILE

    copy = _base_copy(tmp_path, 0o600, "[2.0, 3.0, 4.0]")
    # the study file's own params = "base.toml", beside it: the copy (--write writes the
    # parameter file the study reads, issue 34)
    study = tmp_path / "resonance.toml"
    study.write_text(RESONANCE_FILE.read_text())
    monkeypatch.setattr(resonance_module, "run_resonance",
                        lambda spec: _with_params(short_study, copy))
    where = ["--study", str(study), "--data-dir", str(tmp_path / "data"), "--fig-dir",
             str(tmp_path / "figs")]
    r = CliRunner().invoke(main, ["resonance", *where])
    assert r.exit_code == 0, r.output
    assert sum(x.startswith("warning: trajectories.shaper_frequencies[") for x in
               r.output.splitlines()) == 3
    r = CliRunner().invoke(main, ["resonance", "--write", *where])
    assert r.exit_code == 0, r.output
    assert "warning:" not in r.output and str(copy) in r.output
    assert stat.S_IMODE(copy.stat().st_mode) == 0o600
    found = short_study.designed[0]
    assert list(load_params(copy).trajectories.shaper_frequencies) == [
        round(m.natural_frequency, 4) for m in found]
    # a read-only parameter file is refused, one line, untouched
    copy.chmod(0o444)
    text = copy.read_text()
    r = CliRunner().invoke(main, ["resonance", "--write", *where])
    assert r.exit_code == 2 and "read-only" in r.output and copy.read_text() == text


def test_resonance_is_a_stage_of_reproduce_and_status(tmp_path):
    from repro.pipeline import reproduce

    lines: list[str] = []
    done = reproduce(tmp_path / "data", tmp_path / "figs", tmp_path / "REPORT.md",
                     echo=lines.append, dry_run=True)
    assert "resonance" in done.stale
    assert any(x.startswith("stale") and "platform's modes from the sensors" in x
               for x in lines)
    assert not (tmp_path / "data").exists() or not any((tmp_path / "data").iterdir())


def test_report_section_gives_identified_against_model_modes(tmp_path, short_study):
    from repro.report import resonance_section

    assert resonance_section(tmp_path, tmp_path, tmp_path, load_params()) == (
        "- Not run here: `repro resonance` (no `resonance.csv` in the data directory).")
    write_resonance_tables(short_study, tmp_path)
    md = resonance_section(tmp_path, tmp_path, tmp_path, load_params())
    for r in short_study.modes.itertuples():
        assert (f"| {r.record} | {r.pose} | {r.mode} | {r.identified_hz:.5g} | "
                f"{r.model_hz:.5g} | {r.difference_pct:+.2f} % |") in md
    assert "agree with this identification" in md and "differ from" not in md
    for shaper in ("zv", "zvd", "ei", "multi"):
        assert f"| {shaper} | " in md
    off = load_params().replace(**{"trajectories.shaper_frequencies": [2.0, 3.0, 4.0]})
    assert "**differ from this identification**" in resonance_section(tmp_path, tmp_path,
                                                                       tmp_path, off)
