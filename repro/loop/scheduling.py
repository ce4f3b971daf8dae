"""The priority the OS gives a real-time run's two processes (issue 33 item 3): a real-time
policy at a modest priority, one core each, the garbage collector frozen in the loop; each
step falls back cleanly where it is not permitted, and what was in effect is recorded.

Linux applies a policy and an affinity to one thread and to the threads it creates afterwards
(ZeroMQ's I/O thread among them), so :func:`enter` comes before the process's ZeroMQ context,
and it takes every thread the process has already (a numerical library's worker the plant's
step may wait on) along with the calling one. ``SCHED_RESET_ON_FORK`` makes the processes the
plant starts (the controller) begin with the normal policy: the controller takes its own, on
its own core, before its context.
Everything is undone by :meth:`Scheduling.restore` at the run's end, so the priority is bounded
by the run's duration.
"""

from __future__ import annotations

import gc
import os
from dataclasses import dataclass, field
from typing import Any

#: The real-time priority (1-99 on Linux): modest, above every normal process and below the
#: kernel's own real-time threads (50 and up for interrupt threads on a PREEMPT_RT kernel).
PRIORITY = 10


def cores() -> tuple[int | None, int | None]:
    """(the plant's core, the controller's core): the last two cores this process may run on,
    or (None, None) with fewer than two (then nothing is pinned)."""
    try:
        allowed = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None, None
    return (allowed[-1], allowed[-2]) if len(allowed) >= 2 else (None, None)


@dataclass
class Scheduling:
    """What :func:`enter` put in effect (``facts``: policy, priority, core, gc) and what it
    replaced (to restore)."""

    facts: dict[str, Any]
    _before: dict[int, tuple[int, Any, set[int]]] = field(default_factory=dict)
    _gc: bool = False

    def freeze_gc(self) -> None:
        """Collect once, freeze what exists and stop the collector: no collection pause in the
        loop (the loop allocates little, and the run is bounded)."""
        gc.collect()
        gc.freeze()
        self._gc = gc.isenabled()
        gc.disable()
        self.facts["gc"] = "frozen"

    def restore(self) -> None:
        """Undo :func:`enter` and :meth:`freeze_gc` (best effort: never raises)."""
        if self.facts.get("gc") == "frozen":
            gc.unfreeze()
            if self._gc:
                gc.enable()
        for tid, (policy, param, affinity) in self._before.items():
            try:
                os.sched_setscheduler(tid, policy, param)
                os.sched_setaffinity(tid, affinity)
            except OSError:  # a thread that has ended since
                pass


def _threads() -> list[int]:
    """The process's thread ids (the calling one first), or [0] (the calling thread) where
    /proc does not list them."""
    import threading

    try:
        others = sorted(int(t) for t in os.listdir("/proc/self/task"))
    except OSError:
        return [0]
    me = threading.get_native_id()
    return [me, *(t for t in others if t != me)]


def enter(core: int | None, reset_on_fork: bool = False) -> Scheduling:
    """SCHED_FIFO at :data:`PRIORITY` and ``core`` alone (None: not pinned) for the process's
    threads and those they start from now on; each where permitted, else its reason in the
    facts (nothing is half applied: a refusal on the calling thread leaves every one as it
    was)."""
    facts: dict[str, Any] = {"policy": "normal", "priority": 0, "core": None, "gc": "on"}
    s = Scheduling(facts)
    try:
        tids = _threads()
        for tid in tids:
            s._before[tid] = (os.sched_getscheduler(tid), os.sched_getparam(tid),
                              set(os.sched_getaffinity(tid)))
    except (AttributeError, OSError) as e:  # not Linux
        facts["policy_note"] = f"normal policy kept: {type(e).__name__}: {e}"
        s._before.clear()
        return s
    flags = os.SCHED_FIFO | (os.SCHED_RESET_ON_FORK if reset_on_fork else 0)
    try:
        for tid in tids:
            os.sched_setscheduler(tid, flags, os.sched_param(PRIORITY))
        facts.update(policy="SCHED_FIFO", priority=PRIORITY, threads=len(tids))
    except OSError as e:  # not permitted (no CAP_SYS_NICE)
        s.restore()
        facts["policy_note"] = f"normal policy kept: {type(e).__name__}: {e}"
    if core is not None:
        try:
            for tid in tids:
                os.sched_setaffinity(tid, {core})
            facts["core"] = core
        except OSError as e:
            facts["core_note"] = f"not pinned: {type(e).__name__}: {e}"
    return s
