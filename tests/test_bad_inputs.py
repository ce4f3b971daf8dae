"""Hostile but realistic input, class by class (issue 11): each test is parametrised over many
bad inputs and checks how the class ends now.

1. A damaged run file (bit flips anywhere, garbage in the middle, truncation) is detected by the
   content checksum on read and recomputed; stale temporary files of killed writers are removed,
   a live writer's survive.
2. Bad parameter and experiment files: one ``ParamsError`` line naming the file and the key, and
   ``repro params FILE`` exits 2 with that line.
3. Bad command lines (NaN, inf, absurd values), unwritable paths, a read-only store, a full disk:
   exit 2 with one error line, no traceback, nothing partial left; a failed run shows its reason.
4. Digitized curves that cannot be compared: one line, exit 2.
5. Sensors that clip: reported in the run's reason and warnings, never a silent "ok".
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import synthetic_runs as syn
from click.testing import CliRunner

import repro.fileio as fileio
from repro.cli import main
from repro.loop.execute import execute_run
from repro.loop.simulate import simulate
from repro.loop.trajectories import Hold
from repro.model.params import BASE_FILE, MAX_SEED, ParamsError, load_params
from repro.runs.executors import run_points
from repro.runs.experiment import check_file, load_experiment, run_config
from repro.runs.store import RunStore, StoredRun, StoreError, load

REPO = Path(__file__).resolve().parent.parent


def invoke(*args: str):  # noqa: ANN201 - click's Result
    return CliRunner().invoke(main, [str(a) for a in args])


def error_lines(output: str) -> list[str]:
    """The lines of a command's output that report an error (click's or ours)."""
    return [line for line in output.splitlines() if line.lower().startswith("error")]


# ---------------------------------------------------------------------------------------------
# 1. The store detects damage


def _real_run(store: RunStore) -> tuple[dict, Path]:
    """One real closed-loop run (fig7's kdp8, 2 s), stored; its config and file."""
    exp = load_experiment("fig7")
    spec = exp.run("kdp8")
    config = run_config(exp, dataclasses.replace(spec, duration=2.0))
    stored = run_points({"kdp8": config}, store).runs["kdp8"]
    return config, stored.path


@pytest.fixture(scope="module")
def real_run(tmp_path_factory):  # noqa: ANN201
    root = tmp_path_factory.mktemp("store")
    store = RunStore(root)
    config, path = _real_run(store)
    frame, meta = load(path)
    return {"store": store, "config": config, "path": path, "bytes": path.read_bytes(),
            "frame": frame, "meta": json.dumps(meta, sort_keys=True)}


#: Positions of the flipped bytes: 96 spread over the whole file and 32 in its last 3 % (the
#: footer: schema, column chunk offsets, our metadata).
FLIPS = [("whole", i / 96) for i in range(96)] + [("footer", 0.97 + 0.03 * i / 32)
                                                  for i in range(32)]


def _flip(data: bytes, fraction: float, bit: int) -> tuple[bytes, int]:
    offset = min(int(fraction * len(data)), len(data) - 1)
    damaged = bytearray(data)
    damaged[offset] ^= 1 << bit
    return bytes(damaged), offset


def _read_back(store: RunStore, config: dict):  # noqa: ANN202
    """(detected, frame, metadata JSON) of a read through the store, warnings recorded."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        hit = store.get(config)
    if hit is None:
        return True, caught, None, None
    return False, caught, hit.to_pandas(), json.dumps(hit.metadata, sort_keys=True)


@pytest.mark.parametrize("where, fraction", FLIPS)
def test_a_bit_flip_anywhere_never_reads_back_as_different_numbers(real_run, where, fraction):
    path, original = real_run["path"], real_run["bytes"]
    damaged, offset = _flip(original, fraction, bit=int(fraction * 997) % 8)
    try:
        path.write_bytes(damaged)
        detected, caught, frame, meta = _read_back(real_run["store"], real_run["config"])
    finally:
        path.write_bytes(original)
    if detected:  # a miss, said in a warning naming the file: the run will be recomputed
        assert any(path.name in str(w.message) and "recomputing" in str(w.message)
                   for w in caught), [str(w.message) for w in caught]
    else:  # the flip hit bytes that no read uses (statistics, padding): the same data
        assert frame.equals(real_run["frame"]) and meta == real_run["meta"], offset


def test_most_bit_flips_are_detected_not_just_harmless(real_run):
    """The flips above are not all in unused bytes: most of them are caught by the checksum."""
    detected = 0
    path, original = real_run["path"], real_run["bytes"]
    try:
        for _, fraction in FLIPS:
            path.write_bytes(_flip(original, fraction, bit=int(fraction * 997) % 8)[0])
            detected += _read_back(real_run["store"], real_run["config"])[0]
    finally:
        path.write_bytes(original)
    # "most": how many bytes a read never uses (statistics, padding) depends on the file layout
    assert detected > 0.5 * len(FLIPS), f"{detected} of {len(FLIPS)}"


@pytest.mark.parametrize("damage", ["garbage-middle", "zeros-middle", "truncated-half",
                                    "truncated-footer", "empty", "appended"])
def test_damaged_files_are_missed_with_a_warning_on_every_read(real_run, tmp_path, damage):
    data = real_run["bytes"]
    mid = len(data) // 2
    rng = np.random.default_rng(11)
    damaged = {"garbage-middle": data[:mid] + rng.bytes(2048) + data[mid + 2048:],
               "zeros-middle": data[:mid] + bytes(512) + data[mid + 512:],
               "truncated-half": data[:mid], "truncated-footer": data[:-9], "empty": b"",
               "appended": data + b"\0" * 64}[damage]
    store = RunStore(tmp_path, code=real_run["store"].code_version)
    path = store.path_for(store.key_for(real_run["config"]))
    path.write_bytes(damaged)
    detected, caught, frame, _ = _read_back(store, real_run["config"])
    if damage == "appended":  # bytes after the footer's magic: Parquet reads from the end
        assert detected
    if not detected:
        assert frame.equals(real_run["frame"])
        return
    assert any(path.name in str(w.message) for w in caught)
    with pytest.raises(StoreError, match=path.name):
        load(path)
    # the listing reads (and verifies) only the metadata and t: skipped with a warning, or
    # listed with t's true numbers
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        listed = store.list_runs()
    assert all(r.samples == len(real_run["frame"]) for r in listed)


def test_garbage_in_the_middle_is_recomputed_to_the_same_run(real_run, tmp_path):
    """An intact footer over garbage used to fail every read and never be recomputed."""
    store = RunStore(tmp_path, code=real_run["store"].code_version)
    path = store.path_for(store.key_for(real_run["config"]))
    data = real_run["bytes"]
    mid = len(data) // 2
    path.write_bytes(data[:mid] + np.random.default_rng(5).bytes(4096) + data[mid + 4096:])
    with pytest.warns(UserWarning, match=f"recomputing it: .*{path.name}"):
        again = run_points({"kdp8": real_run["config"]}, store).runs["kdp8"]
    assert again.path == path
    assert again.to_pandas().equals(real_run["frame"])  # deterministic: the same run again


def test_damage_after_lookup_changes_no_number_and_is_caught_at_the_next(real_run, tmp_path):
    """A lookup reads and verifies every column and its run keeps them: a file damaged
    afterwards changes none of that run's numbers, and the next lookup misses it with a
    warning (to recompute it). A run from a lookup that read only metadata (put_run, the
    listing) still verifies its data when it is read."""
    store = RunStore(tmp_path, code=real_run["store"].code_version)
    path = store.path_for(store.key_for(real_run["config"]))
    path.write_bytes(real_run["bytes"])
    hit = store.get(real_run["config"])
    assert hit is not None
    data = bytearray(real_run["bytes"])
    data[len(data) // 3] ^= 0x10
    path.write_bytes(bytes(data))
    assert hit.to_pandas().equals(real_run["frame"])
    with pytest.warns(UserWarning, match=f"recomputing it: .*{path.name}"):
        assert store.get(real_run["config"]) is None
    lazy = StoredRun(path, json.loads(real_run["meta"]))  # metadata only, data unread
    with pytest.raises(StoreError, match=path.name):
        lazy.to_pandas()


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_stale_tmp_files_are_removed_and_live_ones_kept(tmp_path):
    host = fileio._host()
    old = time.time() - 10.0
    dead = tmp_path / f".aaaa.parquet.{_dead_pid()}@{host}.0123abcd.tmp"  # a killed writer's
    legacy = tmp_path / f".bbbb.parquet.{_dead_pid()}.0123abce.tmp"  # named before hosts were
    ancient = tmp_path / f".cccc.parquet.{os.getpid()}@{host}.0123abcf.tmp"  # alive, 2 h old
    live = tmp_path / f".dddd.parquet.{os.getpid()}@{host}.0123abd0.tmp"  # a live writer's
    fresh_dead = tmp_path / f".eeee.parquet.{_dead_pid()}@{host}.0123abd1.tmp"  # just written
    remote = tmp_path / f".ffff.parquet.{_dead_pid()}@elsewhere.0123abd2.tmp"  # other host
    foreign = tmp_path / ".someone-elses.tmp"  # not ours: never touched
    for p in (dead, legacy, ancient, live, fresh_dead, remote, foreign):
        p.write_bytes(b"partial")
    for p in (dead, legacy, live, remote, foreign):
        os.utime(p, (old, old))
    os.utime(ancient, (time.time() - 2 * 3600,) * 2)
    os.utime(foreign, (time.time() - 2 * 3600,) * 2)
    fileio.atomic_write_text(tmp_path / "result.txt", "ok")  # the next write cleans up
    left = {p.name for p in tmp_path.iterdir()}
    assert left == {"result.txt", live.name, fresh_dead.name, remote.name, foreign.name}
    # make clean's command removes them too, with the same rule
    os.utime(fresh_dead, (old, old))
    out = subprocess.run([sys.executable, "-m", "repro.fileio", str(tmp_path)], cwd=REPO,
                         capture_output=True, text=True, check=True).stdout
    assert fresh_dead.name in out
    assert {p.name for p in tmp_path.iterdir()} == {"result.txt", live.name, remote.name,
                                                    foreign.name}


# ---------------------------------------------------------------------------------------------
# 2. Parameter and experiment files

def _base_inherit(body: str) -> str:
    return f'inherits = "{BASE_FILE}"\n{body}'


_EXP = ('[experiment]\nfigure = 7\ntitle = "t"\ntrajectory = "T1-fast"\n'
        'duration = { value = 2.0, unit = "s", source = "test" }\n')
_RUN = '[[runs]]\nlabel = "a"\ndamper = "pd"\nkdp = 1.0\nkdv = 0.0\n'


def _experiment(exp: str = _EXP, runs: str = _RUN) -> str:
    return _base_inherit(exp + runs)


#: (file content (str, or bytes for encoding mistakes), the key named, words of the message)
BAD_FILES = [
    # numeric strings and other non-numbers
    (_base_inherit('[platform]\nmass = "30"\n'), "platform.mass", "expected numbers"),
    (_base_inherit('[gravity]\ng = "9.81"\n'), "gravity.g", "expected numbers"),
    (_base_inherit('[platform]\nstiffness = ["5e4", 6e3, 6e3]\n'), "platform.stiffness",
     "expected numbers"),
    (_base_inherit('[simulation]\nsubsteps = "4"\n'), "simulation.substeps", "integer"),
    (_base_inherit('[sensors]\nseed = "3"\n'), "sensors.seed", "integer"),
    (_base_inherit('[damper]\nkdp = "4"\n'), "damper.kdp", "expected numbers"),
    (_base_inherit('[arm]\nmass = [true, 17.4, 4.8, 0.82, 0.34, 0.09]\n'), "arm.mass",
     "expected numbers"),
    (_base_inherit('[platform]\nmass = 1979-05-27\n'), "platform.mass", "expected numbers"),
    (_base_inherit('[platform]\nmass = { value = "30", unit = "kg" }\n'), "platform.mass",
     "expected numbers"),
    # huge numbers
    (_base_inherit(f'[sensors]\nseed = {2**32}\n'), "sensors.seed", f"<= {MAX_SEED}"),
    (_base_inherit(f'[nn]\nseed = {2**63 - 1}\n'), "nn.seed", f"<= {MAX_SEED}"),
    (_base_inherit('[nn]\nseed = -1\n'), "nn.seed", ">= 0"),
    (_base_inherit(f'[platform]\nmass = {10**400}\n'), "platform.mass", "finite"),
    (_base_inherit('[platform]\nmass = 1e400\n'), "platform.mass", "finite"),
    (_base_inherit('[platform]\nmass = nan\n'), "platform.mass", "finite"),
    (_base_inherit('[platform]\ninertia = [3.0, inf, 5.0]\n'), "platform.inertia", "finite"),
    # runs that would never end, or mean nothing
    (_base_inherit('[simulation]\nsubsteps = 1000000000\n'), "simulation.substeps", "<= 256"),
    (_base_inherit('[simulation]\nsample_rate = 1e-6\n'), "simulation.sample_rate", ">= 8"),
    (_base_inherit('[simulation]\nsample_rate = 1e9\n'), "simulation.sample_rate", "<= 1024"),
    (_base_inherit('[simulation]\nsample_rate = 0.0\n'), "simulation.sample_rate", ">= 8"),
    (_base_inherit('[bench]\nduration = 1e9\n'), "bench.duration", "<= 600"),
    (_base_inherit('[bench]\nmoves = 1000000000000\n'), "bench.moves", "<= 1000"),
    (_base_inherit('[bench]\nmove_time = 1e7\n'), "bench.move_time", "<= 600"),
    (_base_inherit('[trajectories]\nt2_duration = 1e6\n'), "trajectories.t2_duration",
     "<= 600"),
    (_base_inherit('[trajectories]\nt1_dwell = 1e5\n'), "trajectories.t1_dwell", "<= 600"),
    (_base_inherit('[sensors]\nplacement_samples = 1000000000000\n'),
     "sensors.placement_samples", "<= 1000000"),
    (_base_inherit('[nn]\nhidden = 1000000000\n'), "nn.hidden", "<= 1000"),
    (_base_inherit('[damper]\nidentify_window = 1e6\n'), "damper.identify_window", "<= 600"),
    # absurd identification pulses
    (_base_inherit('[damper]\nidentify_pulse_acceleration = 1e6\n'),
     "damper.identify_pulse_acceleration", "torque limit"),
    (_base_inherit('[damper]\nidentify_pulse_acceleration = 100.0\n'),
     "damper.identify_pulse_acceleration", "beyond its torque limit"),
    (_base_inherit('[damper]\nidentify_pulse_time = 5.0\n'), "damper.identify_pulse_time",
     "recorded response"),
    (_base_inherit('[damper]\nidentify_read_time = 1e-6\n'), "damper.identify_read_time",
     "before the first sample"),
    # trajectories beyond the joint limits or the arm's reach
    (_base_inherit('[trajectories]\nt1_move = [0.0, 5.0, 0.0, 0.0, 0.0, 0.0]\n'),
     "trajectories.t1_move", "joint 2 leaves its limits"),
    (_base_inherit('[trajectories]\nt1_move = [0.0, 0.0, -4.0, 0.0, 0.0, 0.0]\n'),
     "trajectories.t1_move", "joint 3 leaves its limits"),
    (_base_inherit('[trajectories]\nt1_move = [3.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n'),
     "trajectories.t1_move", "joint 1 leaves its limits"),
    (_base_inherit('[trajectories]\nt2_radius = 0.5\nt2_centre_direction = 0.0\n'),
     "trajectories.t2_radius", "out of reach"),
    (_base_inherit('[trajectories]\nt2_radius = 5.0\n'), "trajectories.t2_radius", "T2"),
    (_base_inherit('[trajectories]\nt2_sweep = 3.0\n'), "trajectories.t2_sweep",
     "does not close"),
    (_base_inherit('[trajectories]\nt2_sweep = 628.3185307179587\n'), "trajectories.t2_sweep",
     "loops"),
    # encodings
    (_base_inherit('description = "caf\xe9"\n').encode("latin-1"), "exp.toml", "not UTF-8"),
    (_base_inherit("[platform]\nmass = 30.0 # \u00b1 kg\n").encode("utf-16"), "exp.toml",
     "not UTF-8"),
    (b'inherits = "base.toml"\n[platform]\nmass = 30.0\n\xff\xfe\x00garbage\n', "exp.toml",
     "not UTF-8"),
    # structure
    (_base_inherit('[platform]\ncolour = 3\n'), "platform.colour", "unknown parameter"),
    (_base_inherit('[spaceship]\nmass = 3\n'), "spaceship", "unknown parameter group"),
    (_base_inherit('platform = 3\n'), "platform", "must be a table"),
    (_base_inherit('[platform]\nstiffness = [[1.0, 2.0], [3.0]]\n'), "platform.stiffness",
     "expected"),
    (_base_inherit('[platform]\nmass = { value = 30.0, unit = "lb" }\n'), "platform.mass",
     "declared unit"),
    (_base_inherit('[platform]\nmass = { value = 30.0, colour = "red" }\n'), "platform.mass",
     "entry table"),
    ('inherits = 5\n', "inherits", "must be a file name"),
    ('inherits = "exp.toml"\n', "inherits", "circular"),
    ('inherits = "nothere.toml"\n', "nothere.toml", "file not found"),
    (_base_inherit('[platform\nmass = 3\n'), "exp.toml", "invalid TOML"),
    # experiment-level mistakes, checked by repro params too
    (_experiment(_EXP.replace("2.0", "1e9")), "experiment.duration", "600"),
    (_experiment(_EXP.replace("2.0", '"2"')), "experiment.duration", "positive number"),
    (_experiment(_EXP.replace("2.0", "nan")), "experiment.duration", "finite"),
    (_experiment(_EXP.replace("2.0", "-2.0")), "experiment.duration", "positive number"),
    (_experiment(_EXP.replace('unit = "s"', 'unit = "ms"')), "experiment.duration", "unit"),
    (_experiment(_EXP.replace("figure = 7", 'figure = "7"')), "experiment.figure", "integer"),
    (_experiment(_EXP + "colour = 1\n"), "experiment.colour", "unknown key"),
    (_experiment(_EXP.replace('"T1-fast"', '"T9"')), "experiment.trajectory",
     "unknown trajectory"),
    (_experiment(_EXP.replace('title = "t"', "title = 5")), "experiment.title", "string"),
    (_experiment(runs=""), "runs", "at least one"),
    (_base_inherit("runs = 5\n" + _EXP), "runs", "at least one"),
    (_base_inherit(_RUN), "experiment", "missing [experiment]"),
    (_experiment(runs=_RUN.replace('label = "a"\n', "")), "runs[0].label", "missing"),
    (_experiment(runs=_RUN.replace('"pd"', '"mpc"')), "runs[0].damper", "unknown controller"),
    (_experiment(runs=_RUN.replace("kdp = 1.0", "kdp = nan")), "runs[0].kdp", "finite"),
    (_experiment(runs=_RUN.replace("kdp = 1.0", "kdp = inf")), "runs[0].kdp", "finite"),
    (_experiment(runs=_RUN.replace("kdp = 1.0", "kdp = -1.0")), "runs[0].kdp", ">= 0"),
    (_experiment(runs=_RUN.replace("kdp = 1.0", 'kdp = "1"')), "runs[0].kdp", "number"),
    (_experiment(runs=_RUN + f"seed = {2**40}\n"), "runs[0].seed", str(MAX_SEED)),
    (_experiment(runs=_RUN + "seed = -3\n"), "runs[0].seed", "integer"),
    (_experiment(runs=_RUN + 'trajectory = "T3"\n'), "runs[0].trajectory",
     "unknown trajectory"),
    (_experiment(runs=_RUN + "colour = 1\n"), "runs[0].colour", "unknown key"),
    (_experiment(runs=_RUN + "source = 5\n"), "runs[0].source", "string"),
    (_experiment(runs=_RUN + _RUN), "runs", "unique"),
]


@pytest.mark.parametrize("content, key, words", BAD_FILES,
                         ids=[f"{i}-{k}" for i, (_, k, _w) in enumerate(BAD_FILES)])
def test_bad_parameter_files_give_one_line_naming_file_and_key(tmp_path, content, key, words):
    (tmp_path / "base.toml").write_bytes(BASE_FILE.read_bytes())
    path = tmp_path / "exp.toml"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(ParamsError) as info:
        check_file(path)
    msg = str(info.value)
    assert "\n" not in msg and key in msg and words in msg and ".toml" in msg, msg
    result = invoke("params", path)
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert result.output.strip().splitlines() == [f"error: {msg}"]


def test_the_good_files_still_load():
    """The bounds leave every shipped file valid (the parametrised cases are mistakes only)."""
    for name in ("fig7", "fig8", "fig9", "fig10"):
        exp = load_experiment(name)
        assert exp.runs and load_params(exp.path).to_dict() == exp.params.to_dict()
    assert invoke("params", REPO / "experiments" / "fig7.toml").exit_code == 0


# ---------------------------------------------------------------------------------------------
# 3. Command-line values, unwritable paths, failed runs

#: (argv, words of the error line): every one must exit 2 with one error line, no traceback.
BAD_LINES = [
    (["simulate", "--duration", "nan"], "--duration"),
    (["simulate", "--duration", "inf"], "--duration"),
    (["simulate", "--duration", "-inf"], "--duration"),
    (["simulate", "--duration", "1e9"], "--duration"),
    (["simulate", "--duration", "0"], "--duration"),
    (["simulate", "--kdp", "nan"], "--kdp"),
    (["simulate", "--kdp", "inf"], "--kdp"),
    (["simulate", "--kdv", "-1"], "--kdv"),
    (["simulate", "--kdv", "1e300"], "--kdv"),
    (["simulate", "--trajectory", "T9"], "--trajectory"),
    (["simulate", "--damper", "mpc"], "--damper"),
    (["bench", "--substeps", "1000000000"], "--substeps"),
    (["bench", "--runs", "1000000000"], "--runs"),
    (["bench", "--runs", "nan"], "--runs"),
    (["run", "fig7", "-j", "100000"], "--jobs"),
    (["run", "fig7", "-j", "0"], "--jobs"),
    (["run", "no-such-experiment"], "unknown experiment"),
    (["identify-signs", "--pulse-scale", "nan"], "--pulse-scale"),
    (["identify-signs", "--pulse-scale", "inf"], "--pulse-scale"),
    (["identify-signs", "--pulse-scale", "0"], "--pulse-scale"),
    (["identify-signs", "--pulse-scale", "1e9"], "torque limit"),
    (["placement", "--seed", str(2**40)], "--seed"),
    (["placement", "--seed", "-1"], "--seed"),
    (["placement", "--samples", str(10**12)], "--samples"),
    (["sweep", "pd-gains", "--kdp-range", "nan", "10"], "--kdp-range"),
    (["sweep", "pd-gains", "--kdp-range", "1", "inf"], "--kdp-range"),
    (["sweep", "pd-gains", "--kdp-range", "1e-300", "1e300"], "--kdp-range"),
    (["sweep", "pd-gains", "--kdv-range", "-1", "10"], "--kdv-range"),
    (["sweep", "pd-gains", "--kdv-range", "10", "nan"], "--kdv-range"),
    (["sweep", "pd-gains", "--per-decade", "1000000"], "--per-decade"),
    (["sweep", "pd-gains", "--duration", "nan"], "--duration"),
    (["sweep", "pd-gains", "--duration", "1e12"], "--duration"),
    (["sweep", "pd-gains", "-j", "100000"], "--jobs"),
    (["montecarlo", "--samples", str(10**12)], "--samples"),
    (["montecarlo", "--seed", str(2**33)], "--seed"),
    (["montecarlo", "--kdp", "nan", "--kdv", "1"], "--kdp"),
    (["montecarlo", "--kdv", "inf", "--kdp", "1"], "--kdv"),
    (["montecarlo", "--duration", "inf"], "--duration"),
    (["sensitivity", "--duration", "nan"], "--duration"),
    (["sensitivity", "--duration", "-5"], "--duration"),
    (["bench-sweep", "--duration", "inf"], "--duration"),
    (["bench-sweep", "--points", "1000000"], "--points"),
    (["bench-sweep", "--repeats", "1000000"], "--repeats"),
    (["bench-sweep", "-w", "100000"], "--workers"),
    (["compare", "11", "x.csv"], "FIGURE"),
    (["compare", "8", "no/such.csv"], "CSV_FILES"),
    (["params", "no/such/file.toml"], "file not found"),
]


@pytest.mark.parametrize("argv, words", BAD_LINES, ids=[" ".join(a) for a, _ in BAD_LINES])
def test_bad_command_lines_exit_2_with_one_error_line(argv, words):
    result = invoke(*argv)
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    errors = error_lines(result.output)
    assert len(errors) == 1 and words in errors[0], result.output


@pytest.fixture
def figure_store(tmp_path):  # noqa: ANN201
    store = RunStore(tmp_path / "data")
    syn.store_figure_runs(store)
    return store


def _good_csv(tmp_path: Path) -> Path:
    path = tmp_path / "fig8_a_nn.csv"
    t = np.linspace(0.2, 7.8, 100)
    path.write_text("t_s,value_mm\n" + "".join(f"{a},{0.1 * np.sin(a)}\n" for a in t))
    return path


def _enospc_on_fsync(monkeypatch) -> None:  # noqa: ANN001
    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(fileio.os, "fsync", full)


def _read_only(monkeypatch) -> None:  # noqa: ANN001
    real_open = open

    def ro_open(file, mode="r", *args, **kwargs):  # noqa: ANN001, ANN202
        if any(c in mode for c in "wxa+"):
            raise OSError(errno.EROFS, "Read-only file system", str(file))
        return real_open(file, mode, *args, **kwargs)
    monkeypatch.setattr(fileio, "open", ro_open, raising=False)


#: (the failure, the command): each must exit 2 naming the path, and leave no file behind.
OS_ERRORS = [
    ("not-a-directory", "report"), ("full-disk", "report"), ("read-only", "report"),
    ("not-a-directory", "compare"), ("full-disk", "compare"), ("read-only", "compare"),
    ("full-disk", "run"), ("read-only", "run"),
]


@pytest.mark.parametrize("failure, command", OS_ERRORS)
def test_unwritable_paths_exit_2_naming_the_path_and_leave_nothing(
        tmp_path, figure_store, monkeypatch, failure, command):
    out = tmp_path / "out"
    out.mkdir()
    base = out
    if failure == "not-a-directory":
        (out / "file").write_text("")
        base = out / "file"
    elif failure == "full-disk":
        _enospc_on_fsync(monkeypatch)
    else:
        _read_only(monkeypatch)
    before = {p.name for p in out.iterdir()}
    if command == "report":
        target = base / "REPORT.md"
        argv = ["report", "--data-dir", figure_store.root, "--fig-dir", tmp_path / "figs",
                "--out", target]
    elif command == "compare":
        target = base / "figs"
        argv = ["compare", "8", _good_csv(tmp_path), "--data-dir", figure_store.root,
                "--fig-dir", target]
    else:
        target = base / "store"
        exp = tmp_path / "tiny.toml"
        exp.write_text(_experiment(_EXP.replace("2.0", "0.25")))
        argv = ["run", exp, "--data-dir", target]
    result = invoke(*argv)
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    errors = error_lines(result.output)
    assert len(errors) == 1 and str(base) in errors[0], result.output
    left = {p.name for p in out.rglob("*")} - before
    assert not any(n.endswith(".tmp") for n in left) and not any(
        n.endswith((".md", ".png", ".svg", ".parquet")) for n in left), left


def test_runs_stored_as_failed_show_their_reason(tmp_path):
    store = RunStore(tmp_path)
    reason = "EstimationError: eq. 12: the arcsin argument is outside [-1, 1]"
    for name in ("fig7", "fig8", "fig9", "fig10"):  # everything repro check reads
        exp = load_experiment(name)
        for spec in exp.runs:
            store.put(run_config(exp, spec), {"t": np.zeros(0)}, status="failed",
                      reason=reason, label=spec.label)
    for argv in (["run", "fig7"], ["runs"], ["check"]):
        result = invoke(*argv, "--data-dir", tmp_path)
        # repro run shows the reasons, then says how many failed: exit 1 (issue 23)
        assert result.exit_code == (1 if argv[0] == "run" else 0), result.output
        assert "error: m2" not in result.output and "EstimationError" in result.output
        assert ("error: 3 of 3 runs failed" in result.output) == (argv[0] == "run")
    result = invoke("fig7", "--data-dir", tmp_path, "--fig-dir", tmp_path / "figs")
    assert "failed: EstimationError" in result.output


# ---------------------------------------------------------------------------------------------
# 4. repro compare

def _csv(times, values=None, header="t_s,value_mm") -> str:  # noqa: ANN001
    values = values if values is not None else [0.1 * np.sin(t) for t in times]
    return header + "\n" + "".join(f"{t},{v}\n" for t, v in zip(times, values, strict=True))


BAD_CSVS = [
    (_csv(np.linspace(100.0, 110.0, 50)), "does not overlap"),
    (_csv(np.linspace(-50.0, -40.0, 50)), "does not overlap"),
    (_csv(np.linspace(7.0, 20.0, 50)), "does not overlap"),  # a fifth of it inside
    (_csv([1.0] * 20), "constant"),
    (_csv([0.0, 0.0]), "constant"),
    (_csv([0.0, 1.0, 1.0, 2.0]), "more than once"),
    (_csv([2.0, 0.5, 2.0, 3.0, 4.0]), "more than once"),
    (_csv([0.0, 1.0], [1.0, "nan"]), "non-finite"),
    (_csv([0.0, 1.0], [1.0, "abc"]), "non-numeric"),
    (_csv([0.0]), "fewer than 2"),
    (_csv([0.0, 1.0], header="time,value"), "header"),
    ("0.0,1.0,2.0\n1.0,2.0,3.0\n", "2 columns"),
    (b"t_s,value_mm\n0.0,\xff\n1.0,2.0\n", "cannot read"),
]


@pytest.mark.parametrize("content, words", BAD_CSVS, ids=[w for _, w in BAD_CSVS])
def test_bad_digitized_curves_exit_2_with_one_line(tmp_path, figure_store, content, words):
    path = tmp_path / "fig8_a_nn.csv"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    result = invoke("compare", "8", path, "--data-dir", figure_store.root, "--fig-dir",
                    tmp_path / "figs")
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    assert result.output.strip().splitlines() == error_lines(result.output)
    assert len(error_lines(result.output)) == 1 and words in result.output
    assert path.name in result.output


# ---------------------------------------------------------------------------------------------
# 5. Sensors that clip

P = load_params()

#: (changes, the channels expected to be reported at full scale; () = none)
SENSOR_CASES = [
    ({"sensors.offset": [0.1, 0.0, 0.0]}, ("m1",)),
    ({"sensors.offset": [0.0, 0.1, 0.0]}, ("m2",)),
    ({"sensors.offset": [0.0, 0.0, 0.1]}, ("m3",)),
    ({"sensors.offset": [0.0, 0.0, -0.1]}, ("m3",)),
    ({"sensors.offset": [0.2, -0.2, 0.2]}, ("m1", "m2", "m3")),
    ({"sensors.position_full_scale": 0.01}, ("m1", "m2", "m3")),  # under the 17 mm sag
    ({"sensors.velocity_full_scale": 1e-5}, ("m_dot1", "m_dot2", "m_dot3")),  # noise alone
    ({"sensors.velocity_full_scale": 1e-5, "sensors.velocity_source": "differentiated"}, ()),
    ({"sensors.offset": [0.0, 0.1, 0.0], "sensors.adc_bits": 0}, ()),  # ideal: no clipping
    ({}, ()),
]


@pytest.mark.parametrize("changes, channels", SENSOR_CASES,
                         ids=[json.dumps(c) for c, _ in SENSOR_CASES])
def test_clipping_sensors_are_reported_never_a_silent_ok(changes, channels):
    p = P.replace(**changes)
    r = simulate(p, Hold(p.arm.rest_pose), 0.5)
    reported = [w.split()[1] for w in r.warnings]
    assert reported == list(channels), r.warnings
    for w in r.warnings:
        assert w in r.reason and "full scale" in w
    if not channels:
        assert r.reason == "" and r.status == "ok"


def test_a_stored_clipping_run_keeps_the_warning(tmp_path):
    exp = load_experiment("fig7")
    spec = exp.run("kdp8")
    config = run_config(exp, dataclasses.replace(spec, duration=0.5))
    config["params"]["sensors"]["offset"] = [0.0, 0.1, 0.0]
    outcome = execute_run(config)
    assert outcome.status == "ok" and "sensor m2 at the A/D's full scale" in outcome.reason
    stored = run_points({"clip": config}, RunStore(tmp_path)).runs["clip"]
    assert "sensor m2" in stored.metadata["reason"]
    result = invoke("runs", "--data-dir", tmp_path)
    assert "sensor m2" in result.output


def test_compare_names_its_figure_as_every_command_does(tmp_path, figure_store):
    """Issue 34 item 7: ``repro compare fig8`` (as ``repro fig8``, ``repro run fig8``) and
    ``repro compare 8`` are the same comparison; another figure is one usage line."""
    from repro.cli_common import FIGURE

    assert [FIGURE.convert(v, None, None) for v in ("fig8", "8", "Fig10", 7)] == [8, 8, 10, 7]
    outputs = []
    for name in ("fig8", "8"):
        result = invoke("compare", name, _good_csv(tmp_path), "--data-dir", figure_store.root,
                        "--fig-dir", tmp_path / name)
        assert result.exit_code == 0, result.output
        outputs.append(result.output.replace(str(tmp_path / name), "FIGS"))
    assert outputs[0] == outputs[1]
    for bad in ("fig11", "fig", "eight", "6"):
        result = invoke("compare", bad, _good_csv(tmp_path), "--data-dir", figure_store.root)
        assert result.exit_code == 2 and "Traceback" not in result.output
        assert len(error_lines(result.output)) == 1 and "fig7 .. fig10" in result.output
