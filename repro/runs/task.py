"""What a worker process runs: one point from its plain-dict config (:func:`run_task`), and
the pool's initializer (:func:`_start_worker`): the client's environment, and a watchdog that
ends a worker whose client is gone.

Kept apart from :mod:`repro.runs.executors` so that a worker needs only the simulation and,
when it encodes its runs' files (:func:`run_encoded`, the process pool's points), the run
store's encoder with pyarrow. A worker forked from the fork server holds whatever the server
preloaded too (:data:`repro.runs.executors.WORKER_PRELOAD`: the contest's task module brings
pandas), loaded once in the server, not per worker.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import socket
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from repro.loop.execute import RunOutcome, execute_run

Config = Mapping[str, Any]


@dataclass
class TaskResult:
    """A computed point: the run's outcome and who computed it with which code."""

    outcome: RunOutcome
    code_version: str
    worker: str          # host:pid
    #: the run this result was stored as when it arrived (a point computed ahead, see
    #: :meth:`repro.runs.executors.ProcessExecutor.prefetch`), else None: its study stores it
    stored: Any = None
    #: the run file the worker encoded (:class:`repro.runs.store.EncodedRun`, see
    #: :func:`run_encoded`; the outcome's columns are then left out), else None
    encoded: Any = None
    #: what a study's own task measured of the outcome where it was computed (e.g. the
    #: contest's, :func:`repro.studies.contest.measures.measured_run_task`), so that the
    #: study need not read the stored run back to measure it; else None
    measures: Any = None


@dataclass
class TaskFailure:
    """A point that produced no outcome. ``record``: True if the failure belongs to the point
    (an exception in the task, a worker that died computing it alone, a task that killed dask
    workers repeatedly): it is stored as "failed" with ``reason``. False for a failure of the
    infrastructure (lost connection, cancelled): nothing is stored, the next run retries it."""

    reason: str
    record: bool = True


@functools.lru_cache(maxsize=1)
def _worker_code_version() -> str:
    from repro.provenance import code_version

    return code_version()


def run_task(config: Config) -> TaskResult:
    """The task every executor runs: simulate one point from its plain dict (in a worker)."""
    outcome = execute_run(config)
    return TaskResult(outcome, _worker_code_version(), f"{socket.gethostname()}:{os.getpid()}")


Task = Callable[[Config], TaskResult]


def run_encoded(task: Task, label: str, config: Config) -> TaskResult | Any:
    """``task(config)`` in a worker, and its run file encoded there as the store would write
    it under ``label`` (:func:`repro.runs.store.encode_run`, with the worker's code version:
    the client refuses a result of another version and only writes the bytes), so the client
    spends no time on the metadata, checksums and Parquet encoding. The outcome's columns
    are then dropped (they are in the file: not sent twice). What cannot be encoded (a bad
    column, a status without a reason, a result that is no :class:`TaskResult`) is returned
    as the task gave it: the client stores it, or reports what is wrong, as before."""
    result = task(config)
    if not isinstance(result, TaskResult) or result.encoded is not None:
        return result
    from repro.runs.store import encode_run

    outcome = result.outcome
    try:
        result.encoded = encode_run(config, outcome.columns, result.code_version,
                                    status=outcome.status, reason=outcome.reason,
                                    wall_time=outcome.wall_time, label=label,
                                    facts=outcome.facts)
    except Exception:  # noqa: BLE001 - the client stores it the old way and raises there
        return result
    result.outcome = dataclasses.replace(outcome, columns={})
    return result


#: s between a worker's checks that the process that started it is still alive.
PARENT_POLL = 1.0


def _parent_of(pid: int) -> int | None:
    """The parent process id of ``pid`` from ``/proc`` (Linux), None where it cannot be read."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            stat = f.read()
    except OSError:
        return None
    # "pid (comm) state ppid ...": comm may hold spaces and parentheses, so split after the last
    return int(stat[stat.rindex(")") + 2:].split()[1])


def _started_by(client: int) -> bool:
    """Whether ``client`` is this process's parent (a spawned worker) or its parent's parent (a
    worker forked by the client's fork server, :func:`repro.runs.executors.worker_context`).
    A dead client's children are re-parented at once, even while it is a zombie, so this turns
    False as soon as the client dies."""
    parent = os.getppid()
    return parent == client or _parent_of(parent) == client


def _start_worker(parent: int, environ: Mapping[str, str] | None = None) -> None:
    """Pool initializer: the client's environment ``environ`` at the pool's start (a worker
    forked by the fork server inherits the server's, from when it started: so a worker sees the
    client's environment as a spawned one does), and a watchdog thread that ends this worker
    when the client process ``parent`` is gone (killed with SIGKILL, say), so no worker
    outlives the study that started it."""
    if environ is not None:
        os.environ.clear()
        os.environ.update(environ)

    def watch() -> None:
        while True:
            if not _started_by(parent):
                os._exit(1)
            time.sleep(PARENT_POLL)

    threading.Thread(target=watch, name="repro-parent-watchdog", daemon=True).start()
