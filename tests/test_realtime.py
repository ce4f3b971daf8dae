"""The real-time loop (issue 27): the controller in its own process over ZeroMQ, paced by the
wall clock. Short runs (about 0.5 s) with bounded waits; the tests check the accounting
(which torque was applied when, what was counted and detected), never a latency figure, so
they hold on a slow or loaded machine too."""

from __future__ import annotations

import dataclasses
import io
from pathlib import Path

import numpy as np
import pytest

from repro.cli import main
from repro.loop.execute import execute_run, result_columns
from repro.loop.realtime import (
    DEADLINE_FRACTION,
    DEGRADED_MISS_SHARE,
    TIMING_COLUMNS,
    Faults,
    RealtimeSettings,
    degraded_reason,
    longest_miss_run,
    max_consecutive_misses,
    reply_on_time,
    run_realtime,
)
from repro.model.puma import ArmModel, gravity_torques
from repro.runs.experiment import load_experiment, run_config
from repro.runs.realtime import realtime_config, run_realtime_stored
from repro.runs.store import SIGNALS, RunStore, load

#: timing tests (the real-time loop is paced by the wall clock): `make test` runs them after
#: the parallel pass (pyproject.toml, [tool.pytest]), one after the other on one worker
pytestmark = [pytest.mark.timing, pytest.mark.xdist_group("realtime")]

HERE = Path(__file__).resolve().parent
#: wall seconds per simulated second in the agreement tests: twice the margins of real time
SLOW = RealtimeSettings(time_scale=2.0)


def _config(label: str = "nn", duration: float = 0.5, damper: str | None = None) -> dict:
    exp = load_experiment("fig8")
    # the paper's sign matrix (eq. 15): no identification needed for these tests
    exp = dataclasses.replace(exp, params=exp.params.replace(**{"damper.sign_source": "paper"}))
    spec = dataclasses.replace(exp.run(label), duration=duration)
    if damper is not None:
        spec = dataclasses.replace(spec, damper=damper)
    return run_config(exp, spec)


def _u(result) -> np.ndarray:
    return np.asarray(result.u)


def _first_miss(timing) -> int:
    misses = np.flatnonzero(timing["rt_miss"])
    return int(misses[0]) if len(misses) else len(timing["rt_miss"])


@pytest.mark.parametrize("damper", ["nn", "none"])
def test_batch_and_realtime_agree_where_no_deadline_is_missed(damper):
    """The same config in batch and in real time: identical columns (to the bit) up to the
    first missed deadline (all of them when none is missed, the usual case)."""
    config = _config(damper=None if damper == "nn" else damper)
    out = run_realtime(config, SLOW)
    batch = execute_run(config)
    assert batch.status == "ok"
    rt = result_columns(out.result)
    upto = _first_miss(out.timing)
    why = f"{out.result.status} {out.result.reason} {out.summary}"
    # a run without a miss is ok; one with a miss (a loaded machine) is compared up to it
    assert out.result.status == "ok" or upto < len(rt["t"]), why
    if upto == 0:
        pytest.skip(f"the first sample missed its deadline on this machine: {why}")
    assert set(rt) == set(batch.columns), why
    for name, values in batch.columns.items():
        assert np.array_equal(values[:upto], rt[name][:upto], equal_nan=True), (name, why)
    if upto == len(batch.columns["t"]):
        assert out.summary["misses"] == 0


def test_a_late_torque_is_not_applied_the_previous_one_is_held():
    """A damper that overruns at given samples: those samples are counted as misses, their
    late torques are logged in their rows, and the plant held the torque of the sample before;
    every sample on time got its own (saturated) torque."""
    import rt_dampers

    config = _config(duration=0.5, damper=f"{HERE / 'rt_dampers.py'}:SlowDamper")
    out = run_realtime(config, RealtimeSettings())
    r, timing = out.result, out.timing
    # 3 or more misses in 33 samples: over the 1 % share, so the run says so
    assert r.status == "degraded", r.reason
    assert r.reason.startswith(f"{out.summary['misses']} of {out.summary['samples']} samples "
                               f"missed, {out.summary['longest_miss_run']} in a row"), r.reason
    miss = timing["rt_miss"].astype(bool)
    assert all(miss[k] for k in rt_dampers.SLOW_SAMPLES)
    assert out.summary["misses"] == int(miss.sum()) >= len(rt_dampers.SLOW_SAMPLES)
    limit = np.asarray(r.params.arm.torque_limit)
    u = _u(r)
    last = len(u) - 1  # the last row's torque is never applied (it repeats)
    for k in range(last):
        if miss[k]:
            held = u[k - 1] if k > 0 else u[k]
            assert np.array_equal(u[k], held), k
        else:
            assert np.array_equal(u[k], np.clip(r.u_c[k] + r.u_d[k], -limit, limit)), k
    skipped = out.summary["controller_skipped"]
    answered = [k for k in rt_dampers.SLOW_SAMPLES if np.isfinite(r.u_c[k]).all()]
    # the late torque came and is in its row; a busy machine can make the controller answer
    # only the newest of the measurements waiting behind a slow sample (12, 13 in a row), and
    # then it says so in its skipped count
    assert len(answered) == len(rt_dampers.SLOW_SAMPLES) or skipped > 0, out.summary
    for k in answered:
        assert timing["rt_latency"][k] > DEADLINE_FRACTION / r.params.simulation.sample_rate
    assert out.summary["late_replies"] >= len(answered)


