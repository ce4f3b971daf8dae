"""A researcher's own damper named in an experiment file (issue 15 section 1): the example runs
end to end, bad dampers are one line and exit 2 or a stored "failed" run, and an edited damper
file is recomputed."""

from __future__ import annotations

import importlib.util
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.control.registry import DAMPERS, damper_kind, make_damper, resolve_damper_name
from repro.loop.execute import execute_run
from repro.model.params import BASE_FILE, ParamsError, load_params
from repro.model.plant import build_tree, natural_frequencies
from repro.model.signals import Reference, SampledMeasurement
from repro.runs.experiment import experiment_configs, load_experiment, stored_signs
from repro.runs.store import RunStore

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "custom_damper"

#: A damper that needs no sign matrix (no identification: fast) and returns ``OUT``.
FIXED = '''
import numpy as np

class Fixed:
    """returns a fixed torque"""
    uses_sign_matrix = False

    def __init__(self, params, sample_time, sign_matrix, reference):
        assert sign_matrix is None
        self.sample_time = sample_time

    def reset(self):
        pass

    def step(self, measurement, reference):
        return OUT

    def state(self):
        return {}
'''


def _experiment(folder: Path, damper: str, duration: float = 0.5) -> Path:
    path = folder / "exp.toml"
    path.write_text(f'''inherits = "{BASE_FILE}"
[experiment]
trajectory = "hold"
duration = {{ value = {duration}, unit = "s", source = "test: short" }}
[[runs]]
label = "mine"
damper = "{damper}"
''')
    return path


def _run(*args: str):
    return CliRunner().invoke(main, list(args))


def _stored(path: Path, data: Path) -> dict:
    experiment = load_experiment(path)
    store = RunStore(data)
    return {label: (store.key_for(config), store.get(config))
            for label, config in experiment_configs(experiment, stored_signs(store)).items()}


def _readme_table_is_the_output(output: str) -> None:
    """Every row of the README's table is the row `repro run` printed now (same rounding)."""
    readme = (EXAMPLE / "README.md").read_text()
    for label in ("modal", "kd0"):
        printed = next(line.split() for line in output.splitlines()
                       if line.startswith(f"fig8_modal/{label} "))
        row = f"| {label} | {printed[2]} | {printed[3]} | {printed[4]} |"
        assert row in readme, f"README table is stale: expected {row!r}"


def _readme_ratios_are_the_claims(data: Path) -> None:
    """The ratios and verdicts the README states are the claims' current ones."""
    from repro.analysis.claims import check_claims

    readme = " ".join((EXAMPLE / "README.md").read_text().split())
    results = {r.id: r for r in check_claims(RunStore(data), EXAMPLE / "claims.toml")[0]}
    rms = results["modal-fig8-damped-rms"].values
    assert f"is {rms['m2']:.3g} (m2) and {rms['m3']:.3g} (m3) times" in readme
    track = results["modal-fig8-joint-tracking"].values
    assert f"{track['joint 2']:.3g} / {track['joint 3']:.3g} of inverse dynamics" in readme
    verdicts = {cid: r.verdict for cid, r in results.items()}
    assert verdicts == {"modal-fig8-damped-rms": "fail", "modal-fig8-damped-quickly": "fail",
                        "modal-fig8-joint-tracking": "pass"}, "README's verdicts are stale"


def test_example_claims_are_the_papers_claims_field_for_field():
    """The example's claims file is Fig. 8's claims with only id, experiment and run changed,
    so it cannot keep criteria the main file has revised."""
    import tomllib

    main_claims = {c["id"]: c for c in
                   tomllib.loads((BASE_FILE.parent / "claims.toml").read_text())["claims"]}
    example = tomllib.loads((EXAMPLE / "claims.toml").read_text())["claims"]
    assert [c["id"] for c in example] == ["modal-fig8-damped-rms", "modal-fig8-damped-quickly",
                                          "modal-fig8-joint-tracking"]
    for c in example:
        original = main_claims[c["id"].removeprefix("modal-")]
        assert c["run"] == "modal" and c["experiment"].endswith("fig8_modal.toml")
        same = {k: v for k, v in c.items() if k not in ("id", "experiment", "run")}
        assert same == {k: v for k, v in original.items()
                        if k not in ("id", "experiment", "run")}, c["id"]


