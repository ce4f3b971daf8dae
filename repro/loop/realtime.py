"""The closed loop in real time: the controller in its own process, paced by the wall clock,
against the plant advancing in lockstep, over ZeroMQ (issue 27).

Two processes:

* **The plant side** (this process, :func:`run_realtime`): the Exudyn plant
  (:class:`repro.model.plant.ExudynPlant`), the rope sensors' readings (noise, A/D: the sensors'
  half of :meth:`repro.model.sensors.RopeSensors.read1`) and a supervisor. Simulated time is
  wall time (times ``time_scale``): sample k is *released* (its measurement sent) at the
  monotonic clock's ``t0 + k Ts``; the plant integrates much faster than real time, so it
  waits for that instant.
* **The controller process** (:func:`_controller_main`, started with ``spawn``): the deflection
  estimate (eq. 12), computed torque (eq. 2) and the damper: the very per-sample code of the
  batch loop (:class:`repro.loop.simulate.SampleController`), built from the same run config
  (:func:`repro.loop.execute.build_run`). It answers each measurement with its torques.

**Deadline.** The batch loop applies the torque computed from the measurement at t_k over
[t_k, t_k+1) (zero-order hold, no computation delay). The real-time loop keeps that timing, so
that batch and real time are the same run when nothing is late: the torque of sample k must
reach the plant by its deadline, ``DEADLINE_FRACTION Ts`` after the measurement's actual release
(wall clock; the release is at ``t_k`` unless the plant itself is late, and a late plant does not
shorten the controller's time: its late releases are counted apart,
``releases_after_deadline``); the plant then
integrates the step [t_k, t_k+1) with it, in the rest of the period, and releases sample k+1
at t_k+1. A torque that arrives after its deadline is not applied: the plant holds the torque
it applied over the previous sample (a zero-order hold that was not refreshed; before the first
sample, the torque that holds the closed loop's rest state), records a miss, and logs the late
torque in the row it belonged to. A rig that applies u_k when it arrives would add up to the
deadline's delay; this loop states the computation's timing, it does not model that delay.

**Faults.** The supervisor declares the controller lost when a sample misses its deadline and
the controller's process has ended, or no message at all came from it for
``LOST_AFTER_SAMPLES`` consecutive samples and its process is stopped or gone (its state in
/proc): within two samples either way. A controller whose process is running but silent (a
busy machine's, or the host's, scheduling) is late, not lost: its samples are misses with the
torque held, until ``ALIVE_SILENCE_LIMIT`` of silence makes it lost too.
From that sample on the plant applies the safe torque (``SAFE_TORQUES``), records it (column
``rt_safe``), runs on for ``SAFE_STOP_TIME`` and ends the run as "failed: controller lost ...";
every sample up to then is kept. Every message carries a counter (measurements: the sample
index k; replies: their own sequence number), so a message lost or duplicated by the transport
is detected by a gap or a repeat: measurements by the controller (it reports the counts in its
replies), replies by the plant; duplicates are discarded.

**Transport: ZeroMQ** (``pyzmq``, a PAIR socket over ``ipc://``). Chosen over shared memory
because every receive then has a timeout (``poll``), so a killed or stalled peer is a timeout,
never a lock held by a dead process or a segment left in /dev/shm; because messages are framed
(no torn reads of a half-written sample); and because the same code runs over ``tcp://``
between two machines, the step towards a controller on real hardware. Its cost (tens of
microseconds per message here) is small against the 15.6 ms period, and it is measured: it is
in the recorded latency.
"""

from __future__ import annotations

import json
import math
import os
import signal
import struct
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from repro.loop import scheduling
from repro.loop.realtime_limits import (  # noqa: F401 - the limits are read from here too
    ALIVE_SILENCE_LIMIT,
    DEADLINE_FRACTION,
    DEGRADED_MISS_SHARE,
    LOST_AFTER_SAMPLES,
    SAFE_STOP_TIME,
)
from repro.model.plant import N_BASE, natural_frequencies
from repro.model.signals import TIMING_SIGNALS

#: What the plant applies once the controller is lost: "gravity" (the controller model's
#: gravity torque at the measured joint angles, recomputed each sample by the supervisor: the
#: arm neither falls nor is driven; the default) or "hold" (the last applied torque, held).
SAFE_TORQUES = ("gravity", "hold")
DEFAULT_SAFE_TORQUE = "gravity"
#: s a silent controller's process is given to report its end before it is called stalled
#: (a killed process dies only when the kernel next schedules it: on a busy machine, later
#: than the two samples' silence); the plant waits at most this once, at the loss.
ENDED_GRACE = 0.02


def max_consecutive_misses(sample_rate: float, top_mode: float) -> int:
    """The longest run of consecutive misses a run may hold and stay "ok": a quarter of the
    platform's shortest period in samples (``top_mode`` Hz, its highest mode at the run's
    start pose, :func:`repro.model.plant.natural_frequencies`: 3.95 Hz at rest, as
    ``repro resonance`` identifies it, gives 4 at 64 Hz). A torque held longer lags the mode
    it damps by more than 90 degrees: damping turned into stiffness, and past 180 degrees into
    excitation."""
    return max(1, math.floor(sample_rate / (4.0 * top_mode)))


def longest_miss_run(miss: np.ndarray) -> int:
    """The longest run of consecutive 1s (misses) in ``miss`` (0/1 per sample)."""
    best = run = 0
    for x in np.asarray(miss) > 0:
        run = run + 1 if x else 0
        best = max(best, run)
    return best


def degraded_reason(summary: Mapping[str, Any], sample_rate: float, top_mode: float) -> str:
    """"N of M samples missed, K in a row" when the misses exceed :data:`DEGRADED_MISS_SHARE`
    of the samples or their longest run exceeds :func:`max_consecutive_misses`; "" otherwise.
    The plant's own late releases are said apart (their misses are the machine's, not the
    controller's)."""
    n, total = summary["misses"], summary["samples"]
    row = summary["longest_miss_run"]
    limit = max_consecutive_misses(sample_rate, top_mode)
    if n <= DEGRADED_MISS_SHARE * total and row <= limit:
        return ""
    plant = summary.get("releases_after_deadline", 0)
    late = f"; the plant released {plant} after their ideal deadline" if plant else ""
    return (f"{n} of {total} samples missed, {row} in a row (more than "
            f"{DEGRADED_MISS_SHARE:.0%} of the samples or "
            f"{limit} in a row){late}")
