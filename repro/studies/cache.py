"""Reuse a study's output files while its inputs are unchanged (as the run store does for runs).

A study (the placement study, the sign identification, the figures, the claims, the report)
writes its files, then a small stamp ``<name>.key``: the hash of its inputs and of the
simulation code, the files it wrote with the sha256 of each one's bytes, and the lines it
printed. ``repro reproduce`` skips the study while the stamp matches, every file it names
exists and still holds the bytes recorded, and prints the recorded lines again (a warm run
shows the same results as the run that computed them).

An output whose bytes differ from its stamp's record (a damaged file, a hand edit, or another
command that wrote a variant of the study under the same name, e.g. ``repro units --scale
cm-deg``) makes the study stale with a ``warning:`` line naming the file: the study is
recomputed, never replayed over different data. A command that writes such a variant calls
:func:`invalidate_stamps` after writing, which marks the stamps listing those files stale
(with a note, and without the warning).

The pipeline also keeps the last :data:`ARCHIVE_VERSIONS` versions of each stage's outputs
under the hash of their inputs (:func:`archive_outputs`): an edit that is reverted restores
them (:func:`restore_outputs`) instead of running the stage again.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from repro.fileio import atomic_write_bytes, atomic_write_text, host_name, pid_running
from repro.runs.store import code_version, config_hash

#: Stamp layout (2: the outputs' sha256 recorded; a stamp without them is stale; 3: the
#: outputs' paths relative to the stamp's folder, so a store read from another working folder
#: or moved with its figures keeps its stages).
STAMP_FORMAT = 3
#: Size of the blocks an output file is hashed in (bytes).
_BLOCK = 1 << 20


def study_key(config: Mapping[str, Any]) -> str:
    """The hash of a study's inputs and the package's code (what its stamp is matched on)."""
    return f"{config_hash(config)}-{code_version()}"


def file_digest(path: str | Path) -> str:
    """sha256 (hex) of a file's bytes (``OSError`` if it cannot be read)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(_BLOCK), b""):
            h.update(block)
    return h.hexdigest()


@dataclass(frozen=True)
class StudyRecord:
    """What a stamp recorded: the inputs' key, the files written with their sha256, the lines
    printed and any facts the caller needs without recomputing (e.g. how many claims pass)."""

    key: str
    outputs: tuple[str, ...] = ()
    summary: tuple[str, ...] = ()
    facts: dict[str, Any] = field(default_factory=dict)
    digests: dict[str, str] = field(default_factory=dict)

    @property
    def fingerprint(self) -> str:
        """The inputs' key and the outputs' content hashes in one string: what a later study
        that reads these outputs (the report) records of them."""
        body = json.dumps([self.key, sorted(self.digests.items())])
        return f"{self.key}-{hashlib.sha256(body.encode()).hexdigest()[:16]}"


def _relative(path: str | Path, folder: Path) -> str:
    """``path`` as a stamp in ``folder`` records it: relative to that folder (POSIX)."""
    return Path(os.path.relpath(Path(path).resolve(), Path(folder).resolve())).as_posix()


def _located(entry: str, folder: Path) -> str:
    """A recorded output's path as this process names it: ``entry`` below the stamp's
    ``folder`` (as that folder is named here)."""
    return os.path.normpath(os.path.join(folder, entry))


def read_record(stamp: Path, folder: Path | None = None) -> StudyRecord | None:
    """The stamp's record, or None if it is missing, unreadable, of an older layout (no output
    hashes, paths not relative to the stamp) or marked stale (then the study is stale); the
    outputs' paths located from ``folder`` (default: the stamp's own; an archived stamp's is
    the one it was archived from)."""
    folder = Path(stamp).parent if folder is None else Path(folder)
    try:
        data = json.loads(Path(stamp).read_text())
        if data.get("format") != STAMP_FORMAT or data.get("stale"):
            return None
        digests = {_located(str(k), folder): str(v) for k, v in dict(data["sha256"]).items()}
        record = StudyRecord(key=str(data["key"]),
                             outputs=tuple(_located(str(p), folder) for p in data["outputs"]),
                             summary=tuple(map(str, data["summary"])),
                             facts=dict(data["facts"]), digests=digests)
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    if set(record.outputs) != set(record.digests):  # a stamp that lost an output's hash
        return None
    return record


def damaged_outputs(record: StudyRecord) -> list[str]:
    """The recorded outputs whose bytes are not the ones the stamp recorded (or that cannot
    be read)."""
    bad = []
    for path in record.outputs:
        try:
            ok = file_digest(path) == record.digests[path]
        except OSError:
            ok = False
        if not ok:
            bad.append(path)
    return bad


def current_record(stamp: Path, config: Mapping[str, Any],
                   outputs: Sequence[Path] = ()) -> StudyRecord | None:
    """The stamp's record if it holds ``config`` with the present code, every file it recorded
    holds the bytes recorded, and every one of ``outputs`` exists; else None. A recorded file
    that exists with other bytes is named in a warning (the study is then recomputed)."""
    record = read_record(stamp)
    if record is None or record.key != study_key(config):
        return None
    if not all(Path(p).exists() for p in (*record.outputs, *outputs)):
        return None
    bad = damaged_outputs(record)
    if bad:
        warnings.warn(f"study output changed since its stamp {Path(stamp).name} (damaged, "
                      f"edited or rewritten by another command), recomputing the study: "
                      f"{', '.join(bad)}", stacklevel=2)
        return None
    return record


