"""Where study points are computed: in this process, on a local process pool, or on a Dask
cluster; and the resumable runner that stores every point as it completes.

A *point* is one closed-loop run given by its plain-dict config (:func:`repro.runs.experiment.
run_config`). Workers receive only that dict, build the model themselves
(:func:`repro.runs.experiment.execute_run`) and send back the columns, or on a process pool the
run file already encoded (:func:`repro.runs.task.run_encoded`); the store
(:class:`repro.runs.store.RunStore`) is written only by the client process, one atomic file per
point as soon as it arrives, a point handed to the workers ahead of its study
(:func:`prefetch_points`) included. So a study killed at any moment (even by SIGKILL) loses at
most the points in flight, and restarting it recomputes only what is not stored.

Executors (:func:`make_executor`):

- ``--jobs 1``: :class:`SerialExecutor`, in this process.
- ``--jobs N`` (default): :class:`ProcessExecutor`, N worker processes (forked from a warm
  fork server where the platform has one, :func:`worker_context`, else spawned). A worker that
  dies (e.g. a crash inside the simulator) breaks the pool; the points that were in flight are
  then re-run one by one in fresh single-worker pools, so the culprit is recorded as failed and
  the others are computed normally.
- ``--address tcp://HOST:PORT``: :class:`DaskExecutor` on a running ``dask.distributed``
  scheduler (optional extra ``pip install -e .[dask]``); ``--address local`` starts a
  ``LocalCluster`` of N single-threaded worker processes.

Threads: every worker computes one point at a time on one thread (``OMP_NUM_THREADS=1`` etc.,
:data:`THREAD_ENV`), because the model's linear algebra is 9x9 and extra BLAS threads only
oversubscribe the cores the other workers use.

Running a big study on a cluster (the same code version must be installed on every machine;
a worker whose code differs from the client's returns results that are refused, see
:func:`run_points`)::

    # on the scheduler machine
    dask scheduler --host 0.0.0.0 --port 8786
    # on each worker machine, one single-threaded worker per core
    OMP_NUM_THREADS=1 dask worker tcp://SCHEDULER:8786 --nworkers auto --nthreads 1
    # on the client, where the store (data/) lives
    repro sweep pd-gains --address tcp://SCHEDULER:8786 --per-decade 4
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import os
import signal
import socket
import threading
import time
import warnings
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping
from concurrent.futures import FIRST_COMPLETED, CancelledError, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from multiprocessing import get_all_start_methods, get_context
from typing import Any

import numpy as np

from repro.loop.execute import RunOutcome
from repro.runs.store import RunStore, StoredRun, config_hash, run_key
from repro.runs.task import (  # noqa: F401 - run_task, TaskResult, ... are used from here too
    PARENT_POLL,
    Task,
    TaskFailure,
    TaskResult,
    _start_worker,
    _worker_code_version,
    run_encoded,
    run_task,
)

#: Environment pinning the numerical libraries to one thread in worker processes.
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "NUMEXPR_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1"}

Config = Mapping[str, Any]
Item = tuple[str, Config]
#: Stores a point's result as it arrives: (config, result) -> the stored run, or None.
Keep = Callable[[Config, "TaskResult | TaskFailure"], "StoredRun | None"]
#: The label a point's run is stored under, by run key (what a worker that encodes the run
#: file needs, see :func:`repro.runs.task.run_encoded`).
Labels = Mapping[str, str]


#: Modules the process pool's fork server imports before it forks any worker
#: (:func:`worker_context`): the simulation, warmed up by one short run
#: (:mod:`repro.runs.warm_worker`). A study whose task lives in a module of its own adds it
#: (:func:`preload_in_workers`) before its first pool.
WORKER_PRELOAD: list[str] = ["repro.runs.warm_worker"]


def preload_in_workers(module: str) -> None:
    """Have the fork server import ``module`` (a task's) too, if it has not started yet."""
    if module not in WORKER_PRELOAD:
        WORKER_PRELOAD.append(module)


def worker_context() -> Any:
    """The multiprocessing context of the process pools: "forkserver" where the platform has
    it, else "spawn". The fork server is one process per client, started with the first pool
    (within :func:`single_threaded_env`, so its numerical libraries load single-threaded) and
    left when the client ends; it imports :data:`WORKER_PRELOAD` once, so each worker forked
    from it starts warm instead of importing and loading the simulator itself (about 1 s of
    CPU a worker; the suite and the broken pool's one-point pools start many). A forked
    worker is given the client's environment and checks the client's liveness as a spawned
    one does (:func:`repro.runs.task._start_worker`)."""
    if "forkserver" not in get_all_start_methods():  # pragma: no cover - Windows
        return get_context("spawn")
    ctx = get_context("forkserver")
    ctx.set_forkserver_preload(list(WORKER_PRELOAD))
    return ctx


@contextlib.contextmanager
def single_threaded_env() -> Iterator[None]:
    """Set :data:`THREAD_ENV` in ``os.environ`` inside the block (the workers and the fork
    server, which starts with the first pool, inherit it and read it before numpy loads its
    BLAS); the previous values are restored afterwards."""
    old = {k: os.environ.get(k) for k in THREAD_ENV}
    os.environ.update(THREAD_ENV)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


# ---------------------------------------------------------------------------------------------
# Executors


class DeferredJob:
    """A side job of an executor without spare workers: ``fn(*args)`` runs in this process
    when :meth:`result` is first called; later calls give the same result or error."""

    def __init__(self, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
        self._fn, self._args = fn, args
        self._outcome: tuple[bool, Any] | None = None

    def result(self, timeout: float | None = None) -> Any:
        if self._outcome is None:
            try:
                self._outcome = (True, self._fn(*self._args))
            except Exception as e:  # noqa: BLE001 - raised again below, and on every call
                self._outcome = (False, e)
        ok, value = self._outcome
        if not ok:
            raise value
        return value


class Executor:
    """Computes points. Use as a context manager to keep workers alive across calls of
    :meth:`map` (e.g. to time warm workers); :meth:`map` also works outside one."""

    name = "executor"
    #: whether :meth:`prefetch` starts anything (spare workers to compute ahead)
    prefetches = False

    @property
    def workers(self) -> int:
        """Points computed at the same time."""
        return 1

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:  # an interrupt or an error: do not wait for points in flight
            self.abort()

    def close(self) -> None:
        """Release the workers."""

    def abort(self) -> None:
        """Stop at once: cancel what is queued, end the workers, wait for nothing."""
        self.close()

    def map(self, items: Iterable[Item], task: Task = run_task, labels: Labels | None = None
            ) -> Iterator[tuple[str, TaskResult | TaskFailure]]:
        """Run ``task`` on every (key, config); yield (key, result) as each completes.
        ``labels``: the label each key's run will be stored under, for an executor whose
        workers encode the run files (the process pool: :func:`repro.runs.task.run_encoded`);
        the others ignore it."""
        raise NotImplementedError

    def side_job(self, fn: Callable[..., Any], *args: Any) -> Future | DeferredJob:
        """Run ``fn(*args)`` (a module-level function writing local files, e.g. a study that
        simulates nothing) beside the points; here: in this process, when its ``result()`` is
        first asked for (so it runs in its turn)."""
        return DeferredJob(fn, args)

    def prefetch(self, items: Iterable[Item], task: Task = run_task,
                 keep: Keep | None = None, labels: Labels | None = None) -> int:
        """Start computing points that a later :meth:`map` will ask for (the same key and
        task), so that workers are busy while this process does other work; returns how many
        were started. ``keep(config, result)``, if given, stores a point's result as soon as it
        arrives (and returns the stored run, or None if it leaves the result to the map's
        caller); the map then yields the result with that run as its ``stored``; ``labels`` as
        in :meth:`map`. Here: none (a serial executor has no spare workers)."""
        return 0

    def unclaimed(self) -> int:
        """Prefetched points no :meth:`map` has asked for yet."""
        return 0

    def has_ahead(self, key: str, task: Task = run_task) -> bool:
        """Whether the point ``key`` was prefetched with ``task`` and no :meth:`map` has asked
        for it yet."""
        return False

    def describe(self) -> str:
        return f"{self.name} ({self.workers} worker{'s' if self.workers != 1 else ''})"


class SerialExecutor(Executor):
    """In this process, one point after the other (``--jobs 1``).

    An interrupt (Ctrl-C, SIGINT) during a point ends the study with ``KeyboardInterrupt``
    and nothing is recorded for that point, even where the simulator turned the interrupt
    into an error of its own (Exudyn reports an exception raised in a Python callback as a
    failed simulation): an interrupt is not a failure.
    """

    name = "serial"

    def map(self, items: Iterable[Item], task: Task = run_task, labels: Labels | None = None
            ) -> Iterator[tuple[str, TaskResult | TaskFailure]]:
        for key, config in items:
            with _interrupt_flag() as interrupted:
                try:
                    result: TaskResult | TaskFailure = task(config)
                except Exception as e:  # noqa: BLE001 - the point fails, the study goes on
                    result = TaskFailure(f"{type(e).__name__}: {e}")
            if interrupted():
                raise KeyboardInterrupt
            yield key, result


@contextlib.contextmanager
def _interrupt_flag() -> Iterator[Callable[[], bool]]:
    """Inside the block SIGINT raises ``KeyboardInterrupt`` as usual and is also remembered,
    so that an interrupt the code below swallowed is still seen; yields "was it interrupted?".
    Outside the main thread (no signal handlers there) nothing changes."""
    hit = [False]
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return

    def handler(signum: int, frame: Any) -> None:
        hit[0] = True
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield lambda: hit[0]
    finally:
        signal.signal(signal.SIGINT, previous)


#: s a :meth:`ProcessExecutor.map` waits for a prefetched point's result to be stored (a write
#: takes milliseconds; past this the claim stores it itself, which is as good: atomic, the same).
KEEP_WAIT = 60.0


class _Keeper:
    """The done-callback of a point computed ahead: stores its result at once with ``keep``
    (in the pool's result thread, before the pool hands over any later result), so a kill
    before its study claims it loses nothing; :attr:`done` is set once that is over (a
    failed write is left to the claim, which stores the result again and reports the error)."""

    def __init__(self, config: Config, keep: Keep | None) -> None:
        self.config, self.keep = config, keep
        self.done = threading.Event()

    def __call__(self, future: Future) -> None:
        try:
            if self.keep is not None and not future.cancelled() and future.exception() is None:
                result = future.result()
                stored = self.keep(self.config, result)
                if stored is not None and isinstance(result, TaskResult):
                    result.stored = stored
        except Exception:  # noqa: BLE001, S110 - the claim stores it and raises there
            pass
        finally:
            self.done.set()


class ProcessExecutor(Executor):
    """A pool of ``jobs`` worker processes (:func:`worker_context`; each builds its own Exudyn
    systems).

    At most ``2 * jobs`` points of a :meth:`map` are handed to the pool at once, so that the
    workers never wait for the client (which stores results between submissions) and, if a
    worker dies, only those points are suspects: they are re-run one at a time in fresh
    single-worker pools.

    Points may also be handed over ahead of their :meth:`map` (:meth:`prefetch`): the workers
    compute them while this process does other work (draws figures, say), and the map that
    asks for them takes their results as they are. If the pool breaks, a prefetched point is
    computed again in its turn, as if it had never been prefetched. A prefetched point's
    result is stored as soon as it arrives (``keep``, see :func:`prefetch_points`), so a kill
    between its completion and its claim loses nothing. Side jobs run on a pool of their own
    (one worker), so that they never wait behind prefetched points.
    """

    name = "process pool"
    prefetches = True

    def __init__(self, jobs: int) -> None:
        if jobs < 1:
            raise ValueError("jobs must be >= 1")
        self.jobs = jobs
        self._pool: ProcessPoolExecutor | None = None
        self._side_pool: ProcessPoolExecutor | None = None
        # prefetched points not yet asked for: (run key, task) -> its future and the
        # callback that stores its result as it arrives
        self._ahead: dict[tuple[str, Task], tuple[Future, _Keeper]] = {}

    @property
    def workers(self) -> int:
        return self.jobs

    def _new_pool(self, workers: int) -> ProcessPoolExecutor:
        with single_threaded_env():
            pool = ProcessPoolExecutor(max_workers=workers, mp_context=worker_context(),
                                       initializer=_start_worker,
                                       initargs=(os.getpid(), dict(os.environ)))
            # start the workers now, while the environment is pinned: each submission to a
            # pool without an idle worker starts one (they start while this process goes on)
            for _ in range(workers):
                pool.submit(os.getpid)
        return pool

    def close(self) -> None:
        self._ahead.clear()
        for name in ("_pool", "_side_pool"):
            pool = getattr(self, name)
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)
                setattr(self, name, None)

    def _discard_pool(self) -> None:
        self._ahead.clear()  # their futures are broken with the pool
        if self._pool is not None:
            with contextlib.suppress(Exception):
                self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def abort(self) -> None:
        """Cancel the queued points and kill the workers (a point in flight may run for
        seconds; an interrupted study must end now)."""
        self._ahead.clear()
        pools = [p for p in (self._pool, self._side_pool) if p is not None]
        self._pool = self._side_pool = None
        for pool in pools:
            processes = list(getattr(pool, "_processes", {}).values())
            with contextlib.suppress(Exception):
                pool.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                with contextlib.suppress(Exception):
                    process.kill()
            for process in processes:
                with contextlib.suppress(Exception):
                    process.join(timeout=5)

    @staticmethod
    def _submit(pool: ProcessPoolExecutor, task: Task, config: Config,
                label: str | None) -> Future:
        """``task(config)`` on ``pool``; with a ``label``, the worker also encodes the run file
        (:func:`repro.runs.task.run_encoded`), so this process only writes it."""
        if label is None:
            return pool.submit(task, dict(config))
        return pool.submit(run_encoded, task, label, dict(config))

    def _isolated(self, config: Config, task: Task,
                  label: str | None = None) -> TaskResult | TaskFailure:
        pool = self._new_pool(1)
        try:
            return self._submit(pool, task, config, label).result()
        except BrokenProcessPool:
            return TaskFailure("worker process died while computing this point alone "
                               "(e.g. a crash inside the simulator)")
        except Exception as e:  # noqa: BLE001
            return TaskFailure(f"{type(e).__name__}: {e}")
        finally:
            with contextlib.suppress(Exception):
                pool.shutdown(wait=False, cancel_futures=True)

    def side_job(self, fn: Callable[..., Any], *args: Any) -> Future:
        """On a worker of its own (e.g. the animation while this process draws the figures),
        beside the pool's points, prefetched or not."""
        if self._side_pool is None:
            self._side_pool = self._new_pool(1)
        return self._side_pool.submit(fn, *args)

    def prefetch(self, items: Iterable[Item], task: Task = run_task,
                 keep: Keep | None = None, labels: Labels | None = None) -> int:
        """Queue the points on the pool now (in this order); a later :meth:`map` with the
        same task takes their results instead of computing them again; ``keep`` stores each
        result as it arrives (:meth:`Executor.prefetch`); a point with a label in ``labels``
        comes back with its run file encoded under it."""
        started = 0
        for key, config in items:
            if (key, task) in self._ahead:
                continue
            if self._pool is None:
                self._pool = self._new_pool(self.jobs)
            future = self._submit(self._pool, task, config, (labels or {}).get(key))
            keeper = _Keeper(config, keep)
            future.add_done_callback(keeper)
            self._ahead[key, task] = (future, keeper)
            started += 1
        return started

    def unclaimed(self) -> int:
        return len(self._ahead)

    def has_ahead(self, key: str, task: Task = run_task) -> bool:
        return (key, task) in self._ahead

    def map(self, items: Iterable[Item], task: Task = run_task, labels: Labels | None = None
            ) -> Iterator[tuple[str, TaskResult | TaskFailure]]:
        labels = labels or {}
        queue: deque[Item] = deque(items)
        suspects: deque[Item] = deque()
        window = 2 * self.jobs
        while queue or suspects:
            if suspects:
                key, config = suspects.popleft()
                yield key, self._isolated(config, task, labels.get(key))
                continue
            if self._pool is None:
                self._pool = self._new_pool(self.jobs)
            inflight: dict[Future, Item] = {}
            prefetched: dict[Future, _Keeper] = {}

            def broke(future: Future, item: Item,
                      prefetched: dict[Future, _Keeper] = prefetched) -> None:
                # the pool broke: a prefetched point is computed again in its turn, one of
                # this map's own points is a suspect
                if future in prefetched:
                    queue.appendleft(item)
                else:
                    suspects.append(item)

            broken = False
            while (queue or inflight) and not broken:
                while queue and len(inflight) < window:
                    key, config = queue.popleft()
                    ahead = self._ahead.pop((key, task), None)
                    if ahead is not None:
                        future, keeper = ahead
                        prefetched[future] = keeper
                        inflight[future] = (key, config)
                    else:
                        future = self._submit(self._pool, task, config, labels.get(key))
                        inflight[future] = (key, config)
                done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                for future in done:
                    key, config = inflight.pop(future)
                    try:
                        result: TaskResult | TaskFailure = future.result()
                    except BrokenProcessPool:
                        broken = True
                        broke(future, (key, config))
                        continue
                    except Exception as e:  # noqa: BLE001 - e.g. the result did not unpickle
                        result = TaskFailure(f"{type(e).__name__}: {e}")
                    if future in prefetched:  # its result may be being stored: let that end
                        prefetched[future].done.wait(timeout=KEEP_WAIT)
                    yield key, result
            if broken:
                for future, item in inflight.items():
                    broke(future, item)
                self._discard_pool()


class DaskExecutor(Executor):
    """Points as tasks on a ``dask.distributed`` cluster.

    ``address``: a scheduler (``tcp://HOST:PORT``), or ``"local"`` for a ``LocalCluster`` of
    ``n_workers`` single-threaded processes on 127.0.0.1 (closed with the executor). Each task
    gets the point's plain dict; the results come back to this process, which stores them.
    Workers with more than one thread are reported in :attr:`notes` (start them with
    ``--nthreads 1``); dask's nanny already sets ``OMP_NUM_THREADS=1`` in its workers.
    """

    name = "dask"

    def __init__(self, address: str, n_workers: int = 2, timeout: float = 30.0) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise RuntimeError("the Dask executor needs the optional extra: "
                               "pip install -e '.[dask]'") from None
        self.address = address
        self.notes: list[str] = []
        self._cluster = None
        if address != "local":
            probe_scheduler(address, timeout=min(timeout, PROBE_TIMEOUT))
        if address == "local":
            self._cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1,
                                         processes=True, host="127.0.0.1",
                                         dashboard_address=None, env=dict(THREAD_ENV))
            self.client = Client(self._cluster, timeout=timeout)
        else:
            self.client = Client(address, timeout=timeout)
        threads = self._threads()
        many = {w: n for w, n in threads.items() if n > 1}
        if many:
            self.notes.append(f"{len(many)} dask worker(s) run more than one thread; start "
                              f"them with --nthreads 1 (one point per core)")
        with contextlib.suppress(Exception):
            self.client.run(_pin_threads)

    def _threads(self) -> dict[str, int]:
        info = self.client.scheduler_info()
        return {w: int(i.get("nthreads", 1)) for w, i in info.get("workers", {}).items()}

    @property
    def workers(self) -> int:
        return max(1, sum(self._threads().values()))

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.client.close()
        if self._cluster is not None:
            with contextlib.suppress(Exception):
                self._cluster.close()
            self._cluster = None

    def describe(self) -> str:
        return f"dask at {self.address} ({self.workers} worker threads)"

    def map(self, items: Iterable[Item], task: Task = run_task, labels: Labels | None = None
            ) -> Iterator[tuple[str, TaskResult | TaskFailure]]:
        # the results come back as columns: the client encodes the run files (a cluster's
        # workers may have other package versions, whose names the files would carry)
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        queue: deque[Item] = deque(items)
        # a bounded window keeps the scheduler's memory small for very large studies
        window = max(8, 4 * self.workers)
        pending: dict[Any, Item] = {}
        ready = as_completed()

        def submit() -> None:
            while queue and len(pending) < window:
                key, config = queue.popleft()
                future = self.client.submit(task, dict(config), pure=False)
                pending[future] = (key, config)
                ready.add(future)

        submit()
        for future in ready:
            key, _ = pending.pop(future)
            try:
                result: TaskResult | TaskFailure = future.result()
            except KilledWorker as e:
                result = TaskFailure(f"KilledWorker: the point killed dask workers repeatedly "
                                     f"({e})")
            except (OSError, TimeoutError, CancelledError) as e:
                # the connection, not the point (dask's FutureCancelledError is a
                # CancelledError): nothing stored, the next run retries it
                result = TaskFailure(f"{type(e).__name__}: {e}", record=False)
            except Exception as e:  # noqa: BLE001 - an exception raised by the task itself
                result = TaskFailure(f"{type(e).__name__}: {e}")
            future.release()
            yield key, result
            submit()


