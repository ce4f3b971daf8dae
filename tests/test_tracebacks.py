"""Issue 23's remaining cases: every bad input is one ``error:`` line and exit status 2, never
a traceback, and a meaningless result is never a success (huge masses, zero servo gains, an
absurd frame rate or magnification, a binary study file, a damaged run file, collinear rope
sensors, run-time errors naming their file, a folder named like an experiment)."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq
import pytest
import synthetic_runs as syn
from click.testing import CliRunner

import repro.runs.store
from repro.cli import main
from repro.model.params import BASE_FILE
from repro.runs.experiment import EXPERIMENTS_DIR, _resolve, load_experiment, run_config
from repro.runs.store import RunStore, StoredRun


def invoke(*args: str) -> str:
    """``repro ARGS``; asserts exit status 2 and exactly one ``error:`` line, no traceback;
    returns that line."""
    result = CliRunner().invoke(main, list(args))
    output = result.output
    assert "Traceback" not in output, output
    assert result.exit_code == 2, (result.exit_code, output, result.exception)
    errors = [line for line in output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, output
    assert len(output.strip().splitlines()) == 1, output
    return errors[0]


def inherit(tmp_path: Path, body: str, name: str = "p.toml") -> Path:
    path = tmp_path / name
    path.write_text(f'inherits = "{BASE_FILE.as_posix()}"\n{body}')
    return path


# --- huge masses, zero servo gains -------------------------------------------------------------

@pytest.mark.parametrize(("body", "key"), [
    ("[platform]\nmass = 1e30\n", "platform.mass"),
    ("[arm]\nmass = [0.0, 1e30, 4.8, 0.82, 0.34, 0.09]\n", "arm.mass"),
    ("[arm]\npedestal_mass = 1e30\n", "arm.pedestal_mass"),
    ("[platform]\ninertia = [1e30, 1e30, 1e30]\n", "platform.inertia"),
    ("[controller]\nkp = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\nkv = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n",
     "controller.kp"),
])
@pytest.mark.parametrize("command", ["params", "simulate"])
def test_meaningless_plant_or_servo_is_one_line(tmp_path, body, key, command) -> None:
    path = inherit(tmp_path, body)
    args = ["params", str(path)] if command == "params" else \
        ["simulate", "--params", str(path), "--duration", "0.5"]
    line = invoke(*args)
    assert str(path) in line and key in line


# --- repro animate ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def run_file(tmp_path_factory) -> Path:
    """A short synthetic run under fig8:nn's config, stored as the store names it."""
    store = RunStore(tmp_path_factory.mktemp("tb") / "data")
    fig8 = load_experiment("fig8")
    config = run_config(fig8, fig8.run("nn"))
    config["run"].update(label="short", duration=1.0)
    path = store.put(config, syn.columns(duration=1.0, motion_time=0.6, amp=2e-3),
                     status="ok", reason="", label="short")
    StoredRun(path, repro.runs.store.read_metadata(path))  # readable as written
    return path


@pytest.mark.parametrize(("option", "key"), [
    (["--fps", "1e9", "--duration", "1e-7"], "fps"),
    (["-m", "1e300"], "magnification"),
])
def test_animate_absurd_numbers_are_one_line(run_file, tmp_path, option, key) -> None:
    line = invoke("animate", str(run_file), "-o", str(tmp_path / "a.gif"), "--no-poster",
                  "--data-dir", str(run_file.parent), *option)
    assert key in line
    assert not (tmp_path / "a.gif").exists()


def test_animate_run_file_with_garbage_in_the_middle(run_file, tmp_path) -> None:
    """Bytes of a drawn column's data overwritten (the footer intact): the damage is found
    before any frame, one line naming the file."""
    damaged = tmp_path / "damaged.parquet"
    data = bytearray(run_file.read_bytes())
    meta = pq.ParquetFile(run_file).metadata.row_group(0)
    names = [meta.column(i).path_in_schema for i in range(meta.num_columns)]
    chunk = meta.column(names.index("theta2"))
    start = chunk.data_page_offset + chunk.total_compressed_size // 2
    for i in range(start, start + 16):
        data[i] ^= 0xFF
    damaged.write_bytes(bytes(data))
    line = invoke("animate", str(damaged), "-o", str(tmp_path / "a.gif"), "--no-poster",
                  "--data-dir", str(tmp_path))
    assert str(damaged) in line
    assert not (tmp_path / "a.gif").exists()