#: The words for an input part that changed (``repro status``).
_PART_WORDS = {"params": "the parameters", "code": "the package's code",
               "runs": "the runs it reads", "studies": "the studies it reads",
               "environment": "the environment it records", "paths": "where it links to"}


def input_parts(config: Mapping[str, Any]) -> dict[str, str]:
    """A hash of each part of a stage's inputs (each top-level entry; each of its study
    files), so that a stale stamp can say which changed."""
    parts = {}
    for k, v in config.items():
        if k == "files" and isinstance(v, Mapping):
            parts.update({f"files/{name}": config_hash({name: d}) for name, d in v.items()})
        elif k == "params" and isinstance(v, Mapping) and v:
            # one part per parameter group (or entry) the stage reads: "which changed" names it
            parts.update({f"params/{g}": config_hash({g: x}) for g, x in v.items()})
        else:
            parts[k] = config_hash({k: v})
    return parts


def stale_reason(stamp: Path, config: Mapping[str, Any],
                 outputs: Sequence[Path] = ()) -> str | None:
    """Why the stamp is not current (the reasons :func:`current_record` returns None for, in
    words: which of its inputs changed where the stamp recorded them), or None if it is;
    never warns and never writes (``repro status``)."""
    record = read_record(stamp)
    if record is None:
        return "never run with this data directory (no readable stamp)"
    if record.key != study_key(config):
        try:
            before = dict(json.loads(Path(stamp).read_text()).get("parts") or {})
        except (OSError, ValueError, AttributeError):
            before = {}
        now = input_parts(config)
        changed = sorted(k for k in set(before) | set(now) if before.get(k) != now.get(k))
        if not before or not changed:  # an older stamp, or only the code version differs
            return ("its inputs or the package's code changed since it ran")
        groups = [k[len("params/"):] for k in changed if k.startswith("params/")]
        words = [_PART_WORDS.get(k, k[len("files/"):] if k.startswith("files/") else k)
                 for k in changed if not k.startswith("params/")]
        if groups:
            words.insert(0, f"the parameters ({', '.join(groups)})")
        return f"changed since it ran: {', '.join(words)}"
    missing = [str(p) for p in (*record.outputs, *outputs) if not Path(p).exists()]
    if missing:
        return f"output missing: {', '.join(missing)}"
    bad = damaged_outputs(record)
    if bad:
        return f"output changed since its stamp: {', '.join(bad)}"
    return None


def is_current(stamp: Path, config: Mapping[str, Any], outputs: Sequence[Path] = ()) -> bool:
    """True if ``stamp`` records ``config`` with the present code and all outputs exist with
    the bytes recorded."""
    return current_record(stamp, config, outputs) is not None


def mark_current(stamp: Path, config: Mapping[str, Any], outputs: Sequence[Path] = (),
                 summary: Sequence[str] = (), facts: Mapping[str, Any] | None = None) -> str:
    """Record that ``outputs`` now correspond to ``config`` (call after writing them), with the
    sha256 of each one's bytes, the lines the study printed and ``facts`` (JSON values) to give
    back when it is reused. Returns the record's :attr:`StudyRecord.fingerprint`."""
    key = study_key(config)
    paths = [str(p) for p in outputs]
    digests = {p: file_digest(p) for p in paths}
    folder = Path(stamp).parent
    record = {"format": STAMP_FORMAT, "key": key, "outputs": [_relative(p, folder) for p in paths],
              "sha256": {_relative(p, folder): d for p, d in digests.items()},
              "summary": list(summary), "facts": dict(facts or {}),
              "parts": input_parts(config)}
    atomic_write_text(stamp, json.dumps(record, indent=1) + "\n")
    return StudyRecord(key, tuple(paths), digests=digests).fingerprint


def invalidate_stamps(stamp_dir: str | Path, written: Iterable[str | Path]) -> list[Path]:
    """Mark stale every stamp (``stamp_dir/*.key``) that lists one of the files just
    ``written`` with other bytes than those now in it: a command that wrote a variant of a
    study (fewer scales, another grid) under the study's names calls this, so the next
    ``repro reproduce`` recomputes the full study. Returns the stamps marked stale."""
    changed = {Path(p).resolve() for p in written}
    marked: list[Path] = []
    directory = Path(stamp_dir)
    if not changed or not directory.is_dir():
        return marked
    for stamp in sorted(directory.glob("*.key")):
        record = read_record(stamp)
        if record is None:
            continue
        hit = [p for p in record.outputs if Path(p).resolve() in changed]
        if hit and any(p in damaged_outputs(record) for p in hit):
            data = json.loads(stamp.read_text())
            data["stale"] = f"rewritten by another command: {', '.join(hit)}"
            atomic_write_text(stamp, json.dumps(data, indent=1) + "\n")
            marked.append(stamp)
    return marked


