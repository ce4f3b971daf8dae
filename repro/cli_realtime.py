"""``repro realtime EXPERIMENT:LABEL``: a run with its controller in its own process, paced at
the sample rate by the wall clock (issue 27); registered on the main group by ``repro.cli``.

A thin shell over :func:`repro.runs.realtime.run_realtime_stored`; the live view
(``--live``) is :mod:`repro.figures.live` in a process of its own when a display exists, else a
one-line status on the terminal.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from repro.cli_common import DURATION, data_dir_option, friendly_errors
from repro.text import format_table

if TYPE_CHECKING:
    import numpy as np

#: Terminal status lines per second with --live and no display.
STATUS_RATE = 4.0


def has_display() -> bool:
    """Whether a window can be opened (an X11 or Wayland display, or macOS/Windows)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class TerminalStatus:
    """``--live`` without a display: one status line, rewritten in place at STATUS_RATE."""

    def __init__(self, stream: Any = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.last = -1.0
        self.misses = 0
        self.latency: list[float] = []

    def __call__(self, k: int, t: float, m: np.ndarray, timing: Mapping[str, float]) -> None:
        self.misses += int(timing["rt_miss"])
        if timing["rt_latency"] == timing["rt_latency"]:  # not NaN
            self.latency.append(timing["rt_latency"])
        now = time.monotonic()
        if now - self.last < 1.0 / STATUS_RATE:
            return
        self.last = now
        lat = f"{1e3 * max(self.latency[-64:]):.2f} ms" if self.latency else "-"
        safe = "  SAFE TORQUE" if timing["rt_safe"] else ""
        self.stream.write(f"\rt = {t:6.2f} s  m2 = {1e3 * m[1]:+8.3f} mm  m3 = "
                          f"{1e3 * m[2]:+8.3f} mm  latency (max, last 1 s) {lat}  misses "
                          f"{self.misses}{safe}   ")
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()


class LiveWindow:
    """``--live`` with a display: the viewer program, fed one line per sample through a pipe
    that never blocks the plant (a line the viewer cannot take yet is dropped)."""

    def __init__(self) -> None:
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        self.proc = subprocess.Popen([sys.executable, "-m", "repro.figures.live"],
                                     stdin=subprocess.PIPE, env=env)
        assert self.proc.stdin is not None
        os.set_blocking(self.proc.stdin.fileno(), False)
        self.fd = self.proc.stdin.fileno()

    def __call__(self, k: int, t: float, m: np.ndarray, timing: Mapping[str, float]) -> None:
        line = f"{t:.6f} {m[0]:.9g} {m[1]:.9g} {m[2]:.9g} {int(timing['rt_miss'])}\n"
        try:
            os.write(self.fd, line.encode())
        except (BlockingIOError, BrokenPipeError):
            pass  # the viewer is behind or closed: the run goes on

    def close(self) -> None:
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.close()
        except OSError:
            pass


#: s a --load process runs past the run's own duration (the set-up before the clock starts:
#: spawning the controller, building the plant), after which it stops by itself.
LOAD_MARGIN = 5.0
#: The numbers printed for the batch run beside the real-time run's (issue 33 item 1): the
#: contest's vibration and tracking error (repro.analysis.metric_registry).
COMPARED = ("residual_vibration", "dynamic_error")


def _beside_batch(config: dict[str, Any], stored: Any, store: Any, label: str
                  ) -> list[dict[str, str]]:
    """:data:`COMPARED` of the batch run of ``config`` (from the store, or computed and stored
    now) beside the real-time run's, and their difference."""
    from repro.analysis.metric_registry import paired_rows
    from repro.runs.executors import run_points

    batch = run_points({label: config}, store).runs[label]

    def cell(x: float) -> str:
        return "n/a" if x != x else f"{x:.4g}"

    return [{"metric": r["metric"], "batch": cell(r["first"]), "real time": cell(r["second"]),
             "difference": cell(r["difference"])}
            for r in paired_rows(COMPARED, batch, stored)]


def _help() -> str:
    from repro.loop.realtime_limits import (
        ALIVE_SILENCE_LIMIT,
        DEADLINE_FRACTION,
        DEGRADED_MISS_SHARE,
        LOST_AFTER_SAMPLES,
        SAFE_STOP_TIME,
    )

    return (
        "Run RUN (EXPERIMENT:LABEL, e.g. fig8:nn; EXPERIMENT may be a file) in real time: the "
        "plant (the same Exudyn model) advances in lockstep with the monotonic clock, "
        "simulated time = wall time; the controller and its damper run in a separate process "
        "and exchange measurements and torques with it over ZeroMQ, once per sample.\n\n"
        f"A torque that misses its deadline ({DEADLINE_FRACTION:g} Ts after the measurement's "
        "release) is not applied: the plant holds the previous one and counts a miss. A "
        f"controller that dies or is stopped, silent for {LOST_AFTER_SAMPLES} samples, or "
        f"whose running process is silent for {ALIVE_SILENCE_LIMIT:g} s, is lost: the "
        f"plant applies the safe torque for {SAFE_STOP_TIME:g} s and the run ends as "
        "\"failed: controller lost\" (exit status 1). A run whose misses exceed "
        f"{DEGRADED_MISS_SHARE:.0%} of its samples, or that misses more than a quarter of "
        "the platform's shortest period in a row (its highest mode at the start pose: 4 "
        "samples at 64 Hz at rest), is stored and printed as "
        "\"degraded: N of M samples missed, K in a row\" (exit status 1): it measured the "
        "machine, not the damper.\n\n"
        "The run is stored (always recomputed: it measures this machine) with the batch run's "
        "columns, the timing columns rt_* and a timing summary in its metadata; printed: p50, "
        "p99 and max of the controller's compute time, the measurement-to-torque latency and "
        "the release jitter (ms), the counts (misses, messages lost or duplicated), and the "
        "batch run's residual vibration and dynamic error beside the real-time run's with "
        "their difference (the batch run from the store, or computed and stored).")


@click.command("realtime", help=_help(), short_help="A run with the controller in its own "
               "process, at 64 Hz of wall-clock time.")
@click.argument("run")
@click.option("--duration", type=DURATION,
              help="Simulated (= wall-clock) seconds (default: the experiment's duration).")
@click.option("--live", is_flag=True,
              help="Draw the sensors' traces as they arrive: a window when a display exists, "
                   "a one-line terminal status otherwise.")
@click.option("--safe-torque", type=click.Choice(["gravity", "hold"]), default="gravity",
              show_default=True,
              help="What the plant applies when the controller is lost: the controller "
                   "model's gravity torque at the measured joints, or the last torque held.")
@click.option("--load", "load", type=click.IntRange(0, 64), default=0, show_default=True,
              help="Run N CPU-bound processes beside the loop for the run's duration (each "
                   "stops by itself at the run's end plus 5 s, or when this command ends): "
                   "a measurement under a stated load. The run's facts record N.")
@data_dir_option("The run store.", writes=True)
@friendly_errors
def realtime_cmd(run: str, duration: float | None, live: bool, safe_torque: str, load: int,
                 data_dir: Path) -> None:
    """The command's help is :func:`_help` (its numbers come from repro.loop.realtime)."""
    from repro.loop.realtime import TRANSPORT, ControllerLost, RealtimeSettings
    from repro.model.params import ParamsError
    from repro.runs.realtime import (
        RealtimeRunFailed,
        resolve_run_name,
        run_realtime_stored,
        timing_rows,
    )
    from repro.runs.store import RunStore

    store = RunStore(data_dir)
    label, config = resolve_run_name(run, duration, store)
    try:
        settings = RealtimeSettings(safe_torque=safe_torque)
    except ValueError as e:
        raise ParamsError(str(e)) from None
    observer: Any = None
    if live:
        observer = LiveWindow() if has_display() else TerminalStatus()
    click.echo(f"{label}: {config['run']['duration']:g} s in real time at "
               f"{config['params']['simulation']['sample_rate']:g} Hz ...", err=True)
    from repro.loop.load import CpuLoad

    seconds = float(config["run"]["duration"]) * settings.time_scale + LOAD_MARGIN
    try:
        with CpuLoad(load, seconds):
            stored, out = run_realtime_stored(config, store, settings, label=label,
                                              observer=observer, load=load)
    except (ControllerLost, RealtimeRunFailed) as e:
        click.echo(f"error: {e}", err=True)
        sys.exit(1)
    finally:
        if observer is not None:
            observer.close()
    s = out.summary
    click.echo(format_table(timing_rows(s), ["quantity", "p50", "p99", "max"]) + "  (ms)")
    if load:
        click.echo(f"load: {load} CPU-bound processes beside the loop")
    click.echo(f"samples {s['samples']}, deadline {s['deadline_s'] * 1e3:.2f} ms after "
               f"release, misses {s['misses']}, late replies {s['late_replies']}, never "
               f"answered {s['never_answered']}, messages lost "
               f"{s['measurements_lost'] + s['replies_lost']}, duplicated "
               f"{s['measurements_duplicated'] + s['replies_duplicated']}, safe samples "
               f"{s['safe_samples']}, releases after their deadline (the plant late) "
               f"{s['releases_after_deadline']}")
    click.echo(format_table(_beside_batch(config, stored, store, label),
                            ["metric", "batch", "real time", "difference"]))
    click.echo(f"status {stored.status}{': ' + stored.reason if stored.reason else ''}")
    click.echo(f"stored {stored.path} (transport: {TRANSPORT})")
    if stored.status in ("failed", "degraded"):
        sys.exit(1)

