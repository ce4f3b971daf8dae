"""A user's damper runs contained (issue 23, DESIGN.md "Stages, names and trust").

A damper named by class (``file.py:Class``, ``package.module:Class``) is foreign code. It never
runs in the command's process nor in the process that integrates the plant: each run starts
one :class:`DamperProcess` (``python -m repro.control.damper_worker``) that imports the class,
builds the damper and answers ``reset`` and ``step`` over a pipe, and checking a class
(:func:`probe_damper`, what ``repro params`` and the experiment loader do) is such a process
too. Whatever the damper does wrong is then a failed run with the reason, never a hang, a
corrupted column or the command's end:

- **time**: the damper's own wall time in a run (import, construction and every ``step``) has a
  budget, :func:`damper_budget`; a damper over it is killed (with anything it started in its
  process group) and the run is stored "failed: damper exceeded N s". Default
  :data:`BUDGET_BASE` + :data:`BUDGET_PER_SECOND` x the run's simulated duration: the paper's
  damper is a real-time controller (each step within Ts = 1/64 s), so a damper at ten times
  slower than real time on a shared laptop is still far within it, and 30 s cover importing
  heavy packages (torch, jax) in the fresh process. Override: ``repro run --damper-budget S``,
  or the environment variable :data:`BUDGET_ENV` (e.g. for ``repro reproduce``). Checking a
  class (the import alone) has :data:`IMPORT_TIMEOUT` s (:data:`IMPORT_TIMEOUT_ENV`).
- **inputs**: the damper's measurement and reference are fresh read-only arrays in its own
  process (``flags.writeable = False``): the loop's arrays are never the damper's.
- **outputs**: six finite real floats (complex, NaN, a wrong shape: failed), checked in its
  process and again here; its ``state()`` a dict of real numbers.
- **exits**: ``SystemExit``, ``KeyboardInterrupt`` or any exception raised by its code, and its
  process dying (``os._exit``, a crash), are a failed run with the reason. A real Ctrl-C goes to
  the command only (the damper's process is in a session of its own), ends the command as
  before, and ends the damper's process.
- **streams**: its stdout and stderr (Python's and the C level's) go to a capture file, never to
  the command's output; their last :data:`OUTPUT_KEEP` characters are kept with the run
  (``facts.damper_output``).
- **paths**: its ``os.chdir`` changes its own process's directory only; the store's folder was
  resolved by the command before any damper ran anyway.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

#: s, the budget every run's damper has before its duration counts (import and construction).
BUDGET_BASE = 30.0
#: s of the damper's own time per simulated s (ten times slower than real time).
BUDGET_PER_SECOND = 10.0
#: Environment variable that overrides the budget (s) of every run's damper.
BUDGET_ENV = "REPRO_DAMPER_BUDGET"
#: s a damper class may take to import when it is checked (``repro params``, loading a file).
IMPORT_TIMEOUT = 30.0
IMPORT_TIMEOUT_ENV = "REPRO_DAMPER_IMPORT_TIMEOUT"
#: Characters of a damper's captured stdout/stderr kept with its run.
OUTPUT_KEEP = 4000
#: s to wait for a damper process to end after its pipe is closed, before it is killed.
CLOSE_GRACE = 1.0

#: The folder that holds the ``repro`` package: the damper's process imports it from there.
_PACKAGE_ROOT = str(Path(__file__).resolve().parents[2])


class DamperError(ValueError):
    """What a contained damper did wrong, in one line: the reason its run is stored "failed"
    with (``str(e)``, without the type's name)."""


def _positive_env(name: str) -> float | None:
    raw = os.environ.get(name)
    if raw is None or not raw.strip():
        return None
    try:
        value = float(raw)
    except ValueError:
        raise DamperError(f"{name}={raw!r}: expected a positive number of s") from None
    if not (math.isfinite(value) and value > 0):
        raise DamperError(f"{name}={raw!r}: expected a positive number of s")
    return value


def default_budget(duration: float) -> float:
    """The default budget (s) of a damper in a run simulating ``duration`` s."""
    return BUDGET_BASE + BUDGET_PER_SECOND * float(duration)


def damper_budget(duration: float, override: float | None = None) -> float:
    """The budget (s) of a run's damper: ``override`` if given, else :data:`BUDGET_ENV` if set,
    else :func:`default_budget`."""
    if override is not None:
        return float(override)
    env = _positive_env(BUDGET_ENV)
    return env if env is not None else default_budget(duration)


def import_timeout() -> float:
    env = _positive_env(IMPORT_TIMEOUT_ENV)
    return env if env is not None else IMPORT_TIMEOUT


class DamperProcess:
    """One damper's process and the JSON-lines conversation with it
    (:mod:`repro.control.damper_worker`). ``budget``: s of its time (the sum of the waits for
    its answers) before it is killed and :class:`DamperError` raised."""

    def __init__(self, budget: float) -> None:
        self.budget = float(budget)
        self.used = 0.0
        self.output = ""
        self._capture = tempfile.TemporaryFile()  # noqa: SIM115 - closed in close()
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            [_PACKAGE_ROOT, *[p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]])
        env["REPRO_DAMPER_PARENT"] = str(os.getpid())
        for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            env.setdefault(k, "1")
        self._proc = subprocess.Popen(  # noqa: S603 - this interpreter, a module of ours
            [sys.executable, "-m", "repro.control.damper_worker"], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=self._capture, env=env, start_new_session=True,
            close_fds=True)
        self._buffer = b""
        self._closed = False

    # -- the conversation

    def request(self, req: Mapping[str, Any], what: str) -> dict[str, Any]:
        """Send ``req``, wait for the answer within what is left of the budget; the answer's
        fields, or :class:`DamperError` (its error, the budget, its process gone)."""
        if self._closed:
            raise DamperError(f"damper process already ended ({what})")
        start = time.perf_counter()
        try:
            try:
                assert self._proc.stdin is not None
                self._proc.stdin.write(json.dumps(req, allow_nan=True).encode() + b"\n")
                self._proc.stdin.flush()
            except (BrokenPipeError, OSError):
                raise self._died(what) from None
            line = self._read_line(start, what)
        except BaseException:
            self.kill()  # an error or an interrupt (Ctrl-C): the damper goes with it
            raise
        finally:
            self.used += time.perf_counter() - start
        try:
            answer = json.loads(line)
        except ValueError:
            answer = None
        if not isinstance(answer, dict) or not isinstance(answer.get("ok"), bool):
            self.kill()
            raise DamperError(f"damper process sent a malformed answer ({what})")
        if not answer["ok"]:
            error = answer.get("error")
            self.kill()
            raise DamperError(str(error) if isinstance(error, str) and error
                              else f"damper failed ({what})")
        return answer

    def _read_line(self, start: float, what: str) -> bytes:
        assert self._proc.stdout is not None
        fd = self._proc.stdout.fileno()
        while b"\n" not in self._buffer:
            left = self.budget - self.used - (time.perf_counter() - start)
            if left <= 0:
                raise DamperError(f"damper exceeded {self.budget:g} s (its time budget in "
                                  f"this run; {what}; --damper-budget or {BUDGET_ENV} sets "
                                  f"it)")
            ready, _, _ = select.select([fd], [], [], left)
            if not ready:
                continue
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                raise self._died(what)
            self._buffer += chunk
        line, self._buffer = self._buffer.split(b"\n", 1)
        return line

    def _died(self, what: str) -> DamperError:
        try:
            code = self._proc.wait(timeout=CLOSE_GRACE)
        except subprocess.TimeoutExpired:
            code = None
        how = f"exit status {code}" if code is not None and code >= 0 else (
            f"signal {-code}" if code is not None else "its pipe closed")
        return DamperError(f"damper process ended ({how}) during {what}")

    # -- the end

    def kill(self) -> None:
        """End the damper's process and anything in its process group, now."""
        if self._proc.poll() is None:
            with contextlib.suppress(ProcessLookupError, PermissionError, OSError):
                os.killpg(self._proc.pid, signal.SIGKILL)
            with contextlib.suppress(ProcessLookupError, OSError):
                self._proc.kill()
        with contextlib.suppress(Exception):
            self._proc.wait(timeout=5)
        self.close()

    def close(self) -> str:
        """End the conversation (the process exits on its closed pipe, or is killed after
        :data:`CLOSE_GRACE` s); returns the tail of what it printed (also :attr:`output`)."""
        if self._closed:
            return self.output
        self._closed = True
        for stream in (self._proc.stdin, self._proc.stdout):
            with contextlib.suppress(Exception):
                stream.close()  # type: ignore[union-attr]
        try:
            self._proc.wait(timeout=CLOSE_GRACE)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError, PermissionError, OSError):
                os.killpg(self._proc.pid, signal.SIGKILL)
            with contextlib.suppress(Exception):
                self._proc.wait(timeout=5)
        with contextlib.suppress(Exception):
            self._capture.seek(0, os.SEEK_END)
            size = self._capture.tell()
            self._capture.seek(max(0, size - 4 * OUTPUT_KEEP))
            text = self._capture.read().decode("utf-8", errors="replace")
            self.output = text[-OUTPUT_KEEP:]
        with contextlib.suppress(Exception):
            self._capture.close()
        return self.output

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            if not self._closed:
                self.kill()


