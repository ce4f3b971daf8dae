"""No writer can hurt the machine or the wrong file, and bad input is refused before any work
(issue 34): each case ends with one ``error:`` line and a non-zero exit, checked by making the
work itself fail if it is ever reached."""

from __future__ import annotations

import os
import shutil
import stat
from pathlib import Path

import pytest
from click.testing import CliRunner

import repro.fileio as fileio
from repro.cli import main
from repro.model.params import BASE_FILE, ParamsError

REPO = Path(__file__).resolve().parent.parent


def invoke(*args: object):  # noqa: ANN201 - click's Result
    return CliRunner().invoke(main, [str(a) for a in args])


def error_lines(output: str) -> list[str]:
    return [line for line in output.splitlines() if line.lower().startswith("error")]


def one_error(result, *words: str, code: int = 2) -> str:  # noqa: ANN001
    """The single error line of a failed command, checked for ``words`` and ``code``."""
    assert result.exit_code == code, result.output
    assert "Traceback" not in result.output
    errors = error_lines(result.output)
    assert len(errors) == 1, result.output
    assert all(w in errors[0] for w in words), errors[0]
    return errors[0]


class Reached(AssertionError):
    """The work a refused input must never reach was reached."""


def never(*_args: object, **_kwargs: object) -> None:
    raise Reached("the work started before the input was refused")


# ---------------------------------------------------------------------------------------------
# 1. Write targets: a regular file or nothing, links written through, bounded size to read


def test_a_device_target_is_refused_without_reading_it():
    # /dev/full reads as endless zeros: before, glossary --write read it to its end (23.8 GB)
    one_error(invoke("glossary", "--write", "/dev/full"), "/dev/full", "character device")
    with pytest.raises(OSError, match="character device"):
        fileio.atomic_write_text("/dev/full", "x")
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)  # still the device, not a file


@pytest.mark.parametrize("kind", ["fifo", "directory", "dangling link", "too large"])
def test_other_bad_targets_are_refused_and_left_alone(tmp_path, kind):
    target = tmp_path / "README.md"
    if kind == "fifo":
        os.mkfifo(target)
        words = ("FIFO",)
    elif kind == "directory":
        target.mkdir()
        words = ("directory",)
    elif kind == "dangling link":
        target.symlink_to(tmp_path / "nothing.md")
        words = ("link to a missing file",)
    else:
        target.write_bytes(b"x" * (fileio.MAX_REWRITE_BYTES + 1))
        words = (f"{fileio.MAX_REWRITE_BYTES + 1} bytes",)
    before = os.lstat(target)
    with pytest.raises(OSError) as info:
        fileio.read_for_rewrite(target)
    assert all(w in str(info.value) for w in words)
    if kind != "too large":
        with pytest.raises(OSError):
            fileio.atomic_write_text(target, "x")
    after = os.lstat(target)
    assert (after.st_mode, after.st_ino, after.st_size) == (
        before.st_mode, before.st_ino, before.st_size)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["README.md"]  # no .tmp left


def test_a_symlinked_readme_stays_a_link_and_its_target_is_written(tmp_path):
    real = tmp_path / "docs" / "real.md"
    real.parent.mkdir()
    shutil.copyfile(REPO / "README.md", real)
    link = tmp_path / "README.md"
    link.symlink_to(Path("docs") / "real.md")  # relative, as a repository would hold it
    from repro.analysis.metric_registry import GLOSSARY_END, GLOSSARY_START

    text = real.read_text()  # the glossary block emptied: stale
    head, rest = text.split(GLOSSARY_START)
    real.write_text(head + GLOSSARY_START + "\n" + GLOSSARY_END + rest.split(GLOSSARY_END)[1])
    result = invoke("glossary", "--write", link)
    assert result.exit_code == 0, result.output
    assert link.is_symlink() and os.readlink(link) == os.path.join("docs", "real.md")
    assert real.read_text() == (REPO / "README.md").read_text()
    assert str(real) in result.output  # says which file it wrote