def _gravity(params, theta: np.ndarray) -> np.ndarray:
    return gravity_torques(ArmModel.controller_model(params), theta)


@pytest.mark.parametrize("fault", ["kill", "stop"])
def test_a_lost_controller_is_detected_within_two_samples(fault):
    """The controller killed (SIGKILL) or stalled (SIGSTOP) at sample 10: the plant detects
    it within two samples, applies the gravity torque from then on (recorded), runs on for the
    safe stop and ends the run as failed: controller lost, every sample kept."""
    at = 10
    faults = Faults(kill_at=at) if fault == "kill" else Faults(stop_at=at)
    # twice real time: a loaded machine's stall is not mistaken for the injected one
    settings = RealtimeSettings(time_scale=2.0, safe_stop_time=0.1)
    out = run_realtime(_config(duration=1.0), settings, faults)
    r, timing = out.result, out.timing
    ts = 1.0 / r.params.simulation.sample_rate
    assert r.status == "failed" and r.reason.startswith("controller lost"), r.reason
    safe = np.flatnonzero(timing["rt_safe"])
    detected = int(safe[0])
    # the fault's sample or the next: within two samples. A stop takes effect only when the
    # stopped process is next scheduled (its state in /proc is "T" from then on), which on a
    # loaded 2-core machine came a sample later (detected at 12, load 4-6 with mutation runs
    # beside the suite): one more sample for the kernel, for the stop only
    assert at <= detected <= at + (1 if fault == "kill" else 2)
    assert out.summary["controller_lost_at_s"] == pytest.approx(detected * ts)
    n_safe = round(settings.safe_stop_time / ts)
    assert len(safe) == n_safe + 1 and len(r.t) == detected + n_safe + 2
    assert np.array_equal(safe, np.arange(detected, detected + n_safe + 1))
    limit = np.asarray(r.params.arm.torque_limit)
    for k in safe:  # the stated safe torque: gravity compensation at the measured joints
        assert np.array_equal(_u(r)[k], np.clip(_gravity(r.params, r.theta[k]), -limit, limit))
    assert timing["rt_miss"][detected]  # the detecting sample missed its torque
    why = "its process ended" if fault == "kill" else "no message for 2 samples"
    assert why in r.reason and out.events == [r.reason.split("; ")[0]]
    assert np.isfinite(r.theta).all()  # nothing else lost: every sample until the end


def test_the_hold_policy_holds_the_last_torque():
    out = run_realtime(_config(duration=1.0), RealtimeSettings(
        safe_torque="hold", time_scale=2.0, safe_stop_time=0.1), Faults(kill_at=10))
    safe = np.flatnonzero(out.timing["rt_safe"])
    u = _u(out.result)
    assert len(safe) and out.result.status == "failed"
    for k in safe[:-1]:
        assert np.array_equal(u[k], u[safe[0] - 1])


