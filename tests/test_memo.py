"""The per-worker caches (repro.model.memo): a run built from the caches is the same to the bit
as one built afresh, in this process and in a new one; the caches are keyed by the values they
are built from, bounded, per thread, and keep nothing that failed."""

from __future__ import annotations

import dataclasses
import pickle
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from repro.loop.execute import execute_run
from repro.model import memo
from repro.model.params import load_params
from repro.model.plant import build_tree, shared_plant
from repro.runs.experiment import load_experiment, run_config

ROOT = Path(__file__).resolve().parent.parent
DURATION = 0.5  # s: short runs; the set-up is what is cached


@pytest.fixture(scope="module")
def configs() -> dict[str, dict]:
    """A rigid run (T1-fast), an NN run with the sensors in the loop (T2) and a rigid run on a
    softer platform (another plant: it must not be served the first one's)."""
    fig8, fig9 = load_experiment("fig8"), load_experiment("fig9")
    rigid = dataclasses.replace(fig8.run("kd0"), label="rigid", damper="none",
                                duration=DURATION)
    nn = dataclasses.replace(fig9.run("nn"), duration=DURATION)
    out = {"rigid": run_config(fig8, rigid), "nn": run_config(fig9, nn)}
    soft = pickle.loads(pickle.dumps(out["rigid"]))
    soft["params"]["platform"]["stiffness"] = [4.0e4, 5.0e3, 5.0e3]
    out["soft"] = soft
    return out


def _columns(config: dict) -> dict[str, np.ndarray]:
    outcome = execute_run(config)
    assert outcome.status == "ok", outcome.reason
    return outcome.columns


def _assert_identical(a: dict[str, np.ndarray], b: dict[str, np.ndarray], what: str) -> None:
    assert a.keys() == b.keys(), what
    for name in a:
        x, y = np.asarray(a[name]), np.asarray(b[name])
        assert x.dtype == y.dtype and x.shape == y.shape, f"{what}: {name}"
        assert x.tobytes() == y.tobytes(), f"{what}: column {name} differs"


@pytest.fixture(scope="module")
def cached(configs) -> dict[str, dict[str, dict[str, np.ndarray]]]:
    """Every config built afresh (caches off), then twice with the caches (the second time
    from them, in the other order, with the other plant in between)."""
    with memo.disabled():
        fresh = {k: _columns(c) for k, c in configs.items()}
    memo.clear_all()
    first = {k: _columns(c) for k, c in configs.items()}
    before = memo.stats()
    second = {k: _columns(configs[k]) for k in reversed(configs)}
    after = memo.stats()
    return {"fresh": fresh, "first": first, "second": second,
            "hits": {name: after[name][0] - before[name][0] for name in after},
            "misses": {name: after[name][1] - before[name][1] for name in after}}


def test_runs_from_the_caches_equal_fresh_ones_to_the_bit(cached):
    assert cached["hits"]["plant.exudyn"] == 3 and cached["misses"]["plant.exudyn"] == 0
    for name in ("trajectories", "simulate.equilibria", "params.groups", "plant.trees",
                 "endpoint.desired", "puma.arm_models", "sensors.layouts"):
        assert cached["hits"][name] > 0, name
    for label, fresh in cached["fresh"].items():
        _assert_identical(fresh, cached["first"][label], f"{label}, first run")
        _assert_identical(fresh, cached["second"][label], f"{label}, from the caches")


def test_the_other_plant_is_not_served_the_first_ones(cached):
    rigid, soft = cached["second"]["rigid"], cached["second"]["soft"]
    assert not np.array_equal(rigid["gamma"], soft["gamma"])


def test_a_new_process_gives_the_same_columns(configs, cached, tmp_path):
    src, out = tmp_path / "configs.pkl", tmp_path / "columns.pkl"
    src.write_bytes(pickle.dumps(configs))
    code = ("import pickle, sys\n"
            "from repro.loop.execute import execute_run\n"
            "configs = pickle.load(open(sys.argv[1], 'rb'))\n"
            "cols = {k: execute_run(c).columns for k, c in configs.items()}\n"
            "pickle.dump(cols, open(sys.argv[2], 'wb'))\n")
    subprocess.run([sys.executable, "-c", code, str(src), str(out)], check=True, cwd=ROOT,
                   timeout=300)
    new = pickle.loads(out.read_bytes())
    for label, columns in cached["second"].items():
        _assert_identical(new[label], columns, f"{label}, new process")


def test_memo_is_bounded_keeps_no_failure_and_is_per_thread():
    m = memo.Memo("test.memo", size=2)
    try:
        assert m.get("a", lambda: 1) == 1 and m.get("a", lambda: 2) == 1
        m.get("b", lambda: 3)
        m.get("c", lambda: 4)  # "a" is the least recently used: dropped
        assert m.get("a", lambda: 5) == 5

        def fail() -> int:
            raise ValueError("bad")

        with pytest.raises(ValueError):
            m.get("d", fail)
        assert m.get("d", lambda: 6) == 6
        seen = []
        thread = threading.Thread(target=lambda: seen.append(m.get("d", lambda: 7)))
        thread.start()
        thread.join()
        assert seen == [7]  # another thread builds its own
        with memo.disabled():
            assert m.get("d", lambda: 8) == 8
        assert m.get("d", lambda: 9) == 6
    finally:
        del memo._ALL["test.memo"]


def test_keys_follow_exactly_the_values_read():
    p = load_params()
    assert build_tree(p) is build_tree(p.replace(**{"damper.kdp": 3.0}))  # not read by it
    other = p.replace(**{"platform.mass": 31.0})
    assert memo.params_key(other, "platform") != memo.params_key(p, "platform")
    assert build_tree(other) is not build_tree(p)
    assert float(build_tree(other).masses[2]) != float(build_tree(p).masses[2])


def test_a_plant_in_use_is_not_shared():
    p = load_params()
    with shared_plant(p) as outer:
        with shared_plant(p) as inner:
            assert inner is not outer
    with shared_plant(p) as again:
        assert again is outer