def test_atomic_write_through_a_link_replaces_only_the_target(tmp_path):
    real = tmp_path / "a.txt"
    real.write_text("old")
    os.chmod(real, 0o640)
    link = tmp_path / "b.txt"
    link.symlink_to(real)
    assert fileio.atomic_write_text(link, "new") == real
    assert link.is_symlink() and real.read_text() == "new"
    assert stat.S_IMODE(real.stat().st_mode) == 0o640
    assert fileio.atomic_write_text(tmp_path / "c.txt", "fresh") == tmp_path / "c.txt"


# ---------------------------------------------------------------------------------------------
# 2. resonance --write writes the parameter file the study read


def _resonance_study_file(tmp_path: Path, params_body: str) -> tuple[Path, Path]:
    plant = tmp_path / "plant.toml"
    plant.write_text(params_body)
    study = tmp_path / "study.toml"
    text = (REPO / "experiments" / "resonance.toml").read_text()
    study.write_text(text.replace('params = "base.toml"', 'params = "plant.toml"'))
    return study, plant


def _fake_study(spec):  # noqa: ANN001, ANN202
    """What the CLI reads of a study when the tables and lines are patched out: the rest
    pose's identified modes (Hz, -)."""
    from repro.identify.modes import Mode
    from repro.studies.resonance import ResonanceStudy

    found = [Mode(2.0, 0.02, 2.4321), Mode(3.0, 0.03, 3.1234), Mode(3.9, 0.01, 3.9876)]
    return ResonanceStudy(spec, None, None, None, None, (found, found))


def test_resonance_write_goes_to_the_study_files_parameters(tmp_path, monkeypatch):
    import repro.figures.shapers as shapers
    import repro.studies.resonance as resonance

    base_before = BASE_FILE.read_bytes()
    study, plant = _resonance_study_file(tmp_path, BASE_FILE.read_text())
    monkeypatch.setattr(resonance, "run_resonance", _fake_study)
    monkeypatch.setattr(resonance, "resonance_lines", lambda study: [])
    monkeypatch.setattr(resonance, "write_resonance_tables", lambda study, d: [])
    monkeypatch.setattr(shapers, "draw_shapers", lambda study, d: [])
    result = invoke("resonance", "--study", study, "--write", "--data-dir", tmp_path / "d",
                    "--fig-dir", tmp_path / "f")
    assert result.exit_code == 0, result.output
    assert BASE_FILE.read_bytes() == base_before
    from repro.model.params import load_params
    tr = load_params(plant).trajectories
    assert list(tr.shaper_frequencies) == [2.4321, 3.1234, 3.9876]
    assert list(tr.shaper_damping) == [0.02, 0.03, 0.01]
    assert f"wrote {plant}" in result.output


def test_resonance_write_to_a_file_without_the_lines_is_refused_up_front(tmp_path,
                                                                          monkeypatch):
    import repro.studies.resonance as resonance

    base_before = BASE_FILE.read_bytes()
    study, plant = _resonance_study_file(tmp_path, f'inherits = "{BASE_FILE}"\n')
    monkeypatch.setattr(resonance, "run_resonance", never)
    result = invoke("resonance", "--study", study, "--write")
    one_error(result, str(plant), "trajectories.shaper_frequencies")
    assert BASE_FILE.read_bytes() == base_before
    # a read-only parameter file (the user's "do not change"): refused up front too
    shutil.copyfile(BASE_FILE, tmp_path / "ro.toml")
    os.chmod(tmp_path / "ro.toml", 0o444)
    study.write_text(study.read_text().replace('"plant.toml"', '"ro.toml"'))
    one_error(invoke("resonance", "--study", study, "--write"), "ro.toml", "read-only")


# ---------------------------------------------------------------------------------------------
# 3. contest: --add names and --damper duplicates refused before the contest runs


