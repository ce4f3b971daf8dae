"""The run store: one Parquet file per closed-loop run, with provenance, keyed for caching.

A run is stored as ``<root>/<key>.parquet`` with a time column ``t`` and one float64 column per
signal of :data:`SIGNALS` (the one place listing signal names and units). Reading it needs
nothing but ``pandas.read_parquet(path)``. The Parquet schema metadata holds, under the key
``repro`` as JSON (see :func:`load`): the full resolved config, its hash, the code version, the
run status ("ok" / "unstable" / "failed") with its reason and time, the wall time, package
versions and the git commit; every column also carries its unit in its field metadata.

Caching: the key combines :func:`config_hash` (the config's content) with :func:`code_version`
(the content of the package's source files), so an identical request finds the stored run and
a changed config or changed code does not. Writes are atomic: the file is written under a
temporary name in the same directory, flushed to disk and renamed over the final name
(``os.replace``), so a reader never sees a half-written run, even if the writer is killed.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import subprocess
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from repro.fileio import atomic_write

#: Default data directory (relative to the working directory).
DEFAULT_ROOT = Path("data")
#: Schema-metadata key of the run's provenance (JSON).
METADATA_KEY = b"repro"
#: Version of the file layout below; bump on incompatible changes.
FORMAT_VERSION = 1
#: Allowed run statuses.
STATUSES = ("ok", "unstable", "failed")
#: Packages whose versions are recorded.
PACKAGES = ("repro", "exudyn", "numpy", "scipy", "pandas", "pyarrow")

_PACKAGE_DIR = Path(__file__).resolve().parent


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
    """JSON-ready copy: numpy arrays to lists, numpy scalars to Python, tuples to lists."""
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"{where}: keys must be strings, got {k!r}")
            out[k] = _plain(v, f"{where}.{k}")
        return out
    if isinstance(value, np.ndarray):
        return _plain(value.tolist(), where)
    if isinstance(value, list | tuple):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, np.generic):
        return _plain(value.item(), where)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{where}: {value} is not a finite number")
        return value
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{where}: cannot store a {type(value).__name__} in a config")


def canonical_json(config: Mapping[str, Any]) -> str:
    """The config as canonical JSON: sorted keys, no spaces, floats by ``repr`` (exact: the
    shortest string that reads back to the same double)."""
    return json.dumps(_plain(config), sort_keys=True, separators=(",", ":"), allow_nan=False,
                      ensure_ascii=True)


def config_hash(config: Mapping[str, Any]) -> str:
    """sha256 (hex) of :func:`canonical_json`. Note 1 and 1.0 differ, as do 0.0 and -0.0."""
    return hashlib.sha256(canonical_json(config).encode()).hexdigest()


#: Modules that only read stored runs (plotting, analysis, reporting, the command line) or
#: only build configurations (whose changes change the config hash anyway): editing them must
#: not invalidate the store. Everything else (a new module too) counts as simulation code.
_NOT_SIMULATION = frozenset({"figures", "metrics.py", "claims.py", "report.py", "compare.py",
                             "figure_gates.py", "cli.py", "cli_studies.py", "cli_common.py",
                             "plot_placement.py",
                             "plot_signs.py", "bench.py", "study_cache.py", "sweep.py",
                             "montecarlo.py", "sensitivity.py", "executors.py",
                             "scene.py", "cli_animate.py"})


def code_version() -> str:
    """sha256 (hex) over the relative paths and contents of the package's simulation ``.py``
    files, so a change of the simulation code recomputes the runs; the modules in
    :data:`_NOT_SIMULATION` never feed a run and are left out."""
    h = hashlib.sha256()
    files = sorted(p for p in _PACKAGE_DIR.rglob("*.py")
                   if p.relative_to(_PACKAGE_DIR).parts[0] not in _NOT_SIMULATION)
    for path in files:
        rel = path.relative_to(_PACKAGE_DIR).as_posix()
        data = path.read_bytes()
        h.update(f"{rel}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()


def run_key(config_hash_: str, code_version_: str) -> str:
    """The run's key (and file stem): 20 hex digits of sha256(config hash, code version)."""
    return hashlib.sha256(f"{config_hash_}:{code_version_}".encode()).hexdigest()[:20]


