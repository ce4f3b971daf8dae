"""The resonance study (issue 26 item 1): a short version end to end, and its bad input."""

from __future__ import annotations

import dataclasses
import math

import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.model.params import BASE_FILE, ParamsError, load_params
from repro.studies.resonance import (
    load_resonance_spec,
    resonance_lines,
    run_resonance,
    write_resonance_tables,
)


def test_short_study_finds_the_model_modes(tmp_path):
    # the study file's 5 s record (with 4 s the weak second mode, a tenth of the others'
    # energy, comes out 3.5 % off in the sensors' noise: the record length matters)
    spec = dataclasses.replace(load_resonance_spec(), poses=("rest",), spread_points=2)
    study = run_resonance(spec)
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