@pytest.mark.parametrize(("fault", "count"), [
    (Faults(drop_measurements=frozenset({8})), "measurements_lost"),
    (Faults(duplicate_measurements=frozenset({8})), "measurements_duplicated"),
    (Faults(drop_replies=frozenset({8})), "replies_lost"),
    (Faults(duplicate_replies=frozenset({8})), "replies_duplicated"),
])
def test_a_dropped_or_duplicated_message_is_detected_by_its_counter(fault, count):
    """One message dropped or duplicated at sample 8: its counter's gap or repeat is counted
    once, a duplicate is discarded (the controller steps once per sample, the plant applies
    one torque), a drop leaves sample 8 without its torque (a miss, the hold), and the run
    goes on."""
    out = run_realtime(_config(duration=0.5), SLOW, fault)
    s, timing = out.summary, out.timing
    # the run goes on; its status is what its misses make it (a drop is a miss: 1 of 33)
    degraded = degraded_reason(s, out.result.params.simulation.sample_rate, 3.95)
    assert out.result.status == ("degraded" if degraded else "ok"), out.result.reason
    if count.startswith("replies") and s[count] == 0 and s["controller_skipped"]:
        # a busy machine made the controller answer only the newest of several measurements:
        # if it skipped sample 8, the injected reply fault had no reply to act on
        pytest.skip(f"the controller skipped {s['controller_skipped']} samples on this "
                    f"machine: the fault at sample 8 may not have happened ({s})")
    if count in ("measurements_lost", "replies_lost"):
        assert out.result.status == "degraded" and s["misses"] >= 1
    assert s[count] == 1
    others = {"measurements_lost", "measurements_duplicated", "replies_lost",
              "replies_duplicated"} - {count}
    assert all(s[c] == 0 for c in others)
    column = "rt_lost_messages" if count.endswith("lost") else "rt_duplicate_messages"
    assert timing[column].sum() == 1 and np.flatnonzero(timing[column])[0] >= 8
    if count.endswith("lost"):
        assert timing["rt_miss"][8] == 1
        assert np.array_equal(out.result.u[8], out.result.u[7])


def test_a_realtime_run_is_stored_under_its_own_key(tmp_path):
    """The store keeps the batch columns plus the timing columns, the summary in the
    metadata, under a key that is not the batch run's; the checksum is verified on read. A
    second run of the same config is a record of its own: the first is kept, both listed."""
    store = RunStore(tmp_path)
    config = _config(damper="none", duration=0.3)
    stored, out = run_realtime_stored(config, store, SLOW, label="fig8:nn")
    started = stored.metadata["config"]["realtime"]["started"]
    rt = realtime_config(config, SLOW, started)
    assert store.key_for(rt) == stored.key != store.key_for(config)
    assert stored.metadata["label"] == f"fig8:nn (realtime {started})"
    again = store.get(rt)
    assert again is not None
    frame = again.to_pandas()
    assert set(TIMING_COLUMNS) <= set(frame.columns) and all(c in SIGNALS for c in frame)
    summary = again.metadata["facts"]["realtime"]
    assert summary["samples"] == len(frame) and summary["misses"] == out.summary["misses"]
    assert set(summary["latency_s"]) == {"p50", "p99", "max"}
    assert again.metadata["config"]["realtime"]["transport"].startswith("zeromq")
    assert store.get(config) is None  # never mistaken for the batch run
    second, _ = run_realtime_stored(config, store, SLOW, label="fig8:nn")
    assert second.key != stored.key and store.get(rt) is not None  # the first one kept
    listed = {r.key: r.label for r in store.list_runs()}
    assert listed[stored.key] != listed[second.key]  # each listed with its own start
    assert all(listed[k].startswith("fig8:nn (realtime 20") for k in (stored.key, second.key))


def test_cli_realtime(tmp_path):
    from click.testing import CliRunner

    runner = CliRunner()
    r = runner.invoke(main, ["realtime", "--help"])
    assert r.exit_code == 0 and "EXPERIMENT:LABEL" in r.output
    for bad in (["fig8"], ["fig8:nosuch"], ["nosuch:nn"], ["fig8:nn", "--duration", "-1"],
                ["fig8:nn", "--duration", "nan"], ["fig8:nn", "--safe-torque", "brake"]):
        r = runner.invoke(main, ["realtime", *bad, "--data-dir", str(tmp_path)])
        assert r.exit_code == 2, (bad, r.output)
        assert "Traceback" not in r.output
    r = runner.invoke(main, ["realtime", "fig8:kd0", "--duration", "0.3", "--live",
                             "--data-dir", str(tmp_path)], env={"DISPLAY": ""})
    assert "latency" in r.output and "misses" in r.output and "stored" in r.output
    # ok with exit 0, or (a busy machine) degraded with exit 1 and the count said
    if "status degraded: " in r.output:
        assert r.exit_code == 1 and "samples missed" in r.output, r.output
    else:
        assert r.exit_code == 0 and "status ok" in r.output, r.output
    # the batch run beside it: the same numbers where no sample missed (bit-identical runs);
    # 0.3 s ends before the motion does, so the residual window is empty: n/a, not a number
    assert "batch" in r.output and "real time" in r.output and "difference" in r.output
    error = next(line for line in r.output.splitlines() if line.startswith("dynamic joint"))
    vibration = next(line for line in r.output.splitlines() if line.startswith("residual vib"))
    assert vibration.split()[-3:] == ["n/a", "n/a", "n/a"], vibration
    if "misses 0," in r.output:
        batch, realtime, difference = error.split()[-3:]
        assert batch == realtime and float(difference) == 0.0, error


