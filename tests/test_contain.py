"""A user's damper runs contained (issue 23): hanging, mutating, exiting, printing, interrupting
dampers are failed runs with the reason (the command goes on), a damper that sleeps at import
does not hang ``repro params``, file dampers are keyed by their path relative to the
experiment file, and the commands show the foreign code an experiment executes. Each test
fails on the code before containment (there the damper ran in the command's process)."""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.model.params import BASE_FILE
from repro.runs.experiment import (
    PIPELINE_EXPERIMENTS,
    experiment_configs,
    load_experiment,
    pipeline_experiment_names,
    stored_signs,
)
from repro.runs.store import RunStore

#: s a hanging damper may take (the budget override); the tests end within a bound of it.
BUDGET = 2.0
#: s any one command of these tests must end within (a hang would otherwise block the suite).
BOUND = 90.0
#: s the budget of a damper that does not hang: its import and construction in a fresh process
#: (numpy) took over BUDGET on a loaded machine, failing the run for the wrong reason.
LOOSE = 60.0

DAMPER = '''
import numpy as np
{imports}

{at_import}

class D:
    """a test damper"""
    uses_sign_matrix = False

    def __init__(self, params, sample_time, sign_matrix, reference):
        self.n = 0

    def reset(self):
        pass

    def step(self, measurement, reference):
        self.n += 1
{body}
        return np.zeros(6)

    def state(self):
        return {{"n": self.n}}
'''


def _damper(folder: Path, body: str = "        pass", at_import: str = "",
            imports: str = "", name: str = "d.py") -> Path:
    path = folder / name
    path.write_text(DAMPER.format(body=body, at_import=at_import, imports=imports))
    return path


def _experiment(folder: Path, damper: str = "d.py:D", duration: float = 0.5,
                base: str | None = None) -> Path:
    path = folder / "exp.toml"
    path.write_text(f'''inherits = "{base or BASE_FILE}"
[experiment]
trajectory = "hold"
duration = {{ value = {duration}, unit = "s", source = "test: short" }}
[[runs]]
label = "mine"
damper = "{damper}"
''')
    return path


def _invoke(*args: str, env: dict[str, str] | None = None):
    start = time.perf_counter()
    r = CliRunner().invoke(main, list(args), env=env)
    elapsed = time.perf_counter() - start
    assert elapsed < BOUND, f"{args} took {elapsed:.0f} s"
    return r


def _stored(path: Path, data: Path):
    experiment = load_experiment(path)
    store = RunStore(data)
    config = experiment_configs(experiment, stored_signs(store))["mine"]
    return store.key_for(config), store.get(config)


def _run(tmp_path: Path, body: str = "        pass", jobs: str = "1", budget: float = LOOSE,
         **kw: str):
    _damper(tmp_path, body, **kw)
    path = _experiment(tmp_path)
    data = tmp_path / "data"
    r = _invoke("run", str(path), "--data-dir", str(data), "--jobs", jobs,
                "--damper-budget", str(budget))
    return r, _stored(path, data)[1]


# ---------------------------------------------------------------------------------------------
# time


@pytest.mark.timing  # a 2 s budget on the wall clock: run alone (pyproject.toml)
@pytest.mark.parametrize("jobs", ["1", "2"])
@pytest.mark.parametrize("body", [
    "        while True:\n            pass",                 # a busy loop in Python
    "        import time\n        time.sleep(1e6)",          # asleep (in C)
])
def test_a_hanging_step_is_a_failed_run_within_its_budget(tmp_path, jobs, body):
    start = time.perf_counter()
    r, stored = _run(tmp_path, body, jobs, BUDGET)
    assert r.exit_code == 1, (r.stdout, r.stderr)
    assert "exp/mine" in r.stdout  # the command went on to its table
    assert stored.status == "failed"
    assert stored.reason.startswith(f"damper exceeded {BUDGET:g} s"), stored.reason
    assert time.perf_counter() - start < BUDGET + 60


@pytest.mark.timing  # a 2 s budget on the wall clock: run alone (pyproject.toml)
def test_a_hanging_constructor_is_a_failed_run(tmp_path):
    _damper(tmp_path)
    (tmp_path / "d.py").write_text((tmp_path / "d.py").read_text().replace(
        "        self.n = 0", "        import time\n        time.sleep(1e6)"))
    path = _experiment(tmp_path)
    r = _invoke("run", str(path), "--data-dir", str(tmp_path / "data"), "-j", "1",
                env={"REPRO_DAMPER_BUDGET": str(BUDGET)})  # the environment's override
    assert r.exit_code == 1
    stored = _stored(path, tmp_path / "data")[1]
    assert stored.status == "failed" and "damper exceeded 2 s" in stored.reason
    assert "construction" in stored.reason


