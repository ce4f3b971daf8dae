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
