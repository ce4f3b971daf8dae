"""Run files encoded by the workers (issue 25): a process pool's worker encodes its run's file
(metadata, checksums, Parquet bytes) and the client only checks and writes it. The file must be
the one the client would have written itself, byte for byte (the "finished" time and the wall
time aside), and labels, failures and bad results must be stored as before."""

from __future__ import annotations

import copy
import os
import subprocess
import sys
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest

import repro.runs.store as store
from repro.loop.execute import RunOutcome
from repro.model.params import load_params
from repro.runs.executors import (
    ProcessExecutor,
    SerialExecutor,
    TaskResult,
    _store,
    _worker_code_version,
    prefetch_points,
    run_encoded,
    run_points,
    run_task,
)
from repro.runs.store import EncodedRun, RunStore, StoreError, load, read_metadata
from repro.studies.sweep import grid_configs

#: metadata entries that legitimately differ between two stores of the same result
PER_RUN = ("finished", "wall_time", "checksum")


def _configs(kdp=(0.0, 100.0, 1.0e5), duration=0.5):
    params = load_params().replace(**{"trajectories.t1_fast_move_time": 0.2,
                                      "trajectories.t1_dwell": 0.1})
    configs = grid_configs(params, "T1-fast", duration, kdp, [0.0])
    configs["bad"] = {"params": configs["T1-fast/none"]["params"],
                      "run": dict(configs["T1-fast/none"]["run"], label="bad",
                                  trajectory="nope")}
    return configs


class _Frozen(datetime):
    @classmethod
    def now(cls, tz=None):  # noqa: ANN206
        return datetime(2026, 1, 2, 3, 4, 5, tzinfo=tz)


def test_a_worker_encoded_run_file_is_the_client_written_one_byte_for_byte(tmp_path,
                                                                            monkeypatch):
    """The same result stored through the client's own path (columns in, put_run) and through
    the worker's (run_encoded, then the client writes the bytes): the same file, every byte,
    once the clock is the same (the "finished" entry is the only one taken at store time)."""
    monkeypatch.setattr(store, "datetime", _Frozen)
    configs = _configs()
    for label, config in configs.items():
        result = run_task(config)
        old = RunStore(tmp_path / "old")
        by_client = _store(old, config, copy.deepcopy(result), label)
        encoded = run_encoded(lambda c, r=result: copy.deepcopy(r), label, config)
        assert isinstance(encoded.encoded, EncodedRun) and encoded.outcome.columns == {}
        assert encoded.outcome.status == result.outcome.status
        new = RunStore(tmp_path / "new")
        by_worker = _store(new, config, encoded, label)
        assert by_worker.path.name == by_client.path.name == f"{old.key_for(config)}.parquet"
        assert by_worker.path.read_bytes() == by_client.path.read_bytes(), label
        assert by_worker.metadata == by_client.metadata
        assert read_metadata(by_worker.path)["label"] == label


def _stored_files(root):
    out = {}
    for path in sorted(root.glob("*.parquet")):
        frame, meta = load(path)  # verified: checksums hold
        out[path.name] = (frame, {k: v for k, v in meta.items() if k not in PER_RUN})
    return out


def test_pool_runs_encoded_by_workers_match_serial_runs(tmp_path):
    """A process pool (whose workers encode the files) and the serial executor (the client
    encodes) store the same runs: ok, unstable and failed, under the same labels, with the same
    metadata but the time and wall time, and exactly the same columns."""
    configs = _configs()
    serial = run_points(configs, RunStore(tmp_path / "serial"), SerialExecutor())
    with ProcessExecutor(2) as pool:
        items = [(RunStore("unused").key_for(c), c) for c in configs.values()]
        # what the runner asks of the pool: each run comes back encoded, without its columns
        results = dict(pool.map(items, run_task, {k: "x" for k, _ in items}))
        assert all(r.encoded is not None and r.outcome.columns == {} for r in results.values())
        parallel = run_points(configs, RunStore(tmp_path / "pool"), pool)
    statuses = {label: run.status for label, run in parallel.runs.items()}
    assert statuses["bad"] == "failed" and statuses["T1-fast/kdp100000-kdv0"] == "unstable"
    assert statuses == {label: run.status for label, run in serial.runs.items()}
    a, b = _stored_files(tmp_path / "serial"), _stored_files(tmp_path / "pool")
    assert list(a) == list(b) and len(a) == len(configs)
    for name in a:
        assert a[name][1] == b[name][1], name
        assert a[name][0].equals(b[name][0]) and list(a[name][0]) == list(b[name][0]), name
        assert all(a[name][0].dtypes == "float64")


