"""Reuse a study's output files while its inputs are unchanged (as the run store does for runs).

A study (the placement study, the sign identification) writes its files, then a small stamp
``<name>.key`` holding the hash of its configuration and of the simulation code. ``repro
reproduce`` skips the study while the stamp matches and every output file exists.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from repro.fileio import atomic_write_text
from repro.runs.store import code_version, config_hash


def study_key(config: Mapping[str, Any]) -> str:
    return f"{config_hash(config)}-{code_version()}"


def is_current(stamp: Path, config: Mapping[str, Any], outputs: Sequence[Path]) -> bool:
    """True if ``stamp`` records ``config`` with the present code and all outputs exist."""
    try:
        recorded = stamp.read_text().strip()
    except OSError:
        return False
    return recorded == study_key(config) and all(Path(p).exists() for p in outputs)


def mark_current(stamp: Path, config: Mapping[str, Any]) -> None:
    """Record that the outputs now correspond to ``config`` (call after writing them)."""
    atomic_write_text(stamp, study_key(config) + "\n")