def test_example_runs_end_to_end_and_an_edited_damper_is_recomputed(tmp_path, monkeypatch):
    monkeypatch.chdir(EXAMPLE.parents[1])  # the claims file names the experiment from the root
    data = tmp_path / "data"
    r = _run("run", str(EXAMPLE / "fig8_modal.toml"), "--data-dir", str(data), "--jobs", "1")
    assert r.exit_code == 0, r.output
    _readme_table_is_the_output(r.output)
    runs = _stored(EXAMPLE / "fig8_modal.toml", data)
    key, modal = runs["modal"]
    assert modal is not None and modal.status == "ok", modal and modal.reason
    # the key names the file relative to the experiment file, never where it is (issue 23)
    assert modal.config["run"]["damper"] == "modal_damper.py:ModalDamper"
    assert "runtime" not in modal.config
    u_d = modal.to_pandas()[["u_d2", "u_d3"]].to_numpy()
    assert np.max(np.abs(u_d)) > 0.1  # N m: the damper acted
    assert np.max(np.abs(u_d)) <= 10.0 + 1e-12  # its U_MAX
    assert runs["kd0"][1].status == "ok"
    # the example's claims file checks Fig. 8's claims on the modal run (paths from the root)
    r = _run("check", "--claims", str(EXAMPLE / "claims.toml"), "--data-dir", str(data))
    assert r.exit_code == 0, r.output
    for claim in ("modal-fig8-damped-rms", "modal-fig8-damped-quickly",
                  "modal-fig8-joint-tracking"):
        assert claim in r.output
    _readme_ratios_are_the_claims(data)

    # a copy of the example; editing its damper file changes the key and recomputes the run
    copy = tmp_path / "mine"
    shutil.copytree(EXAMPLE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    exp = copy / "fig8_modal.toml"
    exp.write_text(exp.read_text().replace('"../../experiments/base.toml"', f'"{BASE_FILE}"')
                   .replace("value = 8.0", "value = 1.0"))
    assert _run("run", str(exp), "--data-dir", str(data), "--jobs", "1").exit_code == 0
    before, first = _stored(exp, data)["modal"]
    assert first.status == "ok"
    damper_file = copy / "modal_damper.py"
    damper_file.write_text(damper_file.read_text().replace("ZETA_ADD = 0.05", "ZETA_ADD = 0.1"))
    after, missing = _stored(exp, data)["modal"]
    assert after != before and missing is None
    r = _run("run", str(exp), "--data-dir", str(data), "--jobs", "1")
    assert r.exit_code == 0, r.output
    _, second = _stored(exp, data)["modal"]
    assert second.status == "ok"
    # the stronger feedback gives other torques: the run was recomputed with the new code
    assert not np.array_equal(first.column("u_d2"), second.column("u_d2"))


@pytest.mark.parametrize("source, damper, message", [
    ("def broken(:\n", "d.py:Fixed", "does not import"),
    (FIXED.replace("OUT", "np.zeros(6)"), "d.py:Missing", "defines no class 'Missing'"),
    (FIXED.replace("def state", "def other"), "d.py:Fixed", "has no method state"),
    (FIXED, "nowhere.py:Fixed", "no such file"),
    (FIXED, "no_such_package_xyz.module:Fixed", "does not import"),
    (FIXED, "nosuchdamper", "unknown controller"),
])
def test_a_bad_damper_is_one_line_and_exit_2(tmp_path, source, damper, message):
    (tmp_path / "d.py").write_text(source)
    path = _experiment(tmp_path, damper)
    with pytest.raises(ParamsError, match=message):
        load_experiment(path)
    r = _run("run", str(path), "--data-dir", str(tmp_path / "data"), "--jobs", "1")
    assert r.exit_code == 2
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0]