def _pin_threads() -> None:
    """On a dask worker: pin the numerical libraries' threads for anything it spawns."""
    os.environ.update(THREAD_ENV)


#: s to wait for a scheduler to answer: a Dask scheduler sends its handshake at once on
#: connect; on a LAN or loopback a few seconds is generous.
PROBE_TIMEOUT = 5.0


def probe_scheduler(address: str, timeout: float = PROBE_TIMEOUT) -> None:
    """Check that a ``tcp://HOST:PORT`` address is a Dask scheduler before connecting to it:
    the port must accept a connection and the server must send a Dask handshake (a framed
    msgpack message) within ``timeout`` s. Anything else (a closed port, an HTTP server such as
    Dask's own dashboard, a server that speaks another protocol) raises ``OSError`` or
    ``ValueError`` with one line, where dask's own client would wait for minutes or misread
    the answer. Other protocols (tls://, ...) are left to dask."""
    if "://" not in address:
        address = f"tcp://{address}"  # dask's default protocol
    if not address.startswith("tcp://"):
        return
    host, _, port = address[len("tcp://"):].rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"expected tcp://HOST:PORT, got {address!r}")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout) as sock:
            sock.settimeout(timeout)
            head = b""
            while len(head) < 24:
                chunk = sock.recv(24 - len(head))
                if not chunk:
                    break
                head += chunk
    except TimeoutError:
        raise TimeoutError(f"no Dask handshake within {timeout:g} s (not a Dask scheduler, or "
                           f"not reachable)") from None
    total, frames = (int.from_bytes(head[i:i + 8], "little") for i in (0, 8)) \
        if len(head) >= 16 else (0, 0)
    if len(head) < 24 or not (0 < frames <= 16 and 0 < total <= 1 << 20):
        raise ValueError("the server there does not speak Dask's protocol (not a Dask "
                         "scheduler: its dashboard's HTTP port, or another service?)")