@pytest.mark.parametrize("argv, words", [
    (["--add", "fig8"], ["--add 'fig8'", "EXPERIMENT:LABEL"]),
    (["--add", "fig8:nosuch"], ["--add fig8:nosuch", "no run labelled 'nosuch'"]),
    (["--add", "nosuch:nn"], ["--add nosuch:nn", "unknown experiment"]),
    (["--add", ":"], ["--add ':'", "EXPERIMENT:LABEL"]),
    (["--add", "fig8:"], ["EXPERIMENT:LABEL"]),
    (["--add", "fig8:nn", "--add", "fig8:nn"], ["--add fig8:nn", "twice"]),
    (["--damper", "pd", "--damper", "pd"], ["--damper", "'pd'", "twice"]),
], ids=lambda x: " ".join(x) if isinstance(x, list) and x[0].startswith("--") else "")
def test_contest_refuses_bad_names_before_it_runs(tmp_path, monkeypatch, argv, words):
    import repro.studies.contest as contest

    monkeypatch.setattr(contest, "run_contest", never)
    result = invoke("contest", "--data-dir", tmp_path, "-j", "1", *argv)
    one_error(result, *words)


# ---------------------------------------------------------------------------------------------
# 4. Durations below one sample (1/64 s at the 64 Hz loop), refused by every command


#: Every command with a --duration (and what else it needs to parse).
DURATION_COMMANDS = [["simulate"], ["bench", "--sweep"], ["sweep", "pd-gains"], ["montecarlo"],
                     ["sensitivity"], ["frontier"], ["bench-sweep"],
                     ["realtime", "fig7:kdp8"]]


@pytest.mark.parametrize("command", DURATION_COMMANDS, ids=" ".join)
@pytest.mark.parametrize("duration", ["0.001", "0.0078", "1e-300"])
def test_durations_below_one_sample_are_refused_everywhere(command, duration):
    one_error(invoke(*command, "--duration", duration), "--duration", "less than one sample")


def test_one_sample_is_the_shortest_duration():
    from repro.cli_common import DURATION, MIN_DURATION

    assert MIN_DURATION == 1 / 64  # s, one sample of the 64 Hz loop (base.toml)
    assert DURATION.convert("0.015625", None, None) == MIN_DURATION
    with pytest.raises(Exception, match="less than one sample"):
        DURATION.convert("0.0156", None, None)


def test_realtime_checks_the_sample_of_the_experiments_own_rate(tmp_path):
    from repro.runs.realtime import resolve_run_name
    from repro.runs.store import RunStore

    with pytest.raises(ParamsError, match="less than one sample"):
        resolve_run_name("fig7:kdp8", 0.0078, RunStore(tmp_path))


# ---------------------------------------------------------------------------------------------
# 5. A command that only reads the store needs its --data-dir to exist


@pytest.mark.parametrize("command", [["runs"], ["check"], ["report"],
                                     ["compare", "8", REPO / "README.md"],
                                     ["animate", "fig8:nn"]], ids=lambda c: str(c[0]))
def test_read_commands_refuse_a_missing_data_dir(tmp_path, command):
    missing = tmp_path / "no-such-store"
    one_error(invoke(*command, "--data-dir", missing), "--data-dir", "does not exist")
    assert not missing.exists()  # and nothing created there


def test_runs_on_an_empty_store_still_lists_nothing(tmp_path):
    result = invoke("runs", "--data-dir", tmp_path)
    assert result.exit_code == 0 and "no runs stored" in result.output


# ---------------------------------------------------------------------------------------------
# 6. A user damper's tunables and damper_args: finite, capped, what its constructor takes

USER_DAMPER = '''
import numpy as np


class Mine:
    """zero torque, one keyword"""

    uses_sign_matrix = False
    tunables = {TUNABLES}

    def __init__(self, params, sample_time, sign_matrix, reference, gain=1.0{EXTRA}):
        self.gain = gain

    def reset(self):
        pass

    def step(self, measurement, reference):
        return np.zeros(6)

    def state(self):
        return {{}}
'''


