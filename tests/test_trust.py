"""Issue 23, derived outputs verified and meaningless results non-zero: a study's stamp holds the
sha256 of each output and a flipped byte in any of them (a study CSV, a figure PNG, claims.txt)
makes the study stale with a warning; a flipped bit in a stored sign matrix is never used; a
command that writes a variant of a study marks its stamp stale; a run file swapped under a key
is refused; a failed run, a study whose every point failed, a runaway or non-finite comparison
and a failing ffmpeg all exit non-zero; --write keeps a read-only parameter file read-only."""

from __future__ import annotations

import io
import json
import math
import os
import shutil
import stat
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import synthetic_runs as syn
from click.testing import CliRunner

import repro.figures.animate as anim
import repro.identify.signs as signs_module
from repro.cli import main
from repro.cli_animate import resolve_run
from repro.model.params import ParamsError, load_params
from repro.runs.executors import PointsReport
from repro.runs.store import RunStore, StoredRun
from repro.studies.cache import current_record, mark_current


def _run(*args: str):
    return CliRunner().invoke(main, list(args))


def _flip(path: Path, offset: int, bit: int) -> bytes:
    """Flip one bit of ``path`` in place; returns the original bytes."""
    data = path.read_bytes()
    damaged = bytearray(data)
    damaged[offset] ^= 1 << bit
    path.write_bytes(bytes(damaged))
    return data


# ---------------------------------------------------------------------------------------------
# Study stamps: every kind of output verified


