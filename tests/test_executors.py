"""Executors and the resumable runner (issue 7): serial, process pool and Dask LocalCluster give
the same stored runs; a failing point is recorded and the rest go on; a crashing worker is
isolated; a sweep killed by SIGKILL resumes without recomputing or losing finished points."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from repro.loop.execute import RunOutcome
from repro.model.params import BASE_FILE, load_params
from repro.runs.executors import (
    THREAD_ENV,
    ProcessExecutor,
    ProgressState,
    SerialExecutor,
    TaskResult,
    _worker_code_version,
    format_duration,
    make_executor,
    run_points,
    run_task,
)
from repro.runs.store import RunStore
from repro.studies.sweep import grid_configs

ROOT = Path(__file__).resolve().parents[1]


def _params():
    # a short T1-fast (motion ends at 1 s) so that 2 s runs have a residual window
    return load_params().replace(**{"trajectories.t1_fast_move_time": 0.4,
                                    "trajectories.t1_dwell": 0.2})


def _configs(kdp=(0.0, 100.0, 1.0e5), duration=1.0, with_bad=True):
    configs = grid_configs(_params(), "T1-fast", duration, kdp, [0.0])
    if with_bad:
        bad = {"params": configs["T1-fast/none"]["params"],
               "run": dict(configs["T1-fast/none"]["run"], label="bad", trajectory="nope")}
        configs["bad"] = bad
    return configs


def _fake(config, code=None):
    """A task that does not simulate: 3 samples, ok."""
    outcome = RunOutcome({"t": np.arange(3.0)}, "ok", "", 0.0)
    return TaskResult(outcome, code or _worker_code_version(), f"test:{os.getpid()}")


def crash_task(config):
    """Module-level (picklable by reference) task: the worker dies on the point labelled
    'crash', as a segfault in the simulator would kill it."""
    if config["run"]["label"] == "crash":
        os._exit(3)
    return _fake(config)


def stale_task(config):
    return _fake(config, code="0" * 64)


def _frames(report):
    return {k: s.to_pandas() for k, s in report.runs.items()}


def test_serial_and_process_pool_store_identical_runs_and_record_failures(tmp_path):
    configs = _configs()
    serial = run_points(configs, RunStore(tmp_path / "a"), SerialExecutor())
    with ProcessExecutor(2) as pool:
        parallel = run_points(configs, RunStore(tmp_path / "b"), pool)
    assert sorted(serial.computed) == sorted(parallel.computed) == sorted(configs)
    for report in (serial, parallel):
        status = {k: s.status for k, s in report.runs.items()}
        assert status["T1-fast/kdp0-kdv0"] == "ok" and status["bad"] == "failed"
        assert status["T1-fast/kdp100000-kdv0"] == "unstable"  # stopped early, not crashed
        assert report.failed == ["bad"]
        reason = report.runs["bad"].metadata["reason"]
        assert "nope" in reason and "ValueError" in reason
    a, b = _frames(serial), _frames(parallel)
    for k in configs:
        assert a[k].equals(b[k]), k  # deterministic: same config, same numbers
    assert len(a["T1-fast/kdp100000-kdv0"]) < len(a["T1-fast/kdp0-kdv0"])


def test_stored_points_are_reused_and_failed_ones_retried_on_request(tmp_path):
    configs = _configs(kdp=(0.0,))
    store = RunStore(tmp_path)
    first = run_points(configs, store)
    assert sorted(first.computed) == sorted(configs)
    again = run_points(configs, store)
    assert again.computed == [] and sorted(again.cached) == sorted(configs)
    assert again.failed == ["bad"]  # still reported
    retry = run_points(configs, store, retry_failed=True)
    assert retry.computed == ["bad"]
    forced = run_points(configs, store, force=True)
    assert sorted(forced.computed) == sorted(configs)


def test_identical_configs_under_two_labels_are_computed_once(tmp_path):
    configs = _configs(kdp=(0.0,), with_bad=False)
    configs["alias"] = configs["T1-fast/none"]
    report = run_points(configs, RunStore(tmp_path), task=_fake)
    assert report.runs["alias"].path == report.runs["T1-fast/none"].path
    assert len(list(tmp_path.glob("*.parquet"))) == len(configs) - 1


def _with_crash():
    """Four stable points and one whose worker dies (crash_task's label 'crash')."""
    configs = _configs(kdp=(0.0, 1.0, 2.0, 3.0), with_bad=False)
    configs["crash"] = {**configs["T1-fast/kdp1-kdv0"],
                        "run": {**configs["T1-fast/kdp1-kdv0"]["run"], "label": "crash"}}
    return configs


def test_a_crashing_worker_fails_only_its_point(tmp_path):
    configs = _with_crash()
    with ProcessExecutor(2) as pool:
        report = run_points(configs, RunStore(tmp_path), pool, task=crash_task)
    assert report.failed == ["crash"]
    assert "worker process died" in report.runs["crash"].metadata["reason"]
    assert all(report.runs[k].status == "ok" for k in configs if k != "crash")
    assert not report.lost


def marking_task(config):
    """A task that leaves one file per call in the directory the config names (so the test
    can count how often each point was computed, in whichever process)."""
    marks = Path(config["run"]["marks"])
    label = config["run"]["label"]
    (marks / f"{label}.{os.getpid()}.{time.monotonic_ns()}").write_text("")
    return crash_task(config)


def _marked(configs, marks):
    return {k: {**c, "run": {**c["run"], "marks": str(marks)}} for k, c in configs.items()}


def test_prefetched_points_are_computed_once_and_taken_by_the_runner(tmp_path):
    """Points handed to the pool ahead of their study are computed there once; the runner
    that asks for them later stores their results instead of computing them again. Stored
    points are not handed over, and a point prefetched for another task is not taken."""
    from repro.runs.executors import prefetch_points

    marks = tmp_path / "marks"
    marks.mkdir()
    configs = _marked(_configs(kdp=(0.0, 1.0, 2.0, 3.0), with_bad=False), marks)
    labels = sorted(c["run"]["label"] for c in configs.values())
    store = RunStore(tmp_path / "store")
    first = dict(list(configs.items())[:1])
    run_points(first, store, task=marking_task)  # stored before: not handed over
    assert not SerialExecutor().prefetches
    with ProcessExecutor(2) as pool:
        assert pool.prefetches
        # the default task (real runs): not what the runner below asks for, so not taken
        assert prefetch_points(configs, store, pool) == len(configs) - 1 == pool.unclaimed()
        other = RunStore(tmp_path / "other")
        assert pool.prefetch([(other.key_for(c), c) for c in configs.values()],
                             task=marking_task) == len(configs)
        report = run_points(configs, other, pool, task=marking_task)
        assert pool.unclaimed() == len(configs) - 1  # only the run_task points are left
    assert sorted(report.computed) == sorted(configs)
    assert all(run.status == "ok" for run in report.runs.values())
    computed = sorted(m.name.split(".")[0] for m in marks.iterdir())
    # once for the first store's point, once each for the other store
    assert computed == sorted([*labels, first[next(iter(first))]["run"]["label"]])


def test_a_broken_pool_computes_prefetched_points_again_in_their_turn(tmp_path):
    """A worker that dies breaks the pool and every prefetched point in it: those are
    computed again when their study asks for them; only the crashing point is recorded as
    failed."""
    configs = _with_crash()
    store = RunStore(tmp_path)
    with ProcessExecutor(2) as pool:
        items = [(store.key_for(c), c) for c in configs.values()]
        assert pool.prefetch(items, task=crash_task) == len(configs)
        assert pool.prefetch(items, task=crash_task) == 0  # each point once
        report = run_points(configs, store, pool, task=crash_task)
        assert pool.unclaimed() == 0
    assert report.failed == ["crash"]
    assert "worker process died" in report.runs["crash"].metadata["reason"]
    assert all(report.runs[k].status == "ok" for k in configs if k != "crash")
    assert not report.lost


def test_results_of_another_code_version_are_refused(tmp_path):
    configs = _configs(kdp=(0.0,), with_bad=False)
    report = run_points(configs, RunStore(tmp_path), task=stale_task)
    assert set(report.lost) == set(configs) and not report.runs
    assert "another code version" in next(iter(report.lost.values()))
    assert not list(tmp_path.glob("*.parquet"))


def test_progress_counts_and_eta():
    s = ProgressState(total=10, done=4, cached=2, failed=1, unstable=2, elapsed=4.0)
    assert s.rate == pytest.approx(0.5) and s.eta == pytest.approx(12.0)
    text = s.format()
    assert text.startswith("4/10 points (2 stored before)") and "1 failed" in text
    assert "2 unstable" in text and "ETA 0:12" in text
    assert ProgressState(total=3).format().endswith("ETA ?")
    assert format_duration(3725) == "1:02:05"


def test_progress_callback_sees_every_point(tmp_path):
    seen = []
    configs = _configs(kdp=(0.0, 1.0), with_bad=False)
    run_points(configs, RunStore(tmp_path), task=_fake,  # the lookups' phase aside
               progress=lambda st: st.phase or seen.append((st.done, st.total, st.message)))
    assert [d for d, _, _ in seen] == list(range(len(configs) + 1))
    assert all(t == len(configs) for _, t, _ in seen)


def test_make_executor():
    assert isinstance(make_executor(1), SerialExecutor)
    pool = make_executor(3)
    assert isinstance(pool, ProcessExecutor) and pool.workers == 3
    pool.close()


def test_process_pool_workers_are_single_threaded():
    # the client's own setting before the pool (another test in this process may have set it)
    parent_omp = os.environ.get("OMP_NUM_THREADS")
    with ProcessExecutor(2) as pool:
        results = list(pool.map([("a", {}), ("b", {})], task=env_task))
    for _, env in results:
        assert all(env[k] == "1" for k in THREAD_ENV)
    assert os.environ.get("OMP_NUM_THREADS") == parent_omp  # restored in the client


_PARENT_OMP = os.environ.get("OMP_NUM_THREADS")


def loaded_task(config):
    """What a worker had loaded before its first point: the simulation, by the fork server."""
    return {"loaded": "repro.loop.execute" in sys.modules and "exudyn" in sys.modules,
            "probe": os.environ.get("REPRO_TEST_PROBE")}


def test_a_pools_workers_start_warm_with_the_clients_environment(monkeypatch):
    """Workers forked from the fork server have the simulation loaded before any point (its
    preload's warm-up run), and see the client's environment at their pool's start, though
    the server started earlier with another (a first pool here starts it, if none did)."""
    with ProcessExecutor(1) as pool:
        list(pool.map([("a", {})], task=loaded_task))
    monkeypatch.setenv("REPRO_TEST_PROBE", "set after the server started")
    with ProcessExecutor(2) as pool:
        results = list(pool.map([("a", {}), ("b", {})], task=loaded_task))
    assert [r for _, r in results] == [
        {"loaded": True, "probe": "set after the server started"}] * 2


def test_a_worker_knows_its_client_through_a_fork_server():
    """The watchdog's test: the client is the parent (a spawned worker) or the parent's parent
    (a worker forked by the client's fork server); any other process is not."""
    from repro.runs.task import _parent_of, _started_by

    assert _parent_of(os.getpid()) == os.getppid()
    assert _started_by(os.getppid())                       # this process's parent
    assert _started_by(_parent_of(os.getppid()))           # and its parent's parent
    assert not _started_by(os.getpid())                    # not itself
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        assert not _started_by(child.pid)                  # nor a process it started
    finally:
        child.kill()
        child.wait()
    assert _parent_of(2 ** 22 + 12345) is None             # no such process


def env_task(config):
    return {k: os.environ.get(k) for k in THREAD_ENV}


# ---------------------------------------------------------------------------------------------
# Dask


def test_dask_local_cluster_stores_the_same_runs(tmp_path):
    distributed = pytest.importorskip(
        "distributed", reason="dask[distributed] is not installed (pip install -e '.[dask]')")
    from repro.runs.executors import DaskExecutor

    configs = _configs(kdp=(0.0, 1.0e5))
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=None)
    try:
        with DaskExecutor(cluster.scheduler_address) as dask:
            assert dask.workers == 2 and not dask.notes
            threads = {w["nthreads"] for w in dask.client.scheduler_info()["workers"].values()}
            assert threads == {1}
            env = dask.client.run(lambda: os.environ.get("OMP_NUM_THREADS"))
            assert set(env.values()) == {"1"}
            report = run_points(configs, RunStore(tmp_path / "dask"), dask)
    finally:
        cluster.close()
    serial = run_points(configs, RunStore(tmp_path / "serial"))
    assert sorted(report.computed) == sorted(configs) and report.failed == ["bad"]
    assert report.runs["T1-fast/kdp100000-kdv0"].status == "unstable"
    for k in configs:
        assert report.runs[k].to_pandas().equals(serial.runs[k].to_pandas()), k


