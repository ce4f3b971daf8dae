"""The contest command's memo (repro.studies.contest.memo): the same command on the same
inputs puts back the same bytes and prints the same lines; any change of its inputs, or of an
output's bytes that the archive cannot put back, runs the contest."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

import repro.studies.contest as ct
from repro.studies.contest import memo
from tests.test_contest import TINY, _study_file, tiny_registry  # noqa: F401 (fixture)

OPTIONS = {"conditions": (), "dampers": (), "per_decade": None, "check": None}


@pytest.fixture
def spec(tmp_path):
    return ct.load_contest_spec(_study_file(tmp_path, TINY))


def _outputs(tmp_path, text="a"):
    data, figs = tmp_path / "data", tmp_path / "figs"
    data.mkdir(exist_ok=True)
    figs.mkdir(exist_ok=True)
    out = [data / "contest_readings.csv", figs / "contest.png"]
    for i, p in enumerate(out):
        p.write_text(f"{text}{i}\n")
    return data, figs, out


def test_a_kept_run_is_recalled_with_its_lines(tmp_path, spec):
    data, figs, out = _outputs(tmp_path)
    inputs = memo.command_inputs(spec, OPTIONS, data, figs)
    assert memo.recall(data, inputs) is None  # nothing kept yet
    memo.keep(data, inputs, out, ["line 1", "line 2"])
    record = memo.recall(data, inputs)
    assert record is not None and list(record.summary) == ["line 1", "line 2"]
    assert sorted(map(str, record.outputs)) == sorted(map(str, out))


def test_any_changed_input_is_a_miss(tmp_path, spec):
    data, figs, out = _outputs(tmp_path)
    inputs = memo.command_inputs(spec, OPTIONS, data, figs)
    memo.keep(data, inputs, out, ["x"])
    assert memo.recall(data, memo.command_inputs(spec, {**OPTIONS, "per_decade": 2},
                                                 data, figs)) is None
    edited = spec.__class__(**{**spec.__dict__,
                               "params": spec.params.replace(**{"nn.k2": [12.0, 12.0, 12.0]})})
    assert memo.recall(data, memo.command_inputs(edited, OPTIONS, data, figs)) is None
    assert memo.recall(data, {**inputs, "code": "another"}) is None
    assert memo.recall(data, memo.command_inputs(spec, OPTIONS, data, tmp_path)) is None
    assert memo.recall(data, inputs) is not None  # the kept version is still there


def test_an_output_rewritten_since_is_put_back_from_the_archive(tmp_path, spec):
    data, figs, out = _outputs(tmp_path, "kept")
    inputs = memo.command_inputs(spec, OPTIONS, data, figs)
    memo.keep(data, inputs, out, ["x"])
    out[0].write_text("rewritten by reproduce with other options\n")
    out[1].unlink()
    assert memo.recall(data, inputs) is not None
    assert out[0].read_text() == "kept0\n" and out[1].read_text() == "kept1\n"


def test_a_damaged_archive_is_never_replayed(tmp_path, spec):
    data, figs, out = _outputs(tmp_path, "kept")
    inputs = memo.command_inputs(spec, OPTIONS, data, figs)
    memo.keep(data, inputs, out, ["x"])
    out[0].write_text("other bytes\n")
    for f in (memo.memo_stamp(data).parent / ".stage-archive").rglob("0"):
        f.write_text("damaged\n")
    assert memo.recall(data, inputs) is None
    assert out[0].read_text() == "other bytes\n"  # nothing put back


def test_the_same_contest_command_twice_computes_once(tmp_path, tiny_registry):  # noqa: F811
    from repro.cli import main

    study = _study_file(tmp_path, TINY)
    args = ["contest", "--study", str(study), "--data-dir", str(tmp_path / "d"),
            "--fig-dir", str(tmp_path / "f"), "-j", "1", "--no-motions", "--no-check"]
    first = CliRunner().invoke(main, args)
    assert first.exit_code == 0, first.output
    written = {p: p.read_bytes() for p in (tmp_path / "d").glob("contest_*.csv")}
    assert written
    second = CliRunner().invoke(main, args)
    assert second.exit_code == 0, second.output
    assert "nothing computed or reread" in second.stderr
    assert "runs computed" not in second.stderr
    assert second.stdout == first.stdout
    assert {p: p.read_bytes() for p in written} == written
    # elsewhere (the memo misses): every run's measures recalled, no run file reread
    from repro.runs.store import RunStore

    def no_read(self, *a, **k):
        raise AssertionError("a run file was read")

    mp = pytest.MonkeyPatch()
    mp.setattr(RunStore, "get", no_read)
    try:
        other = CliRunner().invoke(main, [a if a != str(tmp_path / "f") else str(tmp_path / "g")
                                          for a in args])
    finally:
        mp.undo()
    assert other.exit_code == 0, other.output
    assert "0 runs computed" in other.stderr and other.stdout == first.stdout
    forced = CliRunner().invoke(main, [*args, "--force"])
    assert forced.exit_code == 0 and "runs computed" in forced.stderr


# ---------------------------------------------------------------------------------------------
# The measures of stored runs (repro.studies.contest.measures)


def _stored(tmp_path, label="r", level=1.0):
    import numpy as np

    from repro.runs.store import RunStore

    store = RunStore(tmp_path / "store")
    config = {"run": {"label": label, "motion_time": 1.0, "duration": 2.0},
              "params": {"x": level}}
    t = np.linspace(0.0, 2.0, 5)
    return store, config, store.put_run(config, {"t": t, "theta2": level * t}, label=label)


def test_a_measure_is_recalled_while_its_file_is_unchanged(tmp_path):
    from repro.studies.contest.measures import MeasureCache
    from repro.studies.contest.points import Measure

    store, config, run = _stored(tmp_path)
    m = Measure("ok", 0.25, 0.5, 1e-6)
    MeasureCache(store).put({"r": (run, m)})
    again = MeasureCache(store)  # read back from its file
    got = again.get(run.key, config, "r")
    assert got is not None and got[1] == m
    assert got[0].end_time == 2.0 and got[0].status == "ok" and got[0].config is config
    # its data, when asked for, is the file's, verified
    assert list(got[0].to_pandas()["theta2"]) == list(run.to_pandas()["theta2"])
    assert MeasureCache(store, enabled=False).get(run.key, config, "r") is None  # --force


def test_a_replaced_run_file_is_measured_again(tmp_path):
    import os

    from repro.studies.contest.measures import MeasureCache
    from repro.studies.contest.points import Measure

    store, config, run = _stored(tmp_path)
    MeasureCache(store).put({"r": (run, Measure("ok", 0.25, 0.5, 1e-6))})
    st = os.stat(run.path)
    os.utime(run.path, ns=(st.st_atime_ns, st.st_mtime_ns + 1))
    assert MeasureCache(store).get(run.key, config, "r") is None
    run.path.unlink()
    assert MeasureCache(store).get(run.key, config, "r") is None


def test_a_line_cut_short_by_a_kill_is_skipped(tmp_path):
    from repro.studies.contest.measures import MeasureCache
    from repro.studies.contest.points import Measure

    store, config, run = _stored(tmp_path)
    _, config2, run2 = _stored(tmp_path, "s", 2.0)
    cache = MeasureCache(store)
    cache.put({"r": (run, Measure("ok", 0.25, 0.5, 1e-6)),
               "s": (run2, Measure("ok", 0.75, 1.5, 1e-6))})
    text = cache.path.read_text()
    cache.path.write_text(text[: len(text) - 10])  # the second line cut short
    again = MeasureCache(store)
    assert again.get(run.key, config, "r")[1].vibration == 0.25
    assert again.get(run2.key, config2, "s") is None


def test_runs_measured_in_the_workers_equal_their_files_read_back(tmp_path, tiny_registry):  # noqa: F811
    """The contest's task measures a run where it is computed (measures.measured_run_task):
    on a pool of 2, its numbers equal those of the stored file read back and measured here,
    exactly, and the contest's runner takes them without reading the file."""
    import math

    from repro.identify.signs import SignMatrices
    from repro.runs.executors import ProcessExecutor
    from repro.runs.store import RunStore
    from repro.studies.contest.measures import MeasuredRun, WorkerMeasure
    from repro.studies.contest.points import measure
    from repro.studies.contest.runner import Runner

    spec = ct.load_contest_spec(_study_file(tmp_path, TINY))
    configs = dict(list(ct.first_round_configs(spec, SignMatrices()).items())[:4])
    store = RunStore(tmp_path / "data")
    with ProcessExecutor(2) as pool:
        runner = Runner(store, pool, False, False, None)
        runner.ensure(configs)
    assert runner.computed == len(configs)
    for label, config in configs.items():
        run = runner.runs[label]
        assert isinstance(run, MeasuredRun) and run._frame is None   # its file not read
        back = store.get(config)                                     # read and verified
        expected, got = measure(back), runner.measures[label]
        for a, b in zip((expected.vibration, expected.error, expected.noise_floor),
                        (got.vibration, got.error, got.noise_floor), strict=True):
            assert a == b or (math.isnan(a) and math.isnan(b))
        assert got.status == expected.status and run.end_time == back.end_time
    # the serial executor gives them too
    from repro.runs.executors import run_points
    from repro.studies.contest.measures import measured_run_task

    report = run_points(configs, RunStore(tmp_path / "serial"), task=measured_run_task)
    assert all(isinstance(report.measures[k], WorkerMeasure) for k in configs)
    assert [report.measures[k].measure for k in configs] == [runner.measures[k] for k in configs]
