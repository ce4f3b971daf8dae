"""The parameter set: provenance of every value and one-line errors on bad input."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.model.params import BASE_FILE, ParamsError, load_params, load_params_from_dict, units


def write(tmp_path, text, name="exp.toml"):
    base = tmp_path / "base.toml"
    base.write_text(BASE_FILE.read_text())
    path = tmp_path / name
    path.write_text(text)
    return path


def test_every_parameter_has_a_value_a_unit_and_a_source():
    p = load_params()
    rows = p.rows()
    assert len(rows) == len(units())
    raw = tomllib.loads(BASE_FILE.read_text())
    for row in rows:
        group, key = row["name"].split(".")
        entry = raw[group][key]
        # the reference file states unit and source explicitly, and the unit is the declared one
        assert isinstance(entry, dict), row["name"]
        assert entry["unit"] == row["unit"], row["name"]
        assert len(entry["source"]) > 10, row["name"]
        src = entry["source"].lower()
        assert any(w in src for w in ("paper", "assumed", "calibrated", "corke", "wang", "issue",
                                      "chosen", "standard", "explicit")), row["name"]


def test_inheriting_file_overrides_one_value_and_records_its_source(tmp_path):
    path = write(tmp_path, 'inherits = "base.toml"\n[platform]\nmass = 33.0\n')
    p = load_params(path)
    assert p.platform.mass == 33.0
    assert p.sources["platform.mass"] == str(path.resolve())
    assert p.platform.stiffness[0] == load_params().platform.stiffness[0]
    assert "assumed" in p.sources["platform.stiffness"]


def test_arrays_are_read_only():
    p = load_params()
    with pytest.raises(ValueError):
        p.platform.stiffness[0] = 1.0


def test_replace_validates_like_a_file():
    p = load_params()
    q = p.replace(**{"platform.mass": 40.0})
    assert q.platform.mass == 40.0 and q.sources["platform.mass"] == "override"
    with pytest.raises(ParamsError, match="platform.mass"):
        p.replace(**{"platform.mass": -1.0})
    with pytest.raises(ParamsError, match="unknown parameter"):
        p.replace(**{"platform.colour": 1.0})




def test_replace_is_the_set_a_file_with_the_overrides_would_give():
    p = load_params()
    changes = {"damper.kdp": 3.0, "sensors.seed": 4, "arm.mass": [0, 17.4, 4.8, 0.82, 0.34,
                                                                  0.09]}
    q = p.replace(**changes)
    raw = p.to_dict()
    for name, value in changes.items():
        group, key = name.split(".")
        raw[group][key] = value
    assert q.to_dict() == load_params_from_dict(raw).to_dict()
    assert q.sources == {**p.sources, **dict.fromkeys(changes, "override")}
    # the unchanged groups are shared (validated once, immutable), the changed ones are new
    assert q.platform is p.platform and q.nn is p.nn
    assert q.damper is not p.damper and q.arm is not p.arm and p.damper.kdp != 3.0


@pytest.mark.parametrize("change", [
    {"arm.torque_limit": [1.0] * 6},                 # the limits the pulses are checked against
    {"controller.model_mass_scale": [1e4] * 6},      # the model the pulses are sized with
    {"damper.identify_pulse_acceleration": 1e4},     # the pulse itself
])
def test_replace_checks_the_identification_pulses_when_their_inputs_change(change):
    with pytest.raises(ParamsError, match="identify_pulse_acceleration.*beyond its torque"):
        load_params().replace(**change)
@pytest.mark.parametrize("text, key, words", [
    ('inherits = "base.toml"\n[platform]\ncolour = 3\n', "platform.colour", "unknown parameter"),
    ('inherits = "base.toml"\n[spaceship]\nmass = 3\n', "spaceship", "unknown parameter group"),
    ('inherits = "base.toml"\n[platform]\nmass = "heavy"\n', "platform.mass", "expected numbers"),
    ('inherits = "base.toml"\n[platform]\nmass = -30.0\n', "platform.mass", "must be > 0"),
    ('inherits = "base.toml"\n[platform]\nstiffness = [1.0, 2.0]\n', "platform.stiffness",
     "shape"),
    ('inherits = "base.toml"\n[platform]\nstiffness = [1.0, -2.0, 3.0]\n', "platform.stiffness",
     "must be > 0"),
    ('inherits = "base.toml"\n[arm]\nmass = [0, 17.4, -4.8, 0.82, 0.34, 0.09]\n', "arm.mass",
     ">= 0"),
    ('inherits = "base.toml"\n[simulation]\nsubsteps = 2.5\n', "simulation.substeps",
     "integer"),
    ('inherits = "base.toml"\n[simulation]\nintegrator = "Euler"\n', "simulation.integrator",
     "not one of"),
    ('inherits = "base.toml"\n[platform]\nmass = { value = 30.0, unit = "lb" }\n',
     "platform.mass", "declared unit"),
    ('inherits = "base.toml"\n[platform]\nmass = true\n', "platform.mass", "expected numbers"),
    ('inherits = "nothere.toml"\n', "nothere.toml", "file not found"),
    ('[platform]\nmass = 30.0\n', "missing", "missing"),
    ('inherits = "base.toml"\n[platform\nmass = 3\n', "exp.toml", "invalid TOML"),
])
def test_bad_input_gives_one_line_naming_file_and_key(tmp_path, text, key, words):
    path = write(tmp_path, text)
    with pytest.raises(ParamsError) as info:
        load_params(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert key in msg and words in msg
    assert ".toml" in msg  # names the file
    # and the CLI turns it into exit status 2 with that line, not a traceback
    result = CliRunner().invoke(main, ["params", str(path)])
    assert result.exit_code == 2
    assert "Traceback" not in result.output
    assert result.output.strip().splitlines() == [f"error: {msg}"]


def test_missing_file_exits_2():
    result = CliRunner().invoke(main, ["params", "no/such/file.toml"])
    assert result.exit_code == 2
    assert "file not found" in result.output


def test_params_table_and_json():
    result = CliRunner().invoke(main, ["params"])
    assert result.exit_code == 0
    lines = result.output.splitlines()
    assert lines[0].split() == ["name", "value", "unit", "source"]
    assert any(line.startswith("platform.mass") and "kg" in line for line in lines)
    result = CliRunner().invoke(main, ["params", "--json"])
    rows = json.loads(result.output)
    by_name = {r["name"]: r for r in rows}
    assert by_name["simulation.sample_rate"]["value"] == 64.0
    assert by_name["simulation.sample_rate"]["unit"] == "Hz"
    assert "IV.B" in by_name["simulation.sample_rate"]["source"]
    assert np.allclose(by_name["arm.mass"]["value"], load_params().arm.mass)


def test_a_parameter_file_is_parsed_once_and_every_reader_gets_its_own_copy(tmp_path):
    """read_toml keeps the parse of a file's bytes: a reader changing what it got changes
    nothing for the next one, and a changed file is parsed again."""
    from repro.model.params import read_toml

    path = tmp_path / "p.toml"
    path.write_text("[platform]\nmass = 31.0\n")
    first = read_toml(path)
    first["platform"]["mass"] = 0.0
    assert read_toml(path) == {"platform": {"mass": 31.0}}
    path.write_text("[platform]\nmass = 32.0\n")
    assert read_toml(path) == {"platform": {"mass": 32.0}}
