"""Robustness Monte Carlo (issue 7): the draws are seeded and independent of N, perturbations
land on the intended parameters, the three controllers share each perturbed plant, and a tiny
study gives its summary, paired comparisons, tables and figure."""

from __future__ import annotations

import numpy as np
import pytest

from repro.analysis.metric_registry import name as metric_name
from repro.control.registry import DAMPER_GROUPS
from repro.model.params import BASE_FILE, ParamsError
from repro.runs.executors import SerialExecutor
from repro.runs.store import RunStore
from repro.studies.montecarlo import (
    CONTROLLERS,
    draw_sample,
    load_montecarlo_spec,
    montecarlo_configs,
    perturbed_params,
    run_montecarlo,
    summary_lines,
    write_montecarlo_tables,
)


@pytest.fixture()
def tiny_study(tmp_path):
    params = tmp_path / "fast.toml"
    params.write_text(f'inherits = "{BASE_FILE}"\n[trajectories]\nt1_fast_move_time = 0.4\n'
                      't1_dwell = 0.2\n')
    study = tmp_path / "mc.toml"
    study.write_text(f'''params = "{params}"
[montecarlo]
samples = 2
seed = 5
trajectory = "T1-fast"
duration = 2.0
pd_gains = [100.0, 1.0]
vary_nn_seed = true
[montecarlo.ranges]
platform_stiffness_scale = [0.8, 1.2]
platform_mass_scale = [0.8, 1.2]
payload_mass = [0.0, 1.0]
model_mass_factor = [0.9, 1.1]
noise_scale = [0.5, 2.0]
''')
    return study


def test_default_study_file():
    spec = load_montecarlo_spec()
    assert spec.samples == 8 and spec.pd_gains is None and spec.trajectory == "T1-fast"
    assert spec.ranges["platform_stiffness_scale"] == (0.8, 1.2)
    assert spec.ranges["payload_mass"][0] == 0.0
    assert load_montecarlo_spec(samples=3, pd_gains=(1.0, 2.0)).pd_gains == (1.0, 2.0)


def test_draws_are_seeded_within_ranges_and_independent_of_n():
    spec = load_montecarlo_spec()
    small = load_montecarlo_spec(samples=2)
    assert draw_sample(spec, 1) == draw_sample(small, 1)
    assert draw_sample(spec, 0) != draw_sample(spec, 1)
    for i in range(spec.samples):
        d = draw_sample(spec, i)
        assert all(0.8 <= s <= 1.2 for s in d["stiffness_scale"])
        assert 0.8 <= d["mass_scale"] <= 1.2 and 0.0 <= d["payload_kg"] <= 1.0
        assert all(0.9 <= f <= 1.1 for f in d["model_mass_factor"])
        assert 0.5 <= d["noise_scale"] <= 2.0


def test_perturbations_land_on_the_parameters():
    spec = load_montecarlo_spec()
    p = spec.params
    draw = {"stiffness_scale": [0.8, 1.0, 1.2], "mass_scale": 1.1, "payload_kg": 0.5,
            "model_mass_factor": [1.0, 0.9, 1.1, 1.0, 1.0], "noise_scale": 2.0,
            "sensor_seed": 11, "nn_seed": 12}
    q = perturbed_params(p, draw)
    assert np.allclose(q.platform.stiffness, np.asarray(p.platform.stiffness) * [0.8, 1, 1.2])
    assert q.platform.mass == pytest.approx(1.1 * p.platform.mass)
    assert np.allclose(q.platform.inertia, 1.1 * np.asarray(p.platform.inertia))
    assert q.arm.mass[5] == pytest.approx(p.arm.mass[5] + 0.5)
    assert np.allclose(q.arm.mass[:5], p.arm.mass[:5])
    assert q.controller.model_mass_scale[0] == p.controller.model_mass_scale[0]
    assert np.allclose(q.controller.model_mass_scale[1:],
                       np.asarray(p.controller.model_mass_scale[1:]) * [1.0, 0.9, 1.1, 1, 1])
    assert q.sensors.position_noise_std == pytest.approx(2 * p.sensors.position_noise_std)
    assert (q.sensors.seed, q.nn.seed) == (11, 12)
    assert perturbed_params(p, draw, vary_nn_seed=False).nn.seed == p.nn.seed