def _user_damper(tmp_path: Path, tunables: str = "{}", extra: str = "",
                 args: str = "") -> Path:
    """An experiment file with one run of a user's damper (file ``mine.py``)."""
    (tmp_path / "mine.py").write_text(USER_DAMPER.replace("{TUNABLES}", tunables)
                                      .replace("{EXTRA}", extra).replace("{{}}", "{}"))
    path = tmp_path / "exp.toml"
    path.write_text(f'inherits = "{BASE_FILE}"\n[experiment]\nfigure = 0\ntitle = "t"\n'
                    f'trajectory = "hold"\nduration = {{ value = 0.5, unit = "s", '
                    f'source = "test" }}\n[[runs]]\nlabel = "a"\ndamper = "mine.py:Mine"\n'
                    f'{args}')
    return path


def _range(rng: str) -> str:
    return f'{{"gain": {{"range": {rng}, "unit": "-", "why": "test"}}}}'


BAD_TUNABLES = [
    (_range("[1e-300, 1e300]"), "600 decades"),
    (_range("[1, float('inf')]"), "finite"),
    (_range("[1, 10**400]"), "finite"),
    (_range("[0, 10]"), "0 < low <= high"),
    (_range("[10, 1]"), "0 < low <= high"),
    (_range("[True, False]"), "two numbers"),
    ('{"nosuch": {"range": [1, 10]}}', "does not take 'nosuch'"),
    ('{"sample_time": {"range": [1, 10]}}', "does not take 'sample_time'"),
]


@pytest.mark.parametrize("tunables, words", BAD_TUNABLES, ids=[w for _, w in BAD_TUNABLES])
def test_bad_tunables_are_one_line_naming_the_file_and_key(tmp_path, monkeypatch, tunables,
                                                           words):
    import repro.runs.executors as executors

    exp = _user_damper(tmp_path, tunables)
    monkeypatch.setattr(executors, "run_points", never)
    for command in (["params", exp], ["run", exp, "--data-dir", tmp_path / "d", "-j", "1"]):
        line = one_error(invoke(*command), words)
        assert "mine.py" in line and "tunables[" in line, line


def test_the_widest_allowed_tunable_range_loads():
    from repro.control.damper_worker import MAX_TUNABLE_DECADES, _finite_range

    assert _finite_range([1e-5, 1e5], "x") == (1e-5, 1e5)
    assert MAX_TUNABLE_DECADES == 10.0
    with pytest.raises(Exception, match="10.0 decades|10 decades"):
        _finite_range([1e-5, 1.01e5], "x")


BAD_ARGS = [
    ("damper_args = { nosuch = 1.0 }\n", "", "does not take 'nosuch'"),
    ("damper_args = { sample_time = 0.1 }\n", "", "does not take 'sample_time'"),
    ("damper_args = { gain = " + "9" * 401 + " }\n", "", "finite number"),
    ("damper_args = { gain = 9007199254740993 }\n", "", "finite number"),  # 2**53 + 1
]


@pytest.mark.parametrize("args, extra, words", BAD_ARGS, ids=[w for *_, w in BAD_ARGS])
def test_bad_damper_args_are_one_line_naming_the_file_and_key(tmp_path, monkeypatch, args,
                                                              extra, words):
    import repro.runs.executors as executors

    exp = _user_damper(tmp_path, args=args, extra=extra)
    monkeypatch.setattr(executors, "run_points", never)
    line = one_error(invoke("params", exp), words)
    assert str(exp) in line and "damper_args." in line, line


def test_damper_args_a_constructor_takes_load(tmp_path):
    from repro.runs.experiment import load_experiment

    exp = load_experiment(_user_damper(tmp_path, args="damper_args = { gain = 2.5 }\n"))
    assert exp.runs[0].damper_args == (("gain", 2.5),)
    # **kwargs takes any keyword (but never one it is built with)
    exp = load_experiment(_user_damper(tmp_path, extra=", **rest",
                                       args="damper_args = { other = 1 }\n"))
    assert exp.runs[0].damper_args == (("other", 1),)
    with pytest.raises(ParamsError, match="does not take 'reference'"):
        load_experiment(_user_damper(tmp_path, extra=", **rest",
                                     args="damper_args = { reference = 1 }\n"))


