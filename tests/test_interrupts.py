"""Interrupts and lost parents end cleanly (issue 11): Ctrl-C during a serial run stores
nothing, Ctrl-C during a parallel study ends it within seconds, a killed study leaves no
worker behind, a wrong cluster address fails fast with one line, and a Monte Carlo whose
points all failed says "n/a"."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from http.server import BaseHTTPRequestHandler, HTTPServer
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import repro.loop.execute
from repro.cli import main
from repro.runs.executors import PROBE_TIMEOUT, SerialExecutor, probe_scheduler, run_points
from repro.runs.experiment import experiment_configs, load_experiment
from repro.runs.store import RunStore

#: timing tests (a signal's effect is awaited on the wall clock):
#: `make test` runs them alone, after the parallel pass (pyproject.toml, [tool.pytest])
pytestmark = pytest.mark.timing

REPO = Path(__file__).resolve().parent.parent
PYTHON = sys.executable


def _config():
    config = experiment_configs(load_experiment("fig7"))["kd0"]
    config["run"] = dict(config["run"], duration=0.25)
    return config


def test_ctrl_c_during_a_serial_run_stores_nothing(tmp_path, monkeypatch):
    """The simulator turns an exception in a Python callback into an error of its own (as
    Exudyn does): the run would be stored as failed. An interrupt is not a failure."""
    real = repro.loop.execute._simulate_config

    def interrupted(config):
        try:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C arrives during the simulation
            time.sleep(1.0)
        except KeyboardInterrupt:
            raise RuntimeError("Exudyn: error in Python user function") from None
        return real(config)

    monkeypatch.setattr(repro.loop.execute, "_simulate_config", interrupted)
    store = RunStore(tmp_path)
    with pytest.raises(KeyboardInterrupt):
        run_points({"kd0": _config()}, store, SerialExecutor())
    assert not list(tmp_path.glob("*.parquet"))  # nothing stored for the interrupted run
    monkeypatch.setattr(repro.loop.execute, "_simulate_config", real)
    report = run_points({"kd0": _config()}, store, SerialExecutor())
    assert report.computed == ["kd0"] and report.runs["kd0"].status == "ok"


def test_retry_failed_recomputes_only_the_failed_runs(tmp_path):
    store = RunStore(tmp_path)
    good, bad = _config(), _config()
    bad["run"] = dict(bad["run"], label="other")
    store.put(bad, {"t": np.zeros(0)}, status="failed", reason="RuntimeError: test")
    first = run_points({"good": good, "bad": bad}, store)
    assert first.computed == ["good"] and first.failed == ["bad"]
    again = run_points({"good": good, "bad": bad}, store, retry_failed=True)
    assert again.computed == ["bad"] and again.cached == ["good"] and not again.failed


def _direct_children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def _children(pid: int) -> list[int]:
    """Every descendant of ``pid``: the pool's workers are its fork server's children."""
    kids = _direct_children(pid)
    return kids + [d for k in kids for d in _children(k)]


def _helper(pid: int) -> bool:
    """Whether ``pid`` is multiprocessing's fork server or resource tracker, not a worker."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            cmd = f.read()
    except OSError:
        return False
    return b"forkserver" in cmd or b"resource_tracker" in cmd


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except OSError:
        return False


#: s a study may take to end after Ctrl-C: about a second here when quiet, but with 8 busy
#: processes and a mutation run beside it (load 11 on 2 cores) its interpreter was still
#: collecting garbage 10 s later; a study that waits out its points, or hangs, takes longer
#: (its 40 points queue behind the two in flight)
STUDY_ENDS = 30.0
#: s, how long a study's workers may take to end after it did: a worker's watchdog ends it
#: within a second of its start (repro.runs.task.PARENT_POLL), but a worker still importing
#: starts only after its imports, tens of seconds on a loaded 2-core machine
WORKERS_GONE = 60.0


def _wait_for(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.2)
    return predicate()


def _study_script(tmp_path: Path) -> Path:
    script = tmp_path / "study.py"
    script.write_text(textwrap.dedent(f"""
        import faulthandler, signal, sys
        faulthandler.register(signal.SIGUSR1)  # the test asks for the stacks of a hang
        from repro.runs.executors import ProcessExecutor, run_points
        from repro.runs.experiment import experiment_configs, load_experiment
        from repro.runs.store import RunStore
        base = experiment_configs(load_experiment("fig7"))["kd0"]
        configs = {{}}
        for i in range(40):
            c = dict(base, run=dict(base["run"], label=f"p{{i}}", duration=4.0))
            c["params"] = dict(c["params"], sensors=dict(c["params"]["sensors"], seed=100 + i))
            configs[f"p{{i}}"] = c
        # the spawned workers import this file as __mp_main__: only the parent runs the study
        # (without the guard every worker died starting a pool of its own, so the study ran
        # on a broken pool, its points each retried alone)
        if __name__ == "__main__":
            with ProcessExecutor(2) as pool:
                print("started", flush=True)
                run_points(configs, RunStore({str(tmp_path / "data")!r}), pool)
    """))
    return script