# ---------------------------------------------------------------------------------------------
# Resume after SIGKILL


SWEEP_STUDY = f'''params = "{BASE_FILE}"
[sweep]
trajectories = ["T1-fast"]
kdp_min = 1.0
kdp_max = 1000.0
kdv_min = 10.0
kdv_max = 10.0
per_decade = 2
include_zero = true
tracking_tolerance = 1.5
[sweep.duration]
T1-fast = 1.0
'''


def test_sweep_killed_mid_way_resumes_without_recomputing(tmp_path):
    from repro.studies.sweep import load_sweep_spec, pd_gain_sweep

    study = tmp_path / "sweep.toml"
    study.write_text(SWEEP_STUDY)
    data = tmp_path / "data"
    total = load_sweep_spec(study).points
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    code = "from repro.cli_studies import sweep_group; sweep_group()"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "pd-gains", "--study", str(study), "--jobs", "2",
         "--data-dir", str(data), "--fig-dir", str(tmp_path / "figs")],
        cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if len(list(data.glob("*.parquet"))) >= 4:
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the sweep finished before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its worker processes
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    before = {p.name: p.stat().st_mtime_ns for p in data.glob("*.parquet")}
    assert 0 < len(before) < total
    report = pd_gain_sweep(load_sweep_spec(study), RunStore(data), SerialExecutor()).report
    # nothing finished was recomputed or lost, everything else was computed once
    assert len(report.cached) == len(before)
    assert len(report.computed) == total - len(before)
    after = {p.name: p.stat().st_mtime_ns for p in data.glob("*.parquet")}
    assert all(after[name] == mtime for name, mtime in before.items())
    assert len(after) == total
    # an interrupted write leaves at most hidden temporary files, never a partial run file
    assert all(p.name.startswith(".") for p in data.iterdir()
               if p.is_file() and p.suffix != ".parquet")


