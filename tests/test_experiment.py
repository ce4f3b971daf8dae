"""Experiment files, the run pipeline (store, cache, parallel runs) and its CLI."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.loop.execute import execute_run
from repro.model.params import BASE_FILE, ParamsError
from repro.runs.executors import ProcessExecutor, SerialExecutor
from repro.runs.experiment import (
    experiment_configs,
    experiment_frames,
    experiment_names,
    load_experiment,
    run_experiment,
)
from repro.runs.store import SIGNALS, RunStore

SHORT = f'''inherits = "{BASE_FILE}"
[experiment]
figure = 0
title = "short test experiment"
trajectory = "T1-fast"
duration = {{ value = 1.0, unit = "s", source = "test: short" }}
[[runs]]
label = "kd0"
damper = "pd"
[[runs]]
label = "nn"
damper = "nn"
'''


@pytest.fixture()
def short(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    return path


def test_shipped_experiments_load_with_the_papers_gains():
    assert {"fig7", "fig8", "fig9", "fig10"} <= set(experiment_names())
    f7, f8, f9 = (load_experiment(n) for n in ("fig7", "fig8", "fig9"))
    assert (f7.run("kd0").kdp, f7.run("kd0").kdv) == (0.0, 0.0)
    assert (f7.run("kdp8").kdp, f7.run("kdp8").kdv) == (8.0, 0.0)
    assert f8.run("nn").damper == "nn" and f8.run("kd0").kdp == 0.0
    assert (f9.run("kdp4-kdv0.25").kdp, f9.run("kdp4-kdv0.25").kdv) == (4.0, 0.25)
    assert f9.run("nn").trajectory == "T2" and f7.run("kd0").trajectory == "T1-fast"
    # Fig. 9 and Fig. 10 are the same runs, and so are Fig. 7's and Fig. 8's Kdp = Kdv = 0
    c9, c10 = experiment_configs(f9), experiment_configs(load_experiment("fig10"))
    assert c9 == c10
    assert experiment_configs(f7)["kd0"] == experiment_configs(f8)["kd0"]


def test_run_store_cache_hit_miss_and_force(short, tmp_path):
    exp = load_experiment(short)
    store = RunStore(tmp_path / "data")
    calls = []

    def record(state):  # the computed runs' messages, "<label>: <status>"
        if state.message:
            calls.append(state.message.split("/", 1)[1])

    first = run_experiment(exp, store, progress=record)
    assert len(calls) == 2 and all(r.status == "ok" for r in first.values())
    frames = experiment_frames(exp, store)
    assert set(frames["nn"].columns) <= set(SIGNALS) and "nn_weight_norm" in frames["nn"]
    assert len(frames["kd0"]) == 65  # 1 s at 64 Hz, both ends
    # identical request: nothing recomputed, same files
    calls.clear()
    again = run_experiment(exp, store, progress=record)
    assert calls == [] and {k: v.path for k, v in again.items()} == {
        k: v.path for k, v in first.items()}
    # a changed number recomputes that run only... here both share the parameter
    changed = short.parent / "changed.toml"
    changed.write_text(SHORT.replace('damper = "pd"', 'damper = "pd"\nkdp = 2.0'))
    calls.clear()
    run_experiment(load_experiment(changed), store,
                   progress=record)
    assert len(calls) == 1 and calls[0].startswith("kd0")
    # --force recomputes
    calls.clear()
    run_experiment(exp, store, force=True, progress=record)
    assert len(calls) == 2
    # a user reads a run with pandas alone
    df = pd.read_parquet(first["kd0"].path)
    assert np.allclose(df["t"].diff().dropna(), 1 / 64)


def test_parallel_runs_equal_serial_runs(short, tmp_path):
    exp = load_experiment(short)
    serial = run_experiment(exp, RunStore(tmp_path / "a"), SerialExecutor())
    with ProcessExecutor(2) as pool:
        parallel = run_experiment(exp, RunStore(tmp_path / "b"), pool)
    for label in serial:
        a, b = serial[label].to_pandas(), parallel[label].to_pandas()
        assert a.equals(b)


def test_a_failing_run_is_recorded_as_failed():
    config = experiment_configs(load_experiment("fig7"))["kd0"]
    config["run"] = dict(config["run"], trajectory="nowhere")
    out = execute_run(config)
    assert out.status == "failed" and "nowhere" in out.reason


@pytest.mark.parametrize("text, words", [
    (SHORT.replace('damper = "nn"', 'damper = "mpc"'), "unknown controller"),
    (SHORT.replace('trajectory = "T1-fast"', 'trajectory = "T9"'), "unknown trajectory"),
    (SHORT.replace("[[runs]]\nlabel = \"nn\"", "[[runs]]\nlabel = \"kd0\""), "unique"),
    (SHORT.replace('unit = "s"', 'unit = "min"'), "unit"),
    (SHORT.replace("figure = 0", "figure = 0\ncolour = 1"), "unknown key"),
    (SHORT + "\n[[runs]]\nlabel = \"x\"\nkdp = -1.0\n", "kdp"),
    (SHORT.replace("[experiment]", "[experiment"), "invalid TOML"),
])
def test_bad_experiment_files_give_one_line_and_exit_2(tmp_path, text, words):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ParamsError) as info:
        load_experiment(path)
    assert words in str(info.value) and "\n" not in str(info.value)
    r = CliRunner().invoke(main, ["run", str(path), "--data-dir", str(tmp_path / "d")])
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert r.output.startswith("error: ") and words in r.output


def test_unknown_experiment_exits_2(tmp_path):
    r = CliRunner().invoke(main, ["run", "fig99", "--data-dir", str(tmp_path)])
    assert r.exit_code == 2 and "unknown experiment" in r.output and "fig7" in r.output


def test_run_and_runs_commands(short, tmp_path):
    data = tmp_path / "data"
    r = CliRunner().invoke(main, ["run", str(short), "--data-dir", str(data), "-j", "2"])
    assert r.exit_code == 0, r.output
    assert "short/kd0" in r.output and "short/nn" in r.output
    r = CliRunner().invoke(main, ["runs", "--data-dir", str(data)])
    assert r.exit_code == 0 and "kd0" in r.output and "ok" in r.output


def test_experiments_run_on_a_dask_cluster_like_on_the_others(short, tmp_path):
    """One runner: `repro run --address local` (a Dask LocalCluster) stores the same runs as
    the serial executor."""
    pytest.importorskip("distributed")
    serial = run_experiment(load_experiment(short), RunStore(tmp_path / "a"), SerialExecutor())
    r = CliRunner().invoke(main, ["run", str(short), "--data-dir", str(tmp_path / "b"),
                                  "--address", "local", "-j", "2"])
    assert r.exit_code == 0, r.output
    dask = RunStore(tmp_path / "b")
    for label, run in serial.items():
        other = dask.get(experiment_configs(load_experiment(short))[label])
        assert other is not None and other.to_pandas().equals(run.to_pandas())

