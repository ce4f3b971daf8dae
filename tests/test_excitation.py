"""The excitation study (issue 12 section 2): a small study through the one runner (stored and
cached), its table and figure, the noise-floor ratios, the pipeline's wiring and the CLI."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest
import synthetic_runs as syn
from click.testing import CliRunner

from repro.cli import main
from repro.figures.excitation import draw_excitation
from repro.model.params import BASE_FILE, ParamsError
from repro.runs.store import RunStore, StoredRun
from repro.studies.excitation import (
    excitation_configs,
    excitation_lines,
    load_excitation_spec,
    run_excitation,
    undamped_excitation,
    vibration_to_noise,
    write_excitation_table,
)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    spec = dataclasses.replace(load_excitation_spec(), factors=(1.0, 2.5), window=1.0)
    store = RunStore(tmp_path_factory.mktemp("exc"))
    return spec, store, run_excitation(spec, store)


def test_study_runs_every_profile_and_duration_once(small):
    spec, store, study = small
    t = study.table
    assert len(t) == 6 and set(t.profile) == {"trapezoidal", "minimum-jerk", "ruckig"}
    # each move's own duration: the ruckig move lasts the ramp time longer (issue 26)
    tr = spec.params.trajectories
    plain = t[t.profile != "ruckig"]
    assert (plain.move_s - plain.move_time_s).abs().max() < 1e-6
    jerky = t[t.profile == "ruckig"]
    assert ((jerky.move_s - jerky.move_time_s) > 0.5 * tr.ruckig_jerk_time).all()
    assert set(t.move_time_s) == {spec.params.trajectories.t1_fast_move_time,
                                  spec.params.trajectories.t1_slow_move_time}
    assert (t.status == "ok").all()
    # the designed durations are marked for the chosen profile only
    chosen = t[t.profile == spec.params.trajectories.profile]
    assert sorted(chosen.designed) == ["T1-fast", "T1-slow"]
    assert set(t[t.profile != spec.params.trajectories.profile].designed) == {""}
    # every run is rigid-body control only, simulated to the window's end
    for config in excitation_configs(spec).values():
        assert config["run"]["damper"] == "none"
        assert config["run"]["duration"] == pytest.approx(config["run"]["motion_time"] + 1.0)
    # the faster move excites the platform more than the slower (both profiles)
    for _, rows in t.groupby("profile"):
        rows = rows.sort_values("move_time_s")
        assert rows.residual_mm.iloc[0] > rows.residual_mm.iloc[1]
    # stored: a second call computes nothing
    again = run_excitation(spec, store)
    assert again.report.computed == [] and len(again.report.cached) == 6
    pd.testing.assert_frame_equal(again.table, study.table)


def test_table_figure_and_lines(small, tmp_path):
    _, _, study = small
    path = write_excitation_table(study, tmp_path)
    back = pd.read_csv(path, keep_default_na=False, na_values=[""])
    assert list(back.profile) == list(study.table.profile)
    figs = draw_excitation(study, tmp_path, ("png",))
    assert figs[0].stat().st_size > 1000
    lines = excitation_lines(study)
    assert lines[0].startswith("noise floor") and any("<- T1-fast" in x for x in lines)


def test_noise_ratio_of_pure_noise_is_one():
    rng = np.random.default_rng(0)
    noise = 1e-4
    cols = syn.columns(amp=0.0)
    for c in ("m1", "m2", "m3"):
        cols[c] = cols[c] + rng.normal(0.0, noise, len(cols["t"]))
    config = syn.config("x")
    config["params"]["sensors"]["position_noise_std"] = noise
    run = StoredRun.from_frame("x", pd.DataFrame(cols), motion_time=2.6, config=config)
    v = vibration_to_noise(run, 2.0)
    assert v["noise_m"] == pytest.approx(noise)
    assert v["residual_to_noise"] == pytest.approx(1.0, abs=0.15)   # 128 samples of noise
    assert v["residual_m"] < 0.5 * noise                             # noise removed
    assert 1.0 < v["peak_to_noise"] < 5.0


def test_undamped_runs_need_the_experiments(tmp_path):
    with pytest.raises(LookupError):
        undamped_excitation(RunStore(tmp_path))
    runs = {f"fig{n}": syn.figure_runs(n) for n in (7, 8, 9, 10)}
    rows = undamped_excitation(runs)
    assert [r["run"] for r in rows] == ["kd0", "kd0-slow", "kd0", "kdp4-kdv0.25",
                                        "kdp4-kdv0.25"]
    assert all(math.isinf(r["residual_to_noise"]) for r in rows)  # synthetic: no noise


def test_bad_study_file_is_one_line(tmp_path):
    f = tmp_path / "excitation.toml"
    f.write_text(f'params = "{BASE_FILE}"\n[excitation]\n'
                 'factors = [1.0]\nprofiles = ["cubic"]\nwindow = 2.0\n')
    with pytest.raises(ParamsError, match="profiles"):
        load_excitation_spec(f)
    result = CliRunner().invoke(main, ["excitation", "--study", str(f)])
    assert result.exit_code == 2 and "profiles" in result.output
