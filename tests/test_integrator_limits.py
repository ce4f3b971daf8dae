"""Numbers valid but unphysical for the explicit integrator are one line and exit 2 naming the
rule (issue 23): the stiffest rate of a joint's friction, damping or spring against the step
(lambda h <= 0.75, experiments/base.toml arm.friction_zone). Each case ran "ok" (unconverged)
or ended in a traceback before."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.model.params import BASE_FILE, STEP_RULE, ParamsError, load_params, stiffest_rates


def _file(tmp_path, body: str):
    path = tmp_path / "p.toml"
    path.write_text(f'inherits = "{BASE_FILE}"\n{body}')
    return path


@pytest.mark.parametrize("body, joint", [
    ("[arm]\nfriction_zone = 1e-9\n", "joint 4"),
    ("[arm]\nfriction_zone = 0.3\n", "joint"),
    ("[arm]\nmotor_inertia = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n", "joint"),
    ("[arm]\nmotor_viscous = [1e6, 1e6, 1e6, 1e6, 1e6, 1e6]\n", "joint"),
    ("[arm]\nmotor_coulomb_positive = [1e6, 1e6, 1e6, 1e6, 1e6, 1e6]\n", "joint"),
    ("[platform]\nstiffness = [1e15, 1e15, 1e15]\n", ""),
])
def test_a_stiff_rate_is_one_line_naming_the_rule(tmp_path, body, joint):
    path = _file(tmp_path, body)
    with pytest.raises(ParamsError, match=r"lambda h <= 0\.75") as e:
        load_params(path)
    assert joint in str(e.value)
    r = CliRunner().invoke(main, ["params", str(path)])
    assert r.exit_code == 2
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "lambda h" in lines[0]


def test_the_rule_says_which_substeps_meet_it(tmp_path):
    path = _file(tmp_path, "[arm]\nfriction_zone = 2.0\n")
    with pytest.raises(ParamsError, match=r"simulation.substeps >= \d+ meets it"):
        load_params(path)
    # and those substeps do
    message = ""
    try:
        load_params(path)
    except ParamsError as e:
        message = str(e)
    need = int(message.rsplit(">= ", 1)[1].split()[0])
    load_params(_file(tmp_path, f"[arm]\nfriction_zone = 2.0\n[simulation]\nsubsteps = {need}\n"))


def test_the_base_parameters_meet_the_rule():
    p = load_params()
    rates, names = stiffest_rates(p)
    h = 1.0 / p.simulation.sample_rate / p.simulation.substeps
    assert max(rates) * h <= STEP_RULE
    assert max(rates) * h > 0.7  # base.toml's own statement: its zone sits near the rule


def test_an_implicit_integrator_is_not_held_to_the_explicit_rule(tmp_path):
    load_params(_file(tmp_path, '[arm]\nfriction_zone = 0.3\n[simulation]\n'
                                'integrator = "GeneralizedAlpha"\n'))


def test_simulate_shorter_than_a_sample_is_exit_2():
    r = CliRunner().invoke(main, ["simulate", "--duration", "0.001"])
    assert r.exit_code == 2 and "less than one sample" in r.output
    assert "Traceback" not in r.output


# a derived set (Params.replace): what the Monte Carlo, the sweeps and per-run overrides make
DERIVED = [({"arm.friction_zone": 1e-9}, "joint 4"),
           ({"arm.motor_viscous": [1e6] * 6}, "joint"),
           ({"platform.stiffness": [1e15] * 3}, "alpha")]


@pytest.mark.parametrize("changes, joint", DERIVED)
def test_a_derived_set_breaking_the_rule_is_a_failed_run_naming_it(tmp_path, changes, joint):
    """Issue 23: the rule was checked for parameter files only; a derived set breaking it ran
    "ok" but unconverged (friction_zone 1e-9: wrist errors 4-16x off a finer step). Every
    run's config is now checked where the run is built: a stored "failed" run with the rule."""
    from repro.model.params import load_params_from_dict
    from repro.runs.executors import SerialExecutor, run_points
    from repro.runs.experiment import experiment_configs, load_experiment
    from repro.runs.store import RunStore

    derived = load_params().replace(**changes)  # a set in the making is not checked
    with pytest.raises(ParamsError, match=r"lambda h <= 0\.75") as e:
        load_params_from_dict(derived.to_dict())
    assert joint in str(e.value) and len(str(e.value).splitlines()) == 1
    config = experiment_configs(load_experiment("fig7"))["kd0"]
    config = dict(config, params=derived.to_dict(),
                  run=dict(config["run"], duration=0.25))
    report = run_points({"derived": config}, RunStore(tmp_path), SerialExecutor())
    stored = report.runs["derived"]
    assert stored.status == "failed", stored.status
    assert "lambda h <= 0.75" in stored.reason and joint in stored.reason


def test_a_derived_set_meeting_the_rule_still_runs(tmp_path):
    from repro.model.params import load_params_from_dict

    p = load_params()
    derived = p.replace(**{"arm.friction_zone": 1e-9, "simulation.substeps": 48,
                           "simulation.integrator": "GeneralizedAlpha"})
    load_params_from_dict(derived.to_dict())  # implicit: not held to the explicit rule
    load_params_from_dict(p.replace(**{"platform.mass": p.platform.mass * 1.2}).to_dict())
