"""Atomic file writes: a reader sees the old file or the new one, never half of either.

A write goes to a hidden temporary file beside its target, named
``.<target name>.<pid>@<host>.<8 hex>.tmp`` (the writer's process id and host name), and is
renamed over the target when complete. A writer killed mid-write leaves its temporary file
behind; :func:`remove_stale_tmp` (called after a write, at most once a second per directory and
process, and by ``make clean``) removes such files once they are certainly abandoned, never a
live writer's (see :func:`is_stale_tmp`).
"""

from __future__ import annotations

import errno
import os
import re
import secrets
import socket
import stat
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import BinaryIO

#: s. A temporary file older than this is stale whoever wrote it: no write of this package takes
#: more than seconds (a run file is a few MB at most), so an hour is a wide margin for a slow or
#: network disk and for a writer on another host (whose process this host cannot see), while a
#: crash's leftovers still go within the hour.
STALE_TMP_AGE = 3600.0
#: s. A temporary file whose writer (same host) is no longer running is stale once it is this old:
#: the writer's pid is in the name, so a dead pid means nobody will rename the file; the few
#: seconds only keep clear of clock and file-system timestamp granularity.
DEAD_WRITER_AGE = 2.0

#: s between two sweeps of a directory for stale temporary files after writes into it (per
#: process). A sweep reads the whole directory (1.6 ms for a store of 5000 runs, more than the
#: write of a run itself), and a dead writer's file is stale only DEAD_WRITER_AGE after it was
#: last written: sweeping more often than this removes nothing sooner.
SWEEP_INTERVAL = DEAD_WRITER_AGE / 2
#: when this process last swept a directory (time.monotonic(), by directory)
_last_sweep: dict[str, float] = {}

#: Our temporary files (not anyone else's .tmp files): target, pid, optional host, token.
_TMP_NAME = re.compile(r"^\.(?P<target>.+)\.(?P<pid>\d+)(?:@(?P<host>[A-Za-z0-9-]+))?"
                       r"\.(?P<token>[0-9a-f]{8})\.tmp$")


def host_name() -> str:
    """This host's name as it appears in temporary file names (letters, digits, -)."""
    return re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname())[:63] or "unknown"


_host = host_name  # the name tests and older callers use


def pid_running(pid: int) -> bool:
    """Whether a process ``pid`` exists on this host (another user's counts as running)."""
    if pid <= 0:
        return True  # not a real writer's pid: leave the decision to the file's age
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # PermissionError: it exists, owned by someone else
        return True
    return True


def is_stale_tmp(path: Path, now: float | None = None) -> bool:
    """Whether ``path`` is an abandoned temporary file of :func:`atomic_write`.

    Stale if it is older than :data:`STALE_TMP_AGE`, or if it was written on this host by a
    process that no longer runs and is older than :data:`DEAD_WRITER_AGE`. A file named without a
    host (written before host names were recorded) counts as this host's. A reused pid only
    delays the removal to the age limit; a live writer's file is never stale before it.
    """
    m = _TMP_NAME.match(path.name)
    if m is None:
        return False
    try:
        age = (time.time() if now is None else now) - path.stat().st_mtime
    except FileNotFoundError:
        return False
    if age > STALE_TMP_AGE:
        return True
    local = m.group("host") in (None, host_name())
    return local and age > DEAD_WRITER_AGE and not pid_running(int(m.group("pid")))


def remove_stale_tmp(directory: str | Path) -> list[Path]:
    """Remove the stale temporary files (:func:`is_stale_tmp`) in ``directory``; returns them."""
    removed = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        if not (entry.name.startswith(".") and entry.name.endswith(".tmp")):
            continue
        path = Path(entry.path)
        if is_stale_tmp(path):
            try:
                path.unlink()
            except OSError:
                continue  # removed meanwhile by another cleaner, or not ours to remove
            removed.append(path)
    return removed