@pytest.mark.parametrize("out, reason", [
    ("0.5", "shape ()"),
    ("np.zeros(2)", "shape (2,)"),
    ("np.full(6, np.nan)", "non-finite"),
])
def test_a_damper_returning_a_bad_torque_is_stored_as_failed(tmp_path, out, reason):
    (tmp_path / "d.py").write_text(FIXED.replace("OUT", out))
    path = _experiment(tmp_path, "d.py:Fixed")
    data = tmp_path / "data"
    r = _run("run", str(path), "--data-dir", str(data), "--jobs", "1")
    # a failed run is no result: the table, then one summary line, exit 1 (issue 23)
    assert r.exit_code == 1, r.output
    assert r.output.strip().splitlines()[-1].startswith("error: 1 of 1 runs failed (exp/mine")
    _, stored = _stored(path, data)["mine"]
    assert stored.status == "failed"
    assert "damper step returned" in stored.reason and reason in stored.reason


def test_an_importable_module_damper_without_signs(tmp_path, monkeypatch):
    (tmp_path / "my_damper_mod_xyz.py").write_text(FIXED.replace("OUT", "np.full(6, 0.25)"))
    monkeypatch.syspath_prepend(str(tmp_path))
    path = _experiment(tmp_path, "my_damper_mod_xyz:Fixed")
    data = tmp_path / "data"
    assert _run("run", str(path), "--data-dir", str(data), "--jobs", "1").exit_code == 0
    _, stored = _stored(path, data)["mine"]
    assert stored.status == "ok", stored.reason
    assert "sign_matrix" not in stored.config["design"]  # uses_sign_matrix = False
    assert len(stored.config["design"]["damper_source_sha256"]) == 64
    assert np.allclose(stored.column("u_d1")[:-1], 0.25)
    sys.modules.pop("my_damper_mod_xyz", None)


def test_built_ins_and_user_classes_share_one_resolution(tmp_path):
    for name, kind in DAMPERS.items():
        assert damper_kind(name) is kind and kind.source_file is None
        assert resolve_damper_name(name, tmp_path) == name
    resolved = resolve_damper_name("modal_damper.py:ModalDamper", EXAMPLE)
    assert resolved == f"{EXAMPLE / 'modal_damper.py'}:ModalDamper"
    kind = damper_kind(resolved)
    assert kind.uses_sign_matrix and kind.source_file == EXAMPLE / "modal_damper.py"
    params = load_params()
    with pytest.raises(ValueError, match="needs the sign matrix"):
        make_damper(params, resolved)
    d = make_damper(params, resolved, np.ones((6, 6)))  # contained: in a process of its own
    try:
        d.reset()
        assert d.step(SampledMeasurement(0.0, np.zeros(6), np.zeros(6)),
                      Reference(np.zeros(6), np.zeros(6), np.zeros(6))).shape == (6,)
    finally:
        d.close()
    # the example's damping matrix adds ZETA_ADD to each platform mode: Phi' C Phi diagonal
    # (the test imports the example itself: the package never does)
    spec = importlib.util.spec_from_file_location("modal_example", EXAMPLE / "modal_damper.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    own = module.ModalDamper(params=params, sample_time=1 / 64, sign_matrix=np.ones((6, 6)),
                             reference=None)
    freqs, phi = natural_frequencies(build_tree(params, locked_arm=True))
    assert np.allclose(phi.T @ own.c @ phi, np.diag(2 * module.ZETA_ADD * 2 * np.pi * freqs),
                       rtol=1e-9, atol=1e-9 * np.max(own.c))


def test_a_damper_file_edited_after_configuring_fails_rather_than_mislabels(tmp_path):
    (tmp_path / "d.py").write_text(FIXED.replace("OUT", "np.zeros(6)"))
    experiment = load_experiment(_experiment(tmp_path, "d.py:Fixed"))
    config = experiment_configs(experiment)["mine"]
    assert execute_run(config).status == "ok"
    (tmp_path / "d.py").write_text(FIXED.replace("OUT", "np.ones(6)"))
    outcome = execute_run(config)  # the stored key would name the old file's code
    assert outcome.status == "failed" and "changed after the run was configured" in outcome.reason