#: s the plant waits for the controller process to start (spawn, imports, building the damper
#: and the trajectory) and say hello: generous, a loaded machine takes seconds.
STARTUP_TIMEOUT = 120.0
#: s between the plant's first sample (its set-up done, the hello received) and its release, so
#: both sides start on the clock ready.
START_LEAD = 0.05
#: s the controller waits for a message before it concludes the plant is gone and exits.
PLANT_SILENCE = 10.0
#: s the plant waits for the controller process to exit after the stop message, then kills it.
SHUTDOWN_TIMEOUT = 5.0
#: The transport, as recorded with the run.
TRANSPORT = "zeromq PAIR over ipc (pyzmq)"

_NS = 1e-9  # s per ns
# measurement: k, release time (ns, monotonic); then float64: t, theta(6), theta_dot(6),
# m(3), m_dot(3), delta(3), delta_dot(3): 25 values
_MEAS_HEAD = struct.Struct("<qq")
_MEAS_LEN = 25
# reply: k, reply sequence, received (ns), sent (ns), measurements missing, measurements
# duplicated, measurements skipped (superseded while the controller was busy), all cumulative;
# then float64: compute time (s), u_c(6), u_d(6), has u_d, delta_hat(3), delta_dot_hat(3)
_REPLY_HEAD = struct.Struct("<qqqqqqq")
_REPLY_LEN = 20


@dataclass(frozen=True)
class RealtimeSettings:
    """How a real-time run is paced and what it does on a fault: stored in the run's config
    (its ``realtime`` entry), so a real-time run is never mistaken for the batch run."""

    deadline_fraction: float = DEADLINE_FRACTION   # of Ts, after the release
    safe_torque: str = DEFAULT_SAFE_TORQUE          # one of SAFE_TORQUES
    time_scale: float = 1.0   # wall s per simulated s: 1 is real time; > 1 slower (tests)
    lost_after_samples: int = LOST_AFTER_SAMPLES
    safe_stop_time: float = SAFE_STOP_TIME          # s simulated

    def __post_init__(self) -> None:
        if not 0.0 < self.deadline_fraction <= 1.0:
            raise ValueError(f"realtime.deadline_fraction: expected 0 < f <= 1, got "
                             f"{self.deadline_fraction!r}")
        if self.safe_torque not in SAFE_TORQUES:
            raise ValueError(f"realtime.safe_torque: expected one of {', '.join(SAFE_TORQUES)}"
                             f", got {self.safe_torque!r}")
        if not (math.isfinite(self.time_scale) and 0.1 <= self.time_scale <= 100.0):
            raise ValueError(f"realtime.time_scale: expected 0.1 .. 100, got "
                             f"{self.time_scale!r}")
        if not 1 <= self.lost_after_samples <= 100:
            raise ValueError("realtime.lost_after_samples: expected 1 .. 100")
        if not (math.isfinite(self.safe_stop_time) and self.safe_stop_time >= 0.0):
            raise ValueError("realtime.safe_stop_time: expected a finite number >= 0 s")

    def to_dict(self) -> dict[str, Any]:
        """The settings as the run's config stores them (with the transport)."""
        return {"deadline_fraction": self.deadline_fraction, "safe_torque": self.safe_torque,
                "time_scale": self.time_scale, "lost_after_samples": self.lost_after_samples,
                "safe_stop_time": self.safe_stop_time, "transport": TRANSPORT}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RealtimeSettings:
        return cls(**{k: v for k, v in data.items() if k != "transport"})

    def deadline_ns(self, ts: float) -> int:
        """The controller's time for one sample's torque, wall ns from the measurement's
        release: ``deadline_fraction`` x ``ts`` (s) at ``time_scale``."""
        return int(round(self.deadline_fraction * ts * self.time_scale * 1e9))


def reply_on_time(k: int, k_now: int, arrival_ns: int, due_ns: int) -> bool:
    """Whether a reply to sample ``k``, read while the plant serves sample ``k_now``, is that
    sample's torque in time: the sample served, arrived (wall ns) no later than its deadline
    ``due_ns`` (release + :meth:`RealtimeSettings.deadline_ns`). A reply after the deadline is
    late even where it comes before the period ends."""
    return k == k_now and arrival_ns <= due_ns


@dataclass(frozen=True)
class Faults:
    """Faults injected for the tests (a rig's transport and controller failures): at sample
    index k, ``kill_at`` kills the controller process (SIGKILL) and ``stop_at`` stalls it
    (SIGSTOP) just before the release; the plant does not send the measurements of
    ``drop_measurements`` and sends those of ``duplicate_measurements`` twice; the controller
    does not send the replies to ``drop_replies`` and sends those to ``duplicate_replies``
    twice."""

    kill_at: int | None = None
    stop_at: int | None = None
    drop_measurements: frozenset[int] = frozenset()
    duplicate_measurements: frozenset[int] = frozenset()
    drop_replies: frozenset[int] = frozenset()
    duplicate_replies: frozenset[int] = frozenset()

    def controller_side(self) -> dict[str, list[int]]:
        return {"drop_replies": sorted(self.drop_replies),
                "duplicate_replies": sorted(self.duplicate_replies)}


#: The timing columns of a real-time run (name: unit), besides the batch run's (their
#: descriptions: repro.model.signals.TIMING_SIGNALS).
TIMING_COLUMNS = {name: unit for name, unit, _ in TIMING_SIGNALS}


@dataclass
class RealtimeResult:
    """A real-time run: the batch loop's result (:class:`repro.loop.simulate.ClosedLoopResult`,
    ``status`` "failed" with the reason when the controller was lost, "degraded" when its misses
    exceed :func:`degraded_reason`'s limits), the timing columns of
    :data:`TIMING_COLUMNS` (each (N+1,)) and their summary (:func:`timing_summary`)."""

    result: Any
    timing: dict[str, np.ndarray]
    summary: dict[str, Any]
    settings: RealtimeSettings
    events: list[str] = field(default_factory=list)


def _percentiles(x: np.ndarray) -> dict[str, float | None]:
    x = x[np.isfinite(x)]
    if not len(x):
        return {"p50": None, "p99": None, "max": None}
    return {"p50": float(np.percentile(x, 50)), "p99": float(np.percentile(x, 99)),
            "max": float(np.max(x))}


def timing_summary(timing: Mapping[str, np.ndarray], counts: Mapping[str, Any]
                   ) -> dict[str, Any]:
    """p50, p99 and max (s) of the compute time, the latency and the release jitter, and the
    counts (misses, safe samples, messages lost or duplicated, ...)."""
    return {"compute_time_s": _percentiles(np.asarray(timing["rt_compute_time"])),
            "latency_s": _percentiles(np.asarray(timing["rt_latency"])),
            "release_jitter_s": _percentiles(np.asarray(timing["rt_release_jitter"])),
            "misses": int(np.nansum(timing["rt_miss"])),
            "longest_miss_run": longest_miss_run(np.nan_to_num(timing["rt_miss"])),
            "safe_samples": int(np.nansum(timing["rt_safe"])),
            **dict(counts)}