def test_a_constructor_without_the_build_keywords_is_refused(tmp_path):
    from repro.runs.experiment import load_experiment

    path = _user_damper(tmp_path)
    src = (tmp_path / "mine.py").read_text()
    (tmp_path / "mine.py").write_text(src.replace("sample_time, sign_matrix, reference",
                                                  "ts, sign_matrix, reference"))
    with pytest.raises(ParamsError, match="cannot take the keyword argument sample_time"):
        load_experiment(path)


def test_the_contest_refuses_a_grid_beyond_its_cap(tmp_path, monkeypatch):
    import repro.studies.contest as contest
    from repro.studies.contest.spec import MAX_GRID_POINTS

    tun = ('{"gain": {"range": [1e-5, 1e5], "unit": "-", "why": "t"}, '
           '"k2": {"range": [1e-5, 1e5], "unit": "-", "why": "t"}}')
    _user_damper(tmp_path, tun, extra=", k2=1.0")
    study = tmp_path / "contest.toml"
    study.write_text((REPO / "experiments" / "contest.toml").read_text().replace(
        'params = "base.toml"', f'params = "{BASE_FILE}"'))
    monkeypatch.setattr(contest, "run_contest", never)
    # 10 decades at 20 a decade: 201 x 201 = 40401 points
    line = one_error(invoke("contest", "--study", study, "--damper", tmp_path / "mine.py:Mine",
                            "--per-decade", "20", "--data-dir", tmp_path / "d"),
                     "201 x", "40401 points", str(MAX_GRID_POINTS))
    assert "mine.py:Mine" in line
    # at 1 a decade the same damper is 11 x 11 = 121 points: accepted
    spec = contest.load_contest_spec(study, dampers=[f"{tmp_path / 'mine.py'}:Mine"],
                                     per_decade=1)
    assert len(spec.dampers) == 1


# ---------------------------------------------------------------------------------------------
# 7. compare: spans and paths too small to score


@pytest.fixture
def figure_store(tmp_path):  # noqa: ANN201
    import synthetic_runs as syn

    from repro.runs.store import RunStore

    store = RunStore(tmp_path / "data")
    syn.store_figure_runs(store)
    return store


def _digitized(tmp_path: Path, name: str, header: str, xs, ys) -> Path:  # noqa: ANN001
    path = tmp_path / name
    rows = "".join(f"{float(x)!r},{float(y)!r}\n" for x, y in zip(xs, ys, strict=True))
    path.write_text(header + "\n" + rows)
    return path


@pytest.mark.parametrize("figure, name, header, xs, ys, words", [
    ("8", "fig8_a_nn.csv", "t_s,value_mm", [0.0, 1e-300], [0.1, 0.2], "time span"),
    ("8", "fig8_a_nn.csv", "t_s,value_mm", [1.0, 1.2, 1.39], [0.1, 0.2, 0.1], "time span"),
    ("10", "fig10_b_desired.csv", "x_m,z_m", [0.5] * 20, [0.3] * 20, "not a path"),
    ("10", "fig10_b_desired.csv", "x_m,z_m", [0.5, 0.5 + 5e-4], [0.3, 0.3 + 5e-4],
     "not a path"),
])
def test_compare_refuses_what_cannot_be_scored(tmp_path, figure_store, figure, name, header,
                                               xs, ys, words):
    path = _digitized(tmp_path, name, header, xs, ys)
    one_error(invoke("compare", figure, path, "--data-dir", figure_store.root, "--fig-dir",
                     tmp_path / "figs"), words, name)
    assert not (tmp_path / "figs").exists()