def probe_damper(name: str) -> dict[str, Any]:
    """Import the class ``name`` (``/abs/file.py:Class`` or ``module:Class``) in a process of
    its own and check it (:data:`IMPORT_TIMEOUT` s): its ``uses_sign_matrix``,
    ``description``, ``title`` (its ``name`` attribute or class name), ``source_file`` and
    ``sha256``; :class:`DamperError` in one line."""
    timeout = import_timeout()
    proc = DamperProcess(timeout)
    try:
        answer = proc.request({"op": "load", "name": name, "sys_path": list(sys.path)},
                              "import")
    except DamperError as e:
        message = str(e)
        if message.startswith("damper exceeded"):
            message = (f"damper {name!r}: its import did not finish within {timeout:g} s "
                       f"({IMPORT_TIMEOUT_ENV} sets the limit)")
        raise DamperError(message) from None
    finally:
        proc.close()
    return {k: answer.get(k) for k in ("uses_sign_matrix", "description", "source_file",
                                       "sha256", "tunables", "keywords", "title")}


class ContainedDamper:
    """A user's damper class behind :class:`DamperProcess`: the loop's ``reset``, ``step``
    and ``state`` (:class:`repro.control.base.Damper`), each a request to the damper's own
    process. ``expected_sha256``: the sha256 of the class's file the run was configured
    with (a different file is a failed run: its key would name other code)."""

    def __init__(self, name: str, params: Any, sample_time: float,
                 sign_matrix: np.ndarray | None, budget: float,
                 expected_sha256: str | None = None,
                 kwargs: Mapping[str, Any] | None = None) -> None:
        self.name = name
        self.process = DamperProcess(budget)
        self._state: dict[str, float] = {}
        try:
            info = self.process.request({"op": "load", "name": name,
                                         "sys_path": list(sys.path)}, "import")
            if expected_sha256 is not None and info.get("sha256") != expected_sha256:
                raise DamperError(f"damper {name!r}: its file changed after the run was "
                                  f"configured (sha256 differs); run again")
            self.sha256 = info.get("sha256")
            signs = None if sign_matrix is None else np.asarray(sign_matrix, float).tolist()
            self.process.request({"op": "build", "params": params.to_dict(),
                                  "sample_time": float(sample_time), "sign_matrix": signs,
                                  "kwargs": dict(kwargs or {})}, "construction")
        except BaseException:
            self.process.kill()
            raise

    def reset(self) -> None:
        self.process.request({"op": "reset"}, "reset")
        self._state = {}

    def step(self, measurement: Any, reference: Any) -> np.ndarray:
        m = measurement
        t = float(m.t)
        req = {"op": "step", "t": t,
               "m": np.concatenate([m.theta, m.theta_dot, m.delta, m.delta_dot]).tolist(),
               "r": np.concatenate([reference.theta, reference.theta_dot,
                                    reference.theta_ddot]).tolist()}
        answer = self.process.request(req, f"step at t = {t:.4f} s")
        u, state = answer.get("u"), answer.get("state")
        if (not isinstance(u, list) or len(u) != 6
                or not all(type(v) is float and math.isfinite(v) for v in u)
                or not isinstance(state, dict)
                or not all(type(v) is float for v in state.values())):
            self.process.kill()
            raise DamperError(f"damper process sent a malformed answer (step at t = {t:.4f} s)")
        self._state = state
        return np.array(u, dtype=float)

    def state(self) -> dict[str, float]:
        return dict(self._state)

    def close(self) -> str:
        """End the damper's process; the tail of what it printed."""
        return self.process.close()