# ---------------------------------------------------------------------------------------------
# The controller process


def _controller_main(endpoint: str, config: dict[str, Any], faults: dict[str, list[int]],
                     parent: int, core: int | None = None) -> None:
    """The controller process: its real-time policy on ``core`` (:mod:`repro.loop.scheduling`,
    before its ZeroMQ context, whose I/O thread inherits it), build the run's controller side,
    say hello, then answer every measurement (the newest one when several wait) until the stop
    message or the plant's silence. Any error is sent as one line and ends the process."""
    import zmq

    from repro.loop import scheduling

    sched = scheduling.enter(core)
    ctx = zmq.Context()
    sock = ctx.socket(zmq.PAIR)
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect(endpoint)
    try:
        _serve(sock, config, faults, parent, sched)
    except Exception as e:  # noqa: BLE001 - the plant records the reason, the run fails
        try:
            sock.send_multipart([b"E", " ".join(f"{type(e).__name__}: {e}".split()).encode()])
        except zmq.ZMQError:
            pass
    finally:
        sock.close(0)
        ctx.term()


def _serve(sock: Any, config: dict[str, Any], faults: dict[str, list[int]], parent: int,
           sched: Any) -> None:
    """Build the controller side of ``config``, say hello, then answer the newest waiting
    measurement with its torques until the stop message or :data:`PLANT_SILENCE`."""
    import zmq

    step, references, sense = _controller_side(config)
    drop = set(faults.get("drop_replies", ()))
    duplicate = set(faults.get("duplicate_replies", ()))
    sched.freeze_gc()  # built and warmed up: no collection pause from here on
    sock.send_multipart([b"H", json.dumps({"pid": os.getpid(), "senses": sense,
                                            "scheduling": sched.facts}).encode()])
    inbox = _Inbox()
    seq = 0
    silence_ms = int(PLANT_SILENCE * 1000)
    while True:
        if not sock.poll(silence_ms) or os.getppid() != parent:
            return  # the plant is gone
        stop, newest = inbox.take(sock, zmq)
        if stop:
            return
        if newest is None:
            continue
        k, _released, received, payload = newest
        v = np.frombuffer(payload, dtype=np.float64)
        t = float(v[0])
        start = time.perf_counter()
        out = step.step(t, v[1:7].copy(), v[7:13].copy(), v[13:16].tolist(),
                        v[16:19].tolist(), v[19:22].tolist(), v[22:25].tolist(),
                        references[k])
        compute = time.perf_counter() - start
        state = step.state()
        body = _reply_body(out, compute)
        if k in drop:
            seq += 1  # the reply is numbered and lost on the way
            continue
        for _ in range(2 if k in duplicate else 1):
            head = _REPLY_HEAD.pack(k, seq, received, time.monotonic_ns(), inbox.missing,
                                    inbox.duplicated, inbox.skipped)
            try:  # never blocks: if the plant is gone, the silence ends this process
                sock.send_multipart([b"R", head, body.tobytes(), json.dumps(state).encode()],
                                    zmq.NOBLOCK)
            except zmq.Again:
                pass
        seq += 1


def _controller_side(config: dict[str, Any]) -> tuple[Any, list[Any], bool]:
    """The controller process's per-sample code for the run ``config``, as the batch loop
    builds and resets it (:class:`repro.loop.simulate.SampleController`), warmed up; the
    reference at every sample instant; whether it senses in the loop."""
    from repro.control.computed_torque import ComputedTorque
    from repro.loop.execute import build_run
    from repro.loop.simulate import SampleController, senses_in_loop
    from repro.loop.trajectories import sample
    from repro.model.sensors import RopeSensors
    from repro.model.signals import Reference

    parts = build_run(config)
    params = parts.params
    ts = 1.0 / params.simulation.sample_rate
    rows = int(round(parts.duration / ts)) + 1
    theta_des, theta_dot_des, theta_ddot_des = sample(parts.motion, np.arange(rows) * ts)
    references = [Reference(theta_des[k], theta_dot_des[k], theta_ddot_des[k])
                  for k in range(rows)]
    controller = ComputedTorque.from_params(params)
    sensors = RopeSensors.from_params(params)
    sensors.warm_kernels()  # before the clock starts
    controller.reset()  # as the batch loop: reset, (the plant's equilibrium), reset
    controller.reset()
    sensors.reset()
    if parts.damper is not None:
        parts.damper.reset()
    sense = senses_in_loop(controller, parts.damper)
    step = SampleController(controller, parts.damper, sensors, sense)
    _warm_up(step, references[0])
    return step, references, sense


@dataclass
class _Inbox:
    """The controller's side of the measurements' counters: the last sample answered and the
    cumulative counts of measurements missing (a gap in k), duplicated (a k not newer than
    the last) and skipped (superseded by a newer one while the controller was busy)."""

    last_k: int = -1
    missing: int = 0
    duplicated: int = 0
    skipped: int = 0

    def take(self, sock: Any, zmq: Any) -> tuple[bool, tuple[int, int, int, bytes] | None]:
        """Read every waiting message: (True, None) on the stop message, else (False, the
        newest measurement (k, released ns, received ns, payload) or None). ``zmq``: the
        module, imported once by the caller (no import per sample)."""
        newest = None
        while True:
            try:
                frames = sock.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                break
            received = time.monotonic_ns()
            if frames[0] == b"S":
                return True, None
            if frames[0] != b"M":
                continue
            k, released = _MEAS_HEAD.unpack(frames[1])
            if k <= self.last_k or (newest is not None and k <= newest[0]):
                self.duplicated += 1
                continue
            gap_from = newest[0] if newest is not None else self.last_k
            self.missing += k - gap_from - 1
            if newest is not None:
                self.skipped += 1
            newest = (k, released, received, frames[2])
        if newest is not None:
            self.last_k = newest[0]
        return False, newest


def _reply_body(out: Any, compute: float) -> np.ndarray:
    """The reply's floats: compute time (s), u_c (6), u_d (6; 0 without a damper), has u_d,
    delta_hat (3), delta_dot_hat (3; NaN where the controller did not estimate)."""
    body = np.empty(_REPLY_LEN)
    body[0] = compute
    body[1:7] = out.u_c
    body[7:13] = out.u_d if out.u_d is not None else 0.0
    body[13] = 0.0 if out.u_d is None else 1.0
    body[14:17] = out.delta_hat if out.delta_hat is not None else math.nan
    body[17:20] = out.delta_dot_hat if out.delta_dot_hat is not None else math.nan
    return body