def test_compare_scores_the_shortest_span_and_path_it_allows(tmp_path, figure_store):
    import numpy as np

    from repro.compare import MIN_PATH_EXTENT, MIN_TIME_SPAN

    t = np.linspace(1.0, 1.0 + 1.001 * MIN_TIME_SPAN, 30)
    path = _digitized(tmp_path, "fig8_a_nn.csv", "t_s,value_mm", t, 0.1 * np.sin(t))
    result = invoke("compare", "8", path, "--data-dir", figure_store.root, "--fig-dir",
                    tmp_path / "figs")
    assert result.exit_code == 0, result.output
    phi = np.linspace(0.0, np.pi, 20)
    r = 0.6 * MIN_PATH_EXTENT  # the half circle's box diagonal: hypot(2 r, r) = 1.34 mm
    path = _digitized(tmp_path, "fig10_b_desired.csv", "x_m,z_m", 0.5 + r * np.cos(phi),
                      0.3 + r * np.sin(phi))
    result = invoke("compare", "10", path, "--data-dir", figure_store.root, "--fig-dir",
                    tmp_path / "figs")
    assert result.exit_code == 0, result.output


# ---------------------------------------------------------------------------------------------
# 8. The step rule names the file and key at fault


def _chain(tmp_path: Path, mid: str, top: str = "") -> Path:
    """top.toml inherits mid.toml, which inherits base.toml."""
    (tmp_path / "mid.toml").write_text(f'inherits = "{BASE_FILE}"\n{mid}')
    path = tmp_path / "top.toml"
    path.write_text(f'inherits = "mid.toml"\n{top}')
    return path


@pytest.mark.parametrize("mid, top, key, where", [
    ("[arm]\nfriction_zone = 1e-9\n", "", "arm.friction_zone", "mid.toml"),
    ("", "[arm]\nmotor_viscous = [1e6, 1e6, 1e6, 1e6, 1e6, 1e6]\n", "arm.motor_viscous",
     "top.toml"),
    ("", "[arm]\nmotor_coulomb_positive = [1e6, 1e6, 1e6, 1e6, 1e6, 1e6]\n",
     "arm.motor_coulomb_positive", "top.toml"),
    ("[arm]\nmotor_inertia = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n", "", "arm.motor_inertia",
     "mid.toml"),
    ("[platform]\nmass = 1e-6\n", "", "platform.mass", "mid.toml"),
    ("", "[platform]\nstiffness = [1e15, 1e15, 1e15]\n", "platform.stiffness", "top.toml"),
    ("", "[arm]\nmotor_coulomb_negative = [-1e6, -1e6, -1e6, -1e6, -1e6, -1e6]\n",
     "arm.motor_coulomb_negative", "top.toml"),
    ("", "[simulation]\nsubsteps = 1\n", "simulation.substeps", "top.toml"),
])
def test_the_step_rule_blames_the_file_and_key_at_fault(tmp_path, mid, top, key, where):
    path = _chain(tmp_path, mid, top)
    line = one_error(invoke("params", path), "lambda h <= 0.75", f"at fault: {key} (")
    assert f"{key} ({tmp_path / where})" in line
    assert "base.toml, arm.friction_zone" not in line  # the old blanket blame


def test_the_step_rule_in_base_toml_alone_names_base_toml(tmp_path, monkeypatch):
    import repro.model.params as params

    monkeypatch.setattr(params, "STEP_RULE", 0.1)  # the shipped values then break it
    with pytest.raises(ParamsError, match="at fault: arm[.][a-z_]+ \\(") as info:
        params.load_params(BASE_FILE)
    assert str(BASE_FILE.resolve()) in str(info.value)


def test_a_derived_sets_step_rule_names_the_override():
    from repro.model.params import load_params, load_params_from_dict

    derived = load_params().replace(**{"arm.friction_zone": 1e-9})
    with pytest.raises(ParamsError, match="at fault: arm.friction_zone \\(in the run's"):
        load_params_from_dict(derived.to_dict())