def make_executor(jobs: int = 1, address: str | None = None) -> Executor:
    """Serial for ``jobs`` 1, a process pool for more, Dask if ``address`` is given
    (``"local"`` starts a LocalCluster of ``jobs`` workers)."""
    if address:
        return DaskExecutor(address, n_workers=max(1, jobs))
    if jobs <= 1:
        return SerialExecutor()
    return ProcessExecutor(jobs)


def default_jobs() -> int:
    """The CPUs this process may use (the default of ``--jobs``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


# ---------------------------------------------------------------------------------------------
# The resumable runner


@dataclass
class ProgressState:
    """Where a study is: points done of total (including those found stored), how they went."""

    total: int
    done: int = 0
    cached: int = 0
    failed: int = 0
    unstable: int = 0
    lost: int = 0
    elapsed: float = 0.0     # s since the computing started
    message: str = ""
    #: "" while points are computed; else the work before it (e.g. "looking up stored
    #: runs"): ``done`` of ``total`` of that work so far (:class:`PhaseTicker`)
    phase: str = ""

    @property
    def computed(self) -> int:
        return self.done - self.cached

    @property
    def rate(self) -> float:
        """Points computed per second so far."""
        return self.computed / self.elapsed if self.elapsed > 0 and self.computed else 0.0

    @property
    def eta(self) -> float:
        """Seconds to go at the rate so far (NaN before the first computed point)."""
        left = self.total - self.done
        if left == 0:
            return 0.0
        return left / self.rate if self.rate > 0 else float("nan")

    def format(self) -> str:
        """E.g. ``12/49 points (5 stored before), 1 failed, 3 unstable, 2.9 points/s,
        ETA 0:13``; in a phase ``looking up stored runs: 120/400 points (118 stored)``."""
        if self.phase:  # a total of 0: not known up front
            return (f"{self.phase}: {self.done}{f'/{self.total}' if self.total else ''} "
                    f"points" + (f" ({self.cached} stored)" if self.cached else ""))
        parts = [f"{self.done}/{self.total} points"]
        if self.cached:
            parts[0] += f" ({self.cached} stored before)"
        for n, what in ((self.failed, "failed"), (self.unstable, "unstable"),
                        (self.lost, "lost")):
            if n:
                parts.append(f"{n} {what}")
        if self.rate > 0:
            parts.append(f"{self.rate:.2f} points/s")
        eta = self.eta
        parts.append("ETA " + (format_duration(eta) if eta == eta else "?"))
        return ", ".join(parts)


#: s between two calls of a study's progress during the work before its points are computed
#: (looking up stored runs, reading them): often enough that the progress line, printed at
#: most every 1.5 s (:class:`repro.cli_common.StudyProgress`), comes at least every 2 s.
PHASE_EVERY = 0.25
#: The clock :class:`PhaseTicker` reads (s; a test's fake clock replaces it).
_clock = time.monotonic


class PhaseTicker:
    """Progress through work that is not computing points (``phase``, ``total`` items, 0 if
    not known up front): the study's ``progress`` is called with it at most every
    :data:`PHASE_EVERY` s, so a cached study that only reads its thousands of stored runs
    still says where it is."""

    def __init__(self, progress: Callable[[ProgressState], None] | None, phase: str,
                 total: int) -> None:
        self.progress, self.phase, self.total = progress, phase, total
        self.last = _clock()

    def __call__(self, done: int, cached: int = 0) -> None:
        """``done`` items of the phase so far (``cached``: of them found stored)."""
        if self.progress is None or _clock() - self.last < PHASE_EVERY:
            return
        self.last = _clock()
        self.progress(ProgressState(total=self.total, done=done, cached=cached,
                                    phase=self.phase))


def format_duration(seconds: float) -> str:
    """``h:mm:ss`` or ``m:ss``."""
    s = int(round(seconds))
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


@dataclass
class PointsReport:
    """What :func:`run_points` did. ``runs``: the stored run of every point that has one, by
    label; ``computed`` / ``cached``: labels computed now / found stored; ``failed``: labels
    whose stored run is "failed" (now or before); ``lost``: points left without a result
    (infrastructure failures), with the reason."""

    runs: dict[str, StoredRun]
    computed: list[str] = field(default_factory=list)
    cached: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)
    lost: dict[str, str] = field(default_factory=dict)
    elapsed: float = 0.0
    executor: str = ""
    #: what the task measured of each point computed now, by label (:attr:`TaskResult.
    #: measures`; a task that measures nothing leaves this empty)
    measures: dict[str, Any] = field(default_factory=dict)

    def all_failed(self) -> bool:
        """True if there are points and every one's stored run is "failed" (a study of them
        has nothing to show)."""
        return bool(self.runs) and all(r.status == "failed" for r in self.runs.values())

    def raise_if_lost(self, what: str = "study") -> None:
        """Raise :class:`LookupError` if some points have no result (lost workers): they are
        not stored, so running the ``what`` again computes them."""
        if self.lost:
            label, reason = next(iter(self.lost.items()))
            raise LookupError(f"{len(self.lost)} point(s) not computed (e.g. {label}: "
                              f"{reason}); run the {what} again to compute them")


def run_points(configs: Mapping[str, Config], store: RunStore,
               executor: Executor | None = None, *, force: bool = False,
               retry_failed: bool = False,
               progress: Callable[[ProgressState], None] | None = None,
               task: Task = run_task) -> PointsReport:
    """Ensure every config (by label) has a stored run; compute the missing ones on
    ``executor`` (serial by default) and store each as soon as it completes.

    Stored points are reused (all recomputed with ``force``; stored "failed" ones with
    ``retry_failed``). Identical configs under several labels are computed once. A point whose
    task fails is stored as "failed" with the reason and the others go on; a result computed
    by a worker with another code version than the store's is refused (lost, not stored).
    """
    executor = executor if executor is not None else SerialExecutor()
    report = PointsReport(runs={}, executor=executor.describe())
    todo: dict[str, list[str]] = {}
    first: dict[str, Config] = {}
    hashes: dict[str, str] = {}  # key -> config hash (computed once a point)
    tick = PhaseTicker(progress, "looking up stored runs", len(configs))
    for i, (label, config) in enumerate(configs.items()):
        tick(i, len(report.runs))
        chash = config_hash(config)
        key = run_key(chash, store.code_version)
        # a point handed ahead is claimed even if its run is stored already (stored as it
        # arrived): it was computed for this study, now
        claim = executor.has_ahead(key, task)
        hit = None if force or claim else store.get(config, chash)
        if hit is not None and not (retry_failed and hit.status == "failed"):
            report.runs[label] = hit
            report.cached.append(label)
            continue
        todo.setdefault(key, []).append(label)
        first.setdefault(key, config)
        hashes.setdefault(key, chash)
    state = ProgressState(total=len(report.runs) + len(todo), done=len(report.runs),
                          cached=len(report.runs))
    for label, stored in report.runs.items():
        if stored.status == "failed":
            report.failed.append(label)
            state.failed += 1
        state.unstable += stored.status == "unstable"
    start = time.perf_counter()
    if progress:
        progress(state)
    items = [(key, first[key]) for key in todo]
    # a point's run is stored under its first label (a pool's workers encode it so)
    names = {key: labels[0] for key, labels in todo.items()}
    for key, result in executor.map(items, task, names):
        labels = todo[key]
        config = first[key]
        stored = result.stored if isinstance(result, TaskResult) else None
        if stored is None:  # not stored as it arrived (a point computed ahead): store it now
            result = _checked(result, store)
            if isinstance(result, TaskFailure) and not result.record:
                for label in labels:
                    report.lost[label] = result.reason
                state.lost += 1
                state.done += 1
                state.elapsed = time.perf_counter() - start
                state.message = f"{labels[0]}: lost ({result.reason})"
                if progress:
                    progress(state)
                continue
            stored = _store(store, config, result, labels[0], key, hashes[key])
        for label in labels:
            report.runs[label] = stored
            if isinstance(result, TaskResult) and result.measures is not None:
                report.measures[label] = result.measures
        report.computed.extend(labels)
        if stored.status == "failed":
            report.failed.extend(labels)
            state.failed += 1
        state.unstable += stored.status == "unstable"
        state.done += 1
        state.elapsed = time.perf_counter() - start
        state.message = f"{labels[0]}: {stored.status}"
        if progress:
            progress(state)
    report.elapsed = time.perf_counter() - start
    return report


def _checked(result: TaskResult | TaskFailure, store: RunStore) -> TaskResult | TaskFailure:
    """``result``, or a lost point (not stored) if a worker with another code version than
    ``store``'s computed it."""
    if isinstance(result, TaskResult) and result.code_version != store.code_version:
        return TaskFailure(f"worker {result.worker} runs another code version "
                           f"({result.code_version[:12]} != {store.code_version[:12]}); "
                           f"install the same repro on every worker", record=False)
    return result