#: Versions of a stage's outputs kept besides the current one (:func:`archive_outputs`).
ARCHIVE_VERSIONS = 3
#: Folder (beside the stamps) holding earlier versions of the stages' outputs.
ARCHIVE_DIR = ".stage-archive"


def _archive_folder(stamp: Path, key: str) -> Path:
    digest = hashlib.sha256(key.encode()).hexdigest()[:24]
    return Path(stamp).parent / ARCHIVE_DIR / Path(stamp).stem / digest


def archive_outputs(stamp: Path) -> Path | None:
    """Keep a copy of the outputs a current stamp records, under the hash of its inputs (so
    that an edit that is reverted restores them instead of recomputing, as the run store keeps
    runs by key); at most :data:`ARCHIVE_VERSIONS` versions per stamp, the oldest dropped.
    Returns the version's folder (None if the stamp is not readable).

    The copy is made in a temporary folder ``<hash>.<pid>@<host>.tmp`` renamed when whole; on
    any error (a full disk) it is removed before the error goes on, and temporary folders of
    writers that no longer run (:func:`_stale_archive_tmp`) are removed by the next archive."""
    import shutil

    record = read_record(stamp)
    if record is None:
        return None
    folder = _archive_folder(stamp, record.key)
    folder.parent.mkdir(parents=True, exist_ok=True)
    for old in folder.parent.glob("*.tmp"):
        if _stale_archive_tmp(old):
            shutil.rmtree(old, ignore_errors=True)
    tmp = folder.with_name(f"{folder.name}.{os.getpid()}@{host_name()}.tmp")
    try:
        tmp.mkdir()
        for i, path in enumerate(record.outputs):
            shutil.copyfile(path, tmp / f"{i}")
        shutil.copyfile(stamp, tmp / "stamp.json")
        shutil.rmtree(folder, ignore_errors=True)
        tmp.rename(folder)  # whole or not at all
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    versions = sorted((p for p in folder.parent.iterdir() if not p.name.endswith(".tmp")),
                      key=lambda p: p.stat().st_mtime_ns)
    for old in versions[:-ARCHIVE_VERSIONS]:
        shutil.rmtree(old, ignore_errors=True)
    return folder


def _stale_archive_tmp(path: Path) -> bool:
    """Whether ``path`` is an abandoned temporary archive folder: named without a writer
    (``<hash>.tmp``, as before writers were named: no live writer uses that name), older than
    :data:`repro.fileio.STALE_TMP_AGE`, or written on this host by a process that no longer
    runs."""
    import time

    from repro.fileio import STALE_TMP_AGE

    writer = path.name[:-len(".tmp")].partition(".")[2]  # "<pid>@<host>" or ""
    pid, _, host = writer.partition("@")
    if not pid.isdigit():
        return True
    try:
        age = time.time() - path.stat().st_mtime
    except OSError:
        return False
    if age > STALE_TMP_AGE:
        return True
    return host == host_name() and not pid_running(int(pid))


def archived_record(stamp: Path, config: Mapping[str, Any], *,
                    over_own: bool = False) -> StudyRecord | None:
    """The record of an archived version of the stamp's outputs made from ``config`` with
    the present code, if one is kept whole (every file with the bytes recorded) and the stamp
    records other inputs (an edit reverted); else None. Outputs of the stamp's own inputs
    that went missing or changed are recomputed, never restored (a damaged, edited or
    rewritten file: see the module docstring), nor for a stamp marked stale; ``over_own``:
    restored in those cases too (the contest command's memo, whose files the pipeline's
    contest stage may rewrite with other options: its archive holds the memo's own bytes)."""
    if not over_own:
        now = read_record(stamp)
        if now is not None and now.key == study_key(config):
            return None
        try:  # a stamp marked stale by a command that wrote a variant: the study runs whole
            if json.loads(Path(stamp).read_text()).get("stale"):
                return None
        except (OSError, ValueError, AttributeError):
            pass
    folder = _archive_folder(stamp, study_key(config))
    record = read_record(folder / "stamp.json", Path(stamp).parent)
    if record is None or record.key != study_key(config):
        return None
    for i, path in enumerate(record.outputs):
        try:
            if file_digest(folder / f"{i}") != record.digests[path]:
                return None
        except OSError:
            return None
    return record


def restore_outputs(stamp: Path, config: Mapping[str, Any], *,
                    over_own: bool = False) -> StudyRecord | None:
    """Put back the archived outputs made from ``config`` (:func:`archived_record`, with
    ``over_own``) where they were written, and their stamp; the record, or None if no such
    version is kept."""
    record = archived_record(stamp, config, over_own=over_own)
    if record is None:
        return None
    folder = _archive_folder(stamp, record.key)
    for i, path in enumerate(record.outputs):
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(Path(path), (folder / f"{i}").read_bytes())
    atomic_write_bytes(Path(stamp), (folder / "stamp.json").read_bytes())
    return record