def test_the_controllers_share_each_perturbed_plant():
    spec = load_montecarlo_spec(samples=2)
    configs, draws = montecarlo_configs(spec, (100.0, 1.0))
    assert len(configs) == 2 * len(CONTROLLERS) and len(draws) == 2
    for i in range(2):
        runs = [configs[f"mc{i}/{c}"] for c in CONTROLLERS]
        # the plant: every group but the dampers' (each run holds only its own damper's)
        plants = [{k: v for k, v in r["params"].items() if k not in DAMPER_GROUPS}
                  for r in runs]
        assert plants[0] == plants[1] == plants[2]
        assert [r["run"]["damper"] for r in runs] == list(CONTROLLERS)
    pd_cfg = configs["mc0/pd"]
    assert (pd_cfg["run"]["kdp"], pd_cfg["params"]["damper"]["kdv"]) == (100.0, 1.0)
    assert configs["mc0/nn"]["params"]["sensors"] != configs["mc1/nn"]["params"]["sensors"]


def test_tiny_study_end_to_end(tiny_study, tmp_path):
    from repro.figures.montecarlo import draw_montecarlo

    spec = load_montecarlo_spec(tiny_study)
    result = run_montecarlo(spec, RunStore(tmp_path / "data"), SerialExecutor())
    assert len(result.samples) == 6 and result.pd_gains == (100.0, 1.0)
    s = result.samples
    # rigid control, small PD gains and the NN are stable on plants within 20 % of the
    # reference over 2 s: every run ends "ok"; a crash (stored as "failed") or an instability
    # here is a regression
    assert (s.status == "ok").all(), s[["sample", "controller", "status", "reason"]]
    assert (s.vibration_m > 0).all() and (s.joint_error_rad > 0).all()
    assert np.isfinite(s[["vibration_m", "joint_error_rad"]].to_numpy()).all()
    assert list(result.summary.stable) == ["2/2"] * 3
    # the paired comparisons are the samples' own numbers, sample by sample
    vib = s.pivot(index="sample", columns="controller", values="vibration_m")
    paired = result.paired.set_index("comparison")
    # the tiny study gives its PD gains: they are "PD", not the sweep's "best PD"
    v = metric_name("residual_vibration")
    for name, a, b in ((f"{v}: NN < PD", "nn", "pd"),
                       (f"{v}: NN < rigid only", "nn", "none"),
                       (f"{v}: PD < rigid only", "pd", "none")):
        assert paired.loc[name, "fraction"] == (vib[a] < vib[b]).mean(), name
        assert paired.loc[name, "median ratio"] == pytest.approx((vib[a] / vib[b]).median())
    assert list(result.summary.controller) == ["NN damper", "PD (eq. 13)", "rigid only"]
    comparisons = list(result.paired.comparison)
    assert f"{v}: NN < PD" in comparisons and not any("best" in c for c in comparisons[:3])
    assert "claim nn-beats-best-pd passes" in comparisons
    assert all(0.0 <= f <= 1.0 for f in result.paired.fraction)
    assert summary_lines(result)[0].startswith("2 samples (seed 5)")
    assert "PD gains as given (not from the sweep): K_dp = 100, K_dv = 1" in summary_lines(
        result)[0] and "best PD" not in summary_lines(result)[0]
    paths = write_montecarlo_tables(result, tmp_path / "out")
    assert [p.name for p in paths] == ["montecarlo_samples.csv", "montecarlo_summary.csv",
                                       "montecarlo_paired.csv"]
    assert all(p.stat().st_size > 0 for p in draw_montecarlo(result, tmp_path / "figs"))


def test_bad_study_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(f'params = "{BASE_FILE}"\n[montecarlo]\nsamples = 0\n[montecarlo.ranges]\n')
    with pytest.raises(ParamsError, match="ranges"):
        load_montecarlo_spec(bad)