# ---------------------------------------------------------------------------------------------
# Provenance
# ---------------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=1)
def package_versions() -> dict[str, str]:
    """Installed versions of :data:`PACKAGES` ("not installed" where missing)."""
    out = {}
    for name in PACKAGES:
        try:
            out[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


@functools.lru_cache(maxsize=1)
def git_commit() -> str:
    """``git rev-parse HEAD`` of the package's repository (suffix "-dirty" if tracked files
    differ from it), or "unknown"."""
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=_PACKAGE_DIR, text=True,
                                capture_output=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=_PACKAGE_DIR, text=True, capture_output=True, timeout=10,
                               check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{commit}-dirty" if dirty else (commit or "unknown")


# ---------------------------------------------------------------------------------------------
# The store
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class StoredRun:
    """A run found in the store: its file and provenance; :meth:`frame` reads the data."""

    path: Path
    metadata: dict[str, Any]

    @property
    def key(self) -> str:
        return self.metadata["key"]

    @property
    def status(self) -> str:
        return self.metadata["status"]

    def frame(self) -> pd.DataFrame:
        """The run's columns (``t`` and the signals), as stored."""
        return pd.read_parquet(self.path)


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
    """Write ``table`` to the open file ``f`` (a seam for the interrupted-write test)."""
    pq.write_table(table, f, compression="zstd")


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

    def get(self, config: Mapping[str, Any]) -> StoredRun | None:
        """The stored run of ``config`` with this code version, or None (a cache miss).

        The file's own config hash and code version must match; an unreadable file is a miss
        (with a warning), so the run is recomputed and the file replaced.
        """
        chash = config_hash(config)
        path = self.path_for(run_key(chash, self.code_version))
        if not path.exists():
            return None
        try:
            meta = read_metadata(path)
        except StoreError as e:
            warnings.warn(f"ignoring unreadable run file: {e}", stacklevel=2)
            return None
        if meta.get("config_hash") != chash or meta.get("code_version") != self.code_version:
            return None
        return StoredRun(path, meta)

    def put(self, config: Mapping[str, Any], columns: Mapping[str, np.ndarray],
            status: str = "ok", reason: str = "", wall_time: float = float("nan"),
            label: str = "") -> Path:
        """Store one run atomically and return its path.

        ``columns``: ``t`` (s) and any signals of :data:`SIGNALS`, 1-D and of equal length
        (converted to float64; NaN and inf are kept, e.g. for an unstable run). ``status`` one of
        :data:`STATUSES`, ``reason`` why if not "ok"; ``wall_time`` s spent computing the run;
        ``label`` a free name shown by :meth:`list_runs`.
        """
        if status not in STATUSES:
            raise StoreError(f"status must be one of {', '.join(STATUSES)}, got {status!r}")
        if status != "ok" and not reason:
            raise StoreError(f"a run with status {status!r} needs a reason")
        unknown = sorted(set(columns) - set(SIGNALS))
        if unknown:
            raise StoreError(f"unknown column(s) {', '.join(unknown)} (the known signals are "
                             f"listed in repro.store.SIGNALS)")
        if "t" not in columns:
            raise StoreError("a run needs a time column 't'")
        arrays = {}
        for name in SIGNALS:  # file order = SIGNALS order, whatever the caller's order
            if name not in columns:
                continue
            arr = np.asarray(columns[name], dtype=np.float64)
            if arr.ndim != 1:
                raise StoreError(f"column {name!r}: expected a 1-D array, got shape {arr.shape}")
            arrays[name] = arr
        lengths = {len(a) for a in arrays.values()}
        if len(lengths) != 1:
            raise StoreError(f"columns differ in length: "
                             f"{ {n: len(a) for n, a in arrays.items()} }")
        chash = config_hash(config)
        key = run_key(chash, self.code_version)
        meta = {
            "format": FORMAT_VERSION,
            "key": key,
            "label": label,
            "config": _plain(config),
            "config_hash": chash,
            "code_version": self.code_version,
            "status": status,
            "reason": reason,
            "finished": datetime.now(UTC).isoformat(timespec="seconds"),
            "wall_time": float(wall_time),
            "versions": package_versions(),
            "git_commit": git_commit(),
            "units": {n: SIGNALS[n] for n in arrays},
        }
        fields = [pa.field(n, pa.float64(), metadata={b"unit": SIGNALS[n].encode(),
                                                      b"doc": SIGNAL_DOCS[n].encode()})
                  for n in arrays]
        schema = pa.schema(fields, metadata={METADATA_KEY: json.dumps(meta).encode()})
        table = pa.Table.from_arrays([pa.array(a) for a in arrays.values()], schema=schema)
        # the temporary file is hidden and ends in .tmp, so listings never see it
        return atomic_write(self.path_for(key), lambda f: _write_parquet(table, f))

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
                meta = read_metadata(path)
                t = pq.read_table(path, columns=["t"]).column("t").to_numpy()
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


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The provenance dict of a run file (without reading its data)."""
    path = Path(path)
    try:
        raw = pq.read_schema(path).metadata or {}
    except (OSError, pa.ArrowException) as e:
        raise StoreError(f"{path}: not a readable Parquet file ({e})") from None
    if METADATA_KEY not in raw:
        raise StoreError(f"{path}: no '{METADATA_KEY.decode()}' metadata (not a run file)")
    try:
        return json.loads(raw[METADATA_KEY])
    except json.JSONDecodeError as e:
        raise StoreError(f"{path}: corrupt run metadata ({e})") from None


def load(path: str | Path) -> tuple[pd.DataFrame, dict[str, Any]]:
    """A run's data (``t`` and one column per signal) and its provenance dict."""
    meta = read_metadata(path)
    return pd.read_parquet(path), meta
