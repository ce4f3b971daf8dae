"""The resume makes progress under repeated kills (issue 23): ``reproduce`` hands its points to
the workers ahead of the studies that ask for them (``prefetch_points``); a point computed ahead
is stored as it completes, not only when its study claims it, so a SIGKILL loses at most the
points in flight and every resume keeps more."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from repro.runs.executors import ProcessExecutor, prefetch_points, run_points
from repro.runs.experiment import experiment_configs, load_experiment
from repro.runs.store import RunStore

#: timing tests (the kills land at wall-clock instants between a run's points):
#: `make test` runs them alone, after the parallel pass (pyproject.toml, [tool.pytest])
pytestmark = pytest.mark.timing

REPO = Path(__file__).resolve().parent.parent
#: points handed ahead in each round (the reproduce's experiments and sweeps, in small)
AHEAD = 6
JOBS = 2


def _configs(seeds: range, duration: float = 0.1) -> dict[str, dict]:
    base = experiment_configs(load_experiment("fig7"))["kd0"]
    out = {}
    for seed in seeds:
        c = dict(base, run=dict(base["run"], label=f"p{seed}", duration=duration))
        c["params"] = dict(c["params"], sensors=dict(c["params"]["sensors"], seed=seed))
        out[f"p{seed}"] = c
    return out


def _script(tmp_path: Path) -> Path:
    """A reproduce in small: hand AHEAD points to a 2-worker pool ahead, then a study that asks
    for one other point (queued behind them), then stay busy (drawing figures, say) until
    killed. Prints "claimed" once the study's point is stored."""
    script = tmp_path / "reproduce_like.py"
    script.write_text(textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(REPO)!r})
        from tests.test_resume_kills import AHEAD, JOBS, _configs
        from repro.runs.executors import ProcessExecutor, prefetch_points, run_points
        from repro.runs.store import RunStore
        if __name__ == "__main__":  # not in the spawned workers
            store = RunStore(sys.argv[1])
            seed = int(sys.argv[2])
            with ProcessExecutor(JOBS) as pool:
                prefetch_points(_configs(range(100, 100 + AHEAD)), store, pool)
                run_points(_configs(range(seed, seed + 1)), store, pool)
                print("claimed", flush=True)
                time.sleep(600)  # busy with other work: the kill comes now
    """))
    return script


def _kept(store: RunStore) -> int:
    return sum(store.path_for(store.key_for(c)).exists()
               for c in _configs(range(100, 100 + AHEAD)).values())


def _run_and_kill(script: Path, data: Path, study_seed: int) -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, str(script), str(data), str(study_seed)],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            cwd=REPO, env=env, start_new_session=True)
    line: list[str] = []
    reader = threading.Thread(target=lambda: line.append(proc.stdout.readline()), daemon=True)
    reader.start()
    try:
        reader.join(timeout=120)
        assert line and line[0].strip() == "claimed", "the study's point was never stored"
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the script and its workers, at once
        proc.wait(timeout=10)


def test_every_resume_after_a_sigkill_keeps_the_points_computed_ahead(tmp_path):
    """Each round is killed once its study's point (queued behind the points handed ahead) is
    stored: by then the workers have computed all but the ones in flight. On the earlier code
    they were stored only when a study claimed them, so every kill lost them all and the
    resume started again from nothing (issue 23's probe: stuck at 90 of 244 runs)."""
    script, data = _script(tmp_path), tmp_path / "data"
    store = RunStore(data)
    kept = [0]
    for round_ in range(5):
        _run_and_kill(script, data, 200 + round_)
        kept.append(_kept(store))
        # nothing kept is ever lost; a round may add nothing when its one remaining point is
        # still in flight beside the study's at the kill (two workers), but not every round
        assert kept[-1] >= kept[-2], f"a kill lost kept points: {kept}"
        if round_ == 0:  # all but the points in flight when the study's point came back
            assert kept[-1] >= AHEAD - JOBS, kept
        if kept[-1] == AHEAD:
            break
    assert kept[-1] == AHEAD, f"no progress under repeated kills: {kept}"
    # what was kept is a whole, verified run, read back like any other
    for config in _configs(range(100, 100 + AHEAD)).values():
        run = store.get(config)
        assert run is not None and run.status == "ok" and len(run.to_pandas()) > 1


def test_a_point_kept_ahead_is_not_written_again_when_its_study_claims_it(tmp_path):
    """The study that asks for a point computed ahead takes the run stored as it completed
    (the same file, written once, reported as computed now, none left unclaimed), and a point
    that failed is left to its study (a failure may be an interrupt the simulator turned into
    an error: an interrupt is never stored as a failure)."""
    store = RunStore(tmp_path)
    configs = _configs(range(300, 302))
    # handed first, it fails at once (building its plant), before the other is simulated
    bad = dict(configs.pop("p301"), params={**configs["p300"]["params"], "arm": "no table"})
    configs = {"p301": bad, **configs}
    good = store.path_for(store.key_for(configs["p300"]))
    with ProcessExecutor(JOBS) as pool:
        assert prefetch_points(configs, store, pool) == 2
        deadline = time.monotonic() + 120
        while not good.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert good.exists(), "a point computed ahead was not stored as it completed"
        assert not store.path_for(store.key_for(bad)).exists()  # failed: its study stores it
        mtime = good.stat().st_mtime_ns
        report = run_points(configs, store, pool)
        assert pool.unclaimed() == 0
    assert sorted(report.computed) == ["p300", "p301"] and report.failed == ["p301"]
    assert good.stat().st_mtime_ns == mtime  # not written a second time
    assert report.runs["p300"].path == good and report.runs["p300"].status == "ok"
    assert report.runs["p301"].status == "failed" and "arm" in report.runs["p301"].reason