def _store(store: RunStore, config: Config, result: TaskResult | TaskFailure,
           label: str, key: str | None = None, chash: str | None = None) -> StoredRun:
    """Store a point's result (a recorded failure as a "failed" run) and return the run.
    ``key`` and ``chash``: the point's run key and config hash if known (not computed again).
    A run file the worker encoded (:func:`repro.runs.task.run_encoded`) is written as it is
    if it is the run asked for (its key and config hash those of ``config`` with the store's
    code version, its label ``label``); else (a point computed ahead for another label, say)
    its columns are stored afresh, as if they had come back alone."""
    if isinstance(result, TaskFailure):
        outcome = RunOutcome({"t": np.zeros(0)}, "failed", result.reason, float("nan"))
    else:
        outcome = result.outcome
        encoded = result.encoded
        if encoded is not None:
            if chash is None:
                chash = config_hash(config)
            if key is None:
                key = run_key(chash, store.code_version)
            meta = encoded.metadata
            if (encoded.key == key and meta.get("config_hash") == chash
                    and meta.get("label") == label):
                return store.put_encoded(encoded)
            outcome = dataclasses.replace(outcome, columns=encoded.columns())
    return store.put_run(config, outcome.columns, status=outcome.status, reason=outcome.reason,
                         wall_time=outcome.wall_time, label=label, facts=outcome.facts,
                         chash=chash)


