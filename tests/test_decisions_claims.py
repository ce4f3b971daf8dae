"""The claims' decisions at their edges (issue 35 item 1): the noise rule exactly at
NOISE_MULTIPLE, and the verdict of a claim over seeds read from the seeds' median, against an
independent median of the seeds judged one by one. Synthetic runs (tests/synthetic_runs.py)."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pandas as pd
import pytest
import synthetic_runs as syn

from repro.analysis import metrics as mt
from repro.analysis.claims import NOISE_MULTIPLE, evaluate_claim, load_claims
from repro.runs.store import StoredRun

CLAIMS = {c.id: c for c in load_claims(evidence="runs")}
WINDOW = 2.0   # s, fig8-damped-rms's window after the motion (experiments/claims.toml)


def _fig8_run(label: str, scale: float, noise_std: float, motion_time: float = 2.6,
              trajectory: str = "T1-fast") -> StoredRun:
    """A run whose m2 and m3 both read ``scale`` x the synthetic decaying sinusoid, with the
    readings' noise std ``noise_std`` (m) in its config."""
    cols = syn.columns(nn=label == "nn", motion_time=motion_time)
    osc = cols["m2"] - 0.02
    cols["m2"], cols["m3"] = 0.02 + scale * osc, 0.03 + scale * osc
    config = syn.config(label, damper="nn" if label == "nn" else "pd", trajectory=trajectory,
                        motion_time=motion_time)
    config["params"]["sensors"] = {**syn.SENSORS, "position_noise_std": noise_std}
    return StoredRun.from_frame(label, pd.DataFrame(cols), motion_time=motion_time,
                                duration=8.0, config=config)


def _std_at_exactly(level: float) -> float:
    """The noise std (m) at which a run's residual RMS in the window after its motion (2.6 s)
    is exactly ``level`` times the reading's noise (stepping one ulp at a time around
    rms / level)."""
    run = _fig8_run("kd0", 1.0, 1.0)
    rms = mt.residual_rms(run, "m2", 2.6, 2.6 + WINDOW)
    std = rms / level
    for _ in range(64):
        floor = mt.reading_noise_rms({"params": {"sensors": {"position_noise_std": std}}})
        if rms / floor == level:
            return std
        std = math.nextafter(std, math.inf if rms / floor > level else 0.0)
    raise AssertionError("no noise std gives the level exactly")


def test_a_comparison_exactly_at_the_noise_multiple_is_decided():
    """kd0 at exactly NOISE_MULTIPLE x the noise floor in the window (on both sensors), the NN
    at a quarter of it: the ratio 0.25 is decided (pass); with the floor a hair larger (the
    level a hair below the multiple) it is inconclusive."""
    claim = CLAIMS["fig8-damped-rms"]
    std = _std_at_exactly(NOISE_MULTIPLE)

    def fig8(noise_std: float) -> dict:
        return {"fig8": {"kd0": _fig8_run("kd0", 1.0, noise_std),
                         "nn": _fig8_run("nn", 0.25, noise_std)}}

    at = evaluate_claim(claim, fig8(std))
    assert at.noise == {"m2": NOISE_MULTIPLE, "m3": NOISE_MULTIPLE}
    assert at.values["m2"] == pytest.approx(0.25, rel=1e-12)
    assert at.verdict == "pass"
    below = evaluate_claim(claim, fig8(std * (1 + 2 ** -30)))
    assert below.noise["m2"] < NOISE_MULTIPLE and below.verdict == "inconclusive"
    # the same decided ratio, not a pass: the NN not damped (ratio 1) fails at the multiple
    undamped = {"fig8": {"kd0": _fig8_run("kd0", 1.0, std), "nn": _fig8_run("nn", 1.0, std)}}
    assert evaluate_claim(claim, undamped).verdict == "fail"


def test_the_larger_run_exactly_at_the_multiple_decides_a_greater_than_claim():
    """speed-degrades (fast / slow residual >= 2, the fast run the larger): the fast run at
    exactly NOISE_MULTIPLE x the floor, the slow one at a quarter of its amplitude: decided,
    a pass; a hair below the multiple, inconclusive; the slow run as large, decided, a fail."""
    claim = CLAIMS["speed-degrades"]
    std = _std_at_exactly(NOISE_MULTIPLE)

    def fig7(noise_std: float, slow_scale: float) -> dict:
        return {"fig7": {"kd0": _fig8_run("kd0", 1.0, noise_std),
                         "kd0-slow": _fig8_run("kd0-slow", slow_scale, noise_std, 5.0,
                                               "T1-slow")}}

    at = evaluate_claim(claim, fig7(std, 0.25))
    assert at.noise["m2"] == NOISE_MULTIPLE and at.verdict == "pass"
    assert evaluate_claim(claim, fig7(std * (1 + 2 ** -30), 0.25)).verdict == "inconclusive"
    assert evaluate_claim(claim, fig7(std, 1.0)).verdict == "fail"


def _seeded(ratios: list[float]) -> dict:
    """Fig. 8's runs with NN seeds nn, nn.s1, ... whose residual vibration is ``ratios`` x
    kd0's (noise-free)."""
    runs = syn.figure_runs(8)
    kd0_amp = 3e-4   # m: syn.figure_runs's kd0, decay 1/s as the NN seeds below
    for i, r in enumerate(ratios):
        label = "nn" if i == 0 else f"nn.s{i}"
        runs[label] = syn.run(label, damper="nn", amp=r * kd0_amp)
    return {"fig8": runs}


@pytest.mark.parametrize("ratios", [
    [0.1, 0.45, 0.3, 0.2, 0.4],     # median 0.3; mean 0.29; the first seed 0.1
    [0.4, 0.05, 0.35, 0.45, 0.3],   # median 0.35; max 0.45
])
def test_the_seeds_value_is_the_median_of_each_seeds_own(ratios):
    """An independent median: each seed judged alone (a one-seed experiment), then
    statistics.median of their values; the multi-seed claim's value is that median, whatever
    the order of the seeds."""
    claim = CLAIMS["fig8-damped-rms"]
    alone = [evaluate_claim(claim, _seeded([r])).values for r in ratios]
    for sig in ("m2", "m3"):
        expected = statistics.median(v[sig] for v in alone)
        assert expected == pytest.approx(statistics.median(ratios), rel=1e-9)
        for order in (ratios, ratios[::-1], sorted(ratios)):
            r = evaluate_claim(claim, _seeded(order))
            assert r.values[sig] == pytest.approx(expected, rel=1e-12), order
            assert r.verdict == "pass" and f"{len(ratios)}/{len(ratios)} seeds pass" in r.note


def test_a_median_between_two_seeds_of_an_even_count():
    """Four seeds 0.2, 0.3, 0.6, 0.7: the median 0.45 lies between the two middle seeds, is
    below the 0.5 threshold, but only half the seeds agree: inconclusive (SEED_AGREEMENT)."""
    claim = CLAIMS["fig8-damped-rms"]
    r = evaluate_claim(claim, _seeded([0.7, 0.2, 0.6, 0.3]))
    assert r.values["m2"] == pytest.approx(0.45, rel=1e-9)
    assert r.verdict == "inconclusive" and "2/4 seeds pass" in r.note
    assert np.isfinite(r.values["m3"])