def _warm_up(step: Any, ref: Any) -> None:
    """One step of a copy of the controller side at rest (first calls of numpy and Pinocchio
    are slower than the rest): the real one starts untouched. A damper that cannot be copied
    is not warmed."""
    import copy

    try:
        twin = copy.deepcopy(step)
        zeros3 = [0.0, 0.0, 0.0]
        twin.step(0.0, np.array(ref.theta), np.zeros(6), zeros3, zeros3, zeros3, zeros3, ref)
        twin.state()
    except Exception:  # noqa: BLE001, S110 - warming is optional; the run itself reports
        pass


# ---------------------------------------------------------------------------------------------
# The plant side


class ControllerLost(RuntimeError):
    """The controller process did not start or say hello in time."""


class _Controller:
    """The controller process: ``python -m repro.loop.realtime ENDPOINT`` (a program of its
    own, as a controller on a rig would be, and independent of how the plant's program was
    started), the run's config and the faults to inject on its stdin as JSON, its stderr kept
    in ``folder`` for the failure's reason."""

    def __init__(self, endpoint: str, config: Mapping[str, Any], faults: Faults,
                 folder: Path, core: int | None = None) -> None:
        import subprocess
        import sys

        env = dict(os.environ)
        # the parent's import path: the package and a user's damper module import alike
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
        self._stderr_path = folder / "controller.err"
        self._stderr = open(self._stderr_path, "wb")  # noqa: SIM115 - closed in close()
        self._popen = subprocess.Popen(
            [sys.executable, "-m", "repro.loop.realtime", endpoint, str(os.getpid())],
            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._stderr, env=env)
        assert self._popen.stdin is not None
        with _suppress(BrokenPipeError):
            self._popen.stdin.write(json.dumps({"config": config,
                                                "faults": faults.controller_side(),
                                                "core": core}).encode())
            self._popen.stdin.close()
        self.pid = self._popen.pid

    @property
    def exitcode(self) -> int | None:
        """None while the process runs, else its exit code (-N: killed by signal N)."""
        return self._popen.poll()

    def state(self) -> str | None:
        """The process's state letter from /proc (R running, S sleeping, T stopped, Z zombie,
        ...), or None where /proc does not tell."""
        try:
            stat = Path(f"/proc/{self.pid}/stat").read_text()
        except OSError:
            return None
        return stat.rpartition(")")[2].split()[0] if ")" in stat else None

    def ended_within(self, seconds: float) -> int | None:
        """The exit code if the process ends within ``seconds``, else None: a process killed
        a moment ago on a busy machine dies only once the kernel schedules it."""
        import subprocess

        try:
            return self._popen.wait(timeout=seconds)
        except subprocess.TimeoutExpired:
            return None

    def stderr_tail(self, chars: int = 300) -> str:
        """The end of what the process wrote on stderr, on one line."""
        try:
            text = self._stderr_path.read_text(errors="replace")
        except OSError:
            return ""
        return " ".join(text.split())[-chars:]

    def stop(self, sock: Any) -> None:
        """The stop message, then SIGKILL if it has not exited within SHUTDOWN_TIMEOUT (a
        stalled process is continued first, so it can read the stop)."""
        import subprocess

        import zmq

        if self.exitcode is None:
            with _suppress():
                os.kill(self.pid, signal.SIGCONT)
            with _suppress(zmq.ZMQError):
                sock.send_multipart([b"S"], zmq.NOBLOCK)
            try:
                self._popen.wait(SHUTDOWN_TIMEOUT)
            except subprocess.TimeoutExpired:
                self._popen.kill()
                self._popen.wait(SHUTDOWN_TIMEOUT)

    def close(self) -> None:
        self._stderr.close()
        with _suppress():
            self._stderr_path.unlink()


def _miss_verdict(state: Mapping[str, Any], proc: _Controller, silent: int, lost_after: int,
                  ts: float, t: float, drain: Callable[[], None]) -> str:
    """Why the controller is gone, seen from a sample (at ``t`` s) that missed its torque after
    ``silent`` samples without a message: its error (``state["failed"]``, also one still in
    transit from a process that has ended: ``drain`` reads it), "controller lost: ..." (its
    process ended, or :func:`_silence` after ``lost_after`` samples), or "" (a miss, the torque
    held)."""
    what = ""
    if not state["failed"] and proc.exitcode is None and silent >= lost_after:
        what = _silence(proc, silent, silent == lost_after, silent * ts, lost_after)
    if not state["failed"] and proc.exitcode is not None:
        drain()
    if state["failed"]:
        return state["failed"]
    if proc.exitcode is not None:
        what = f"its process ended (exit code {proc.exitcode})"
    return f"controller lost: {what} at t = {t:.4f} s" if what else ""


