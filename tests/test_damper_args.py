"""A user's damper class takes keyword arguments from an experiment file's [[runs]]
(``damper_args``, part of the run key), and declares what the contest tunes it over
(``tunables``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from repro.model.params import BASE_FILE, ParamsError

DAMPER = '''
import numpy as np


class GainDamper:
    """Rate feedback of the heave on joint 2 with one gain."""

    uses_sign_matrix = False
    tunables = {"gain": {"range": [100.0, 1000.0], "unit": "N m s/m", "zero": False,
                         "why": "test: the size of the PD's K_dv that acts"}}

    def __init__(self, params, sample_time, sign_matrix, reference, gain=0.0):
        self.gain = float(gain)
        self.reference = reference

    def reset(self):
        self.reference.reset()

    def step(self, measurement, reference):
        _, rate = self.reference(measurement.delta, measurement.delta_dot)
        u = np.zeros(6)
        u[1] = -self.gain * rate[0]
        return u

    def state(self):
        return {"gain": self.gain}
'''


def _experiment(tmp_path, args: str, damper: str = "gain_damper.py:GainDamper"):
    (tmp_path / "gain_damper.py").write_text(DAMPER)
    path = tmp_path / "exp.toml"
    path.write_text(f'inherits = "{BASE_FILE}"\n[experiment]\nfigure = 0\ntitle = "t"\n'
                    f'trajectory = "T1-fast"\nduration = {{ value = 3.0, unit = "s", '
                    f'source = "test" }}\n[[runs]]\nlabel = "a"\ndamper = "{damper}"\n{args}')
    return path


def test_keyword_arguments_reach_the_class_and_key_the_run(tmp_path):
    from repro.runs.experiment import experiment_configs, load_experiment, run_experiment
    from repro.runs.store import RunStore

    store = RunStore(tmp_path / "data")
    runs = {}
    keys = set()
    for gain in (0.0, 500.0):
        exp = load_experiment(_experiment(tmp_path, f"damper_args = {{ gain = {gain} }}\n"))
        (config,) = experiment_configs(exp).values()
        assert config["run"]["damper_args"] == {"gain": gain}
        keys.add(store.key_for(config))
        runs[gain] = run_experiment(exp, store)["a"]
    assert len(keys) == 2
    u0, u1 = (runs[g].column("u_d2") for g in (0.0, 500.0))
    assert not np.any(u0) and np.any(u1)
    # a run without damper_args keeps the config (and key) it had before the option existed
    exp = load_experiment(_experiment(tmp_path, ""))
    (config,) = experiment_configs(exp).values()
    assert "damper_args" not in config["run"]


@pytest.mark.parametrize("args, damper, message", [
    ("damper_args = { gain = 5.0 }\n", "pd", "only a user's damper class"),
    ("damper_args = { gain = nan }\n", "gain_damper.py:GainDamper", "finite"),
    ("damper_args = 3\n", "gain_damper.py:GainDamper", "table"),
])
def test_bad_keyword_arguments_are_one_line(tmp_path, args, damper, message):
    from repro.runs.experiment import load_experiment

    with pytest.raises(ParamsError, match=message):
        load_experiment(_experiment(tmp_path, args, damper))


def test_the_contest_tunes_a_users_declared_keyword(tmp_path, monkeypatch):
    from repro.control import registry
    from repro.runs.store import RunStore
    from repro.studies import contest as ct

    (tmp_path / "gain_damper.py").write_text(DAMPER)
    kind = registry.damper_kind(f"{tmp_path / 'gain_damper.py'}:GainDamper")
    (t,) = kind.tunables
    assert t.key == "damper_args.gain" and (t.low, t.high) == (100.0, 1000.0)
    # the PD narrowed to one point, so the contest is a handful of runs
    monkeypatch.setitem(registry.DAMPERS, "pd", dataclasses.replace(
        registry.DAMPERS["pd"], tunables=(registry.Tunable(
            "damper.kdp", "K_dp", 1000.0, 1000.0, "-", False, "test"),)))
    study = tmp_path / "contest.toml"
    study.write_text(f'params = "{BASE_FILE}"\n[contest]\ndampers = ["pd", '
                     f'"gain_damper.py:GainDamper"]\nper_decade = 1\nmax_extensions = 0\n'
                     f'realisations = 1\nholdout = 1\nrefine_rounds = 0\ncheck = false\n'
                     f'budgets = [1.5]\n'
                     f'[[conditions]]\nname = "short"\ntrajectory = "T1-fast"\n'
                     f'duration = 3.0\n')
    spec = ct.load_contest_spec(study)
    result = ct.run_contest(spec, RunStore(tmp_path / "data"))
    pts = result.points[("short", spec.dampers[1])]
    assert sorted(p.values["damper_args.gain"] for p in pts) == [100.0, 1000.0]
    assert {p.label for p in pts} == {"GainDamper-gain100", "GainDamper-gain1000"}
    # the two gains are two different runs: the keyword reached the class
    v = sorted(p.vibration for p in pts)
    assert v[0] < v[1]