def test_terminal_status_and_live_viewer(tmp_path):
    from repro.cli_realtime import TerminalStatus
    from repro.figures.live import draw

    stream = io.StringIO()
    status = TerminalStatus(stream)
    row = {"rt_miss": 1.0, "rt_latency": 0.001, "rt_safe": 0.0}
    status(0, 0.0, np.array([0.1, 0.2, 0.3]), row)
    status.close()
    assert "misses 1" in stream.getvalue() and "\n" in stream.getvalue()
    png = tmp_path / "live.png"
    lines = [f"{k / 64:.6f} 0.1 {0.2 + 1e-4 * k} 0.3 {int(k == 3)}\n" for k in range(20)]
    assert draw(["garbage\n", *lines], png) == 20 and png.stat().st_size > 0


def test_a_controller_error_fails_the_run_with_its_reason_and_the_safe_torque():
    """The damper returns NaN at sample 6: the controller process reports the error (the
    batch loop's check, one line) and ends; the plant applies the safe torque from that
    sample on and the run is failed with the reason."""
    config = _config(duration=0.5, damper=f"{HERE / 'rt_dampers.py'}:NaNDamper")
    out = run_realtime(config, RealtimeSettings(time_scale=2.0, safe_stop_time=0.05))
    r = out.result
    skipped = out.summary["controller_skipped"]
    if r.status != "failed" and skipped:
        # a busy machine made the controller answer only the newest of several measurements
        # (seen twice in 9 rounds at load 8): if it skipped sample 6, its damper never saw the
        # sample it fails at, and the run ends as its misses make it, never "ok" with them
        assert r.status == "degraded" or out.summary["misses"] == 0, r.reason
        pytest.skip(f"the controller skipped {skipped} samples on this machine: the damper's "
                    f"error at sample 6 may not have happened ({r.status}: {r.reason})")
    assert r.status == "failed"
    # a user's damper runs contained (repro.control.contain): its check is DamperError's
    assert r.reason.startswith("controller error: "), r.reason
    assert "damper step returned a non-finite torque at t = 0.0938 s" in r.reason, r.reason
    safe = np.flatnonzero(out.timing["rt_safe"])
    # from the error's sample on; or from the next, when the error's report (from the damper's
    # contained process through the controller's) came after sample 6's deadline, which then
    # missed and held its torque (seen in a round of the timing pass at load 13)
    assert safe[0] == 6 or (safe[0] == 7 and out.timing["rt_miss"][6]), (safe[:3], r.reason)
    assert np.isfinite(r.u).all()
    limit = np.asarray(r.params.arm.torque_limit)
    for k in range(safe[0]):  # before it, every torque on time was applied (a miss held)
        applied = (r.u[k - 1] if k else r.u[k]) if out.timing["rt_miss"][k] else np.clip(
            r.u_c[k] + r.u_d[k], -limit, limit)
        assert np.array_equal(r.u[k], applied), k


# ---------------------------------------------------------------------------------------------
# The status: degraded when the misses exceed their limits (no clock involved)


def test_the_longest_run_of_misses_is_counted():
    assert longest_miss_run(np.array([])) == 0
    assert longest_miss_run(np.array([0, 0, 0])) == 0
    assert longest_miss_run(np.array([1, 0, 1, 1, 1, 0, 1, 1])) == 3
    assert longest_miss_run(np.array([1, 1, 1, 1])) == 4