# ---------------------------------------------------------------------------------------------
# 9. The stages' archive leaves no temporary folder behind


def _stamped(tmp_path: Path, x: int) -> Path:
    from repro.studies.cache import mark_current

    out, stamp = tmp_path / "table.csv", tmp_path / "contest.key"
    out.write_text(f"{x}\n")
    mark_current(stamp, {"params": {"x": x}}, [out])
    return stamp


def _dead_pid() -> int:
    import subprocess
    import sys

    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_a_full_disk_while_archiving_leaves_no_temporary_folder(tmp_path, monkeypatch):
    import errno

    from repro.studies.cache import ARCHIVE_DIR, archive_outputs, restore_outputs

    stamp = _stamped(tmp_path, 1)
    real = shutil.copyfile
    calls = []

    def full(src, dst, **kw):  # noqa: ANN001, ANN003, ANN202
        calls.append(dst)
        if len(calls) == 2:  # the stamp's copy, after the output's
            raise OSError(errno.ENOSPC, "No space left on device", str(dst))
        return real(src, dst, **kw)

    monkeypatch.setattr(shutil, "copyfile", full)
    with pytest.raises(OSError, match="No space"):
        archive_outputs(stamp)
    archive = tmp_path / ARCHIVE_DIR / "contest"
    assert len(calls) == 2 and list(archive.iterdir()) == []  # nothing half-kept
    monkeypatch.setattr(shutil, "copyfile", real)
    folder = archive_outputs(stamp)  # the next good run: one whole version
    assert [p.name for p in archive.iterdir()] == [folder.name]
    _stamped(tmp_path, 2)
    assert restore_outputs(stamp, {"params": {"x": 1}}) is not None
    assert (tmp_path / "table.csv").read_text() == "1\n"


def test_stale_archive_folders_go_and_a_live_writers_stays(tmp_path):
    from repro.fileio import host_name
    from repro.studies.cache import ARCHIVE_DIR, archive_outputs

    archive = tmp_path / ARCHIVE_DIR / "contest"
    archive.mkdir(parents=True)
    legacy = archive / "0123456789abcdef01234567.tmp"  # as the old code named them
    dead = archive / f"0123456789abcdef01234568.{_dead_pid()}@{host_name()}.tmp"
    live = archive / f"0123456789abcdef01234569.{os.getpid()}@{host_name()}.tmp"
    other = archive / "0123456789abcdef0123456a.1@some-other-host.tmp"  # cannot tell: kept
    for d in (legacy, dead, live, other):
        d.mkdir()
        (d / "0").write_text("partial")
    folder = archive_outputs(_stamped(tmp_path, 1))
    assert sorted(p.name for p in archive.iterdir()) == sorted([folder.name, live.name,
                                                                other.name])


# ---------------------------------------------------------------------------------------------
# 10. Every command that stores checks its folders are writable before any work

#: Commands that store runs or tables in --data-dir (and what else they need to parse).
STORING = [["run", "fig7"], ["fig7"], ["sweep", "pd-gains"], ["montecarlo"], ["sensitivity"],
           ["frontier"], ["contest"], ["units"], ["excitation"], ["resonance"],
           ["realtime", "fig7:kdp8"], ["identify-signs"], ["placement"], ["reproduce"]]


def _unwritable(tmp_path: Path, how: str, monkeypatch) -> tuple[Path, Path]:  # noqa: ANN001
    """A store path that cannot be written, and the folder the error must name. We run as
    root, whom chmod a-w does not stop: the mode bits are checked (fileio.is_read_only), and
    a read-only file system is simulated by the probe file's creation failing with EROFS."""
    import errno

    if how == "file-in-place":
        (tmp_path / "blocker").write_text("")
        return tmp_path / "blocker" / "store", tmp_path / "blocker"
    folder = tmp_path / "ro"
    folder.mkdir()
    if how == "chmod":
        folder.chmod(0o555)
        return folder / "store", folder
    real = open

    def ro_open(file, mode="r", *args, **kwargs):  # noqa: ANN001, ANN202
        if any(c in mode for c in "wxa+"):
            raise OSError(errno.EROFS, "Read-only file system", str(file))
        return real(file, mode, *args, **kwargs)

    monkeypatch.setattr(fileio, "open", ro_open, raising=False)
    return folder, folder