def _sweep_after_write(directory: Path) -> None:
    """:func:`remove_stale_tmp` on ``directory`` unless this process swept it less than
    :data:`SWEEP_INTERVAL` ago."""
    now = time.monotonic()
    key = os.fspath(directory)
    last = _last_sweep.get(key)
    if last is not None and now - last < SWEEP_INTERVAL:
        return
    _last_sweep[key] = now
    remove_stale_tmp(directory)


def fsync_dir(directory: Path) -> None:
    """Make a rename in ``directory`` durable (POSIX); a no-op where that is impossible."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def is_read_only(path: str | Path) -> bool:
    """True if ``path`` exists and is read-only: no write permission bit set (what ``chmod
    a-w`` does; checked on the bits, so also for root, whom ``os.access`` always lets write),
    or not writable by this process."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return not mode & 0o222 or not os.access(path, os.W_OK)


#: bytes. The largest file a writer reads before rewriting it (``repro glossary --write``'s
#: README.md, the ``--write`` of ``repro trajectories`` / ``resonance``'s parameter file):
#: those are hand-edited text files of tens of kB (README.md 60 kB, base.toml 30 kB), so 4 MiB
#: is over 60 times the largest, and reading that much takes milliseconds; anything larger is
#: not such a file (a device, a log, a data file named by mistake) and is refused before it
#: is read, never read to its end.
MAX_REWRITE_BYTES = 4 * 2**20

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO"),
          (stat.S_ISSOCK, "a socket"))


def _kind(mode: int) -> str:
    """What a non-regular file is, in words (``stat`` mode)."""
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def write_target(path: str | Path) -> Path:
    """The file a write to ``path`` replaces: ``path`` itself, or, for a symbolic link (or a
    path through linked folders), the link's final target, written through so that the link
    stays a link. Raises ``OSError`` naming ``path`` (before anything is computed or written)
    if the target exists and is not a regular file (a device such as ``/dev/full``, a FIFO, a
    directory, a socket) or is a link to nothing: a rename over a device node would replace
    the device itself, and a link to nothing says nothing certain about where to write."""
    path = Path(path)
    target = Path(os.path.realpath(path))
    same = target == Path(os.path.abspath(path))  # no link on the way: keep the path as given
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        if path.is_symlink():
            raise OSError(errno.ENOENT, f"a symbolic link to a missing file ({target}): "
                                        "not written", str(path)) from None
        return path if same else target
    except OSError as e:  # e.g. a file where a folder of the path should be
        raise OSError(e.errno, e.strerror, str(path)) from None
    if not stat.S_ISREG(mode):
        raise OSError(errno.EINVAL, f"{_kind(mode)}, not a regular file: not written",
                      str(path))
    return path if same else target


def read_for_rewrite(path: str | Path, max_bytes: int = MAX_REWRITE_BYTES) -> str:
    """The UTF-8 text of a file a writer rewrites (e.g. README.md's generated block), read
    only if it is a regular file (links followed) of at most ``max_bytes``
    (:data:`MAX_REWRITE_BYTES`); else ``OSError`` naming ``path``, with nothing read. The
    check is on the opened file itself (``fstat``), so a file swapped meanwhile is caught."""
    path = Path(path)
    write_target(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # a FIFO swapped in: no hang
    except OSError as e:
        raise OSError(e.errno, e.strerror, str(path)) from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise OSError(errno.EINVAL, f"{_kind(st.st_mode)}, not a regular file: not read",
                          str(path))
        if st.st_size > max_bytes:
            raise OSError(errno.EFBIG, f"{st.st_size} bytes, more than the {max_bytes} a "
                                       "rewritten file may have: not read", str(path))
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:  # grew while read
        raise OSError(errno.EFBIG, f"more than the {max_bytes} bytes a rewritten file may "
                                   "have: not read", str(path))
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise OSError(errno.EINVAL, f"not UTF-8 text (byte at offset {e.start})",
                      str(path)) from None


def check_writable_dir(path: str | Path) -> Path:
    """Check, before any work, that files can be written into the folder ``path`` (made on
    the first write if missing): its nearest existing folder must be a folder, not read-only
    by its mode bits (:func:`is_read_only`: ``chmod a-w``, which does not stop root), and
    take a new file: a hidden probe file (named as :func:`atomic_write`'s temporary files, so
    a killed probe's is swept as stale) is created and removed, which a read-only file
    system or a folder this user may not write refuses, also for root. Raises ``OSError``
    naming ``path``; returns it. Not checked: free space (a probe needs none)."""
    path = Path(path)
    existing = path
    while not os.path.lexists(existing) and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, f"{existing} is not a folder", str(path))
    if is_read_only(existing):
        raise PermissionError(errno.EACCES, f"cannot write into {existing} (read-only)",
                              str(path))
    probe = existing / f".write-probe.{os.getpid()}@{host_name()}.{secrets.token_hex(4)}.tmp"
    try:
        with open(probe, "xb"):
            pass
        os.unlink(probe)
    except OSError as e:
        raise type(e)(e.errno, f"cannot write into {existing} ({e.strerror or e})",
                      str(path)) from None
    return path


