"""Imported by the process pool's fork server, and only there
(:func:`repro.runs.executors.worker_context`): the simulation's modules, and one short
rigid-body run, which loads the compiled kernels and builds the simulator's first plant once.
Every worker forked from the server then starts warm: its first point costs what any other
does. A spawned worker imports and warms up on its own first point, about 1 s of CPU each
(0.15 s of imports and 0.9 s of the first run's loading, measured on this project's 2-core
AMD EPYC host), which a contest pays twice and a test suite that starts pools in many tests
pays each time.

Nothing here may stop the server: a warm-up that fails leaves each worker to warm up on its
own first point, as a spawned one does.
"""

from __future__ import annotations

#: s simulated by the warm-up run: a few samples, enough to take every step of the loop once
WARM_DURATION = 0.05


def warm_up() -> None:
    """One rigid-body run of ``WARM_DURATION`` s (experiment fig7's ``kd0``: no damper, so no
    sign matrix or design is needed), its result dropped; any error is swallowed (see the
    module's docstring)."""
    try:
        from repro.runs.experiment import load_experiment, run_config
        from repro.runs.store import encode_run  # noqa: F401 - a pool's worker encodes its runs
        from repro.runs.task import run_task

        experiment = load_experiment("fig7")
        config = run_config(experiment, experiment.run("kd0"))
        config["run"] = dict(config["run"], duration=WARM_DURATION)
        run_task(config)
    except Exception:  # noqa: BLE001, S110 - see the module's docstring
        pass


warm_up()