def test_run_task_reports_its_code_version():
    cfg = _configs(kdp=(0.0,), with_bad=False)["T1-fast/none"]
    result = run_task(cfg)
    assert result.code_version == RunStore("unused").code_version
    assert result.outcome.status == "ok"


def _pid_and_file(path: str) -> int:
    """A side job: writes a file, returns the process it ran in."""
    Path(path).write_text("written by a side job\n")
    return os.getpid()


def _failing_job() -> None:
    raise LookupError("fig8: run 'nn' is not stored")


def test_a_side_job_runs_beside_the_points_and_hands_back_its_result_or_error(tmp_path):
    """The pipeline's studies that simulate nothing (placement, the animation) run as side
    jobs: serially in this process, on a pool worker with a process pool, and a failure
    reaches whoever waits for the result with its own type and message."""
    with SerialExecutor() as serial:
        job = serial.side_job(_pid_and_file, str(tmp_path / "a"))
        assert not (tmp_path / "a").exists()  # in its turn: when its result is asked for
        assert job.result() == os.getpid() and (tmp_path / "a").exists()
        failing = serial.side_job(_failing_job)
        for _ in range(2):  # the same error every time it is asked
            with pytest.raises(LookupError, match="not stored"):
                failing.result()
    with ProcessExecutor(2) as pool:
        job = pool.side_job(_pid_and_file, str(tmp_path / "b"))
        # points computed meanwhile are not held up by it for long: a worker is free
        report = run_points(_configs(kdp=(0.0,), with_bad=False), RunStore(tmp_path / "s"),
                            pool, force=True, task=_fake)
        assert job.result(timeout=60) != os.getpid()
        assert (tmp_path / "b").read_text().startswith("written")
        assert len(report.runs) == len(_configs(kdp=(0.0,), with_bad=False))
        with pytest.raises(LookupError, match="not stored"):
            pool.side_job(_failing_job).result(timeout=60)


