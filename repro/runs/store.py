"""The run store: one Parquet file per closed-loop run, with provenance, keyed for caching.

A run is stored as ``<root>/<key>.parquet`` with a time column ``t`` and one float64 column per
signal of :data:`SIGNALS` (the one place listing signal names and units). Reading it needs
nothing but ``pandas.read_parquet(path)``. The Parquet schema metadata holds, under the key
``repro`` as JSON (see :func:`load`): the full resolved config, its hash, the code version, the
run status ("ok" / "unstable" / "failed"; "degraded" for a real-time run that missed its
deadlines too often) with its reason and time, the wall time, package
versions and the git commit; every column also carries its unit in its field metadata.

Caching: the key combines :func:`config_hash` (the config's content) with :func:`code_version`
(the content of the package's source files), so an identical request finds the stored run and
a changed config or changed code does not. Writes are atomic: the file is written under a
temporary name in the same directory, flushed to disk and renamed over the final name
(``os.replace``), so a reader never sees a half-written run, even if the writer is killed.

Damage: the metadata holds a content checksum (``checksum``, see :func:`content_checksum`): the
sha256 of every column's values (as little-endian float64 bytes) and of the rest of the
metadata (canonical JSON). Every read verifies what it reads (:meth:`RunStore.get` the whole
file, :meth:`StoredRun.frame` and :func:`load` the columns they return, :func:`read_metadata`
the metadata), so a flipped bit, garbage written over the middle, or a truncated file is a
:class:`StoreError`, never different numbers; :meth:`RunStore.get` treats such a file as a
missing run (a warning names it) and the run is recomputed and replaced.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import io
import json
import math
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from repro.fileio import atomic_write
from repro.model.signals import TIMING_SIGNALS
from repro.provenance import code_version, git_commit, package_versions

if TYPE_CHECKING:  # pandas only in annotations: a worker encoding runs does not import it
    import pandas as pd

#: Default data directory (relative to the working directory).
DEFAULT_ROOT = Path("data")
#: Schema-metadata key of the run's provenance (JSON).
METADATA_KEY = b"repro"
#: Version of the file layout below; bump on incompatible changes (2: content checksum).
FORMAT_VERSION = 2
#: What the metadata's ``checksum`` entry covers (stored with it, for readers of the file).
CHECKSUM_COVERS = ("sha256 of each column's values as little-endian float64 bytes ('columns'), "
                   "and of the canonical JSON (sorted keys, no spaces) of the whole metadata "
                   "but this digest ('metadata')")
#: Allowed run statuses.
STATUSES = ("ok", "unstable", "failed", "degraded")


def _signal_table() -> list[tuple[str, str, str]]:
    """(name, unit, description) of every storable column, in file order."""
    rows = [("t", "s", "time of the sample instant t_k = k Ts")]
    joints = range(1, 7)
    rows += [(f"theta{i}", "rad", f"joint {i} angle") for i in joints]
    rows += [(f"theta_dot{i}", "rad/s", f"joint {i} rate") for i in joints]
    rows += [(f"theta_des{i}", "rad", f"desired joint {i} angle") for i in joints]
    rows += [(f"theta_dot_des{i}", "rad/s", f"desired joint {i} rate") for i in joints]
    rows += [(f"u_c{i}", "N m", f"computed torque (eq. 2) requested on joint {i}")
             for i in joints]
    rows += [(f"u_d{i}", "N m", f"damper torque (eq. 13 or the NN) requested on joint {i}")
             for i in joints]
    rows += [(f"u{i}", "N m", f"torque applied on joint {i} (u_c + u_d after saturation, held "
              "over the sample)") for i in joints]
    deflections = (("gamma", "m"), ("alpha", "rad"), ("beta", "rad"))
    rows += [(n, u, f"true base deflection {n}") for n, u in deflections]
    rows += [(f"{n}_dot", f"{u}/s", f"true base deflection rate {n}_dot") for n, u in deflections]
    rows += [(f"m{i}", "m", f"rope sensor {i} position reading (eq. 8)") for i in (1, 2, 3)]
    rows += [(f"m_dot{i}", "m/s", f"rope sensor {i} velocity reading") for i in (1, 2, 3)]
    rows += [(f"{n}_hat", u, f"estimated base deflection {n} (eq. 12)") for n, u in deflections]
    rows += [(f"{n}_dot_hat", f"{u}/s", f"estimated base deflection rate {n}_dot")
             for n, u in deflections]
    for suffix, what in (("", "true (plant kinematics, true deflection)"),
                         ("_des", "desired (desired joint angles, undeflected base)"),
                         ("_hat", "sensed (plant kinematics, estimated deflection)")):
        rows += [(f"{c}_ee{suffix}", "m", f"end-effector {c}, world frame, {what}")
                 for c in "xyz"]
    rows += [("nn_weight_norm", "-", "Euclidean norm of the neural damper's weight vector")]
    rows += list(TIMING_SIGNALS)  # a real-time run's (repro.loop.realtime)
    return rows


_TABLE = _signal_table()
#: Every storable column and its unit, in file order. Runs store a subset (``t`` always).
SIGNALS: dict[str, str] = {name: unit for name, unit, _ in _TABLE}
#: A one-line description of every column of :data:`SIGNALS`.
SIGNAL_DOCS: dict[str, str] = {name: doc for name, _, doc in _TABLE}


class StoreError(ValueError):
    """A run cannot be stored or read (bad columns, status, or file)."""


# ---------------------------------------------------------------------------------------------
# Keys
# ---------------------------------------------------------------------------------------------

def _plain(value: Any, where: str = "config") -> Any:
    """JSON-ready copy: numpy arrays to lists, numpy scalars to Python, tuples to lists.
    TypeError or ValueError naming the entry (``where``) for what a config cannot hold."""
    try:
        return _plain_fast(value)
    except (TypeError, ValueError):
        return _plain_named(value, where)  # the same checks again, to name the entry


def _plain_fast(value: Any) -> Any:
    """:func:`_plain` without the entry's name in errors. The common leaves are tested first
    by exact type: a config holds thousands of them, and naming each entry or testing it
    against abstract classes first cost more than the copy itself."""
    kind = type(value)
    if kind is float:
        if not math.isfinite(value):
            raise ValueError("not a finite number")
        return value
    if kind is str or kind is int or kind is bool or value is None:
        return value
    if kind is dict or (kind is not list and isinstance(value, Mapping)):
        out = {}
        for k, v in value.items():
            if type(k) is not str and not isinstance(k, str):
                raise TypeError("keys must be strings")
            out[k] = _plain_fast(v)
        return out
    if kind is list or kind is tuple:
        return [_plain_fast(v) for v in value]
    return _plain_named(value, "config")  # the rarer types (arrays, numpy scalars, paths)


def _plain_named(value: Any, where: str) -> Any:
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"{where}: keys must be strings, got {k!r}")
            out[k] = _plain_named(v, f"{where}.{k}")
        return out
    if isinstance(value, np.ndarray):
        return _plain_named(value.tolist(), where)
    if isinstance(value, list | tuple):
        return [_plain_named(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, np.generic):
        return _plain_named(value.item(), where)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{where}: {value} is not a finite number")
        return value
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{where}: cannot store a {type(value).__name__} in a config")


#: Top-level config keys that are not part of a run's identity: ``runtime`` holds where a
#: user's damper file is on this machine and its time budget (issue 23: the key has the file's
#: path relative to the experiment file and its sha256, never its absolute location).
UNHASHED = ("runtime",)


def hashed_config(config: Mapping[str, Any]) -> dict[str, Any]:
    """``config`` without its :data:`UNHASHED` keys: what the key and the stored metadata
    hold."""
    return {k: v for k, v in config.items() if k not in UNHASHED}


def canonical_json(config: Mapping[str, Any]) -> str:
    """The config (without its :data:`UNHASHED` keys) as canonical JSON: sorted keys, no
    spaces, floats by ``repr`` (exact: the shortest string that reads back to the same
    double)."""
    return _canonical_plain(_plain(hashed_config(config)))


def _canonical_plain(plain: Any) -> str:
    """:func:`canonical_json` of a config already made plain (:func:`_plain` of its
    :func:`hashed_config`)."""
    return json.dumps(plain, sort_keys=True, separators=(",", ":"), allow_nan=False,
                      ensure_ascii=True)


def config_hash(config: Mapping[str, Any]) -> str:
    """sha256 (hex) of :func:`canonical_json`. Note 1 and 1.0 differ, as do 0.0 and -0.0."""
    return _plain_hash(_plain(hashed_config(config)))


def _plain_hash(plain: Any) -> str:
    """:func:`config_hash` of a config already made plain."""
    return hashlib.sha256(_canonical_plain(plain).encode()).hexdigest()


def run_key(config_hash_: str, code_version_: str) -> str:
    """The run's key (and file stem): 20 hex digits of sha256(config hash, code version)."""
    return hashlib.sha256(f"{config_hash_}:{code_version_}".encode()).hexdigest()[:20]