def _keep_ahead(store: RunStore, label: str, config: Config,
                result: TaskResult | TaskFailure, key: str | None = None,
                chash: str | None = None) -> StoredRun | None:
    """Store a point computed ahead as soon as it arrives (:func:`prefetch_points`), if it is
    "ok" or "unstable" and of ``store``'s code version; None (its study's :func:`run_points`
    stores it, as before) for the rest: a failed point may be an interrupt the simulator
    turned into an error of its own (see :class:`SerialExecutor`), and an interrupt is never
    stored as a failure."""
    result = _checked(result, store)
    if not isinstance(result, TaskResult) or result.outcome.status not in ("ok", "unstable"):
        return None
    return _store(store, config, result, label, key, chash)


def prefetch_points(configs: Mapping[str, Config], store: RunStore, executor: Executor, *,
                    force: bool = False, task: Task = run_task) -> int:
    """Hand the points of ``configs`` that have no run file in ``store`` (all with ``force``)
    to ``executor`` ahead of time (:meth:`Executor.prefetch`), so that its workers compute
    them while this process does other work; returns how many were handed over (0 on an
    executor without spare workers). Only the file's existence is looked at (a warm run costs
    a hash and a stat per point): a damaged or failed stored run is computed in its turn by
    the :func:`run_points` that asks for it.

    A handed point's run is stored as soon as the workers return it ("ok" and "unstable"
    ones; a failed one by the :func:`run_points` that asks for it), so a kill before any
    study asks for it loses nothing: under repeated kills every resume keeps more.
    ``task``: the one the study's :func:`run_points` will run them with."""
    if not executor.prefetches:
        return 0
    items: dict[str, Config] = {}
    labels: dict[str, str] = {}
    hashes: dict[str, str] = {}
    for label, config in configs.items():
        chash = config_hash(config)
        key = run_key(chash, store.code_version)
        if force or not store.path_for(key).exists():
            items.setdefault(key, config)
            labels.setdefault(key, label)
            hashes.setdefault(key, chash)
    if not items:
        return 0
    handed = 0
    for key, config in items.items():  # one keep per point: it stores under the point's label
        handed += executor.prefetch([(key, config)], task,
                                    keep=functools.partial(_keep_ahead, store, labels[key],
                                                           key=key, chash=hashes[key]),
                                    labels={key: labels[key]})
    return handed


def warn_notes(executor: Executor) -> None:
    """Emit the executor's notes (e.g. multi-threaded dask workers) as warnings."""
    for note in getattr(executor, "notes", []):
        warnings.warn(note, stacklevel=2)