def test_decoder_message_over_lines_stays_one_line(run_file, tmp_path) -> None:
    """Garbage over the footer's metadata: pyarrow's message spans lines; still one line."""
    damaged = tmp_path / "damaged.parquet"
    data = bytearray(run_file.read_bytes())
    size = int.from_bytes(data[-8:-4], "little")  # the footer's length
    start = len(data) - 8 - size
    for i in range(start, start + 64):
        data[i] = 0x0E
    damaged.write_bytes(bytes(data))
    line = invoke("animate", str(damaged), "-o", str(tmp_path / "a.gif"), "--no-poster",
                  "--data-dir", str(tmp_path))
    assert line.count(str(damaged)) == 1


# --- a binary study file ------------------------------------------------------------------------

def test_frontier_binary_study_file(tmp_path) -> None:
    study = tmp_path / "study.toml"
    study.write_bytes(bytes(range(128, 256)) * 8)
    line = invoke("frontier", "--study", str(study), "--data-dir", str(tmp_path / "data"),
                  "-j", "1")
    assert str(study) in line and "UTF-8" in line


# --- collinear rope sensors ---------------------------------------------------------------------

@pytest.mark.parametrize(("sx", "sz"), [
    ("[0.0, 0.3, 0.6]", "[0.0, 0.0, 0.0]"),    # on the x arm
    ("[0.1, 0.2, 0.3]", "[0.1, 0.2, 0.3]"),    # on a diagonal
])
def test_params_rejects_collinear_sensors(tmp_path, sx, sz) -> None:
    """eq. 9's A is singular: repro params says so, as repro run would, naming the keys."""
    path = inherit(tmp_path, f'[sensors]\nsx = {sx}\nsz = {sz}\nestimator = "newton"\n')
    line = invoke("params", str(path))
    assert str(path) in line and "sensors.sx, sensors.sz" in line and "collinear" in line


# --- run-time layout and trajectory errors name the experiment file -----------------------------

def fig7_copy(tmp_path: Path, extra: str) -> Path:
    """experiments/fig7.toml, inheriting the shipped base by its path, with ``extra`` added."""
    text = (EXPERIMENTS_DIR / "fig7.toml").read_text()
    text = text.replace('inherits = "base.toml"', f'inherits = "{BASE_FILE.as_posix()}"')
    path = tmp_path / "mine.toml"
    path.write_text(text + extra)
    return path


@pytest.mark.parametrize(("extra", "key"), [
    ("\n[trajectories]\nt1_move = [0.0, 0.6, -9.0, 0.0, 0.0, 0.0]\n", "trajectories.t1_move"),
    # a general layout with eq. 12's estimator: accepted as parameters, not for a run
    ("\n[sensors]\nsx = [0.1, 0.6, 0.0]\n", "sensors.sx, sensors.sz"),
])
def test_run_time_errors_name_the_experiment_file(tmp_path, extra, key) -> None:
    path = fig7_copy(tmp_path, extra)
    line = invoke("run", str(path), "--data-dir", str(tmp_path / "data"), "-j", "1")
    assert line.startswith(f"error: {path}: ") and key in line
    assert not list((tmp_path / "data").glob("*.parquet"))  # no run started


# --- a folder named like an experiment ----------------------------------------------------------

def test_a_folder_does_not_shadow_an_experiment(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "fig7").mkdir()
    assert _resolve("fig7") == EXPERIMENTS_DIR / "fig7.toml"
    assert load_experiment("fig7").path == EXPERIMENTS_DIR / "fig7.toml"
    # the experiment is found (its run is just not stored here), not the folder
    (tmp_path / "data").mkdir()  # an empty store (a missing one is refused: issue 34)
    line = invoke("animate", "fig7:kd0", "--data-dir", str(tmp_path / "data"))
    assert "not stored" in line and "directory" not in line


def test_a_file_path_is_still_an_experiment_file(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    fig7_copy(tmp_path, "").rename(tmp_path / "fig7")  # a file without the suffix
    assert _resolve("fig7") == Path("fig7")
    assert _resolve("other.toml") == Path("other.toml")


def test_no_rest_state_is_a_params_error_not_a_linalg_error() -> None:
    """A controller without position gains (built past the parameter checks): the closed
    loop's rest state is singular; one line naming the keys to check."""
    import numpy as np

    from repro.control.computed_torque import ComputedTorque
    from repro.loop.simulate import closed_loop_equilibrium
    from repro.model.params import ParamsError, load_params
    from repro.model.plant import ExudynPlant
    from repro.model.puma import ArmModel
    from repro.model.signals import Reference

    p = load_params()
    ct = ComputedTorque(ArmModel.controller_model(p), np.zeros(6), np.zeros(6))
    rest = np.array(p.arm.rest_pose)
    with pytest.raises(ParamsError, match="controller.kp") as e:
        closed_loop_equilibrium(ExudynPlant(p).tree, ct, Reference(rest, np.zeros(6), np.zeros(6)))
    assert "\n" not in str(e.value)