# ---------------------------------------------------------------------------------------------
# Provenance
# ---------------------------------------------------------------------------------------------

# ---------------------------------------------------------------------------------------------
# The store
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class StoredRun:
    """A run: its provenance (``metadata``: config, status, reason, ...) and its data, read
    from ``path`` once, when first asked for (:meth:`to_pandas`). The one type every reader
    of runs (metrics, claims, figures, report) takes; :meth:`from_frame` makes one in memory
    (synthetic runs in tests)."""

    path: Path | None
    metadata: dict[str, Any]
    _frame: pd.DataFrame | None = field(default=None, repr=False)
    # the whole file's columns, read and verified already (by RunStore.get): the frame is
    # made from them when first asked for, without reading the file again
    _table: pa.Table | None = field(default=None, repr=False)

    @classmethod
    def from_frame(cls, label: str, frame: pd.DataFrame, status: str = "ok", reason: str = "",
                   motion_time: float | None = None, duration: float | None = None,
                   config: Mapping[str, Any] | None = None) -> StoredRun:
        """A run held in memory: ``frame`` with column ``t`` (s) and signals of
        :data:`SIGNALS`; ``motion_time`` (s) when the trajectory's motion ends and
        ``duration`` (s) the simulated time asked for (default: ``config``'s, else 0 and
        NaN); ``config`` the rest of its config, if any."""
        config = dict(config or {})
        run = dict(config.get("run", {}))
        run["label"] = label
        run["motion_time"] = float(motion_time if motion_time is not None
                                   else run.get("motion_time", 0.0))
        run["duration"] = float(duration if duration is not None
                                else run.get("duration", math.nan))
        config["run"] = run
        meta = {"key": "", "label": label, "status": status, "reason": reason,
                "config": config}
        return cls(None, meta, frame)

    def with_label(self, label: str) -> StoredRun:
        """The same run under another label (e.g. ``fig8:nn`` for a title)."""
        config = {**self.config, "run": {**self.config.get("run", {}), "label": label}}
        return StoredRun(self.path, {**self.metadata, "config": config}, self._frame,
                         self._table)

    def replaced(self, frame: pd.DataFrame | None = None, **metadata: Any) -> StoredRun:
        """An in-memory copy with another frame and/or metadata entries (e.g. ``status``)."""
        return StoredRun(None, {**self.metadata, **metadata},
                         self.to_pandas() if frame is None else frame)

    @property
    def key(self) -> str:
        return self.metadata["key"]

    @property
    def status(self) -> str:
        """"ok", "unstable", "failed" or, for a real-time run whose deadlines were missed too
        often, "degraded" (:data:`STATUSES`)."""
        return self.metadata.get("status", "ok")

    @property
    def reason(self) -> str:
        """Why the run is not "ok" ("" if it is)."""
        return self.metadata.get("reason", "")

    @property
    def config(self) -> dict[str, Any]:
        """The run's full config: ``params``, ``run`` and, for dampers, ``design``."""
        return self.metadata.get("config", {})

    @property
    def label(self) -> str:
        """The run's label in its experiment or study (e.g. ``kd0``)."""
        return self.config.get("run", {}).get("label") or self.metadata.get("label", "")

    @property
    def motion_time(self) -> float:
        """When the trajectory's motion ends, s."""
        return float(self.config.get("run", {}).get("motion_time", 0.0))

    @property
    def duration(self) -> float:
        """The simulated time asked for, s (an unstable run stops earlier)."""
        return float(self.config.get("run", {}).get("duration", math.nan))

    def to_pandas(self, columns: list[str] | None = None) -> pd.DataFrame:
        """The run's columns (``t`` and the signals, SI units of :data:`SIGNALS`), as stored
        and verified against the checksums of :attr:`metadata` (:class:`StoreError` if
        damaged); the whole frame is read once and kept, ``columns`` reads just those."""
        if self._frame is None and self._table is not None:
            object.__setattr__(self, "_frame", self._table.to_pandas())
            object.__setattr__(self, "_table", None)
        if self._frame is not None:
            return self._frame if columns is None else self._frame[columns]
        if self.path is None:
            raise StoreError("an in-memory run without a frame")
        # verified against the checksums of the metadata (StoreError if damaged)
        frame = verified_table(self.path, self.metadata, columns).to_pandas()
        if columns is None:
            object.__setattr__(self, "_frame", frame)
        return frame

    @property
    def t(self) -> np.ndarray:
        """Sample times, s."""
        return self.column("t")

    def column(self, name: str) -> np.ndarray:
        """One signal as a float array (SI unit of :data:`SIGNALS`)."""
        frame = self.to_pandas()
        if name not in frame.columns:
            why = f" (it {self.stop_note})" if self.status == "failed" else ""
            raise KeyError(f"run {self.label!r} has no column {name!r}{why}")
        return frame[name].to_numpy(dtype=float)

    @property
    def end_time(self) -> float:
        """Time of the last stored sample, s (NaN for an empty run)."""
        t = self.t
        return float(t[-1]) if len(t) else math.nan

    @property
    def stop_note(self) -> str:
        """"" for an ok run, else e.g. "unstable at t = 3.41 s" or "failed: ..."."""
        if self.status == "ok":
            return ""
        if self.status == "unstable":
            return f"unstable at t = {self.end_time:.2f} s"
        return f"{self.status}: {self.reason}" if self.reason else self.status


