"""What a worker process runs: one point from its plain-dict config (:func:`run_task`), and
the pool's initializer that ends a worker whose parent is gone.

Kept apart from :mod:`repro.runs.executors` so that a worker imports only the simulation: not
the run store, pandas or pyarrow, which only the client process uses (each worker saves their
import, about a second here).
"""

from __future__ import annotations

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


#: s between a worker's checks that the process that started it is still alive.
PARENT_POLL = 1.0


def _exit_with_parent(parent: int) -> None:
    """Pool initializer: a watchdog thread ends this worker when its parent process is gone
    (killed with SIGKILL, say), so no worker outlives the study that started it."""

    def watch() -> None:
        while True:
            time.sleep(PARENT_POLL)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="repro-parent-watchdog", daemon=True).start()
