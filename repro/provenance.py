"""Where a result comes from: the simulation code's version, the packages' versions, the commit.

:func:`code_version` hashes the packages whose code feeds a run (:data:`SIMULATION_PACKAGES`),
so the run store (:mod:`repro.runs.store`) and the design-time caches
(:mod:`repro.identify.signs`) recompute what a code change may have changed, and nothing else.
"""

from __future__ import annotations

import functools
import hashlib
import subprocess
from importlib import metadata as importlib_metadata
from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent
#: Packages whose versions are recorded.
PACKAGES = ("repro", "exudyn", "numpy", "scipy", "pandas", "pyarrow")

#: The packages whose code feeds a run: the model, the controllers and the closed loop (and, in
#: it, how a run's columns are made). Everything else (design-time identification, whose
#: results enter a run through its config; storage, studies, analysis, figures, the command
#: line) only builds configurations, whose changes change the config hash anyway, or reads
#: stored runs: editing it must not invalidate the store.
SIMULATION_PACKAGES = ("model", "control", "loop")


def simulation_files(packages: tuple[str, ...] = SIMULATION_PACKAGES,
                     package_dir: str | Path | None = None) -> list[Path]:
    """The ``.py`` files of ``packages`` (sub-packages of ``repro``, or of the copy of it at
    ``package_dir``), sorted."""
    root = Path(package_dir) if package_dir is not None else _PACKAGE_DIR
    return sorted(p for pkg in packages for p in (root / pkg).rglob("*.py"))


def code_version(packages: tuple[str, ...] = SIMULATION_PACKAGES,
                 package_dir: str | Path | None = None) -> str:
    """sha256 (hex) over the relative paths and contents of :func:`simulation_files`, so a
    change of the simulation code recomputes the runs and nothing else does. ``package_dir``:
    a copy of the package to hash instead of the running one (for tests)."""
    root = Path(package_dir) if package_dir is not None else _PACKAGE_DIR
    h = hashlib.sha256()
    for path in simulation_files(packages, root):
        rel = path.relative_to(root).as_posix()
        data = path.read_bytes()
        h.update(f"{rel}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def source_version() -> str:
    """sha256 (hex) over every ``.py`` file of the package (studies' caches: a study's own code
    decides its tables as much as the simulation's does); hashed once a process (every stage,
    design and measure asks for it, and one process runs one version of the code)."""
    h = hashlib.sha256()
    for path in sorted(_PACKAGE_DIR.rglob("*.py")):
        h.update(path.relative_to(_PACKAGE_DIR).as_posix().encode() + b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()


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