@dataclass(frozen=True)
class RunSummary:
    """One line of :meth:`RunStore.list_runs`."""

    key: str
    path: Path
    label: str
    status: str
    reason: str
    finished: str        # ISO 8601 UTC time the run was stored
    wall_time: float     # s
    samples: int
    duration: float      # s, last t
    config_hash: str
    current_code: bool   # stored with the present code version


def _write_parquet(table: pa.Table, f: BinaryIO) -> None:
    """Write ``table`` to the open file ``f`` (a seam for the interrupted-write test). No
    dictionary encoding (a continuous signal has no repeated values to gain from it: Arrow
    tries it and falls back) and no column statistics (every reader reads whole columns):
    12 -> 4 ms a run here, and reading back 10 -> 6 ms. Snappy (Parquet's default codec):
    sampled float signals compress only about 1.4x whatever the codec (a contest run: 340 kB
    raw, 224 kB zstd, 243 kB snappy), and zstd's 8 % smaller file cost twice the CPU to
    write (3.0 against 1.4 ms a run, in every worker) and 1.5x to read (3.4 against 2.3 ms,
    in every study): issue 25. The codec does not enter the content checksum."""
    pq.write_table(table, f, compression="snappy", use_dictionary=False, write_statistics=False)


@dataclass(frozen=True)
class EncodedRun:
    """A run file made outside the store (:func:`encode_run`, in a worker process): its key,
    its metadata as written into it, and the file's bytes (:meth:`RunStore.put_encoded`
    writes them)."""

    key: str
    metadata: dict[str, Any]
    data: bytes

    def columns(self) -> dict[str, np.ndarray]:
        """The file's columns (read back from :attr:`data`)."""
        table = pq.read_table(pa.BufferReader(self.data))
        return {name: table.column(name).to_numpy() for name in table.column_names}