def test_consecutive_misses_a_quarter_of_the_shortest_period():
    """The top mode at rest (3.95 Hz, as repro resonance identifies it, base.toml's
    trajectories.shaper_frequencies): a quarter period is 63 ms, 4 samples at 64 Hz, 8 at
    128 Hz; at exactly 4 Hz 4 samples still fit (62.5 ms = 4 Ts), above not."""
    from repro.model.plant import build_tree, natural_frequencies

    params = load_experiment("fig8").params
    top = float(np.max(natural_frequencies(build_tree(params), np.zeros(6))[0]))
    assert top == pytest.approx(max(params.trajectories.shaper_frequencies), abs=0.01)
    assert max_consecutive_misses(64.0, top) == 4
    assert max_consecutive_misses(128.0, top) == 8
    assert max_consecutive_misses(64.0, 4.0) == 4
    assert max_consecutive_misses(64.0, 4.1) == 3
    assert max_consecutive_misses(10.0, top) == 1  # never below one sample


def _summary(misses: int, samples: int, row: int, plant: int = 0) -> dict:
    return {"misses": misses, "samples": samples, "longest_miss_run": row,
            "releases_after_deadline": plant}


@pytest.mark.parametrize(("misses", "samples", "row", "degraded"), [
    (0, 513, 0, False),
    (5, 513, 1, False),     # 0.97 %: within 1 %
    (5, 500, 2, False),     # exactly 1 %: the limit itself is allowed
    (6, 500, 2, True),      # 1.2 %
    (4, 513, 4, False),     # 4 in a row: a quarter period at 64 Hz, allowed
    (5, 1000, 5, True),     # 0.5 %, but 5 in a row
    (100, 513, 3, True),    # the 20 % stored as "ok"
])
def test_a_run_is_degraded_past_the_share_or_the_run_of_misses(misses, samples, row, degraded):
    assert DEGRADED_MISS_SHARE == 0.01
    why = degraded_reason(_summary(misses, samples, row), 64.0, 3.95)
    assert bool(why) == degraded, why
    if degraded:
        assert why.startswith(f"{misses} of {samples} samples missed, {row} in a row")


def test_a_reply_between_the_deadline_and_the_periods_end_is_late():
    """Worked example at 64 Hz (Ts = 15.625 ms) with the deadline at 0.75 Ts (11.71875 ms
    after the release): a reply at 13 ms, before the period ends but after the deadline, is
    late; at the deadline itself and before it, in time; a reply to the sample before, never.
    At time_scale 2 the deadline is twice as far (23.4375 ms of wall time)."""
    ts = 1 / 64
    settings = RealtimeSettings(deadline_fraction=0.75)
    assert settings.deadline_ns(ts) == 11_718_750
    assert RealtimeSettings(deadline_fraction=0.75, time_scale=2.0).deadline_ns(ts) == 23_437_500
    assert RealtimeSettings(deadline_fraction=1.0).deadline_ns(ts) == 15_625_000
    release = 7_000_000_000
    due = release + settings.deadline_ns(ts)
    assert not reply_on_time(5, 5, release + 13_000_000, due)       # between the two limits
    assert not reply_on_time(5, 5, due + 1, due)                      # one ns late
    assert reply_on_time(5, 5, due, due)                              # at the deadline
    assert reply_on_time(5, 5, release + 1_000_000, due)
    assert not reply_on_time(4, 5, release + 1_000_000, due)          # the sample before's


@pytest.mark.parametrize("fraction, scale", [(0.5, 1.0), (0.75, 1.0), (0.75, 2.0), (1.0, 3.0)])
def test_a_reply_is_in_time_up_to_its_deadline_and_late_from_one_ns_after(fraction, scale):
    """A property of the deadline: over every arrival from the release to two periods after,
    a reply is in time exactly until release + fraction x Ts x time_scale (wall ns, computed
    here by hand from the numbers), late from one ns after, the period's end included."""
    ts = 1 / 64
    period = round(ts * scale * 1e9)
    limit = round(fraction * ts * scale * 1e9)
    settings = RealtimeSettings(deadline_fraction=fraction, time_scale=scale)
    release = 123_456_789
    due = release + settings.deadline_ns(ts)
    assert due == release + limit
    arrivals = release + np.arange(0, 2 * period, 997)
    on_time = [reply_on_time(3, 3, int(a), due) for a in arrivals]
    assert on_time == [bool(a <= release + limit) for a in arrivals]
    assert reply_on_time(3, 3, release + limit, due)
    assert not reply_on_time(3, 3, release + limit + 1, due)
    assert reply_on_time(3, 3, release + period, due) is (fraction == 1.0)


