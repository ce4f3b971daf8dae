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
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from repro.runs.store import RunStore, StoredRun, read_metadata, verified_table
from repro.studies.contest.points import Measure

#: The cache's folder in the store.
MEASURES_DIR = ".measures"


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