def _outputs(folder: Path) -> list[Path]:
    """One output of each kind a stamp lists: a study CSV, a figure PNG, claims.txt."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    csv = folder / "sweep_pd_T1-fast.csv"
    frame = pd.DataFrame({"kdp": [0.0, 1.0, 8.0], "kdv": [0.0, 0.25, 0.0],
                          "m2_rms_mm": [0.1234, 0.0567, 0.0891]})
    frame.to_csv(csv, index=False)
    png = folder / "sweep_pd_T1-fast.png"
    fig = Figure(figsize=(2, 1.5), dpi=50)
    fig.add_subplot().plot([0, 1, 2], [1, 0, 1])
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    png.write_bytes(buf.getvalue())
    claims = folder / "claims.txt"
    claims.write_text("claim  verdict  measured\nfig7-negligible  PASS  0.93 of kd0\n")
    return [csv, png, claims]


#: Bit flips tried in each output: every byte of the small text files, this many evenly
#: spaced bytes of the PNG.
PNG_FLIPS = 256


def test_a_flipped_bit_in_any_stamped_output_makes_the_study_stale_with_a_warning(tmp_path):
    outputs = _outputs(tmp_path)
    stamp = tmp_path / "sweep_pd.key"
    inputs = {"study": "sweep_pd", "runs": ["a=1"]}
    mark_current(stamp, inputs, outputs, ["best PD: kdp 4"], {"n": 1})
    assert current_record(stamp, inputs) is not None
    tried = {}
    for path in outputs:
        size = path.stat().st_size
        offsets = (range(size) if path.suffix != ".png"
                   else np.linspace(0, size - 1, PNG_FLIPS).astype(int))
        for i, offset in enumerate(offsets):
            original = _flip(path, int(offset), i % 8)
            with pytest.warns(UserWarning, match=rf"recomputing the study: .*{path.name}"):
                assert current_record(stamp, inputs) is None
            path.write_bytes(original)
        tried[path.suffix] = len(offsets)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert current_record(stamp, inputs) is not None  # restored: current again
    assert tried[".csv"] > 50 and tried[".txt"] > 50 and tried[".png"] == PNG_FLIPS


def test_a_stamp_without_output_hashes_or_marked_stale_is_stale(tmp_path):
    (out,) = _outputs(tmp_path)[2:]
    stamp = tmp_path / "claims.key"
    mark_current(stamp, {"x": 1}, [out])
    data = json.loads(stamp.read_text())
    old = {k: v for k, v in data.items() if k not in ("format", "sha256")}  # the old layout
    stamp.write_text(json.dumps(old))
    assert current_record(stamp, {"x": 1}) is None
    stamp.write_text(json.dumps({**data, "stale": "rewritten"}))
    assert current_record(stamp, {"x": 1}) is None


def test_a_command_writing_a_variant_of_a_study_marks_its_stamp_stale(tmp_path):
    """``repro units --scale cm-deg`` writes units_study.csv with one scale: the stamp that
    lists it (other bytes now) is marked stale; a stamp whose files were rewritten with the
    same bytes, or that lists other files, stays current."""
    from repro.studies.cache import invalidate_stamps

    table, figure, claims = _outputs(tmp_path)
    units, other = tmp_path / "units.key", tmp_path / "claims.key"
    mark_current(units, {"u": 1}, [table, figure])
    mark_current(other, {"c": 1}, [claims])
    assert invalidate_stamps(tmp_path, [figure]) == []  # same bytes: nothing to do
    table.write_text("scale,all_three\ncm-deg,pass\n")
    assert invalidate_stamps(tmp_path, [table, figure]) == [units]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # marked stale: no "damaged" warning any more
        assert current_record(units, {"u": 1}) is None
    assert current_record(other, {"c": 1}) is not None


# ---------------------------------------------------------------------------------------------
# Sign matrices


def _fake_identification(calls: list[int]):
    used = np.zeros((6, 6))
    used[1] = [1, -1, 0, 1, -1, 0]
    used[2] = [-1, 0, 1, -1, 0, 1]

    def identify(params, pulse_scale=1.0):  # noqa: ANN001, ARG001 - identify_signs' signature
        calls.append(1)
        return SimpleNamespace(used=used.copy())

    return identify, used


def test_every_bit_flip_in_a_sign_file_is_caught_never_used(tmp_path, monkeypatch):
    calls: list[int] = []
    identify, used = _fake_identification(calls)
    monkeypatch.setattr(signs_module, "identify_signs", identify)
    params = load_params()
    cache = tmp_path / "signs"
    assert np.array_equal(signs_module.SignMatrices(cache).matrix(params), used)
    (path,) = cache.glob("*.json")
    key = path.stem
    original = path.read_bytes()
    flips = caught = 0
    for offset in range(len(original)):
        for bit in range(8):
            _flip(path, offset, bit)
            with warnings.catch_warnings(record=True) as seen:
                warnings.simplefilter("always")
                got = signs_module.SignMatrices(cache)._cached(key)
            flips += 1
            # a damaged file is never read as a matrix: None (identified again) with a warning
            assert got is None and any("damaged sign matrix file" in str(w.message)
                                       for w in seen), (offset, bit, got)
            caught += 1
            path.write_bytes(original)
    assert flips == caught == 8 * len(original) > 1500
    # end to end: a damaged file is identified again (warning) and rewritten valid
    _flip(path, original.index(b"-1"), 0)  # "-1" -> ",1"
    with pytest.warns(UserWarning, match=f"damaged sign matrix file.*{key}"):
        assert np.array_equal(signs_module.SignMatrices(cache).matrix(params), used)
    assert len(calls) == 2 and path.read_bytes() == original


def test_a_sign_file_of_another_key_is_not_used(tmp_path, monkeypatch):
    calls: list[int] = []
    identify, _ = _fake_identification(calls)
    monkeypatch.setattr(signs_module, "identify_signs", identify)
    params = load_params()
    cache = tmp_path / "signs"
    signs_module.SignMatrices(cache).matrix(params)
    (path,) = cache.glob("*.json")
    other = cache / ("0" * 64 + ".json")
    shutil.copy(path, other)
    with pytest.raises(ValueError, match="holds identification"):
        signs_module.read_sign_file(other, "0" * 64)


# ---------------------------------------------------------------------------------------------
# A run file swapped under a key


def test_animate_refuses_a_run_file_swapped_under_a_key(tmp_path):
    store = RunStore(tmp_path / "data")
    a = store.put(syn.config("a"), syn.columns(duration=1.0, motion_time=0.5), label="a")
    b = store.put(syn.config("b", kdp=1.0), syn.columns(duration=1.0, motion_time=0.5,
                                                        amp=1e-3), label="b")
    assert resolve_run(a.stem, store).key == a.stem  # intact: resolves
    shutil.copy(b, a)  # b's run under a's key
    for name in (a.stem, a.stem[:12], str(a)):
        with pytest.raises(ParamsError, match="holds run"):
            resolve_run(name, store)
    r = _run("animate", a.stem[:12], "--data-dir", str(store.root), "--fig-dir",
             str(tmp_path / "figs"))
    assert r.exit_code == 2
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "holds run" in lines[0]
    assert not (tmp_path / "figs").exists()


# ---------------------------------------------------------------------------------------------
# Studies whose every point failed


def _every_run_fails(monkeypatch) -> None:  # noqa: ANN001
    """Every simulation raises (in this process: -j 1). Before issue 34 a duration under one
    sample did this; such a duration is now refused up front."""
    import repro.loop.simulate as simulate

    def fail(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise RuntimeError("test: this point fails")

    monkeypatch.setattr(simulate, "simulate", fail)


def test_a_sweep_whose_every_point_failed_exits_1_and_writes_nothing(tmp_path, monkeypatch):
    _every_run_fails(monkeypatch)
    data, figs = tmp_path / "data", tmp_path / "figs"
    r = _run("sweep", "pd-gains", "--duration", "0.25", "--kdp-range", "1", "10",
             "--kdv-range", "1", "10", "--data-dir", str(data), "--fig-dir", str(figs),
             "-j", "1")
    assert r.exit_code == 1, r.output
    assert "error: every one of the" in r.output and "points of the sweep failed" in r.output
    assert not list(data.glob("*.csv")) and not figs.exists()


def test_a_montecarlo_whose_every_point_failed_exits_1(tmp_path, monkeypatch):
    _every_run_fails(monkeypatch)
    r = _run("montecarlo", "--duration", "0.25", "--samples", "1", "--kdp", "1", "--kdv", "0",
             "--data-dir", str(tmp_path / "data"), "--fig-dir", str(tmp_path / "figs"),
             "-j", "1")
    assert r.exit_code == 1, r.output
    assert "points of the Monte Carlo failed" in r.output


def test_frontier_and_units_exit_1_when_every_point_failed(tmp_path, monkeypatch):
    """The frontier's and the units study's computations (minutes) replaced by results whose
    every point failed: the commands exit 1 before writing anything."""
    import repro.studies.frontier as frontier
    import repro.studies.units as units

    failed = StoredRun.from_frame("x", pd.DataFrame({"t": [0.0]}), status="failed",
                                  reason="boom")
    report = PointsReport(runs={"lqr/rho1": failed, "none": failed},
                          failed=["lqr/rho1", "none"])
    monkeypatch.setattr(frontier, "run_frontier",
                        lambda *a, **k: SimpleNamespace(report=report, sweep_report=report))
    r = _run("frontier", "--data-dir", str(tmp_path / "d"), "--fig-dir", str(tmp_path / "f"),
             "-j", "1")
    assert r.exit_code == 1 and "points of the frontier failed (e.g. lqr/rho1: boom)" in r.output
    monkeypatch.setattr(units, "units_study",
                        lambda *a, **k: SimpleNamespace(points=3, failed=3))
    r = _run("units", "--data-dir", str(tmp_path / "d"), "--fig-dir", str(tmp_path / "f"),
             "-j", "1")
    assert r.exit_code == 1 and "points of the units study failed" in r.output
    assert not (tmp_path / "d").exists() or not list((tmp_path / "d").glob("*.csv"))


def test_a_report_with_one_ok_point_is_not_all_failed():
    ok = StoredRun.from_frame("y", pd.DataFrame({"t": [0.0]}))
    failed = ok.replaced(status="failed", reason="boom")
    assert PointsReport(runs={"a": failed, "b": failed}).all_failed()
    assert not PointsReport(runs={"a": failed, "b": ok}).all_failed()
    assert not PointsReport(runs={}).all_failed()


# ---------------------------------------------------------------------------------------------
# repro compare: bounded memory, finite scores


def _csv(path: Path, x: np.ndarray, y: np.ndarray, panel: str, line: str) -> Path:
    rows = "\n".join(f"{a:.9g},{b:.9g}" for a, b in zip(x, y, strict=True))
    path.write_text(f"# panel: {panel}\n# line: {line}\n{rows}\n")
    return path


def test_compare_refuses_a_curve_that_would_resample_to_millions_of_samples(tmp_path):
    from repro.compare import CompareError, compare_figure

    # pairs of points 10 us apart: the median step is 10 us over 7.6 s, 760 000 samples
    t = np.repeat(np.linspace(0.2, 7.8, 150), 2)
    t[1::2] += 1e-5
    path = _csv(tmp_path / "neardup.csv", t, 0.1 * np.sin(t), "a", "nn")
    assert path.stat().st_size < 8000
    with pytest.raises(CompareError, match="would resample to .* samples"):
        compare_figure(8, [path], syn.figure_runs(8), out_dir=None)


def test_compare_cli_cap_and_non_finite_scores_exit_2(tmp_path):
    store = RunStore(tmp_path / "data")
    syn.store_figure_runs(store)
    t = np.repeat(np.linspace(0.2, 7.8, 150), 2)
    t[1::2] += 1e-6  # the file: a microsecond apart
    near = _csv(tmp_path / "neardup.csv", t, 0.1 * np.sin(t), "a", "kd0")
    phi = np.linspace(0, 2 * math.pi, 40)
    huge = _csv(tmp_path / "huge.csv", 1e200 * np.cos(phi), 1e200 * np.sin(phi), "b", "desired")
    for figure, path, words in (("7", near, "would resample"), ("10", huge, "not a finite")):
        r = _run("compare", figure, str(path), "--data-dir", str(store.root), "--fig-dir",
                 str(tmp_path / "figs"))
        assert r.exit_code == 2, r.output
        errors = [x for x in r.output.splitlines() if x.startswith("error: ")]
        assert len(errors) == 1 and words in errors[0], r.output


# ---------------------------------------------------------------------------------------------
# animate: ffmpeg's exit status


def _fake_ffmpeg(folder: Path, body: str) -> str:
    exe = folder / "fake-ffmpeg"
    # reads the frames, then runs ``body`` with $last the output file ffmpeg was given
    exe.write_text(f"#!/bin/sh\nfor a; do last=$a; done\ncat > /dev/null\n{body}\n")
    exe.chmod(0o755)
    return str(exe)


@pytest.mark.parametrize("body, words", [
    # an unplayable partial file, then a failure (what the issue saw claimed as written)
    ('echo junk > "$last"; echo "Unknown encoder libx264" >&2; exit 1', "exit status 1"),
    ("exit 0", "left no video file"),
])
def test_a_failing_ffmpeg_is_one_line_and_no_video(tmp_path, monkeypatch, body, words):
    import imageio_ffmpeg
    import imageio_ffmpeg._io

    exe = _fake_ffmpeg(tmp_path, body)
    monkeypatch.setattr(anim, "ffmpeg_exe", lambda: exe)
    # the code before issue 23 encoded through imageio-ffmpeg's own lookup: the same binary
    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", lambda: exe)
    monkeypatch.setattr(imageio_ffmpeg._io, "get_ffmpeg_exe", lambda: exe)
    from test_animate import short_columns, stored

    store = RunStore(tmp_path / "data")
    run = stored(store, short_columns(0.5), "short", duration=0.5)
    out = tmp_path / "figs" / "a.mp4"
    r = _run("animate", run.key, "-o", str(out), "--no-poster", "--fps", "10",
             "--data-dir", str(store.root))
    assert r.exit_code == 2, r.output
    assert not any(x.startswith("wrote") for x in r.output.splitlines())
    errors = [x for x in r.output.splitlines() if x.startswith("error: ")]
    assert len(errors) == 1 and "ffmpeg" in errors[0] and words in errors[0], r.output
    assert not out.exists() and not [p for p in out.parent.iterdir() if p.suffix != ".png"]


# ---------------------------------------------------------------------------------------------
# trajectories --write: the file's mode


def _base_copy(tmp_path: Path, mode: int) -> Path:
    from repro.model.params import BASE_FILE

    copy = tmp_path / "base.toml"
    copy.write_text(BASE_FILE.read_text())
    copy.chmod(mode)
    return copy


def test_trajectories_write_refuses_a_read_only_file_and_leaves_it_as_it_was(tmp_path,
                                                                           monkeypatch):
    import repro.model.params as params_module

    copy = _base_copy(tmp_path, 0o444)
    before = copy.read_bytes()
    monkeypatch.setattr(params_module, "BASE_FILE", copy)
    r = _run("trajectories", "--design", "--write")
    assert r.exit_code == 2, r.output
    errors = [x for x in r.output.splitlines() if x.startswith("error: ")]
    assert len(errors) == 1 and str(copy) in errors[0] and "read-only" in errors[0]
    assert copy.read_bytes() == before
    assert stat.S_IMODE(copy.stat().st_mode) == 0o444


def test_a_rewritten_file_keeps_its_mode(tmp_path):
    from repro.studies.trajectory_design import design_lines, write_design

    copy = _base_copy(tmp_path, 0o640)
    lines = design_lines(load_params(copy))
    write_design([lines[0].replace(" = ", " = ", 1)], copy)
    assert stat.S_IMODE(copy.stat().st_mode) == 0o640
    os.chmod(copy, 0o600)
    from repro.fileio import atomic_write_text

    atomic_write_text(copy, "x = 1\n")
    assert stat.S_IMODE(copy.stat().st_mode) == 0o600 and copy.read_text() == "x = 1\n"
