"""The ``repro contest`` command's memo: its outputs and printed lines kept under the hash of
everything they are made from, so that the same command again (nothing edited, the same code)
puts the same files back and prints the same lines without rebuilding and rereading thousands
of runs (issue 34: a warm contest within 3 s of CPU; it took 90 s to reread 6,433 runs).

The inputs hashed (:func:`command_inputs`): every parameter of the study's plant, the contents
of the study file and of the Monte Carlo file (the perturbed plants), each user damper's
source file (as the run store keys its runs), the command's options, where it writes, and
every source file of the package. The runs themselves are not: they are a deterministic
function of those inputs (runs are deterministic, the store's keys hold the simulation code),
so a memo of the same inputs holds what rereading them would give.

The memo is a study stamp (:mod:`repro.studies.cache`) in ``DATA_DIR/.contest-memo/``, with
the last :data:`repro.studies.cache.ARCHIVE_VERSIONS` versions archived beside it: outputs
that another command rewrote since are put back from the archive (verified by their sha256),
never replayed over other bytes. ``--force`` and ``--retry-failed`` recompute; ``--add``
runs are placed afresh each time (the memo is not used with it).
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from repro.studies.cache import (
    StudyRecord,
    archive_outputs,
    damaged_outputs,
    mark_current,
    read_record,
    restore_outputs,
    study_key,
)
from repro.studies.contest.spec import ContestSpec

#: The memo's folder in the data directory (beside the stages' stamps, not among them: the
#: pipeline's stamps are ``DATA_DIR/*.key``).
MEMO_DIR = ".contest-memo"


def memo_stamp(data_dir: str | Path) -> Path:
    """The memo's stamp for the contest command writing into ``data_dir``."""
    return Path(data_dir) / MEMO_DIR / "contest.key"


def _digest(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def command_inputs(spec: ContestSpec, options: Mapping[str, Any], data_dir: str | Path,
                   fig_dir: str | Path) -> dict[str, Any]:
    """Everything the contest command's outputs are made from (module docstring): the config
    its memo is keyed by (:func:`repro.studies.cache.study_key`)."""
    from repro.control.registry import damper_source_sha256
    from repro.provenance import source_version
    from repro.studies.montecarlo import MONTECARLO_FILE

    files = {"study": _digest(spec.path), "montecarlo": _digest(MONTECARLO_FILE)}
    files.update({f"damper:{d}": damper_source_sha256(d) for d in spec.dampers
                  if damper_source_sha256(d) is not None})
    return {"study": "contest-command", "params": spec.params.to_dict(), "files": files,
            "options": {k: (list(v) if isinstance(v, tuple) else v)
                        for k, v in sorted(options.items())},
            "writes": [str(Path(data_dir).resolve()), str(Path(fig_dir).resolve())],
            "code": source_version()}


def recall(data_dir: str | Path, inputs: Mapping[str, Any]) -> StudyRecord | None:
    """The memo's record of ``inputs`` if its outputs are in place with the bytes recorded,
    or once they are put back from the archive; None if the memo holds no whole version of
    these inputs (then the contest runs)."""
    stamp = memo_stamp(data_dir)
    record = read_record(stamp)
    if record is not None and record.key == study_key(inputs):
        if all(Path(p).exists() for p in record.outputs) and not damaged_outputs(record):
            return record
    # another version, or this one rewritten since by another command: the archived copy
    return restore_outputs(stamp, inputs, over_own=True)


def keep(data_dir: str | Path, inputs: Mapping[str, Any], outputs: Sequence[Path],
         printed: Sequence[str]) -> None:
    """Record ``outputs`` (just written) and the lines ``printed`` as the memo of ``inputs``,
    and archive them."""
    stamp = memo_stamp(data_dir)
    stamp.parent.mkdir(parents=True, exist_ok=True)
    mark_current(stamp, inputs, outputs, printed)
    archive_outputs(stamp)