def atomic_write(path: str | Path, write: Callable[[BinaryIO], None], *,
                 refuse_read_only: bool = False) -> Path:
    """Call ``write(f)`` on a new hidden temporary file beside ``path``, flush and fsync it, then
    rename it over ``path`` (atomic on POSIX). On any error, or if the process is killed, no
    partial file is ever at ``path``; an interrupted write leaves only a hidden ``.tmp`` file,
    removed as stale by a later write in the same directory (:func:`remove_stale_tmp`; a
    process sweeps a directory at most every :data:`SWEEP_INTERVAL` s).

    The target is checked first (:func:`write_target`): a symbolic link is written through
    (its final target is replaced, the link kept), anything but a regular file or nothing
    (a device such as ``/dev/full``, a FIFO, a directory, a dangling link) is refused.

    An ``OSError`` (read-only directory, full disk, ...) is re-raised naming ``path``. With
    ``refuse_read_only``, a read-only ``path`` (:func:`is_read_only`) is a ``PermissionError``
    naming it and is left as it is (a rename would replace it regardless of its mode: for a
    file a user edits, such as ``base.toml``, a read-only mode means "do not change").

    The temporary file is opened with "xb", not by ``tempfile.mkstemp`` (whose files are
    private), so a new file gets the umask's permissions like any other file; a file that
    replaces one keeps that one's permission bits (as an editor's save does).
    """
    path = write_target(path)
    if refuse_read_only and is_read_only(path):
        raise PermissionError(errno.EACCES, "read-only file, not rewritten", str(path))
    tmp = path.parent / f".{path.name}.{os.getpid()}@{host_name()}.{secrets.token_hex(4)}.tmp"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "xb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        try:
            mode: int | None = stat.S_IMODE(os.stat(path).st_mode)
        except FileNotFoundError:
            mode = None
        if mode is not None:
            os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException as e:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass  # e.g. a read-only directory, where the file was never created
        if isinstance(e, OSError):  # a full disk, a read-only store: name the target, not tmp
            raise type(e)(e.errno, e.strerror, str(path)) from e
        raise
    fsync_dir(path.parent)
    _sweep_after_write(path.parent)
    return path


def atomic_write_bytes(path: str | Path, data: bytes, *, refuse_read_only: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write(path, lambda f: f.write(data), refuse_read_only=refuse_read_only)


def atomic_write_text(path: str | Path, text: str, *, refuse_read_only: bool = False) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write_bytes(path, text.encode(), refuse_read_only=refuse_read_only)


def main(directories: Iterable[str]) -> int:
    """``python -m repro.fileio DIR...`` (``make clean``): remove stale temporary files."""
    for directory in directories:
        for path in remove_stale_tmp(directory):
            print(f"removed stale temporary file {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
