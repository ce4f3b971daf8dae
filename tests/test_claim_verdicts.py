"""Every claim of ``experiments/claims.toml`` on synthetic runs whose verdict is known.

For each claim the runs are built so that the claim's statistic takes a chosen value exactly
(up to rounding): a ratio claim gets a run whose signal is the reference's scaled by the
chosen ratio (the RMS of c x is c times that of x), a settling-time claim gets a burst whose
envelope leaves the band at a chosen sample. Then the verdict must be the one the claim's
*sentence* gives (the table :data:`INTENT` below, written from the paper's words and the
thresholds' reasons in the claims file, not read from it): a clearly passing value, a clearly
failing one, values a hair on either side of the threshold, and the threshold itself.

A comparison flipped in the claims file or in the operator table of ``repro.analysis.claims`` fails
these tests; so does a window placed on the wrong run's motion, a combine rule swapped, or an
``if_unstable`` turned round.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np
import pandas as pd
import pytest

# The one place naming the claims implementation (re-point here if the package moves).
from repro.analysis.claims import evaluate_claim, load_claims
from repro.runs.store import StoredRun

CLAIMS = {c.id: c for c in load_claims(evidence="runs")}

RATE = 64.0                      # Hz, the paper's sample rate (section IV.B)
TS = 1.0 / RATE


@dataclasses.dataclass(frozen=True)
class Intent:
    """What the paper's sentence means for a claim: on which side of ``threshold`` the
    statistic passes ("above" or "below"), whether the threshold itself passes, a clearly
    passing and a clearly failing value, and what an unstable ``run`` means."""

    side: str
    threshold: float
    at_threshold: str
    clear_pass: float
    clear_fail: float
    if_unstable: str
    combine: str = "all"


#: Written from the sentences and the reasons of experiments/claims.toml (see its header: "a
#: change of less than 20 % is negligible", "at least a third lower", "within 1 s", ...).
INTENT: dict[str, Intent] = {
    # "suppression almost negligible": kdp8 / kd0 at least 0.8 (less than a 20 % reduction)
    "fig7-negligible": Intent("above", 0.8, "pass", 0.97, 0.4, "fail"),
    # "performance degrades significantly" with speed: fast / slow at least doubled
    "speed-degrades": Intent("above", 2.0, "pass", 5.0, 1.1, "pass"),
    # "damped out": NN / none at most a half
    "fig8-damped-rms": Intent("below", 0.5, "pass", 0.2, 0.9, "fail"),
    # "very quickly": settled within 1 s of the motion's end
    "fig8-damped-quickly": Intent("below", 1.0, "pass", 0.5, 2.5, "fail"),
    # "joint tracking not affected": NN / none at most 10 % larger
    "fig8-joint-tracking": Intent("below", 1.1, "pass", 1.0, 1.5, "fail"),
    # Fig. 9, "reduced" after and during the motion: at least 20 % lower
    "fig9-reduced-after": Intent("below", 0.8, "pass", 0.4, 0.97, "fail"),
    "fig9-reduced-during": Intent("below", 0.8, "pass", 0.4, 0.97, "fail"),
    # best PD "not satisfactory": longer than the 1 s of "quickly" on at least one sensor
    "pd-unsatisfactory": Intent("above", 1.0, "fail", 2.5, 0.5, "pass", combine="any"),
    # "significant improvement" of the end point: at least a third lower
    "fig10-endpoint": Intent("below", 0.667, "pass", 0.4, 0.9, "fail"),
}


def test_every_claim_has_an_intent():
    assert set(INTENT) == set(CLAIMS)


# ---------------------------------------------------------------------------------------------
# Synthetic runs with a chosen statistic
# ---------------------------------------------------------------------------------------------

#: Motion ends (s) of the runs, different per label so that a window placed on the wrong run's
#: motion end measures something else (the signal during the motion is ten times larger).
MOTION_TIME = {"run": 2.5, "reference": 4.0, "band_reference": 3.0}
DURATION = 9.0
SENSORS = {"position_noise_std": 0.0, "adc_bits": 0, "position_full_scale": 0.05}
#: A burst's envelope is above the band when more than this fraction of the envelope's window
#: lies in the burst (band / burst amplitude = 0.55 with the band reference's amplitude below):
#: 32 samples x 0.55^2 = 9.68, so 10 or more of the 32 samples.
BAND_RATIO = 0.55


def _signal_shape(t: np.ndarray, motion_time: float) -> np.ndarray:
    """Unit-amplitude vibration: a 2.5 Hz sinusoid decaying at 0.7/s after the motion (as a
    function of the time since the motion's end), ten times larger during the motion."""
    tau = t - motion_time
    after = np.exp(-0.7 * np.maximum(tau, 0)) * np.sin(2 * math.pi * 2.5 * tau + 0.3)
    return np.where(tau < 0, 10.0 * np.sin(2 * math.pi * 1.7 * t), after)


def _burst(t: np.ndarray, motion_time: float, samples: int, amp: float) -> np.ndarray:
    """+-amp alternating every sample for ``samples`` samples from the motion's end, 0 after;
    a large slow swing during the motion (outside every settling window)."""
    k = np.rint((t - motion_time) * RATE).astype(int)
    x = np.where((k >= 0) & (k < samples), amp * np.where(k % 2 == 0, 1.0, -1.0), 0.0)
    return np.where(k < 0, 5.0 * amp * np.sin(2 * math.pi * 0.7 * t), x)


def make_run(label: str, motion_time: float, *, sensor: Mapping[str, np.ndarray] | None = None,
             joint_err: Mapping[int, np.ndarray] | None = None,
             ee_dev: np.ndarray | None = None, status: str = "ok",
             stop: float | None = None, duration: float = DURATION) -> StoredRun:
    """A run with the store's columns: rope readings 10/20/30 mm plus ``sensor[col]``, joints
    2 and 3 following a motion with error ``joint_err[j]``, the end point on a circle with a
    deviation ``ee_dev`` (x only) and a static sag at t = 0. Arrays are on the 64 Hz grid of
    ``duration`` s; ``stop`` (s) truncates the run (unstable), a failed run is empty."""
    t = np.arange(int(round(duration * RATE)) + 1) * TS
    n = len(t)
    zero = np.zeros(n)
    cols: dict[str, np.ndarray] = {"t": t}
    sensor = sensor or {}
    for i, off in ((1, 0.01), (2, 0.02), (3, 0.03)):
        cols[f"m{i}"] = off + sensor.get(f"m{i}", zero)
    s = np.clip(t / motion_time, 0.0, 1.0)
    joint_err = joint_err or {}
    for j in range(1, 7):
        des = {2: 0.6, 3: -0.9}.get(j, 0.0) * np.sin(math.pi * s) ** 2
        cols[f"theta_des{j}"] = des
        cols[f"theta{j}"] = des - joint_err.get(j, zero)
    phi = 2 * math.pi * s
    xd, zd = 0.45 + 0.1 * np.cos(phi), 1.0 + 0.1 * np.sin(phi)
    dev = zero if ee_dev is None else ee_dev
    cols.update(x_ee_des=xd, z_ee_des=zd, x_ee=xd + 0.003 + dev, z_ee=zd - 0.02,
                gamma=zero, alpha=zero, beta=zero)
    frame = pd.DataFrame(cols)
    reason = ""
    if status == "unstable":
        frame = frame[frame.t <= (stop if stop is not None else motion_time + 0.5) + 1e-12]
        reason = "deflection beyond its bound"
    elif status == "failed":
        frame = frame.iloc[:0]
        reason = "RuntimeError: synthetic"
    config = {"params": {"sensors": dict(SENSORS)},
              "run": {"label": label, "motion_time": motion_time, "duration": duration}}
    return StoredRun.from_frame(label=label, frame=frame.reset_index(drop=True), status=status,
                   reason=reason, motion_time=motion_time, duration=duration, config=config)


def _grid(motion_time: float, duration: float = DURATION) -> np.ndarray:
    return np.arange(int(round(duration * RATE)) + 1) * TS


def _signal_name(s: str | int) -> str:
    return f"joint {s}" if isinstance(s, int) else ("X-Z" if s == "xz" else s)


def ratio_runs(claim, values: Mapping[str, float], late: float | None = None
               ) -> dict[str, StoredRun]:
    """Runs of a ratio claim whose statistic is ``values[signal name]`` on each signal; with
    ``late``, the run's signals are ``late`` times the reference's from t = 5 s on instead."""
    assert claim.statistic == "ratio"
    out = {}
    for role, label in (("reference", claim.reference), ("run", claim.run)):
        mt = MOTION_TIME[role]
        t = _grid(mt)
        shape = _signal_shape(t, mt)
        sensor, joints, ee = {}, {}, None
        for sig in claim.signals:
            scale = values[_signal_name(sig)] if role == "run" else 1.0
            if late is not None and role == "run":
                scale = np.where(t < 5.0, scale, late)
            if claim.metric == "residual_rms":
                # 0.3 mm after each run's own motion end (the window's start)
                sensor[sig] = scale * 3e-4 * shape
            elif claim.metric == "oscillation_rms":
                # the window is the whole run: the same 3 Hz oscillation in time, scaled
                sensor[sig] = scale * 3e-4 * (1 + 0.5 * np.sin(2 * math.pi * 0.2 * t)) \
                    * np.sin(2 * math.pi * 3.0 * t)
            elif claim.metric in ("joint_error_rms", "dynamic_joint_error_rms"):
                joints[sig] = scale * 0.01 * np.sin(2 * math.pi * 1.3 * t + sig)
            elif claim.metric == "endpoint_error_rms":
                # deviation zero at t = 0, where the metric removes the static offset
                ee = scale * 2e-3 * np.sin(2 * math.pi * 2.5 * t)
            else:
                raise AssertionError(claim.metric)
        out[label] = make_run(label, mt, sensor=sensor, joint_err=joints, ee_dev=ee)
    return out


def settling_samples(claim, values: Mapping[str, float]) -> dict[str, int]:
    """Burst length (samples) per sensor giving settling times ``values`` (s, multiples of
    1/64): with a band of BAND_RATIO x the burst amplitude, the 32-sample centred moving RMS
    is above the band while at least 10 of its samples are in the burst, so the last sample
    above is 6 after the burst's last, and the envelope has settled from the 7th."""
    out = {}
    for sig in claim.signals:
        k = round(values[sig] * RATE)
        assert abs(k - values[sig] * RATE) < 1e-9, "settling times on the sample grid"
        out[sig] = k - 7
    return out


def settling_runs(claim, values: Mapping[str, float]) -> dict[str, StoredRun]:
    """Runs of a settling-time claim whose settling time on each sensor is ``values[sensor]``.

    The band reference vibrates at amplitude B for 3 s after its motion (peak envelope B), so
    the band is band_fraction x B (the reading noise is zero); the claim's run bursts at
    amplitude band / BAND_RATIO. When the band reference is the run itself its peak envelope
    is its own amplitude, so the band is band_fraction x that amplitude instead."""
    assert claim.metric == "settling_time" and claim.statistic == "value"
    lengths = settling_samples(claim, values)
    mt = MOTION_TIME["run"]
    t = _grid(mt)
    out = {}
    if claim.band_reference == claim.run:
        # band = band_fraction x own peak: more than 32 x 0.1^2 = 0.32 burst samples in the
        # window is above, i.e. 1 or more: last above 15 after the burst, settled from 16
        assert claim.band_fraction == pytest.approx(0.1)
        sensor = {s: _burst(t, mt, lengths[s] + 7 - 16, 1e-3) for s in claim.signals}
        assert all(lengths[s] + 7 - 16 >= 2 for s in claim.signals)
    else:
        big = 2e-3
        band = claim.band_fraction * big
        sensor = {s: _burst(t, mt, lengths[s], band / BAND_RATIO) for s in claim.signals}
        mt_ref = MOTION_TIME["band_reference"]
        t_ref = _grid(mt_ref)
        ref = {s: _burst(t_ref, mt_ref, 3 * 64, big) for s in claim.signals}
        out[claim.band_reference] = make_run(claim.band_reference, mt_ref, sensor=ref)
    out[claim.run] = make_run(claim.run, mt, sensor=sensor)
    return out


def runs_for(claim, values: Mapping[str, float] | float) -> dict[str, dict[str, StoredRun]]:
    """``{experiment: {label: run}}`` giving ``claim`` the statistic ``values`` (one per
    signal, or one for all)."""
    if not isinstance(values, Mapping):
        values = {_signal_name(s): float(values) for s in claim.signals}
    build = settling_runs if claim.metric == "settling_time" else ratio_runs
    return {claim.experiment: build(claim, values)}


def verdict(claim, values) -> str:
    return evaluate_claim(claim, runs_for(claim, values)).verdict


def _near(intent: Intent, claim) -> tuple[float, float]:
    """A value just on the passing and one just on the failing side of the threshold: one
    sample for a settling time, a relative 1e-6 for a ratio."""
    step = TS if claim.metric == "settling_time" else 1e-6 * intent.threshold
    up, down = intent.threshold + step, intent.threshold - step
    return (up, down) if intent.side == "above" else (down, up)


# ---------------------------------------------------------------------------------------------
# The tests
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("cid", sorted(INTENT))
def test_the_statistic_is_the_one_the_runs_were_built_for(cid):
    """The synthetic runs give the claim the chosen statistic (so the verdicts below are
    judged on known values)."""
    claim = CLAIMS[cid]
    for value in (INTENT[cid].clear_pass, INTENT[cid].clear_fail):
        r = evaluate_claim(claim, runs_for(claim, value))
        assert set(r.values) == {_signal_name(s) for s in claim.signals}
        for v in r.values.values():
            assert v == pytest.approx(value, rel=1e-12, abs=1e-12), (cid, value, r.values)


@pytest.mark.parametrize("cid", sorted(INTENT))
def test_clearly_passing_and_clearly_failing(cid):
    claim, intent = CLAIMS[cid], INTENT[cid]
    assert verdict(claim, intent.clear_pass) == "pass"
    assert verdict(claim, intent.clear_fail) == "fail"


@pytest.mark.parametrize("cid", sorted(INTENT))
def test_a_hair_either_side_of_the_threshold(cid):
    claim, intent = CLAIMS[cid], INTENT[cid]
    passing, failing = _near(intent, claim)
    assert verdict(claim, passing) == "pass", (cid, passing)
    assert verdict(claim, failing) == "fail", (cid, failing)


@pytest.mark.parametrize("cid", sorted(INTENT))
def test_at_the_threshold(cid):
    """The threshold itself: exact for settling times (a whole number of samples); for a ratio
    the claim is judged against its own measured ratio, so the comparison meets equality."""
    claim, intent = CLAIMS[cid], INTENT[cid]
    if claim.metric == "settling_time":
        assert verdict(claim, intent.threshold) == intent.at_threshold
        return
    runs = runs_for(claim, intent.threshold)
    measured = evaluate_claim(claim, runs).values
    for name, v in measured.items():
        assert v == pytest.approx(intent.threshold, rel=1e-12)
        exact = dataclasses.replace(claim, threshold=v, signals=(
            next(s for s in claim.signals if _signal_name(s) == name),))
        assert evaluate_claim(exact, runs).verdict == intent.at_threshold, (cid, name)


@pytest.mark.parametrize("cid", sorted(c for c in INTENT if len(CLAIMS[c].signals) > 1))
def test_combining_the_signals(cid):
    """"all": one failing signal fails the claim; "any": one passing signal passes it."""
    claim, intent = CLAIMS[cid], INTENT[cid]
    assert claim.combine == intent.combine
    names = [_signal_name(s) for s in claim.signals]
    for bad in names:
        mixed = {n: intent.clear_fail if n == bad else intent.clear_pass for n in names}
        assert verdict(claim, mixed) == ("fail" if intent.combine == "all" else "pass"), bad
        only = {n: intent.clear_pass if n == bad else intent.clear_fail for n in names}
        assert verdict(claim, only) == ("fail" if intent.combine == "all" else "pass"), bad


@pytest.mark.parametrize("cid", sorted(INTENT))
def test_unstable_and_failed_runs(cid):
    """An unstable run means what the sentence says; a failed run or an unstable or failed
    reference fails the claim whatever the data would say."""
    claim, intent = CLAIMS[cid], INTENT[cid]
    assert claim.if_unstable == intent.if_unstable
    runs = runs_for(claim, intent.clear_pass)
    exp = runs[claim.experiment]
    good = exp[claim.run]

    def with_run(label, status):
        old = exp[label]
        changed = make_run(label, old.motion_time, status=status)
        return {claim.experiment: {**exp, label: changed}}

    r = evaluate_claim(claim, with_run(claim.run, "unstable"))
    assert r.verdict == intent.if_unstable and "unstable" in r.note
    flipped = dataclasses.replace(claim, if_unstable={"pass": "fail", "fail": "pass"}[
        intent.if_unstable])
    assert evaluate_claim(flipped, with_run(claim.run, "unstable")).verdict == \
        flipped.if_unstable
    assert evaluate_claim(claim, with_run(claim.run, "failed")).verdict == "fail"
    for other in claim.runs_needed():
        if other == claim.run:
            continue
        for status in ("unstable", "failed"):
            r = evaluate_claim(claim, with_run(other, status))
            assert r.verdict == "fail" and f"reference {other}" in r.note, (other, status)
    assert good.status == "ok"


@pytest.mark.parametrize("cid", sorted(INTENT))
def test_missing_runs_are_not_applicable(cid):
    claim = CLAIMS[cid]
    runs = runs_for(claim, INTENT[cid].clear_pass)
    for label in claim.runs_needed():
        partial = {claim.experiment: {k: v for k, v in runs[claim.experiment].items()
                                      if k != label}}
        r = evaluate_claim(claim, partial)
        assert r.verdict == "n/a" and label in r.note and r.claim is claim
    r = evaluate_claim(claim, {})
    assert r.verdict == "n/a" and r.claim is claim and claim.experiment in r.note


# every operator of the criteria, on the same data: statistic below, at and above the threshold
TRUTH = {"<": (True, False, False), "<=": (True, True, False),
         ">=": (False, True, True), ">": (False, False, True)}


@pytest.mark.parametrize("op", sorted(TRUTH))
@pytest.mark.parametrize("cid", ["fig8-damped-rms", "fig8-damped-quickly"])
def test_every_operator_below_at_and_above(op, cid):
    claim = dataclasses.replace(CLAIMS[cid], op=op, combine="all")
    thr = claim.threshold
    step = TS if claim.metric == "settling_time" else 0.01 * thr
    for value, expected in zip((thr - step, thr, thr + step), TRUTH[op], strict=True):
        runs = runs_for(claim, value)
        measured = evaluate_claim(claim, runs).values
        exact = dataclasses.replace(claim, threshold=thr)
        if value == thr and claim.metric != "settling_time":
            # equality for a ratio: compare each signal with its own measured value
            for name, v in measured.items():
                one = dataclasses.replace(exact, threshold=v, signals=(name,))
                got = evaluate_claim(one, runs).verdict
                assert got == ("pass" if expected else "fail"), (op, name)
            continue
        got = evaluate_claim(exact, runs).verdict
        assert got == ("pass" if expected else "fail"), (op, value, measured)


def test_window_beyond_the_run_is_not_applicable():
    claim = CLAIMS["fig7-negligible"]   # a 2 s window after the motion's end
    runs = runs_for(claim, 0.97)
    short = make_run(claim.run, MOTION_TIME["run"], duration=MOTION_TIME["run"] + 1.5)
    runs[claim.experiment][claim.run] = short
    r = evaluate_claim(claim, runs)
    assert r.verdict == "n/a" and "window ends" in r.note


def test_a_zero_reference_is_not_applicable():
    claim = CLAIMS["fig8-damped-rms"]
    runs = runs_for(claim, 0.2)
    ref = runs[claim.experiment][claim.reference]
    runs[claim.experiment][claim.reference] = make_run(claim.reference, ref.motion_time)
    r = evaluate_claim(claim, runs)
    assert r.verdict == "n/a" and "not defined" in r.note


WHOLE_RUN = sorted(c.id for c in CLAIMS.values()
                   if c.window.start == 0 and not c.window.from_motion_end
                   and c.window.length is None and c.statistic == "ratio")


@pytest.mark.parametrize("cid", WHOLE_RUN)
def test_whole_run_windows_see_the_whole_run(cid):
    """A run that is as good as it should be until 5 s and three times worse after: over the
    whole run (the claim's window) the ratio is well on the failing side; a window cut short
    would see only the good part."""
    claim, intent = CLAIMS[cid], INTENT[cid]
    assert intent.side == "below"
    runs = {claim.experiment: ratio_runs(claim, {_signal_name(s): intent.clear_pass
                                                 for s in claim.signals}, late=3.0)}
    r = evaluate_claim(claim, runs)
    assert r.verdict == "fail", r.values
    assert all(v > 1.5 for v in r.values.values()), r.values


def test_whole_run_windows_exist():
    assert WHOLE_RUN == ["fig10-endpoint", "fig8-joint-tracking", "fig9-reduced-during"]


def _window_claims(tmp_path, window: str) -> list:
    path = tmp_path / "claims.toml"
    path.write_text(f"""[[claims]]
id = "w"
figure = 7
section = "V"
sentence = "s"
experiment = "fig7"
metric = "residual_rms"
signals = ["m2"]
run = "kdp8"
reference = "kd0"
statistic = "ratio"
window = {window}
op = ">="
threshold = 0.8
why = "w"
""")
    return load_claims(path)


def test_window_forms_of_the_claims_file(tmp_path):
    """start = "motion_end" with an offset, or a time; length or stop = "run_end"."""
    from repro.analysis.claims import ClaimsError

    w = _window_claims(tmp_path, '{ start = "motion_end", offset = 0.5, length = 0.75 }')[0]
    assert (w.window.start, w.window.from_motion_end, w.window.length) == (0.5, True, 0.75)
    run = make_run("x", 2.5)
    assert w.window.bounds(run) == (3.0, 3.75)
    w = _window_claims(tmp_path, '{ start = 1.5, stop = "run_end" }')[0]
    assert (w.window.start, w.window.from_motion_end, w.window.length) == (1.5, False, None)
    assert w.window.bounds(run) == (1.5, DURATION)
    for bad in ('{ length = 2.0 }', '{ start = "motion_end", length = 0.0 }',
                '{ start = "motion_end", length = -1.0 }', '{ start = "motion_end" }',
                '{ start = "motion_end", length = true }', '"motion_end"'):
        with pytest.raises(ClaimsError, match="window"):
            _window_claims(tmp_path, bad)


def test_duplicate_claim_ids_are_refused(tmp_path):
    from repro.analysis.claims import ClaimsError

    one = (tmp_path / "c.toml")
    _window_claims(tmp_path, '{ start = "motion_end", length = 2.0 }')
    text = (tmp_path / "claims.toml").read_text()
    one.write_text(text + "\n" + text)
    with pytest.raises(ClaimsError, match="duplicate id 'w'"):
        load_claims(one)
    one.write_text(text + "\n" + text.replace('id = "w"', 'id = "v"'))
    assert [c.id for c in load_claims(one)] == ["w", "v"]