def _drain(sock: Any, handle: Callable[[list[bytes]], Any], state: Mapping[str, Any]) -> None:
    """Read what the controller sends within ``ENDED_GRACE`` (an error sent before its
    process ended may still be on its way), until it has failed."""
    end = time.monotonic_ns() + int(ENDED_GRACE * 1e9)
    while not state["failed"] and sock.poll(max(0, (end - time.monotonic_ns()) // 1_000_000)):
        handle(sock.recv_multipart())


def _silence(proc: _Controller, silent: int, first: bool, seconds: float,
             lost_after: int) -> str:
    """Why a controller silent for ``silent`` samples (``seconds`` of simulated time) is lost,
    or "" while it is merely late: its process ended (a kill not yet reaped is given
    ``ENDED_GRACE`` the first time), stopped (SIGSTOP: state T in /proc), or running but silent
    past :data:`ALIVE_SILENCE_LIMIT`; a running process below it is late, not lost (a loaded
    machine's scheduling, or the host's), and its samples are misses with the torque held."""
    code = proc.ended_within(ENDED_GRACE) if first else proc.exitcode
    if code is not None:
        return f"its process ended (exit code {code})"
    state = proc.state()
    if state is None:  # no /proc: the rule of two samples alone
        return f"no message for {lost_after} samples"
    if state in ("T", "t"):
        return f"no message for {lost_after} samples, its process stopped"
    if state in ("Z", "X"):
        return f"its process ended (state {state})"
    if seconds >= ALIVE_SILENCE_LIMIT:
        return (f"no message for {silent} samples ({seconds:.2f} s) while its process runs "
                f"(state {state})")
    return ""


def _sleep_until(deadline_ns: int) -> None:
    remaining = deadline_ns - time.monotonic_ns()
    if remaining > 0:
        time.sleep(remaining * _NS)


#: Called after every sample with (k, t s, readings m (3,) m, the sample's timing row).
Observer = Callable[[int, float, np.ndarray, Mapping[str, float]], None]


def run_realtime(config: Mapping[str, Any], settings: RealtimeSettings | None = None,
                 faults: Faults | None = None, observer: Observer | None = None
                 ) -> RealtimeResult:
    """Run the closed loop of the run ``config`` (the plain dict of
    :func:`repro.runs.experiment.run_config`) in real time: the controller in its own process,
    the plant paced by the wall clock (module docstring: deadline, faults, transport).

    Returns the batch loop's result (same columns; "failed: controller lost ..." or "failed:
    controller error ..." when it failed) with the timing columns and their summary.
    ``observer(k, t, m, timing)`` is called after every sample (the live view); it runs in the
    plant's slack and should take well under a millisecond. ``faults``: test hooks.

    The steps: :func:`_set_up` (everything built before the clock starts), the controller
    process started, :meth:`_PlantLoop.on_sample` at every sample of the plant's run, then
    :func:`_result` (status, summary, columns)."""
    # the transport's first import (it reads files) before the set-up, not under the
    # real-time policy
    import zmq  # noqa: F401

    settings = settings if settings is not None else RealtimeSettings()
    faults = faults if faults is not None else Faults()
    setup = _set_up(config)
    record = _Record.empty(setup.rows)
    tmp = tempfile.mkdtemp(prefix="repro-rt-")
    endpoint = f"ipc://{Path(tmp) / 'loop'}"
    # the plant's real-time policy and core before its ZeroMQ context (its I/O thread inherits
    # them); the controller starts with the normal policy and takes its own on the other core
    plant_core, controller_core = scheduling.cores()
    sched = scheduling.enter(plant_core, reset_on_fork=True)
    try:
        zctx, sock, proc = _start_controller(endpoint, config, faults, Path(tmp),
                                             controller_core)
    except BaseException:
        sched.restore()
        raise
    loop = _PlantLoop(setup, settings, faults, record, sock, proc, observer)
    try:
        hello = _wait_hello(sock, proc)
        sense = bool(hello["senses"])
        scheduling_facts = {"plant": sched.facts, "controller": hello.get("scheduling", {})}
        sched.freeze_gc()  # set up: no collection pause from the first sample on
        log = setup.plant.run(setup.q0, np.zeros(setup.plant.n), setup.n_samples,
                              loop.on_sample)
    finally:
        sched.restore()
        _shutdown(sock, proc)
        zctx.term()
        proc.close()
        with _suppress():
            (Path(tmp) / "loop").unlink(missing_ok=True)
            os.rmdir(tmp)
    return _result(setup, settings, record, loop.state, log, sense, scheduling_facts)


@dataclass(frozen=True)
class _Setup:
    """The plant side of a real-time run as built before the clock starts (:func:`_set_up`)."""

    params: Any                # repro.model.params.Params
    plant: Any                 # repro.model.plant.ExudynPlant
    model_ct: Any              # the plant side's ComputedTorque: the safe stop's gravity torque
    sensors: Any               # repro.model.sensors.RopeSensors, warmed and reset
    ts: float                  # s, the sample time
    n_samples: int             # sample periods the plant integrates
    rows: int                  # n_samples + 1: samples, the last one's torque not applied
    theta_des: np.ndarray      # rad (rows, 6), the reference at the sample instants
    theta_dot_des: np.ndarray  # rad/s (rows, 6)
    q0: np.ndarray             # the closed loop's rest state (plant coordinates: m, rad)
    rest_torque: np.ndarray    # N m (6,), holds q0: the hold before sample 0
    top_mode: float            # Hz, the platform's highest mode at the start pose
    # the instability check's arguments as plain floats (repro.loop.simulate._instability)
    delta0: list[float]        # m, rad: the base's coordinates at rest
    theta_des_lists: list[list[float]]  # rad, theta_des row by row
    bound_delta: list[float]   # m, rad, rad
    bound_error: float         # rad


def _set_up(config: Mapping[str, Any]) -> _Setup:
    """The plant, the plant side's controller model, the sensors, the reference at the sample
    instants, the rest state and the bounds of the run ``config``: everything done before the
    clock starts (in the batch loop's order, so its numbers are the batch loop's)."""
    from repro.control.computed_torque import ComputedTorque
    from repro.loop.simulate import closed_loop_equilibrium
    from repro.loop.trajectories import make_trajectory, sample
    from repro.model.params import load_params_from_dict
    from repro.model.plant import ExudynPlant
    from repro.model.sensors import RopeSensors
    from repro.model.signals import Reference

    params = load_params_from_dict(config["params"])
    run = config["run"]
    motion = make_trajectory(params, run["trajectory"])
    plant = ExudynPlant(params)
    # the plant side's own copy of the controller model: the closed loop's rest state (as the
    # batch loop computes it) and the gravity torque of the safe stop
    model_ct = ComputedTorque.from_params(params)
    sensors = RopeSensors.from_params(params)
    sensors.warm_kernels()  # before the clock starts
    ts = 1.0 / params.simulation.sample_rate
    n_samples = int(round(float(run["duration"]) / ts))
    rows = n_samples + 1
    theta_des, theta_dot_des, theta_ddot_des = sample(motion, np.arange(rows) * ts)
    ref0 = Reference(theta_des[0], theta_dot_des[0], theta_ddot_des[0])
    model_ct.reset()
    q0 = closed_loop_equilibrium(plant.tree, model_ct, ref0)
    rest_torque = model_ct.step(_measurement(q0), ref0)  # holds q0: the hold before sample 0
    delta0 = q0[:N_BASE].tolist()
    # Hz, the platform's highest mode at the start pose: the degraded status's limit on misses
    # in a row (set up before the clock starts)
    top_mode = float(np.max(natural_frequencies(plant.tree, q0[N_BASE:])[0]))
    theta_des_lists = theta_des.tolist()
    bound_delta = params.simulation.unstable_deflection.tolist()
    bound_error = params.simulation.unstable_joint_error
    sensors.reset()
    return _Setup(params, plant, model_ct, sensors, ts, n_samples, rows, theta_des,
                  theta_dot_des, q0, rest_torque, top_mode, delta0, theta_des_lists,
                  bound_delta, bound_error)


@dataclass
class _Record:
    """What the plant side records, one row per sample (allocated before the clock starts):
    the controller's replies, the readings, the timing columns and the counts."""

    u_c: np.ndarray            # N m (rows, 6), the computed torque replied; NaN: no reply
    u_d: np.ndarray            # N m (rows, 6), the damper's torque replied
    m: np.ndarray              # m (rows, 3), the ropes' readings
    m_dot: np.ndarray          # m/s (rows, 3)
    delta_hat: np.ndarray      # m, rad (rows, 3), the controller's deflection estimate
    delta_dot_hat: np.ndarray  # m/s, rad/s (rows, 3)
    timing: dict[str, np.ndarray]       # TIMING_COLUMNS, each (rows,)
    damper_log: dict[str, np.ndarray]   # the damper's state as replied, each (rows,)
    answered: np.ndarray       # (rows,) bool: a reply (on time or late) came for the sample
    release_ns: np.ndarray     # ns (rows,), monotonic: when the sample's measurement was sent
    counts: dict[str, int]
    events: list[str]

    @classmethod
    def empty(cls, rows: int) -> _Record:
        timing = {name: np.full(rows, math.nan) for name in TIMING_COLUMNS}
        for name in ("rt_miss", "rt_safe", "rt_lost_messages", "rt_duplicate_messages"):
            timing[name][:] = 0.0
        counts = {"late_replies": 0, "never_answered": 0, "measurements_lost": 0,
                  "measurements_duplicated": 0, "replies_lost": 0, "replies_duplicated": 0,
                  "controller_skipped": 0, "measurements_undeliverable": 0,
                  # the plant's own lateness: samples released after their ideal deadline had
                  # passed (the controller's deadline then runs from the late release)
                  "releases_after_deadline": 0,
                  # samples a running controller was silent for, short of ALIVE_SILENCE_LIMIT
                  "controller_late_samples": 0}
        return cls(u_c=np.full((rows, 6), math.nan), u_d=np.full((rows, 6), math.nan),
                   m=np.zeros((rows, 3)), m_dot=np.zeros((rows, 3)),
                   delta_hat=np.full((rows, 3), math.nan),
                   delta_dot_hat=np.full((rows, 3), math.nan), timing=timing, damper_log={},
                   answered=np.zeros(rows, dtype=bool),
                   release_ns=np.zeros(rows, dtype=np.int64), counts=counts, events=[])


def _start_controller(endpoint: str, config: Mapping[str, Any], faults: Faults, folder: Path,
                      core: int | None) -> tuple[Any, Any, _Controller]:
    """The plant's ZeroMQ context and socket, bound at ``endpoint``, and the controller process
    started (on ``core``) to connect to it."""
    import zmq

    zctx = zmq.Context()
    sock = zctx.socket(zmq.PAIR)
    sock.setsockopt(zmq.LINGER, 0)
    sock.bind(endpoint)
    proc = _Controller(endpoint, config, faults, folder, core)
    return zctx, sock, proc


class _PlantLoop:
    """The plant side's per-sample work (:meth:`on_sample`, the plant's callback) and the
    supervisor's state: ``state`` holds "reason" (the plant unstable), "failed" (the run's
    failure), "lost_at" (s, the controller lost), "end_at" (the sample the safe stop ends at),
    "prev" (N m, the torque applied over the last sample), and the reply counters ("last_seq",
    "last_message_k", "totals": the controller's cumulative measurement counts)."""

    def __init__(self, setup: _Setup, settings: RealtimeSettings, faults: Faults,
                 record: _Record, sock: Any, proc: _Controller,
                 observer: Observer | None) -> None:
        import zmq

        from repro.loop.simulate import _instability
        from repro.model.puma import gravity_torques

        self.setup, self.settings, self.faults, self.record = setup, settings, faults, record
        self.sock, self.proc, self.observer = sock, proc, observer
        # imported once here: nothing is imported inside the timed loop
        self._instability, self._gravity = _instability, gravity_torques
        self._noblock, self._again = zmq.NOBLOCK, zmq.Again
        self.period_ns = int(round(setup.ts * settings.time_scale * 1e9))
        self.deadline_ns = settings.deadline_ns(setup.ts)
        self.safe_samples = int(round(settings.safe_stop_time / setup.ts))
        # the clock starts at the plant's first sample, not before its set-up: building and
        # initialising the multibody system the first time in a process takes a few tenths
        # of a second, which would otherwise make sample 0 late and the controller look lost
        self.t0 = 0  # ns, monotonic: sample 0's release, set at sample 0
        self.state: dict[str, Any] = {
            "reason": "", "failed": "", "lost_at": None, "last_seq": -1, "last_message_k": -1,
            "prev": np.asarray(setup.rest_torque, float), "end_at": None, "totals": (0, 0, 0)}

    def on_sample(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray | None:
        """Sample ``k`` at ``t`` s (the plant's coordinates ``q``, rates ``qd``): check the
        bounds, read the sensors, wait for the release instant, send the measurement and wait
        for its torque within the deadline; the torque (N m) to apply over [t_k, t_k+1), or
        None to stop the run (unstable, or the safe stop over)."""
        if k == 0:
            self.t0 = time.monotonic_ns() + int(START_LEAD * 1e9)
        s, state, rec = self.setup, self.state, self.record
        qs, qds = q.tolist(), qd.tolist()
        reason = self._instability(qs, qds, s.delta0, s.theta_des_lists[k], s.bound_delta,
                                   s.bound_error)
        if reason:
            state["reason"] = f"{reason} at t = {t:.4f} s"
            return None
        if state["end_at"] is not None and k >= state["end_at"]:
            return None  # the safe stop is over
        readings = s.sensors.read1(qs[:N_BASE], qds[:N_BASE])
        rec.m[k], rec.m_dot[k] = readings
        ideal = self.t0 + k * self.period_ns
        if state["lost_at"] is None and not state["failed"]:
            if self.faults.kill_at == k:
                os.kill(self.proc.pid, signal.SIGKILL)
            if self.faults.stop_at == k:
                os.kill(self.proc.pid, signal.SIGSTOP)
        _sleep_until(ideal)
        on_time = False
        if state["lost_at"] is None and not state["failed"]:
            due = self._release(k, t, q, qd, readings, ideal)
            on_time = self._await_reply(k, due)
            if not on_time:
                self._miss(k, t, due)
        torque = self._torque(k, q, on_time)
        if self.observer is not None:
            self.observer(k, t, rec.m[k], {name: float(col[k])
                                           for name, col in rec.timing.items()})
        return torque

    def _release(self, k: int, t: float, q: np.ndarray, qd: np.ndarray, readings: Any,
                 ideal: int) -> Any:
        """Send sample ``k``'s measurement (due at ``ideal`` ns) and record its release; its
        deadline (ns, monotonic): the controller's time runs from the actual release."""
        rec, faults = self.record, self.faults
        payload = np.concatenate([[t], q[N_BASE:], qd[N_BASE:], *readings,
                                  q[:N_BASE], qd[:N_BASE]])
        message = [b"M", b"", payload.tobytes()]
        rec.release_ns[k] = time.monotonic_ns()
        message[1] = _MEAS_HEAD.pack(k, int(rec.release_ns[k]))
        if k not in faults.drop_measurements:
            for _ in range(2 if k in faults.duplicate_measurements else 1):
                try:  # never blocks: a peer that is gone is the deadline's business
                    self.sock.send_multipart(message, self._noblock)
                except self._again:
                    rec.counts["measurements_undeliverable"] += 1
        rec.timing["rt_release_jitter"][k] = (rec.release_ns[k] - ideal) * _NS
        if rec.release_ns[k] >= ideal + self.deadline_ns:
            rec.counts["releases_after_deadline"] += 1  # the plant late, not the controller
        return rec.release_ns[k] + self.deadline_ns

    def _await_reply(self, k: int, due: Any) -> bool:
        """Read the controller's messages until sample ``k``'s torque came on time (True), the
        deadline ``due`` (ns) passed, the controller failed or a late reply answered it."""
        sock, on_time = self.sock, False
        while not on_time and not self.state["failed"] and not self.record.answered[k]:
            if sock.poll(0):  # waiting already: read it, its arrival is its send time
                on_time = self._handle(sock.recv_multipart(), None, k, due)
                continue
            wait_ms = (due - time.monotonic_ns()) / 1e6
            if wait_ms <= 0:
                break
            if sock.poll(max(1, math.ceil(wait_ms))):
                frames = sock.recv_multipart()
                on_time = self._handle(frames, time.monotonic_ns(), k, due)
        return on_time

    def _miss(self, k: int, t: float, due: Any) -> None:
        """Sample ``k`` (at ``t`` s) missed its deadline ``due`` (ns): count it, and declare
        the controller lost or late (:func:`_miss_verdict`)."""
        state, settings = self.state, self.settings
        self.record.timing["rt_miss"][k] = 1.0
        silent = k - max(state["last_message_k"], -1) if k >= 1 else 0
        why = _miss_verdict(state, self.proc, silent, settings.lost_after_samples,
                            self.setup.ts, t,
                            lambda: _drain(self.sock, lambda f: self._handle(f, None, k, due),
                                           state))
        if why:
            _lose(state, k, t, why, self.safe_samples, self.record.events)
        elif silent >= settings.lost_after_samples:
            self.record.counts["controller_late_samples"] += 1

    def _torque(self, k: int, q: np.ndarray, on_time: bool) -> np.ndarray:
        """The torque (N m) for sample ``k``: the safe torque once the controller is lost, the
        reply's when on time, else the hold; the applied one (clipped to the plant's limit)
        is the next hold."""
        state, rec = self.state, self.record
        if state["lost_at"] is not None:
            rec.timing["rt_safe"][k] = 1.0
            if self.settings.safe_torque == "gravity":
                torque = self._gravity(self.setup.model_ct.model, q[N_BASE:])
            else:
                torque = state["prev"]
        elif on_time:
            torque = rec.u_c[k] + rec.u_d[k]
        else:
            torque = state["prev"]  # the hold: the torque applied over the last sample
        limit = self.setup.plant.torque_limit
        state["prev"] = np.minimum(np.maximum(torque, -limit), limit)
        return torque

    def _handle(self, frames: list[bytes], arrived: int | None, k_now: int, due: Any) -> bool:
        """One message from the controller, read during sample ``k_now`` whose deadline is
        ``due`` (ns); True if it is that sample's torque, on time. ``arrived``: when it came
        (ns), the plant waiting for it; None if it was waiting already when the plant looked
        (the plant was late itself): its arrival is then taken as its send time (the same
        monotonic clock), so the plant's lateness is not the controller's."""
        kind = frames[0]
        if kind == b"E":
            self.state["failed"] = f"controller error: {frames[1].decode(errors='replace')}"
            return False
        if kind != b"R":
            return False
        k, seq, _recv, sent, missing, duplicated, skipped = _REPLY_HEAD.unpack(frames[1])
        arrival = arrived if arrived is not None else sent
        if not self._count(k_now, seq, (missing, duplicated, skipped)):
            return False
        rec = self.record
        if not 0 <= k < self.setup.rows or rec.answered[k]:
            return False
        body = np.frombuffer(frames[2], dtype=np.float64)
        rec.answered[k] = True
        rec.timing["rt_compute_time"][k] = body[0]
        rec.timing["rt_latency"][k] = (arrival - rec.release_ns[k]) * _NS
        rec.u_c[k] = body[1:7]
        rec.u_d[k] = body[7:13]
        rec.delta_hat[k], rec.delta_dot_hat[k] = body[14:17], body[17:20]
        for key, value in json.loads(frames[3]).items():
            rec.damper_log.setdefault(key, np.full(self.setup.rows, math.nan))[k] = value
        if not reply_on_time(k, k_now, arrival, due):
            rec.counts["late_replies"] += 1
            return False
        return True

    def _count(self, k_now: int, seq: int, totals: tuple[int, int, int]) -> bool:
        """Account a reply numbered ``seq`` read during sample ``k_now``, with the controller's
        cumulative ``totals`` (measurements missing, duplicated, skipped): False if it is a
        duplicate (discarded), else True, the gaps counted."""
        state, counts, timing = self.state, self.record.counts, self.record.timing
        if seq <= state["last_seq"]:
            counts["replies_duplicated"] += 1
            timing["rt_duplicate_messages"][k_now] += 1
            return False
        if seq > state["last_seq"] + 1:
            lost = seq - state["last_seq"] - 1
            counts["replies_lost"] += lost
            timing["rt_lost_messages"][k_now] += lost
        state["last_seq"] = seq
        state["last_message_k"] = k_now
        old = state["totals"]
        new_missing, new_dups = totals[0] - old[0], totals[1] - old[1]
        if new_missing:
            counts["measurements_lost"] += new_missing
            timing["rt_lost_messages"][k_now] += new_missing
        if new_dups:
            counts["measurements_duplicated"] += new_dups
            timing["rt_duplicate_messages"][k_now] += new_dups
        counts["controller_skipped"] += totals[2] - old[2]
        state["totals"] = totals
        return True


def _result(setup: _Setup, settings: RealtimeSettings, record: _Record,
            state: Mapping[str, Any], log: Any, sense: bool,
            scheduling_facts: dict[str, Any]) -> RealtimeResult:
    """The run's result from the plant's ``log`` and the ``record``: the columns cut to the
    samples run, the estimates where the loop did not read them, the timing summary and the
    status (failed, unstable, degraded or ok)."""
    from repro.loop.simulate import ClosedLoopResult

    n = len(log.t)
    unstable = bool(state["reason"])
    measured = (n - 1 if unstable or (state["end_at"] is not None and n < setup.rows)
                else n)
    rec, counts = record, record.counts
    counts["never_answered"] = int(np.sum(~rec.answered[:measured]
                                          & (rec.timing["rt_safe"][:measured] == 0)))
    _complete(setup, rec, log, measured, n, sense)
    notes = tuple(setup.sensors.saturation(log.t[:measured], rec.m[:measured],
                                           rec.m_dot[:measured]))
    cut = {name: col[:n] for name, col in rec.timing.items()}
    counts.update({"samples": n, "deadline_s": settings.deadline_fraction * setup.ts,
                   "sample_time_s": setup.ts, "time_scale": settings.time_scale,
                   "safe_torque": settings.safe_torque, "transport": TRANSPORT,
                   "controller_lost_at_s": (None if state["lost_at"] is None
                                            else float(state["lost_at"])),
                   "scheduling": scheduling_facts})
    summary = timing_summary(cut, counts)
    degraded = degraded_reason(summary, setup.params.simulation.sample_rate, setup.top_mode)
    status, reason = _status(state, unstable, degraded, notes)
    result = ClosedLoopResult(
        t=log.t, q=log.q, qd=log.qd, theta_des=setup.theta_des[:n],
        theta_dot_des=setup.theta_dot_des[:n], u_c=rec.u_c[:n], u_d=rec.u_d[:n], u=log.u,
        m=rec.m[:n], m_dot=rec.m_dot[:n], delta_hat=rec.delta_hat[:n],
        delta_dot_hat=rec.delta_dot_hat[:n],
        damper_state={key: v[:n] for key, v in rec.damper_log.items()},
        compute_time=rec.timing["rt_compute_time"][:n].copy(), status=status, reason=reason,
        stop_time=float(log.t[-1]), params=setup.params, warnings=notes)
    return RealtimeResult(result, cut, summary, settings, rec.events)


def _complete(setup: _Setup, rec: _Record, log: Any, measured: int, n: int,
              sense: bool) -> None:
    """Fill what the loop did not: the estimates of a controller that does not sense in the
    loop (as the batch loop), and the row that stopped the run (never measured)."""
    if not sense:
        # as the batch loop: nothing read the estimate in the loop; the estimates of the
        # readings taken, sample by sample (the numbers of RopeSensors.measure_run)
        for k in range(measured):
            est, rate = setup.sensors.estimate1(rec.m[k].tolist(), rec.m_dot[k].tolist(),
                                                log.q[k, :N_BASE].tolist(),
                                                log.qd[k, :N_BASE].tolist())
            rec.delta_hat[k], rec.delta_dot_hat[k] = est, rate
        rec.u_d[~np.isnan(rec.u_c[:, 0])] = 0.0
    if n > measured:  # the row that stopped the run was never measured
        rec.m[measured:], rec.m_dot[measured:] = 0.0, 0.0
        rec.delta_hat[measured:] = rec.delta_dot_hat[measured:] = 0.0


def _status(state: Mapping[str, Any], unstable: bool, degraded: str,
            notes: tuple[str, ...]) -> tuple[str, str]:
    """The run's status and reason: failed (the controller lost or in error), unstable,
    degraded (:func:`degraded_reason`) or ok, in that precedence; the sensors' ``notes``
    follow the reason."""
    if state["failed"] or state["lost_at"] is not None:
        return "failed", "; ".join([state["failed"] or "controller lost", *notes])
    if unstable:
        return "unstable", "; ".join([state["reason"], *notes])
    if degraded:
        return "degraded", "; ".join([degraded, *notes])
    return "ok", "; ".join(notes)


def _lose(state: dict[str, Any], k: int, t: float, why: str, safe_samples: int,
          events: list[str]) -> None:
    """Declare the controller lost at sample ``k``: the safe torque from now on, for
    ``safe_samples`` samples."""
    state["lost_at"] = t
    if not state["failed"]:
        state["failed"] = why
    state["end_at"] = k + safe_samples + 1
    events.append(why)


def _measurement(q: np.ndarray) -> Any:
    from repro.model.signals import SampledMeasurement

    return SampledMeasurement(0.0, q[N_BASE:], np.zeros(len(q) - N_BASE))


def _wait_hello(sock: Any, proc: Any) -> dict[str, Any]:
    """The controller's hello (its pid and whether it senses), or :class:`ControllerLost`
    after STARTUP_TIMEOUT or when its process ends first."""
    end = time.monotonic() + STARTUP_TIMEOUT
    while time.monotonic() < end:
        if sock.poll(100):
            frames = sock.recv_multipart()
            if frames[0] == b"H":
                return json.loads(frames[1])
            if frames[0] == b"E":
                raise ControllerLost(f"controller failed to start: {frames[1].decode()}")
        if proc.exitcode is not None:
            raise ControllerLost(f"controller process ended at start (exit code "
                                 f"{proc.exitcode}): {proc.stderr_tail()}")
    raise ControllerLost(f"controller process did not start within {STARTUP_TIMEOUT:g} s")


def _shutdown(sock: Any, proc: _Controller) -> None:
    """Stop the controller process and close the plant's socket."""
    proc.stop(sock)
    sock.close(0)


class _suppress:
    """contextlib.suppress for OSError (and the given types), without the import."""

    def __init__(self, *types: type[BaseException]) -> None:
        self.types = (OSError, *types)

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind: Any, value: Any, tb: Any) -> bool:
        return kind is not None and issubclass(kind, self.types)


def _main(argv: list[str]) -> None:
    """The controller process's entry: ``python -m repro.loop.realtime ENDPOINT PARENT_PID``
    with ``{"config": ..., "faults": ..., "core": ...}`` as JSON on stdin."""
    import sys

    data = json.loads(sys.stdin.buffer.read())
    _controller_main(argv[0], data["config"], data["faults"], int(argv[1]), data.get("core"))


if __name__ == "__main__":
    import sys

    _main(sys.argv[1:])