def test_a_cached_study_says_where_it_is_at_least_every_2_s(tmp_path, monkeypatch):
    """Issue 34 item 7: a study whose runs are all stored spends its time reading them; its
    progress line still comes at least every 2 s of that work. A fake clock: each lookup of a
    stored run takes 0.3 s, 40 of them 12 s."""
    import click

    from repro import cli_common
    from repro.runs import executors
    from repro.runs.store import RunStore as Store

    configs = _configs(kdp=tuple(float(k) for k in range(40)), with_bad=False)
    store = Store(tmp_path)
    run_points(configs, store, task=_fake)  # stored now: the next pass only reads
    now = [0.0]
    get = Store.get

    def slow_get(self, config, chash=None):  # noqa: ANN001, ANN202
        now[0] += 0.3
        return get(self, config, chash)

    printed = []
    monkeypatch.setattr(Store, "get", slow_get)
    monkeypatch.setattr(executors, "_clock", lambda: now[0])
    monkeypatch.setattr(cli_common.click, "echo",
                        lambda text, **kw: printed.append((now[0], click.unstyle(text))))
    progress = cli_common.StudyProgress("study", clock=lambda: now[0])
    progress.tty = False  # a log: throttled lines, not one rewritten in place
    report = run_points(configs, store, task=_fake, progress=progress)
    assert len(report.cached) == len(configs) and now[0] == pytest.approx(0.3 * len(configs))
    times = [0.0] + [t for t, _ in printed]
    assert max(b - a for a, b in zip(times, times[1:], strict=False)) <= 2.0, printed
    assert now[0] - times[-1] <= 2.0
    reading = [text for _, text in printed if "looking up stored runs" in text]
    assert reading and reading[0].startswith("study: looking up stored runs: ")
    assert printed[-1][1].startswith(f"study: {len(configs)}/{len(configs)} points")