@functools.cache
def _signal_field(name: str) -> pa.Field:
    """The Arrow field of signal ``name``: float64 with its unit and doc (made once: a run
    file has some 70 of them, and each costs a few us to build)."""
    return pa.field(name, pa.float64(), metadata={b"unit": SIGNALS[name].encode(),
                                                  b"doc": SIGNAL_DOCS[name].encode()})


def run_table(config: Mapping[str, Any], columns: Mapping[str, np.ndarray], code: str, *,
              status: str = "ok", reason: str = "", wall_time: float = float("nan"),
              label: str = "", facts: Mapping[str, Any] | None = None,
              chash: str | None = None) -> tuple[str, dict[str, Any], pa.Table]:
    """A run's key, metadata (with its content checksum) and Arrow table, as a run file
    holds them (arguments: :meth:`RunStore.put_run`; ``code`` the code version of the key).
    :class:`StoreError` for bad columns or status."""
    if status not in STATUSES:
        raise StoreError(f"status must be one of {', '.join(STATUSES)}, got {status!r}")
    if status != "ok" and not reason:
        raise StoreError(f"a run with status {status!r} needs a reason")
    unknown = sorted(set(columns) - set(SIGNALS))
    if unknown:
        raise StoreError(f"unknown column(s) {', '.join(unknown)} (the known signals are "
                         f"listed in repro.runs.store.SIGNALS)")
    if "t" not in columns:
        raise StoreError("a run needs a time column 't'")
    arrays = {}
    for name in SIGNALS:  # file order = SIGNALS order, whatever the caller's order
        if name not in columns:
            continue
        arr = np.asarray(columns[name], dtype=np.float64)
        if arr.ndim != 1:
            raise StoreError(f"column {name!r}: expected a 1-D array, got shape {arr.shape}")
        arrays[name] = np.ascontiguousarray(arr)  # the Arrow column's buffer, below
    lengths = {len(a) for a in arrays.values()}
    if len(lengths) != 1:
        raise StoreError(f"columns differ in length: "
                         f"{ {n: len(a) for n, a in arrays.items()} }")
    plain = _plain(hashed_config(config))
    if chash is None:  # the config made plain once, for its hash and for the metadata
        chash = _plain_hash(plain)
    key = run_key(chash, code)
    meta = {
        "format": FORMAT_VERSION,
        "key": key,
        "label": label,
        "config": plain,
        "config_hash": chash,
        "code_version": code,
        "status": status,
        "reason": reason,
        "finished": datetime.now(UTC).isoformat(timespec="seconds"),
        "wall_time": float(wall_time),
        "versions": package_versions(),
        "git_commit": git_commit(),
        "units": {n: SIGNALS[n] for n in arrays},
        "facts": _plain(dict(facts or {}), "facts"),
    }
    meta["checksum"] = content_checksum(meta, arrays)
    fields = [_signal_field(n) for n in arrays]
    schema = pa.schema(fields, metadata={METADATA_KEY: json.dumps(meta).encode()})
    # each column wraps its array's buffer, as pa.array(a) would copy it (the same values, no
    # validity bitmap: NaN is a value); pa.array imports pandas, which a worker never needs
    table = pa.Table.from_arrays([pa.Array.from_buffers(pa.float64(), len(a),
                                                        [None, pa.py_buffer(a)])
                                  for a in arrays.values()], schema=schema)
    return key, meta, table


