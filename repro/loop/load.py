"""A bounded CPU load beside a real-time run (issue 33 item 4): N processes that each spin on
the CPU and stop by themselves after a given time, so a measurement under load can be repeated
by anyone and can never leave a busy process behind (each also ends when its parent is gone)."""

from __future__ import annotations

import subprocess
import sys
from types import TracebackType

#: The spinning process: busy until its end time or until its parent is gone (checked every
#: 10 ms of spinning, so it never outlives the run that asked for it by more than that).
_SPIN = """
import os, sys, time
parent, end = int(sys.argv[1]), time.monotonic() + float(sys.argv[2])
while time.monotonic() < end and os.getppid() == parent:
    stop = time.monotonic() + 0.01
    while time.monotonic() < stop:
        pass
"""
#: The most processes a load may start (beyond it a 2-core machine measures only its queue).
MAX_LOAD = 64


class CpuLoad:
    """``with CpuLoad(n, seconds):`` runs ``n`` CPU-bound processes for at most ``seconds``
    (wall), ended at the block's exit whatever happens inside it."""

    def __init__(self, processes: int, seconds: float) -> None:
        if not 0 <= processes <= MAX_LOAD:
            raise ValueError(f"load: 0 to {MAX_LOAD} processes, got {processes}")
        if not seconds > 0:
            raise ValueError(f"load: a positive duration, got {seconds}")
        self.processes, self.seconds = processes, float(seconds)
        self._procs: list[subprocess.Popen[bytes]] = []

    def __enter__(self) -> CpuLoad:
        import os

        for _ in range(self.processes):
            self._procs.append(subprocess.Popen(
                [sys.executable, "-c", _SPIN, str(os.getpid()), repr(self.seconds)],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL))
        return self

    def running(self) -> int:
        """How many of the load's processes are still running."""
        return sum(p.poll() is None for p in self._procs)

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 tb: TracebackType | None) -> None:
        for p in self._procs:
            if p.poll() is None:
                p.kill()
        for p in self._procs:
            p.wait()
        self._procs.clear()