def failed_task(config):
    """Module-level (picklable) task: a run that fails with some columns."""
    outcome = RunOutcome({"t": np.arange(3.0), "theta1": np.ones(3)}, "failed", "boom", 0.5,
                         {"start_readings": [1.0, 2.0, 3.0]})
    return TaskResult(outcome, _worker_code_version(), f"test:{os.getpid()}")


def bad_column_task(config):
    outcome = RunOutcome({"t": np.arange(3.0), "not_a_signal": np.ones(3)}, "ok", "", 0.0)
    return TaskResult(outcome, _worker_code_version(), f"test:{os.getpid()}")


def test_a_point_computed_ahead_under_another_label_is_stored_under_its_claims(tmp_path):
    """A point prefetched under one label and left to its study (a failed run is not stored as
    it arrives) is stored under the label of the study that claims it, as before; its file is
    the one the client would have written from the columns."""
    config = _configs(kdp=(0.0,))["T1-fast/none"]
    store_ = RunStore(tmp_path / "pool")
    with ProcessExecutor(2) as pool:
        key = store_.key_for(config)
        assert pool.prefetch([(key, config)], task=failed_task, labels={key: "ahead"}) == 1
        report = run_points({"claim": config}, store_, pool, task=failed_task)
    run = report.runs["claim"]
    assert run.metadata["label"] == "claim" and read_metadata(run.path)["label"] == "claim"
    assert run.status == "failed" and run.reason == "boom"
    run_points({"claim": config}, RunStore(tmp_path / "serial"), task=failed_task)
    a, b = _stored_files(tmp_path / "pool"), _stored_files(tmp_path / "serial")
    assert list(a) == list(b)
    for name in a:
        assert a[name][1] == b[name][1] and a[name][0].equals(b[name][0])


def test_prefetched_runs_stored_as_they_arrive_carry_the_prefetch_label(tmp_path):
    config = _configs(kdp=(0.0,))["T1-fast/none"]
    store_ = RunStore(tmp_path)
    with ProcessExecutor(2) as pool:
        assert prefetch_points({"first": config}, store_, pool) == 1
        report = run_points({"later": config}, store_, pool)
    assert report.runs["later"].metadata["label"] == "first"  # stored as it arrived, as before
    assert read_metadata(report.runs["later"].path)["label"] == "first"


def test_a_result_the_worker_cannot_encode_is_refused_by_the_client_as_before(tmp_path):
    """A result with a column the store does not know: the worker leaves it as it is, and the
    client's store refuses it with the same error as without a pool."""
    configs = {"x": _configs(kdp=(0.0,))["T1-fast/none"]}
    with pytest.raises(StoreError, match="not_a_signal"):
        run_points(configs, RunStore(tmp_path / "serial"), task=bad_column_task)
    with ProcessExecutor(2) as pool, pytest.raises(StoreError, match="not_a_signal"):
        run_points(configs, RunStore(tmp_path / "pool"), pool, task=bad_column_task)
    assert not list((tmp_path / "pool").glob("*.parquet"))


def test_an_encoded_run_of_another_code_version_is_refused(tmp_path):
    config = _configs(kdp=(0.0,))["T1-fast/none"]
    encoded = run_encoded(failed_task, "x", config).encoded
    with pytest.raises(StoreError, match="code version"):
        RunStore(tmp_path, code="0" * 64).put_encoded(encoded)
    assert not list(tmp_path.glob("*.parquet"))


def test_a_worker_encoding_its_run_imports_pyarrow_but_not_pandas():
    """What a pool's worker imports to encode a run: the store's encoder and pyarrow, never
    pandas (about 0.1 s more a worker to start, and memory, for nothing it uses)."""
    script = ("import sys, numpy as np\n"
              "from repro.runs.task import run_encoded, TaskResult, _worker_code_version\n"
              "from repro.loop.execute import RunOutcome\n"
              "def task(config):\n"
              "    return TaskResult(RunOutcome({'t': np.arange(3.0)}, 'ok', '', 0.0),\n"
              "                      _worker_code_version(), 'w')\n"
              "r = run_encoded(task, 'x', {'run': {'label': 'x'}})\n"
              "assert r.encoded is not None and 'pyarrow' in sys.modules\n"
              "print('pandas' in sys.modules)\n")
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root),
                                                       os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         env=env, cwd=root, check=True).stdout
    assert out.strip() == "False"
