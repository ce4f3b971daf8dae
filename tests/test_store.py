"""Tests of repro.runs.store: Parquet round trip with units and provenance, the cache key (config
hash + code version), atomic writes under a killed writer, and input errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import repro.provenance as provenance
import repro.runs.store as store
from repro.provenance import code_version
from repro.runs.store import (
    SIGNALS,
    RunStore,
    StoreError,
    config_hash,
    load,
    read_metadata,
)

REPO = Path(__file__).resolve().parent.parent


def config(**changes):
    c = {"experiment": "fig7", "run": {"name": "pd-8", "trajectory": "T1-fast",
                                       "controller": "pd", "kdp": 8.0, "kdv": 0.0, "seed": 3},
         "params": {"platform": {"mass": 30.0, "stiffness": np.array([5.0e4, 6.0e3, 6.0e3])},
                    "arm": {"rest_pose": np.zeros(6)}}}
    c["run"].update(changes)
    return c


def columns(n=65):
    t = np.arange(n) / 64.0
    cols = {"t": t, "theta2": np.sin(t), "u_c2": 40.0 + t, "gamma": -0.0166 + 1e-3 * np.cos(t),
            "m1": 1e-3 * t, "x_ee": 0.45 + 0 * t, "nn_weight_norm": np.linspace(1.0, 2.0, n)}
    return cols


def test_signals_are_documented_with_units():
    assert next(iter(SIGNALS)) == "t" and SIGNALS["t"] == "s"
    for i in range(1, 7):
        for name, unit in ((f"theta{i}", "rad"), (f"theta_dot{i}", "rad/s"),
                           (f"theta_des{i}", "rad"), (f"theta_dot_des{i}", "rad/s"),
                           (f"u_c{i}", "N m"), (f"u_d{i}", "N m"), (f"u{i}", "N m")):
            assert SIGNALS[name] == unit
    for name, unit in (("gamma", "m"), ("alpha", "rad"), ("beta_dot", "rad/s"), ("m3", "m"),
                       ("gamma_hat", "m"), ("alpha_dot_hat", "rad/s"), ("x_ee", "m"),
                       ("z_ee_des", "m"), ("y_ee_hat", "m"), ("nn_weight_norm", "-")):
        assert SIGNALS[name] == unit
    assert set(store.SIGNAL_DOCS) == set(SIGNALS)


def test_round_trip_of_columns_and_metadata(tmp_path):
    runs = RunStore(tmp_path, code="code-a")
    cols = columns()
    # caller's column order does not matter; the file uses SIGNALS order
    path = runs.put(config(), dict(reversed(list(cols.items()))), status="unstable",
                    reason="|alpha| > 0.1 rad at t = 0.8 s", wall_time=1.25, label="fig7/pd-8")
    assert path == runs.path_for(runs.key_for(config())) and path.parent == tmp_path
    frame = pd.read_parquet(path)  # all a user needs
    assert list(frame.columns) == [n for n in SIGNALS if n in cols]
    for name, values in cols.items():
        assert frame[name].dtype == np.float64
        np.testing.assert_array_equal(frame[name].to_numpy(), values)
    data, meta = load(path)
    pd.testing.assert_frame_equal(data, frame)
    assert meta["config"] == json.loads(store.canonical_json(config()))
    assert meta["config"]["params"]["platform"]["stiffness"] == [5.0e4, 6.0e3, 6.0e3]
    assert meta["config_hash"] == config_hash(config())
    assert meta["code_version"] == "code-a"
    assert meta["status"] == "unstable" and meta["reason"].startswith("|alpha|")
    assert meta["wall_time"] == 1.25 and meta["label"] == "fig7/pd-8"
    assert meta["finished"].endswith("+00:00")
    assert set(meta["versions"]) >= {"repro", "exudyn", "numpy", "pandas", "pyarrow"}
    assert meta["versions"]["numpy"] == np.__version__
    assert isinstance(meta["git_commit"], str) and meta["git_commit"]
    assert meta["units"] == {n: SIGNALS[n] for n in frame.columns}
    # units also on each column of the schema
    schema = pq.read_schema(path)
    assert schema.field("theta2").metadata[b"unit"] == b"rad"
    assert schema.field("u_c2").metadata[b"unit"] == b"N m"


def test_config_hash_is_canonical_and_exact():
    a = config()
    b = json.loads(store.canonical_json(config()))  # lists instead of arrays, same numbers
    b = {k: b[k] for k in reversed(list(b))}  # other key order
    assert config_hash(a) == config_hash(b)
    assert len(config_hash(a)) == 64
    c = config(kdp=float(np.nextafter(8.0, 9.0)))  # one ulp
    assert config_hash(c) != config_hash(a)
    with pytest.raises(ValueError, match="finite"):
        config_hash({"x": float("nan")})
    with pytest.raises(TypeError, match="object"):
        config_hash({"x": object()})


def test_cache_hit_and_miss(tmp_path, monkeypatch):
    monkeypatch.setattr(store, "code_version", lambda: "code-1")
    runs = RunStore(tmp_path)
    assert runs.get(config()) is None
    path = runs.put(config(), columns(), wall_time=0.5)
    hit = RunStore(tmp_path).get(config())  # an identical request, new process-like store
    assert hit is not None and hit.path == path and hit.status == "ok"
    np.testing.assert_array_equal(hit.to_pandas()["theta2"], columns()["theta2"])
    assert runs.get(config(kdp=4.0)) is None  # changed config
    monkeypatch.setattr(store, "code_version", lambda: "code-2")
    assert RunStore(tmp_path).get(config()) is None  # changed code
    assert [r.current_code for r in RunStore(tmp_path).list_runs()] == [False]


def test_code_version_follows_the_source_files(tmp_path, monkeypatch):
    pkg = tmp_path / "pkg"
    (pkg / "figures").mkdir(parents=True)
    (pkg / "model").mkdir()
    (pkg / "model" / "a.py").write_text("x = 1\n")
    (pkg / "figures" / "fig.py").write_text("y = 1\n")
    monkeypatch.setattr(provenance, "_PACKAGE_DIR", pkg)
    v1 = code_version()
    (pkg / "figures" / "fig.py").write_text("y = 2\n")  # plotting code does not key runs
    assert code_version() == v1
    (pkg / "model" / "a.py").write_text("x = 2\n")
    assert code_version() != v1
    monkeypatch.undo()
    assert code_version() == code_version() and len(code_version()) == 64


def test_input_errors(tmp_path):
    runs = RunStore(tmp_path, code="c")
    with pytest.raises(StoreError, match=r"unknown column\(s\) theta7, thetta1"):
        runs.put(config(), {**columns(), "thetta1": np.zeros(65), "theta7": np.zeros(65)})
    with pytest.raises(StoreError, match="time column"):
        runs.put(config(), {"theta1": np.zeros(3)})
    with pytest.raises(StoreError, match="differ in length"):
        runs.put(config(), {"t": np.zeros(3), "theta1": np.zeros(4)})
    with pytest.raises(StoreError, match="1-D"):
        runs.put(config(), {"t": np.zeros((3, 2))})
    with pytest.raises(StoreError, match="status"):
        runs.put(config(), columns(), status="done")
    with pytest.raises(StoreError, match="needs a reason"):
        runs.put(config(), columns(), status="failed")
    with pytest.raises(StoreError, match="invalid run key"):
        runs.path_for("../etc")
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_unreadable_files_are_skipped_and_missed(tmp_path):
    runs = RunStore(tmp_path, code="c")
    good = runs.put(config(), columns())
    (tmp_path / "0123abcd.parquet").write_bytes(b"PAR1 not really")
    with pytest.warns(UserWarning, match="skipping unreadable"):
        listed = runs.list_runs()
    assert [r.path for r in listed] == [good]
    assert listed[0].samples == 65 and listed[0].duration == 1.0 and listed[0].status == "ok"
    # a damaged file at a run's own path is a cache miss (to be recomputed), not a crash
    damaged = runs.path_for(runs.key_for(config(kdp=1.0)))
    damaged.write_bytes(b"garbage")
    with pytest.warns(UserWarning, match="unreadable run file"):
        assert runs.get(config(kdp=1.0)) is None
    with pytest.raises(StoreError, match="not a readable Parquet"):
        read_metadata(damaged)


def test_write_is_atomic_when_the_writer_is_killed(tmp_path):
    """A child process stores one run, then is SIGKILLed half-way through writing a second:
    no file appears at the second run's path, and the store lists only the complete run."""
    script = textwrap.dedent(f"""
        import sys, time
        import numpy as np
        import repro.runs.store as store
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_store import columns, config

        runs = store.RunStore({str(tmp_path)!r}, code="c")
        runs.put(config(), columns())

        def slow_writer(table, f):
            # write the first half of the real file, then hang: the parent kills us here
            import io, pyarrow.parquet as pq
            buf = io.BytesIO()
            pq.write_table(table, buf)
            data = buf.getvalue()
            f.write(data[: len(data) // 2])
            f.flush()
            print("half-written", flush=True)
            time.sleep(60)

        store._write_parquet = slow_writer
        runs.put(config(kdp=4.0), columns(6400))
    """)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO),
                                                       os.environ.get("PYTHONPATH", "")]))
    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = child.stdout.readline()
        assert line.strip() == "half-written", child.stderr.read()
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=20)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == -signal.SIGKILL
    runs = RunStore(tmp_path, code="c")
    assert not runs.path_for(runs.key_for(config(kdp=4.0))).exists()
    leftovers = [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert len(leftovers) == 1 and leftovers[0].name.endswith(".tmp")  # killed mid-write
    assert [r.key for r in runs.list_runs()] == [runs.key_for(config())]
    assert runs.get(config(kdp=4.0)) is None and runs.get(config()) is not None
    # the interrupted run is simply recomputed and stored
    runs.put(config(kdp=4.0), columns())
    assert len(runs.list_runs()) == 2


def test_a_lookup_reads_the_run_file_once(tmp_path, monkeypatch):
    """A lookup verifies every column, and its run keeps them: using the run (its frame, a
    column, a relabelled copy) reads nothing more."""
    runs = RunStore(tmp_path, code="c")
    runs.put(config(), columns())
    reads = []
    real = store.verified_table

    def counted(path, *args, **kwargs):
        reads.append(path)
        return real(path, *args, **kwargs)

    monkeypatch.setattr(store, "verified_table", counted)
    hit = runs.get(config())
    np.testing.assert_array_equal(hit.to_pandas()["theta2"], columns()["theta2"])
    np.testing.assert_array_equal(hit.column("m1"), columns()["m1"])
    assert hit.with_label("other").to_pandas().equals(hit.to_pandas())
    assert len(reads) == 1


def test_a_value_changed_under_its_checksum_is_refused_on_read(tmp_path):
    """An independent digest: each column's stored checksum is sha256 of its values as
    little-endian float64 bytes. One value moved by one ulp in a file rewritten with the old
    metadata (a valid Parquet file): reading it is a StoreError naming the column."""
    import hashlib

    import pyarrow as pa

    runs = RunStore(tmp_path, code="c")
    path = runs.put(config(), columns())
    sums = read_metadata(path)["checksum"]["columns"]
    for name, values in columns().items():
        assert sums[name] == hashlib.sha256(np.asarray(values, dtype="<f8").tobytes()
                                            ).hexdigest(), name
    load(path)  # intact: reads
    table = pq.read_table(path)
    values = table.column("theta2").to_numpy().copy()
    values[10] = np.nextafter(values[10], np.inf)
    i = table.column_names.index("theta2")
    damaged = table.set_column(i, "theta2", pa.array(values)).replace_schema_metadata(
        table.schema.metadata)
    pq.write_table(damaged, path)
    assert read_metadata(path)["checksum"]["columns"] == sums
    with pytest.raises(StoreError, match="'theta2' does not match its checksum"):
        load(path)


def test_a_damaged_column_makes_the_lookup_a_miss_naming_it(tmp_path):
    """The store's lookup (RunStore.get): every column of the file in turn moved by one ulp
    at one sample, the old checksums kept, is a miss with a warning naming that column (the
    run is recomputed, never read); the intact file reads back the values written, bit for
    bit."""
    import pyarrow as pa

    runs = RunStore(tmp_path, code="c")
    path = runs.put(config(), columns())
    original = pq.read_table(path)
    for name, values in columns().items():
        np.testing.assert_array_equal(runs.get(config()).column(name), values)
    for name in original.column_names:
        values = original.column(name).to_numpy().copy()
        values[3] = np.nextafter(values[3], -np.inf)
        i = original.column_names.index(name)
        pq.write_table(original.set_column(i, name, pa.array(values)).replace_schema_metadata(
            original.schema.metadata), path)
        with pytest.warns(UserWarning, match=f"'{name}' does not match its checksum"):
            assert runs.get(config()) is None   # a miss: recomputed, never read