def test_the_plants_late_releases_are_said_apart():
    why = degraded_reason(_summary(20, 100, 2, plant=7), 64.0, 3.95)
    assert "the plant released 7 after their ideal deadline" in why
    assert "plant" not in degraded_reason(_summary(20, 100, 2), 64.0, 3.95)


# ---------------------------------------------------------------------------------------------
# The stated load beside a run (repro realtime --load N)


def test_a_load_runs_its_processes_and_ends_them():
    import time

    from repro.loop.load import CpuLoad

    with CpuLoad(2, 60.0) as cpu:
        assert cpu.running() == 2
    assert cpu.running() == 0  # ended at the block's exit, long before its 60 s
    with CpuLoad(1, 0.2) as cpu:  # and one stops by itself at its time
        end = time.monotonic() + 30.0
        while cpu.running() and time.monotonic() < end:
            time.sleep(0.05)
        assert cpu.running() == 0
    for bad in ((-1, 1.0), (65, 1.0), (1, 0.0), (1, float("nan"))):
        with pytest.raises(ValueError, match="load"):
            CpuLoad(*bad)


def test_cli_realtime_records_its_load(tmp_path):
    from click.testing import CliRunner

    r = CliRunner().invoke(main, ["realtime", "fig8:kd0", "--duration", "0.3", "--load", "2",
                                  "--data-dir", str(tmp_path)])
    assert "load: 2 CPU-bound processes beside the loop" in r.output, r.output
    runs = [run for run in RunStore(tmp_path).list_runs() if "realtime" in run.label]
    assert len(runs) == 1
    _, meta = load(tmp_path / f"{runs[0].key}.parquet")
    assert meta["facts"]["realtime"]["load_processes"] == 2
    bad = CliRunner().invoke(main, ["realtime", "fig8:kd0", "--load", "65",
                                    "--data-dir", str(tmp_path)])
    assert bad.exit_code == 2 and "Traceback" not in bad.output


# ---------------------------------------------------------------------------------------------
# Lost or late: the controller's process state decides (no clock involved)


class _Proc:
    def __init__(self, state: str | None, code: int | None = None) -> None:
        self._state, self._code = state, code

    def state(self) -> str | None:
        return self._state

    @property
    def exitcode(self) -> int | None:
        return self._code

    def ended_within(self, seconds: float) -> int | None:
        return self._code


def test_a_running_silent_controller_is_late_until_its_limit_then_lost():
    from repro.loop.realtime import ALIVE_SILENCE_LIMIT, _silence

    assert ALIVE_SILENCE_LIMIT == 0.4  # the lowest mode's period (2.5 Hz)
    ts = 1 / 64
    for state in ("R", "S", "D"):  # running, waiting, in the kernel: alive
        assert _silence(_Proc(state), 2, True, 2 * ts, 2) == ""
        assert _silence(_Proc(state), 25, False, 25 * ts, 2) == ""  # 0.39 s: still late
        why = _silence(_Proc(state), 26, False, 26 * ts, 2)  # 0.41 s: lost
        assert why.startswith("no message for 26 samples (0.41 s) while its process runs")
    stopped = "no message for 2 samples, its process stopped"
    assert _silence(_Proc("T"), 2, True, 2 * ts, 2) == stopped
    ended = "its process ended (exit code -9)"
    assert _silence(_Proc("R", code=-9), 2, True, 2 * ts, 2) == ended
    assert _silence(_Proc("Z"), 2, True, 2 * ts, 2).startswith("its process ended")
    assert _silence(_Proc(None), 2, True, 2 * ts, 2) == "no message for 2 samples"


def test_the_real_time_policy_is_taken_and_given_back():
    import os

    from repro.loop import scheduling

    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority,
              os.sched_getaffinity(0))
    core = sorted(before[2])[-1]
    s = scheduling.enter(core)
    try:
        if s.facts["policy"] == "SCHED_FIFO":  # permitted here (root)
            assert os.sched_getscheduler(0) == os.SCHED_FIFO
            assert os.sched_getparam(0).sched_priority == scheduling.PRIORITY
        else:  # not permitted: the reason is recorded and nothing changed
            assert "normal policy kept" in s.facts["policy_note"]
            assert os.sched_getscheduler(0) == before[0]
        assert os.sched_getaffinity(0) == {core} and s.facts["core"] == core
        s.freeze_gc()
        import gc

        assert not gc.isenabled() and s.facts["gc"] == "frozen"
    finally:
        s.restore()
    import gc

    assert gc.isenabled()
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority,
            os.sched_getaffinity(0)) == before