@pytest.mark.parametrize("how", ["file-in-place", "chmod", "read-only-fs"])
@pytest.mark.parametrize("command", STORING, ids=" ".join)
def test_storing_commands_refuse_an_unwritable_store_before_any_work(tmp_path, monkeypatch,
                                                                     command, how):
    from repro.cli import main as group

    store, named = _unwritable(tmp_path, how, monkeypatch)
    cmd = group.commands[command[0]]
    if command[0] == "sweep":
        cmd = cmd.commands[command[1]]
    monkeypatch.setattr(cmd, "callback", never)  # the command's body: never entered
    line = one_error(invoke(*command, "--data-dir", store), "--data-dir", str(named))
    assert "not a folder" in line or "read-only" in line.lower(), line
    assert not store.exists() or store == named


@pytest.mark.parametrize("command", [["fig7"], ["sweep", "pd-gains"], ["compare", "8",
                                     REPO / "README.md"], ["resonance"]],
                         ids=lambda c: " ".join(map(str, c[:2])))
def test_figure_folders_are_checked_too(tmp_path, monkeypatch, command):
    from repro.cli import main as group

    (tmp_path / "blocker").write_text("")
    cmd = group.commands[command[0]]
    if command[0] == "sweep":
        cmd = cmd.commands[command[1]]
    monkeypatch.setattr(cmd, "callback", never)
    extra = ["--data-dir", tmp_path] if command[0] == "compare" else []
    one_error(invoke(*command, *extra, "--fig-dir", tmp_path / "blocker" / "figs"),
              "--fig-dir", "not a folder")


def test_the_probe_leaves_nothing_and_accepts_a_missing_folder(tmp_path):
    assert fileio.check_writable_dir(tmp_path / "new" / "store") == tmp_path / "new" / "store"
    assert list(tmp_path.iterdir()) == []  # no folder made, no probe file left
    assert fileio.check_writable_dir(tmp_path) == tmp_path
    assert list(tmp_path.iterdir()) == []


def test_report_checks_its_target_before_reading_the_store(tmp_path, monkeypatch):
    import repro.report as report

    monkeypatch.setattr(report, "write_report", never)
    (tmp_path / "data").mkdir()
    for out, words in (("/dev/full", "character device"),
                       (tmp_path / "blocker" / "REPORT.md", "Not a directory")):
        (tmp_path / "blocker").write_text("")
        one_error(invoke("report", "--data-dir", tmp_path / "data", "--out", out), words)


def test_files_with_durations_below_one_sample_are_refused(tmp_path):
    exp = tmp_path / "exp.toml"
    exp.write_text(f'inherits = "{BASE_FILE}"\n[experiment]\nfigure = 0\ntitle = "t"\n'
                   f'trajectory = "hold"\nduration = {{ value = 0.01, unit = "s", '
                   f'source = "test" }}\n[[runs]]\nlabel = "a"\ndamper = "none"\n')
    one_error(invoke("params", exp), "experiment.duration", "less than one sample")
    study = tmp_path / "contest.toml"
    text = (REPO / "experiments" / "contest.toml").read_text().replace(
        'params = "base.toml"', f'params = "{BASE_FILE}"')
    import re

    text, n = re.subn(r"^duration = .*$", "duration = 0.01", text, count=1, flags=re.M)
    assert n == 1
    study.write_text(text)
    from repro.studies.contest import load_contest_spec

    with pytest.raises(ParamsError, match=r"conditions.*duration: 0.01 s is less than one"):
        load_contest_spec(study)