def encode_run(config: Mapping[str, Any], columns: Mapping[str, np.ndarray], code: str,
               **kwargs: Any) -> EncodedRun:
    """The run file :meth:`RunStore.put_run` would write (the same :func:`run_table`, the same
    :func:`_write_parquet`), as bytes: a worker process encodes its run and the client only
    writes the file (:meth:`RunStore.put_encoded`). Arguments: :func:`run_table`."""
    key, meta, table = run_table(config, columns, code, **kwargs)
    buffer = io.BytesIO()
    _write_parquet(table, buffer)
    return EncodedRun(key, meta, buffer.getvalue())


class RunStore:
    """Parquet run files under ``root`` (default ``data/``), keyed by config and code.

    ``code`` is the code version the keys use, by default :func:`code_version` of the running
    package (computed once, when the store is opened).
    """

    def __init__(self, root: str | Path = DEFAULT_ROOT, code: str | None = None) -> None:
        self.root = Path(root)
        self.code_version = code if code is not None else code_version()

    def key_for(self, config: Mapping[str, Any]) -> str:
        """The run key of ``config`` with this store's code version."""
        return run_key(config_hash(config), self.code_version)

    def path_for(self, key: str) -> Path:
        """``<root>/<key>.parquet``."""
        if not key or any(c not in "0123456789abcdef" for c in key):
            raise StoreError(f"invalid run key {key!r}")
        return self.root / f"{key}.parquet"

    def get(self, config: Mapping[str, Any], chash: str | None = None) -> StoredRun | None:
        """The stored run of ``config`` with this code version, or None (a cache miss);
        ``chash`` its :func:`config_hash` if the caller has it already.

        The file's own config hash and code version must match; an unreadable or damaged file
        (checksum mismatch, see the module docstring) is a miss with a warning naming it, so the
        run is recomputed and the file replaced.
        """
        chash = chash if chash is not None else config_hash(config)
        path = self.path_for(run_key(chash, self.code_version))
        if not path.exists():
            return None
        try:
            with _open_run_file(path) as file:  # one open for the metadata and the columns
                meta = read_metadata(path, file)
                if (meta.get("config_hash") != chash
                        or meta.get("code_version") != self.code_version):
                    return None
                # every column: a damaged run is recomputed now
                table = verified_table(path, meta, file=file)
        except StoreError as e:
            warnings.warn(f"unreadable run file, recomputing it: {e}", stacklevel=2)
            return None
        # the run keeps the columns just verified: its data is not read a second time
        return StoredRun(path, meta, _table=table)

    def put_run(self, config: Mapping[str, Any], columns: Mapping[str, np.ndarray],
                status: str = "ok", reason: str = "", wall_time: float = float("nan"),
                label: str = "", facts: Mapping[str, Any] | None = None,
                chash: str | None = None) -> StoredRun:
        """Store one run atomically and return it (its metadata as written; its frame is read
        from the file, checksums verified, when first used: the runner does not read every
        run straight back).

        ``columns``: ``t`` (s) and any signals of :data:`SIGNALS`, 1-D and of equal length
        (converted to float64; NaN and inf are kept, e.g. for an unstable run). ``status`` one of
        :data:`STATUSES`, ``reason`` why if not "ok"; ``wall_time`` s spent computing the run;
        ``label`` a free name shown by :meth:`list_runs`; ``facts`` model quantities of the run
        its readers need (:class:`repro.loop.execute.RunOutcome`); ``chash`` the config's
        :func:`config_hash` if the caller has it already (not computed again).
        The file is what :func:`encode_run` makes (one implementation).
        """
        key, meta, table = run_table(config, columns, self.code_version, status=status,
                                     reason=reason, wall_time=wall_time, label=label,
                                     facts=facts, chash=chash)
        # the temporary file is hidden and ends in .tmp, so listings never see it
        path = atomic_write(self.path_for(key), lambda f: _write_parquet(table, f))
        return StoredRun(path, meta)  # read back and verified when first used

    def put_encoded(self, encoded: EncodedRun) -> StoredRun:
        """Store a run file another process encoded (:func:`encode_run`, e.g. a worker)
        atomically, as :meth:`put_run` stores one, and return it. Only its key, code version
        and status are checked here (the caller checks the key is the one it asked for)."""
        meta = encoded.metadata
        if meta.get("key") != encoded.key or meta.get("code_version") != self.code_version:
            raise StoreError(f"encoded run {encoded.key!r}: not of this store's code version "
                             f"{self.code_version[:12]}")
        status = meta.get("status")
        if status not in STATUSES or (status != "ok" and not meta.get("reason")):
            raise StoreError(f"encoded run {encoded.key!r}: bad status {status!r}")
        data = encoded.data
        path = atomic_write(self.path_for(encoded.key), lambda f: f.write(data))
        return StoredRun(path, meta)  # read back and verified when first used

    def put(self, config: Mapping[str, Any], columns: Mapping[str, np.ndarray],
            **kwargs: Any) -> Path:
        """:meth:`put_run`, returning the file's path."""
        path = self.put_run(config, columns, **kwargs).path
        assert path is not None
        return path

    def list_runs(self) -> list[RunSummary]:
        """Summaries of the complete runs under ``root``, oldest first (unreadable files are
        skipped with a warning; temporary files of interrupted writes are never listed)."""
        out = []
        if not self.root.is_dir():
            return out
        for path in sorted(self.root.glob("*.parquet")):
            if path.name.startswith("."):
                continue
            try:
                with _open_run_file(path) as file:
                    meta = read_metadata(path, file)
                    t = verified_table(path, meta, ["t"], file).column("t").to_numpy()
            except (StoreError, OSError, pa.ArrowException, KeyError) as e:
                warnings.warn(f"skipping unreadable run file {path}: {e}", stacklevel=2)
                continue
            out.append(RunSummary(key=meta.get("key", path.stem), path=path,
                                  label=meta.get("label", ""), status=meta.get("status", "?"),
                                  reason=meta.get("reason", ""),
                                  finished=meta.get("finished", ""),
                                  wall_time=float(meta.get("wall_time", float("nan"))),
                                  samples=len(t),
                                  duration=float(t[-1]) if len(t) else 0.0,
                                  config_hash=meta.get("config_hash", ""),
                                  current_code=meta.get("code_version") == self.code_version))
        out.sort(key=lambda r: (r.finished, r.key))
        return out


