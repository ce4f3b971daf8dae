"""Reuse a study's output files while its inputs are unchanged (as the run store does for runs).

A study (the placement study, the sign identification, the figures, the claims, the report)
writes its files, then a small stamp ``<name>.key``: the hash of its inputs and of the
simulation code, the files it wrote and the lines it printed. ``repro reproduce`` skips the
study while the stamp matches and every file it names exists, and prints the recorded lines
again (a warm run shows the same results as the run that computed them).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from repro.fileio import atomic_write_text
from repro.runs.store import code_version, config_hash


def study_key(config: Mapping[str, Any]) -> str:
    return f"{config_hash(config)}-{code_version()}"


@dataclass(frozen=True)
class StudyRecord:
    """What a stamp recorded: the inputs' key, the files written, the lines printed and any
    facts the caller needs without recomputing (e.g. how many claims pass)."""

    key: str
    outputs: tuple[str, ...] = ()
    summary: tuple[str, ...] = ()
    facts: dict[str, Any] = field(default_factory=dict)


def read_record(stamp: Path) -> StudyRecord | None:
    """The stamp's record, or None if it is missing or unreadable (then the study is stale)."""
    try:
        data = json.loads(Path(stamp).read_text())
        return StudyRecord(key=str(data["key"]), outputs=tuple(map(str, data["outputs"])),
                           summary=tuple(map(str, data["summary"])), facts=dict(data["facts"]))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def current_record(stamp: Path, config: Mapping[str, Any],
                   outputs: Sequence[Path] = ()) -> StudyRecord | None:
    """The stamp's record if it holds ``config`` with the present code and every file it
    recorded, and every one of ``outputs``, exists; else None."""
    record = read_record(stamp)
    if record is None or record.key != study_key(config):
        return None
    if not all(Path(p).exists() for p in (*record.outputs, *outputs)):
        return None
    return record


def is_current(stamp: Path, config: Mapping[str, Any], outputs: Sequence[Path] = ()) -> bool:
    """True if ``stamp`` records ``config`` with the present code and all outputs exist."""
    return current_record(stamp, config, outputs) is not None


def mark_current(stamp: Path, config: Mapping[str, Any], outputs: Sequence[Path] = (),
                 summary: Sequence[str] = (), facts: Mapping[str, Any] | None = None) -> str:
    """Record that ``outputs`` now correspond to ``config`` (call after writing them), with the
    lines the study printed and ``facts`` (JSON values) to give back when it is reused.
    Returns the recorded key."""
    key = study_key(config)
    record = {"key": key, "outputs": [str(p) for p in outputs],
              "summary": list(summary), "facts": dict(facts or {})}
    atomic_write_text(stamp, json.dumps(record, indent=1) + "\n")
    return key