def _start_study(tmp_path: Path) -> tuple[subprocess.Popen, list[int]]:
    """A 40-point study on a 2-worker pool in a subprocess, once its workers run."""
    proc = subprocess.Popen([PYTHON, str(_study_script(tmp_path))], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=REPO)
    assert proc.stdout.readline().strip() == "started"
    # the two workers, besides the fork server and the resource tracker where they run
    # (a forked worker's command line is its server's: the helpers are the study's children)
    assert _wait_for(lambda: len(_children(proc.pid)) - len(
        [p for p in _direct_children(proc.pid) if _helper(p)]) >= 2, 60)
    return proc, _children(proc.pid)


def test_ctrl_c_during_a_parallel_study_ends_it_and_its_workers(tmp_path):
    proc, workers = _start_study(tmp_path)
    try:
        time.sleep(1.0)  # points in flight
        proc.send_signal(signal.SIGINT)
        start = time.monotonic()
        try:
            proc.wait(timeout=STUDY_ENDS)  # it ends: an interrupt is not waited out
        except subprocess.TimeoutExpired:
            # a hang: fail with where each of the study's threads was
            proc.send_signal(signal.SIGUSR1)
            time.sleep(1.0)
            proc.kill()
            _, err = proc.communicate(timeout=10)
            pytest.fail(f"the study did not end within {STUDY_ENDS:g} s of Ctrl-C; its "
                        f"threads:\n{err}")
        assert time.monotonic() - start < STUDY_ENDS
        assert _wait_for(lambda: not any(_alive(w) for w in workers), WORKERS_GONE)
    finally:
        proc.kill()


def test_a_killed_study_leaves_no_worker_behind(tmp_path):
    proc, workers = _start_study(tmp_path)
    try:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        # each worker's watchdog sees its parent gone within about a second of starting; but a
        # worker is started by its initializer only after its imports, which took more than
        # 10 s with mutation runs beside the suite (load 6 on 2 cores; the resource tracker,
        # one of `workers`, ends with the last of them): the wait is wide against that
        assert _wait_for(lambda: not any(_alive(w) for w in workers), WORKERS_GONE), workers
    finally:
        proc.kill()
        for w in _children(proc.pid):
            os.kill(w, signal.SIGKILL)


class _Silent(BaseHTTPRequestHandler):
    def do_GET(self):  # noqa: N802 - http.server's name
        self.send_response(200)
        self.end_headers()

    def log_message(self, *args):
        pass


def _serve(handler_factory) -> tuple[str, callable]:
    """A server on a free loopback port; returns its tcp:// address and a stop function."""
    if handler_factory == "http":
        server = HTTPServer(("127.0.0.1", 0), _Silent)
        thread = threading.Thread(target=server.serve_forever, daemon=True)
        thread.start()
        return f"tcp://127.0.0.1:{server.server_address[1]}", server.shutdown
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen()
    stop = threading.Event()

    def speak_first():
        sock.settimeout(0.2)
        while not stop.is_set():
            try:
                conn, _ = sock.accept()
            except OSError:
                continue
            conn.sendall(b"\xff" * 64)  # e.g. an SSH banner: another protocol, speaking first
            conn.close()

    threading.Thread(target=speak_first, daemon=True).start()
    return f"tcp://127.0.0.1:{sock.getsockname()[1]}", lambda: (stop.set(), sock.close())


def _closed_port() -> str:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return f"tcp://127.0.0.1:{port}"


#: s a wrong address may take beyond the probe's own timeout (importing distributed, the
#: command's start): 9.5 s in all at load 11 on 2 cores with the 5 s probe; without the probe
#: the client waits out distributed's connect timeout (30 s) or hangs
FAILS_FAST = 12.0


@pytest.mark.parametrize("kind", ["closed", "http", "speaks-first"])
def test_a_wrong_cluster_address_fails_fast_with_one_line(kind, tmp_path):
    if kind == "closed":
        address, stop = _closed_port(), (lambda: None)
    else:
        address, stop = _serve("http" if kind == "http" else "banner")
    try:
        start = time.monotonic()
        with pytest.raises((OSError, ValueError)):
            probe_scheduler(address, timeout=3.0)
        assert time.monotonic() - start < 3.0 + FAILS_FAST
        start = time.monotonic()
        r = CliRunner().invoke(main, ["run", "fig7", "--data-dir", str(tmp_path),
                                      "--address", address])
        assert time.monotonic() - start < PROBE_TIMEOUT + FAILS_FAST
        assert r.exit_code == 2 and "Traceback" not in r.output, r.output
        lines = [x for x in r.output.strip().splitlines() if x.startswith("error:")]
        assert len(lines) == 1 and "--address" in lines[0] and address in lines[0], r.output
    finally:
        stop()


def test_a_monte_carlo_whose_points_all_failed_says_n_a():
    import pandas as pd

    from repro.studies.montecarlo import CONTROLLERS, load_montecarlo_spec, paired

    spec = load_montecarlo_spec(samples=2)
    rows = [{"sample": i, "controller": c, "status": "failed", "reason": "RuntimeError: x",
             "vibration_m": float("nan"), "joint_error_rad": float("nan"),
             "noise_floor_m": 2.6e-5, "key": f"k{i}{c}"}
            for i in range(2) for c in CONTROLLERS]
    table = paired(pd.DataFrame(rows), spec, (10.0, 10.0))
    claims = table[table.comparison.str.startswith("claim ")]
    assert len(claims) and set(claims.samples) == {"n/a"}, claims
