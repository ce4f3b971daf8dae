"""The NN's gain calibration (repro.studies.calibration): its scenario set, its chooser's
stability margin, and a tiny grid end to end."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from repro.model.params import load_params
from repro.studies import calibration as cal
from repro.studies.montecarlo import draw_sample, load_montecarlo_spec, perturbed_params


@pytest.fixture(scope="module")
def params():
    # a short bench motion keeps the motion scenario cheap; the pulse scenarios don't use it
    return load_params().replace(**{"bench.duration": 1.5})


@pytest.fixture(scope="module")
def scenarios(params):
    return cal.calibration_scenarios(params)


def test_scenarios_cover_poses_pulses_and_plants(params, scenarios):
    pulses = [s for s in scenarios if s.is_pulse]
    rest = np.array(params.arm.rest_pose)
    t1_end = rest + np.array(params.trajectories.t1_move)
    plants = {s.plant for s in pulses}
    assert plants == {"nominal"} | {f"drawn{i}" for i in range(cal.PERTURBED_PLANTS)}
    assert cal.PERTURBED_PLANTS >= 3
    # every plant x pose x pulsed joint (2 and 3), pulses at 40 % of the plant's torque limit
    assert len(pulses) == len(plants) * 2 * 2
    for plant in plants:
        mine = [s for s in pulses if s.plant == plant]
        combos = {(tuple(np.round(s.pose, 12)), s.pulse_joint) for s in mine}
        assert combos == {(tuple(np.round(p, 12)), j) for p in (rest, t1_end) for j in (1, 2)}
        for s in mine:
            assert s.pulse_torque == pytest.approx(
                cal.PULSE_FRACTION * s.params.arm.torque_limit[s.pulse_joint])
    # the perturbed plants are the Monte Carlo's draws from the calibration's own seed
    spec = load_montecarlo_spec()
    assert spec.seed != cal.PLANT_SEED
    calib_spec = dataclasses.replace(spec, params=params, seed=cal.PLANT_SEED)
    for i in range(cal.PERTURBED_PLANTS):
        p = next(s.params for s in pulses if s.plant == f"drawn{i}").to_dict()
        drawn = perturbed_params(params, draw_sample(calib_spec, i), spec.vary_nn_seed)
        assert p == drawn.to_dict()
        assert p["platform"] != params.to_dict()["platform"]
        mc = perturbed_params(params, draw_sample(spec, i), spec.vary_nn_seed)
        assert p["platform"] != mc.to_dict()["platform"]
    # the nominal plant is the parameter set itself; the bench motion is the one non-pulse
    assert all(s.params.to_dict() == params.to_dict() for s in scenarios
               if s.plant == "nominal")
    assert [s.name for s in scenarios if not s.is_pulse] == ["nominal/bench-motion"]


def _point(k1, ratio, margin_bad=None, bad=None, names=("a", "b", "c")):
    status = {n: ("unstable" if n == bad else "ok") for n in names}
    margin = {n: ("unstable" if n == margin_bad else "ok") for n in (*names, "motion")}
    return cal.CalibrationPoint(k1, 1.0, status, {n: ratio for n in names}, margin)


@pytest.mark.parametrize("scenario", ["a", "b", "c", "motion"])
def test_chooser_rejects_a_point_unstable_at_the_margin_on_any_scenario(scenario):
    best_but_fragile = _point(3000.0, 0.2, margin_bad=scenario)
    robust = _point(1000.0, 0.5)
    assert not best_but_fragile.stable_at_margin
    assert best_but_fragile.first_unstable(at_margin=True) == scenario
    assert cal.choose([best_but_fragile, robust]) is robust
    with pytest.raises(RuntimeError, match="3x"):
        cal.choose([best_but_fragile])


def test_chooser_rejects_a_point_unstable_at_its_gains_and_takes_the_least_ratio():
    unstable = _point(3000.0, 0.1, bad="b")
    assert np.isnan(unstable.residual_ratio)
    good, better = _point(100.0, 0.6), _point(300.0, 0.4)
    assert cal.choose([unstable, good, better]) is better


def test_elastic_rms_weighs_by_the_spring_rates(params):
    t = np.linspace(0.0, 2.0, 201)
    delta = np.zeros((201, 3))
    delta[:, 1] = 1e-3 * np.sin(2 * np.pi * 3 * t)  # alpha only, amplitude 1 mrad
    k_alpha = params.platform.stiffness[1]
    # RMS of sqrt(K_alpha) alpha over whole periods: sqrt(K_alpha) 1e-3 / sqrt(2)
    assert cal.elastic_rms(params, t, delta, (0.0, 2.0)) == pytest.approx(
        np.sqrt(k_alpha) * 1e-3 / np.sqrt(2), rel=1e-2)


def test_tiny_grid_end_to_end(params, scenarios):
    """Two points on every scenario with short windows: a tame one and one whose 3x gains are
    far beyond any stable learning rate; the chooser must take the tame one, the margin probe
    must stop at an unstable multiple, and the frozen zero-output net is rigid-body control."""
    res = cal.calibrate_nn(params, grid=[(300.0, 10.0), (1e6, 3e4)], window=(0.5, 1.5),
                           margin_probes=(3.0, 1e3), scenarios=scenarios)
    tame, wild = res.points
    assert tame.stable and tame.stable_at_margin
    assert not wild.stable_at_margin
    assert res.chosen is tame
    assert set(tame.ratios) == {s.name for s in scenarios if s.is_pulse}
    assert all(0.0 < r < 2.0 for r in tame.ratios.values())
    assert res.margin_stable == 3.0 and res.margin_unstable == 1e3 and res.margin_failure
    rows = {r["variant"]: r for r in res.ablation}
    frozen = rows["frozen, zero output init (eta = 0: rigid-body)"]
    # no output weights and no learning: u_d = 0 exactly, the same runs as without a damper
    assert frozen["mean ratio"] == 1.0 and frozen["min"] == 1.0 and frozen["max"] == 1.0
    assert rows["learning (zero output init)"]["mean ratio"] == pytest.approx(
        tame.residual_ratio)
