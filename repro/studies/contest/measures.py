"""The contest's measures of stored runs, kept by run key so that a contest that reads its
runs again (a resumed reproduce, an edit that leaves most runs as they were) does not reread
and re-verify thousands of Parquet files (issue 34: 47 s of a warm contest's 110 s went to
reading 6,433 runs and measuring them).

A run's measures are recorded once it was read whole and verified against its checksums
(:meth:`repro.runs.store.RunStore.get`) and measured, with the size and modification time of
its file; they are trusted while the file is there with that size and time (the store writes
by atomic rename, so a run recomputed or replaced has another), and while the package's code
is the one that measured them (the cache's file is named by :func:`repro.provenance.
source_version`: any code change starts a new one). A file damaged in place with its size and
time unchanged is not noticed here; it is the next time its data is read
(:class:`MeasuredRun` reads and verifies it when asked).

The file is one JSON line per run, appended; a line cut short by a kill is skipped.

A run computed for the contest is measured where it was computed (:func:`measured_run_task`,
the contest's task on every executor): the worker has its columns in memory, so the contest's
process neither reads its file back nor measures it (about 12 ms a run there, of a cold
contest's ten thousand).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from repro.runs.executors import preload_in_workers
from repro.runs.store import (
    SIGNALS,
    RunStore,
    StoredRun,
    hashed_config,
    read_metadata,
    verified_table,
)
from repro.runs.task import Config, TaskResult, run_task
from repro.studies.contest.points import Measure, measure

#: The cache's folder in the store.
MEASURES_DIR = ".measures"

# the contest's task is this module's: a pool's fork server imports it once, so the workers
# forked from it need not (the contest package's imports: about 1 s of CPU a worker)
preload_in_workers(__name__)


@dataclass(frozen=True, eq=False)
class MeasuredRun(StoredRun):
    """A stored run known by its recorded measures: its config the one the contest built (the
    run's key is its hash), its status, reason and end time recorded; its data read from the
    file, and verified against the file's own checksums, only when asked for."""

    recorded_end_time: float = math.nan

    @property
    def end_time(self) -> float:
        """Time of the last stored sample, s (as recorded)."""
        return self.recorded_end_time

    def to_pandas(self, columns: list[str] | None = None) -> pd.DataFrame:
        """The run's columns as stored, verified against the file's own checksums (read once,
        when first asked for)."""
        if self._frame is None:
            assert self.path is not None
            frame = verified_table(self.path, read_metadata(self.path)).to_pandas()
            object.__setattr__(self, "_frame", frame)
        assert self._frame is not None
        return self._frame if columns is None else self._frame[columns]


@dataclass(frozen=True)
class WorkerMeasure:
    """A run's :class:`Measure` and the time of its last sample (s), taken where it was
    computed (:func:`measured_run_task`)."""

    measure: Measure
    end_time: float


def measure_outcome(config: Config, status: str, reason: str,
                    columns: dict[str, Any]) -> WorkerMeasure:
    """The contest's :func:`~repro.studies.contest.points.measure` of a run as the store
    would give it back: its hashed config, its status and reason, and its columns as float64
    in the file's order (the same numbers as the file's: Parquet keeps float64 exactly)."""
    frame = pd.DataFrame({n: np.asarray(columns[n], dtype=np.float64)
                          for n in SIGNALS if n in columns})
    run = StoredRun(None, {"status": status, "reason": reason,
                           "config": hashed_config(config)}, frame)
    t = frame["t"].to_numpy() if "t" in frame else np.zeros(0)
    return WorkerMeasure(measure(run), float(t[-1]) if len(t) else math.nan)


def measured_run_task(config: Config) -> TaskResult:
    """The contest's task: :func:`repro.runs.task.run_task`, and the run measured where it
    was computed (:attr:`TaskResult.measures`, a :class:`WorkerMeasure`; None if measuring
    failed: the contest then reads the stored run back and measures it itself, where the
    same error, if it is the run's, is raised with its traceback)."""
    result = run_task(config)
    out = result.outcome
    try:
        result.measures = measure_outcome(config, out.status, out.reason, out.columns)
    except Exception:  # noqa: BLE001 - the run is stored all the same; read back, measured
        result.measures = None
    return result


def _stat(path: Path) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_size, st.st_mtime_ns


class MeasureCache:
    """The measures of a store's runs by key (module docstring); ``enabled=False``: never
    trusted nor recorded (``--force``)."""

    def __init__(self, store: RunStore, enabled: bool = True) -> None:
        from repro.provenance import source_version

        self.store, self.enabled = store, enabled
        self.path = store.root / MEASURES_DIR / f"contest-{source_version()[:16]}.jsonl"
        self._rows: dict[str, dict[str, Any]] = self._load() if enabled else {}

    def _load(self) -> dict[str, dict[str, Any]]:
        rows: dict[str, dict[str, Any]] = {}
        try:
            text = self.path.read_text()
        except OSError:
            return rows
        for line in text.splitlines():
            try:
                row = json.loads(line)
                rows[str(row["key"])] = row
            except (ValueError, KeyError, TypeError):
                continue  # a line cut short by a kill
        return rows

    def __len__(self) -> int:
        """How many runs' measures are recorded."""
        return len(self._rows)

    def get(self, key: str, config: dict[str, Any], label: str
            ) -> tuple[MeasuredRun, Measure] | None:
        """The run of ``key`` (built from ``config``) and its measure, if recorded for its file
        as it is now; else None."""
        row = self._rows.get(key) if self.enabled else None
        if row is None:
            return None
        path = self.store.path_for(key)
        if _stat(path) != (row["size"], row["mtime_ns"]):
            return None
        meta = {"key": key, "label": label, "status": row["status"], "reason": row["reason"],
                "config": config}
        m = Measure(row["status"], float(row["vibration"]), float(row["error"]),
                    float(row["floor"]))
        return MeasuredRun(path, meta, recorded_end_time=float(row["end_time"])), m

    def put(self, measured: dict[str, tuple[StoredRun, Measure]]) -> None:
        """Record the measures of runs just read and verified (appended to the file)."""
        if not self.enabled:
            return
        lines = []
        for run, m in measured.values():
            if run.path is None or not run.key:
                continue
            st = _stat(run.path)
            if st is None or run.key in self._rows:
                continue
            try:
                end = run.end_time
            except (KeyError, ValueError):  # a failed run without samples
                end = math.nan
            row = {"key": run.key, "size": st[0], "mtime_ns": st[1], "status": m.status,
                   "reason": run.reason, "vibration": m.vibration, "error": m.error,
                   "floor": m.noise_floor, "end_time": end}
            self._rows[run.key] = row
            lines.append(json.dumps(row) + "\n")
        if not lines:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a") as f:
            f.write("".join(lines))