def test_the_default_budget_follows_the_run_length():
    from repro.control.contain import BUDGET_BASE, BUDGET_PER_SECOND, damper_budget

    assert damper_budget(8.0) == BUDGET_BASE + BUDGET_PER_SECOND * 8.0
    assert damper_budget(8.0, 3.0) == 3.0


@pytest.mark.timing  # a 2 s budget on the wall clock: run alone (pyproject.toml)
@pytest.mark.parametrize("at_import", [
    "import time\ntime.sleep(1e6)",
    "while True:\n    pass",
])
def test_a_damper_that_hangs_at_import_does_not_hang_params(tmp_path, at_import):
    _damper(tmp_path, at_import=at_import)
    path = _experiment(tmp_path)
    for args in (["params", str(path)], ["params", str(path), "--json"],
                 ["run", str(path), "--data-dir", str(tmp_path / "data"), "-j", "1"]):
        r = _invoke(*args, env={"REPRO_DAMPER_IMPORT_TIMEOUT": str(BUDGET)})
        assert r.exit_code == 2, (args, r.stdout, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ")
        assert f"did not finish within {BUDGET:g} s" in lines[0]
        assert not r.stdout


# ---------------------------------------------------------------------------------------------
# inputs


@pytest.mark.parametrize("body", [
    "        measurement.theta[0] = 5.0",
    "        reference.theta_dot[:] = 0.0",
    "        measurement.delta += 1.0",
])
def test_a_damper_writing_into_its_inputs_fails(tmp_path, body):
    r, stored = _run(tmp_path, body)
    assert r.exit_code == 1
    assert stored.status == "failed" and "read-only" in stored.reason, stored.reason


def test_a_damper_forcing_its_inputs_writable_corrupts_no_column(tmp_path):
    # it may unlock its own copy: the loop's arrays are in another process
    body = ("        for a in (measurement.theta, reference.theta):\n"
            "            a.flags.writeable = True\n"
            "            a[:] = 7.0")
    r, mutating = _run(tmp_path, body)
    assert r.exit_code == 0, (r.stdout, r.stderr)
    clean_dir = tmp_path / "clean"
    clean_dir.mkdir()
    r, clean = _run(clean_dir)
    assert mutating.status == clean.status == "ok"
    for column in ("theta2", "theta3", "theta_des2", "theta_des3", "u_d2"):
        assert np.array_equal(mutating.column(column), clean.column(column)), column


# ---------------------------------------------------------------------------------------------
# outputs and exits


@pytest.mark.parametrize("body, reason", [
    ("        return np.zeros(6) + 0.1j", "complex"),
    ("        return np.zeros(6, dtype=complex)", "complex"),
    ("        return ['a'] * 6", "damper step returned list"),
    ("        return np.full(6, np.inf)", "non-finite"),
    ("        raise SystemExit(3)", "SystemExit: 3"),
    ("        import sys\n        sys.exit(3)", "SystemExit: 3"),
    ("        raise KeyboardInterrupt", "KeyboardInterrupt"),
    ("        raise RuntimeError('boom')", "RuntimeError: boom"),
    ("        import os\n        os._exit(3)", "exit status 3"),
    ("        import os, signal\n        os.kill(os.getpid(), signal.SIGKILL)", "signal 9"),
    ("        import sys\n        sys.stdout.close()\n        sys.stderr.close()\n"
     "        raise ValueError('closed')", "ValueError: closed"),
])
def test_a_misbehaving_step_is_a_failed_run_and_the_command_goes_on(tmp_path, body, reason):
    # the damper says where it runs first: in a process of its own, never the command's (the
    # earlier code gave some of these cases the same failed run, from inside the command)
    where = "        import os as _os\n        print('PID', _os.getpid(), flush=True)\n"
    r, stored = _run(tmp_path, where + body)
    assert r.exit_code == 1, (r.exit_code, r.stdout, r.stderr)  # not 3, not an interrupt
    assert "exp/mine" in r.stdout
    assert r.stderr.strip().splitlines()[-1].startswith("error: 1 of 1 runs failed")
    assert stored.status == "failed" and reason in stored.reason, stored.reason
    if reason.split(":")[0] in ("SystemExit", "KeyboardInterrupt", "RuntimeError", "ValueError"):
        assert stored.reason.startswith("damper step raised"), stored.reason
    said = stored.metadata["facts"].get("damper_output", "")
    pids = [int(w) for line in said.splitlines() if line.startswith("PID ")
            for w in line.split()[1:2]]
    assert pids and os.getpid() not in pids, said


@pytest.mark.parametrize("body, reason", [
    ("        import sys\n        sys.exit(3)", "SystemExit: 3"),
    ("        raise KeyboardInterrupt", "KeyboardInterrupt"),
    ("        import os\n        os._exit(3)", "exit status 3"),
])
def test_a_misbehaving_step_on_a_process_pool_is_a_failed_run(tmp_path, body, reason):
    r, stored = _run(tmp_path, body, "2")
    assert r.exit_code == 1, (r.exit_code, r.stdout, r.stderr)
    assert stored.status == "failed" and reason in stored.reason, stored.reason


def test_a_damper_changing_directory_moves_no_store(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    _damper(tmp_path, f"        import os\n        os.chdir({str(elsewhere)!r})")
    path = _experiment(tmp_path)
    r = _invoke("run", "exp.toml", "--data-dir", "data", "-j", "1")
    assert r.exit_code == 0, (r.stdout, r.stderr)
    assert Path.cwd() == tmp_path
    assert list((tmp_path / "data").glob("*.parquet")) and not list(elsewhere.iterdir())
    assert _stored(path, tmp_path / "data")[1].status == "ok"


# ---------------------------------------------------------------------------------------------
# streams


def test_a_printing_damper_prints_nothing_into_the_commands_output(tmp_path):
    at_import = ("print('IMPORT-NOISE')\nimport os, sys\nos.write(1, b'FD-NOISE\\n')\n"
                 "print('ERR-NOISE', file=sys.stderr)")
    body = "        print('STEP-NOISE')\n        os.write(2, b'FD2-NOISE\\n')"
    _damper(tmp_path, body, at_import=at_import, imports="import os")
    path = _experiment(tmp_path)
    r = _invoke("params", str(path), "--json")
    assert r.exit_code == 0, r.stderr
    json.loads(r.stdout)  # the parameters alone
    r = _invoke("run", str(path), "--data-dir", str(tmp_path / "data"), "-j", "1")
    assert r.exit_code == 0, (r.stdout, r.stderr)
    for noise in ("IMPORT-NOISE", "FD-NOISE", "ERR-NOISE", "STEP-NOISE", "FD2-NOISE"):
        assert noise not in r.stdout and noise not in r.stderr
    stored = _stored(path, tmp_path / "data")[1]
    kept = stored.metadata["facts"]["damper_output"]
    assert "STEP-NOISE" in kept and "FD2-NOISE" in kept


# ---------------------------------------------------------------------------------------------
# visible code and keys


def test_params_and_run_list_the_foreign_code(tmp_path):
    damper = _damper(tmp_path)
    path = _experiment(tmp_path)
    import hashlib

    sha = hashlib.sha256(damper.read_bytes()).hexdigest()
    r = _invoke("params", str(path))
    assert r.exit_code == 0
    assert any(line.startswith("foreign code:") and "d.py:D" in line and sha in line
               and str(damper) in line for line in r.stdout.splitlines())
    r = _invoke("params", str(path), "--json")
    assert sha in r.stderr and sha not in r.stdout
    r = _invoke("run", str(path), "--data-dir", str(tmp_path / "data"), "-j", "1")
    assert r.exit_code == 0 and sha in r.stderr
    # a built-in experiment executes no foreign code
    r = _invoke("params", str(BASE_FILE.parent / "fig7.toml"))
    assert "foreign code" not in r.stdout


def test_a_file_dampers_key_is_relative_to_its_experiment(tmp_path):
    keys = []
    for where in ("one", "two/deeper"):
        folder = tmp_path / where
        folder.mkdir(parents=True)
        _damper(folder)
        keys.append(_stored(_experiment(folder), tmp_path / "data")[0])
    assert keys[0] == keys[1]  # the same damper in two folders: one key
    # a moved project keeps its runs: run, move, find the run stored
    project = tmp_path / "project"
    project.mkdir()
    (project / "lib").mkdir()
    _damper(project / "lib")
    exp = _experiment(project, "lib/d.py:D")
    data = tmp_path / "store"
    assert _invoke("run", str(exp), "--data-dir", str(data), "-j", "1").exit_code == 0
    moved = tmp_path / "moved"
    shutil.move(project, moved)
    key, stored = _stored(moved / "exp.toml", data)
    assert stored is not None and stored.status == "ok"
    assert stored.config["run"]["damper"] == "lib/d.py:D"
    assert str(tmp_path) not in json.dumps(stored.config)
    # another file at the same place is another key
    (moved / "lib" / "d.py").write_text((moved / "lib" / "d.py").read_text() + "\n# edit\n")
    assert _stored(moved / "exp.toml", data)[0] != key


def test_reproduce_runs_only_its_declared_experiments(tmp_path, monkeypatch):
    import repro.runs.experiment as experiment_module

    folder = tmp_path / "experiments"
    shutil.copytree(BASE_FILE.parent, folder)
    _damper(folder, "        pass", name="dropped.py")
    _experiment(folder, "dropped.py:D").rename(folder / "dropped.toml")
    monkeypatch.setattr(experiment_module, "EXPERIMENTS_DIR", folder)
    assert "dropped" in experiment_module.experiment_names()
    assert pipeline_experiment_names() == list(PIPELINE_EXPERIMENTS) == [
        "fig7", "fig8", "fig9", "fig10"]
    assert "dropped" in pipeline_experiment_names(every_file=True)
    r = _invoke("reproduce", "--help")
    assert "--every-experiment-file" in r.stdout


def test_built_in_dampers_stay_in_process(monkeypatch):
    """No subprocess for the built-ins (their runs stay fast and bit-identical)."""
    import subprocess

    from repro.control.registry import make_damper
    from repro.model.params import load_params

    def refuse(*a, **k):
        raise AssertionError("a built-in damper started a process")

    monkeypatch.setattr(subprocess, "Popen", refuse)
    params = load_params()
    assert make_damper(params, "pd", np.ones((6, 6))).__class__.__name__ == "PDDamper"
    assert make_damper(params, "none") is None


def test_no_damper_process_outlives_its_run(tmp_path):
    r, stored = _run(tmp_path, "        import time\n        time.sleep(1e6)", budget=BUDGET)
    assert stored.status == "failed"
    mine = [p for p in Path("/proc").iterdir() if p.name.isdigit()]
    left = []
    for p in mine:
        try:
            cmd = (p / "cmdline").read_bytes()
            env_parent = f"REPRO_DAMPER_PARENT={os.getpid()}".encode()
            if b"repro.control.damper_worker" in cmd and env_parent in (p / "environ"
                                                                        ).read_bytes():
                left.append(p.name)
        except OSError:
            continue
    assert not left, left


@pytest.mark.timing  # sleeps on the wall clock against a budget: run alone (pyproject.toml)
def test_the_budget_is_the_sum_of_the_calls_not_each_one(tmp_path):
    """Steps of 0.3 s each against 1 s left of the budget once the damper is built: each call
    alone fits, their sum does not; the fourth at the latest is over (0.3 x 4 = 1.2 s of
    sleep alone), and the time charged when it stops is the budget (its own time, summed)."""
    from types import SimpleNamespace

    from repro.control.contain import ContainedDamper, DamperError
    from repro.model.params import load_params

    _damper(tmp_path, "        import time\n        time.sleep(0.3)")
    d = ContainedDamper(f"{tmp_path / 'd.py'}:D", load_params(), 1 / 64, None, LOOSE)
    try:
        d.process.budget = d.process.used + 1.0   # s: what is left once it is built
        z = np.zeros(6)
        m = SimpleNamespace(t=0.0, theta=z, theta_dot=z, delta=z[:3], delta_dot=z[:3])
        ref = SimpleNamespace(theta=z, theta_dot=z, theta_ddot=z)
        d.step(m, ref)                                      # 0.3 s: within what is left
        with pytest.raises(DamperError, match="damper exceeded"):
            for _ in range(3):
                d.step(m, ref)
        assert d.process.used == pytest.approx(d.process.budget, abs=0.25)
    finally:
        d.close()


@pytest.mark.timing  # sleeps on the wall clock against a budget: run alone (pyproject.toml)
def test_the_resets_time_counts_against_the_steps(tmp_path):
    """The budget is one sum over the damper's requests of every kind: 0.6 s left once it is
    built, a reset of 0.4 s fits, and then a step of 0.4 s (alone within 0.6 s) is over; the
    error names the step."""
    from types import SimpleNamespace

    from repro.control.contain import ContainedDamper, DamperError
    from repro.model.params import load_params

    _damper(tmp_path, "        import time\n        time.sleep(0.4)")
    (tmp_path / "d.py").write_text((tmp_path / "d.py").read_text().replace(
        "    def reset(self):\n        pass",
        "    def reset(self):\n        import time\n        time.sleep(0.4)"))
    d = ContainedDamper(f"{tmp_path / 'd.py'}:D", load_params(), 1 / 64, None, LOOSE)
    try:
        d.process.budget = d.process.used + 0.6   # s left once built
        d.reset()
        z = np.zeros(6)
        m = SimpleNamespace(t=0.0, theta=z, theta_dot=z, delta=z[:3], delta_dot=z[:3])
        with pytest.raises(DamperError, match="damper exceeded .*step at t = 0.0000 s"):
            d.step(m, SimpleNamespace(theta=z, theta_dot=z, theta_ddot=z))
    finally:
        d.close()