def _metadata_digest(meta: Mapping[str, Any]) -> str:
    """sha256 of the metadata's canonical JSON without the digest itself (the column digests
    and the rest of the ``checksum`` entry are covered too)."""
    body = dict(meta)
    if isinstance(body.get("checksum"), dict):
        body["checksum"] = {k: v for k, v in body["checksum"].items() if k != "metadata"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _column_digest(values: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(values, dtype="<f8").tobytes()).hexdigest()


def content_checksum(meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """The ``checksum`` metadata entry of a run: sha256 (hex) of each column's float64 values
    and of the other metadata entries (what exactly: :data:`CHECKSUM_COVERS`)."""
    checksum: dict[str, Any] = {
        "algorithm": "sha256", "covers": CHECKSUM_COVERS,
        "columns": {name: _column_digest(a) for name, a in arrays.items()}}
    checksum["metadata"] = _metadata_digest({**meta, "checksum": checksum})
    return checksum


@contextlib.contextmanager
def _open_run_file(path: Path) -> Iterator[pq.ParquetFile]:
    """The run file opened for reading (its footer parsed once, for the metadata and the
    columns); :class:`StoreError` naming it if it is not a readable Parquet file."""
    try:
        file = pq.ParquetFile(path)
    except Exception as e:  # noqa: BLE001 - a damaged file makes the decoder raise anything
        # (OSError, ArrowInvalid, UnicodeDecodeError, ... were seen in the bit-flip test)
        raise StoreError(f"{path}: not a readable Parquet file ({e})") from None
    try:
        yield file
    finally:
        file.close()


def read_metadata(path: str | Path, file: pq.ParquetFile | None = None) -> dict[str, Any]:
    """The provenance dict of a run file (without reading its data), its checksum verified
    (``file``: the file already open, see :func:`_open_run_file`)."""
    path = Path(path)
    try:
        raw = (file.schema_arrow if file is not None else pq.read_schema(path)).metadata or {}
    except Exception as e:  # noqa: BLE001 - a damaged file makes the decoder raise anything
        # (OSError, ArrowInvalid, UnicodeDecodeError, ... were seen in the bit-flip test)
        raise StoreError(f"{path}: not a readable Parquet file ({e})") from None
    if METADATA_KEY not in raw:
        raise StoreError(f"{path}: no '{METADATA_KEY.decode()}' metadata (not a run file)")
    try:
        meta = json.loads(raw[METADATA_KEY])
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise StoreError(f"{path}: corrupt run metadata ({e})") from None
    checksum = meta.get("checksum") if isinstance(meta, dict) else None
    if not isinstance(checksum, dict) or not isinstance(checksum.get("columns"), dict):
        raise StoreError(f"{path}: no content checksum (damaged, or stored by an older repro "
                         f"version: recompute it)")
    if checksum.get("metadata") != _metadata_digest(meta):
        raise StoreError(f"{path}: run metadata does not match its checksum (damaged file)")
    return meta


def check_key(path: str | Path, meta: Mapping[str, Any]) -> None:
    """:class:`StoreError` unless the run file ``path``, named by its key (``<key>.parquet``),
    holds that key's run: its metadata's key is the file's stem and is the key of its stored
    config hash and code version, and that hash is its config's (a file copied or renamed
    over another key's is never read as that run)."""
    path = Path(path)
    key = path.stem
    stored = meta.get("key")
    chash, code = meta.get("config_hash"), meta.get("code_version")
    if stored != key:
        raise StoreError(f"{path}: holds run {str(stored)[:20]!r}, not {key!r} (a file renamed "
                         f"or copied over another run's)")
    if (not isinstance(chash, str) or not isinstance(code, str)
            or run_key(chash, code) != key):
        raise StoreError(f"{path}: its config hash and code version do not make the key {key!r}")
    try:
        actual = config_hash(meta.get("config", {}))
    except StoreError:
        actual = ""
    if actual != chash:
        raise StoreError(f"{path}: its config does not match its config hash")


def verified_table(path: str | Path, meta: Mapping[str, Any],
                   columns: list[str] | None = None,
                   file: pq.ParquetFile | None = None) -> pa.Table:
    """The run file's ``columns`` (default: all it stored) as an Arrow table, each column checked
    against ``meta``'s checksum; :class:`StoreError` naming the file if unreadable or damaged
    (``file``: the file already open, see :func:`_open_run_file`)."""
    sums = meta["checksum"]["columns"]
    names = list(sums) if columns is None else list(columns)
    missing = [n for n in names if n not in sums]
    if missing:
        raise KeyError(f"{path}: the run has no column(s) {', '.join(missing)}")
    try:
        if file is not None:
            table = file.read(columns=names)
        else:
            with pq.ParquetFile(path) as opened:  # less work than pq.read_table's dataset
                table = opened.read(columns=names)
    except Exception as e:  # noqa: BLE001 - as in read_metadata
        raise StoreError(f"{path}: unreadable run data ({e})") from None
    if table.column_names != names:
        raise StoreError(f"{path}: columns {table.column_names} are not the stored {names} "
                         f"(damaged file)")
    for name in names:
        col = table.column(name)
        if (col.type != pa.float64() or col.null_count
                or _column_digest(col.to_numpy()) != sums[name]):
            raise StoreError(f"{path}: column {name!r} does not match its checksum "
                             f"(damaged file)")
    return table


def load(path: str | Path) -> tuple[pd.DataFrame, dict[str, Any]]:
    """A run's data (``t`` and one column per signal) and its provenance dict, verified."""
    with _open_run_file(Path(path)) as file:
        meta = read_metadata(path, file)
        return verified_table(path, meta, file=file).to_pandas(), meta
