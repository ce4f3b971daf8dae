"""The "inconclusive" verdict (issue 12 section 3): a vibration comparison whose runs both stay
within NOISE_MULTIPLE x the sensors' noise floor is neither a pass nor a fail; above it the
verdict follows the numbers. Synthetic runs (tests/synthetic_runs.py) with a stated noise std."""

from __future__ import annotations

import math

import numpy as np
import pytest
import synthetic_runs as syn

from repro.analysis.claims import (
    NOISE_MULTIPLE,
    VERDICTS,
    combine_verdict,
    evaluate_claim,
    grid_noise_level,
    load_claims,
)
from repro.analysis.grid import PointMetrics
from repro.report import reproduction_mark

CLAIMS = {c.id: c for c in load_claims(evidence="runs")}
NOISE = 1e-4  # m: the readings' noise std the synthetic configs declare


def _noisy(run, noise: float = NOISE):
    config = dict(run.config)
    config["params"] = {"sensors": {**syn.SENSORS, "position_noise_std": noise}}
    return run.replaced(config=config)


def _fig8(kd0_amp: float, nn_decay: float) -> dict:
    """Fig. 8's runs: undamped kd0 (amplitude kd0_amp, decay 1/s) and NN (decay nn_decay)."""
    runs = {"kd0": syn.run("kd0", amp=kd0_amp), "nn": syn.run("nn", damper="nn",
                                                              amp=kd0_amp, decay=nn_decay)}
    return {"fig8": {k: _noisy(v) for k, v in runs.items()}}


def _kd0_level(amp: float) -> float:
    """kd0's residual RMS in fig8-damped-rms's window, in units of NOISE (analytic check)."""
    run = syn.run("kd0", amp=amp)
    from repro.analysis.metrics import residual_rms
    return residual_rms(run, "m2", run.motion_time, run.motion_time + 2.0) / NOISE


def test_verdicts_include_inconclusive():
    assert "inconclusive" in VERDICTS and NOISE_MULTIPLE > 2.0


def test_reference_within_the_noise_is_inconclusive():
    amp = 3e-4  # m: a small undamped vibration (its level is measured below, not assumed)
    level = _kd0_level(amp)
    assert level < NOISE_MULTIPLE
    claim = CLAIMS["fig8-damped-rms"]
    # the NN damps well (4/s against 1/s): a pass on the numbers, but within the noise
    r = evaluate_claim(claim, _fig8(amp, nn_decay=4.0))
    assert r.verdict == "inconclusive"
    assert r.values["m2"] <= 0.5                  # the ratio alone would pass
    assert r.noise["m2"] == pytest.approx(level, rel=1e-6)
    assert "within the noise" in r.measured() and f"{level:.2f}" in r.measured()
    assert r.holds is None
    # the same, not damped (ratio 1): a fail on the numbers, still inconclusive
    assert evaluate_claim(claim, _fig8(amp, nn_decay=1.0)).verdict == "inconclusive"


def test_reference_above_the_noise_gives_pass_or_fail():
    amp = 3e-3  # ten times larger: kd0 well above the multiple
    assert _kd0_level(amp) > NOISE_MULTIPLE
    claim = CLAIMS["fig8-damped-rms"]
    assert evaluate_claim(claim, _fig8(amp, nn_decay=4.0)).verdict == "pass"
    assert evaluate_claim(claim, _fig8(amp, nn_decay=1.0)).verdict == "fail"


def test_a_larger_run_above_the_noise_decides_even_if_the_reference_is_below():
    # speed-degrades: the fast kd0 (3 mm amplitude) against a slow run at the noise: the ratio
    # is resolved (the slow run cannot read below the noise), so it passes
    fast = _noisy(syn.run("kd0", amp=3e-3))
    slow = _noisy(syn.run("kd0-slow", trajectory="T1-slow", motion_time=5.0, amp=1e-4))
    r = evaluate_claim(CLAIMS["speed-degrades"], {"fig7": {"kd0": fast, "kd0-slow": slow}})
    assert r.verdict == "pass" and r.noise["m2"] > NOISE_MULTIPLE


def test_non_vibration_claims_are_not_judged_by_the_noise():
    runs = _fig8(3e-4, 4.0)
    r = evaluate_claim(CLAIMS["fig8-joint-tracking"], runs)
    assert r.verdict in ("pass", "fail") and r.noise == {}


def test_combine_rules():
    ok, clear = {"a": True, "b": False}, {"a": True, "b": False}
    assert combine_verdict(ok, clear, "all") == "inconclusive"   # b's failure is in the noise
    assert combine_verdict(ok, clear, "any") == "pass"           # a passes clearly
    assert combine_verdict({"a": False, "b": True}, clear, "all") == "fail"
    assert combine_verdict({"a": False, "b": True}, clear, "any") == "inconclusive"
    assert combine_verdict({"a": True, "b": True}, {"a": True, "b": True}, "all") == "pass"


def _point(vibration: float, floor: float = NOISE) -> PointMetrics:
    return PointMetrics("ok", "", math.nan, math.nan, vibration, floor, 0.01, 8.0, 1.0, "k")


def test_grid_kind_within_the_noise():
    assert grid_noise_level([0.0], NOISE) == pytest.approx(1.0)       # pure noise reads 1
    assert grid_noise_level([np.sqrt(8) * NOISE], NOISE) == pytest.approx(3.0)
    from repro.analysis.claims import _within_noise
    _, ok = _within_noise("m", True, _point(1e-4), 2e-4)
    assert ok == "inconclusive"
    _, ok = _within_noise("m", True, _point(1e-4), 5e-4)
    assert ok is True


class _R:
    def __init__(self, verdict: str) -> None:
        self.verdict = verdict


def test_mark_counts_inconclusive_as_not_reproduced():
    assert reproduction_mark([_R("pass"), _R("pass")]) == "[Re]"
    assert reproduction_mark([_R("pass"), _R("inconclusive")]) == "[~Re]"
    assert reproduction_mark([_R("inconclusive")]) == "[¬Re]"
