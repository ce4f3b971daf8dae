"""The process a user's damper runs in (issue 23): ``python -m repro.control.damper_worker``.

Started by :class:`repro.control.contain.DamperProcess`, one per run (and one per check of a
damper class, :func:`repro.control.contain.probe_damper`). It talks to its parent in JSON lines
over the pipes it was started with, which it moves to private descriptors before any of the
user's code runs: descriptor 0 then reads ``/dev/null`` and 1 and 2 both write to the capture
file the parent gave as stderr, so whatever the damper prints (from Python or from C) never
reaches the command's own output or the protocol. JSON, not pickle, so that nothing the damper
sends back can execute code in the parent; floats cross it by ``repr``, exactly.

Requests (one JSON object a line) and their answers (``{"ok": true, ...}`` or
``{"ok": false, "error": "<one line>"}``; anything the user's code raises, ``SystemExit`` and
``KeyboardInterrupt`` included, is such an error, never the end of this process)::

    {"op": "load", "name": "/abs/file.py:Class" | "module:Class", "sys_path": [...]}
        -> uses_sign_matrix, description, title, source_file, sha256, tunables, keywords
    {"op": "build", "params": {...}, "sample_time": Ts, "sign_matrix": [[...]] | null}
    {"op": "reset"}
    {"op": "step", "t": t, "m": [theta(6), theta_dot(6), delta(3), delta_dot(3)],
     "r": [theta(6), theta_dot(6), theta_ddot(6)]}   -> u (6 floats), state {name: float}

The step's inputs are fresh arrays marked read-only (``flags.writeable = False``): the loop's
own arrays never reach the damper, and a damper that writes into its inputs fails with
numpy's error. Its torque must be six finite real numbers, its state a dict of real numbers.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import math
import os
import signal
import sys
import threading
import time
import types
from pathlib import Path
from typing import Any

#: s between checks that the parent process is still alive.
PARENT_POLL = 0.5
#: The keywords every damper class is built with (the op "build" below); a ``damper_args``
#: entry or a tunable cannot be one of them.
BUILD_KEYWORDS = ("params", "sample_time", "sign_matrix", "reference")
#: Decades a declared tunable's range may span: 10, as the command line's swept gains
#: (repro.cli_common.MIN_RANGE_GAIN to MAX_GAIN). The built-ins span at most 5 (lqr.rho, 0.01
#: to 1000); at the contest's finest 20 points a decade 10 decades are 201 grid values a
#: tunable, and a range of [1e-300, 1e300] (12,000 values at 20 a decade) is a typo.
MAX_TUNABLE_DECADES = 10.0


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def _split(name: str) -> tuple[str, str, bool]:
    where, _, cls = name.rpartition(":")
    return where, cls, where.endswith(".py") or "/" in where or "\\" in where


class _Failure(Exception):
    """A mistake of the damper's, reported to the parent in one line."""


def _load(name: str, sys_path: list[str]) -> tuple[type, dict[str, Any]]:
    where, cls_name, is_file = _split(name)
    sha = None
    if is_file:
        path = Path(where)
        try:
            code = path.read_bytes()
        except OSError as e:
            raise _Failure(f"{path}: cannot read the damper's file ({e.strerror or e})"
                           ) from None
        sha = hashlib.sha256(code).hexdigest()
        module = types.ModuleType(f"repro_user_damper_{sha[:16]}")
        module.__file__ = str(path)
        sys.modules[module.__name__] = module  # dataclasses and pickling look the module up
        sys.path.insert(0, str(path.parent))  # as when a script runs: its folder importable
        try:
            exec(compile(code, str(path), "exec"), module.__dict__)  # noqa: S102 - the user's
        except BaseException as e:  # noqa: BLE001 - SystemExit at import too
            raise _Failure(f"{path}: does not import ({_one_line(e)})") from None
        source = str(path)
    else:
        sys.path[:] = [*sys_path, *[p for p in sys.path if p not in sys_path]]
        try:
            module = importlib.import_module(where)
        except BaseException as e:  # noqa: BLE001
            raise _Failure(f"damper {name!r}: module {where!r} does not import "
                           f"({_one_line(e)})") from None
        source = getattr(module, "__file__", None)
        if source is not None:
            try:
                sha = hashlib.sha256(Path(source).read_bytes()).hexdigest()
            except OSError as e:
                raise _Failure(f"damper {name!r}: cannot read {source} ({e.strerror or e})"
                               ) from None
            source = str(Path(source).resolve())
    cls = getattr(module, cls_name, None)
    if not isinstance(cls, type):
        raise _Failure(f"damper {name!r}: {where} defines no class {cls_name!r}")
    missing = [m for m in ("reset", "step", "state") if not callable(getattr(cls, m, None))]
    if missing:
        raise _Failure(f"damper {name!r}: class {cls_name} has no method {', '.join(missing)} "
                       f"(a damper needs reset, step, state)")
    uses = getattr(cls, "uses_sign_matrix", True)
    if not isinstance(uses, bool):
        raise _Failure(f"damper {name!r}: {cls_name}.uses_sign_matrix must be True or False")
    doc = str(cls.__doc__ or "").strip().splitlines()
    keywords = _constructor_keywords(cls, name)
    title = getattr(cls, "name", None)  # what people call it: a one-line string, or none
    title = " ".join(title.split()) if isinstance(title, str) else ""
    return cls, {"uses_sign_matrix": uses,
                 "description": doc[0] if doc else f"user damper {cls_name}",
                 "title": title or cls_name,
                 "source_file": source, "sha256": sha,
                 "tunables": _declared_tunables(cls, name, keywords),
                 "keywords": keywords}


def _constructor_keywords(cls: type, name: str) -> list[str] | None:
    """The keyword arguments ``cls(...)`` takes besides :data:`BUILD_KEYWORDS` (sorted), or
    None if it takes any (``**kwargs``) or its signature cannot be read; :class:`_Failure` if
    it cannot take the build keywords themselves (every run would fail at construction)."""
    import inspect

    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):  # a C extension's class: found out when built
        return None
    params = sig.parameters.values()
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return None
    by_keyword = {p.name for p in params if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD,
                                                       inspect.Parameter.KEYWORD_ONLY)}
    missing = [k for k in BUILD_KEYWORDS if k not in by_keyword]
    if missing:
        raise _Failure(f"damper {name!r}: {cls.__name__}({sig}) cannot take the keyword "
                       f"argument{'s' if len(missing) > 1 else ''} {', '.join(missing)} it is "
                       f"built with ({', '.join(BUILD_KEYWORDS)}, then its damper_args)")
    return sorted(by_keyword - set(BUILD_KEYWORDS))


def _declared_tunables(cls: type, name: str,
                       keywords: list[str] | None = None) -> dict[str, dict[str, Any]]:
    """The class's ``tunables``: keyword -> {"range": [low, high], "unit": str, "zero": bool,
    "why": str} (what the contest tunes it over, on a log grid), checked to plain JSON values:
    a keyword the constructor takes (``keywords``, None: any) and not a build keyword, a range
    of two finite numbers (not booleans) with 0 < low <= high spanning at most
    :data:`MAX_TUNABLE_DECADES` decades."""
    raw = getattr(cls, "tunables", {}) or {}
    if not isinstance(raw, dict):
        raise _Failure(f"damper {name!r}: tunables must be a dict of keyword -> "
                       f"{{'range': [low, high], 'unit': ..., 'why': ...}}")
    out = {}
    for key, entry in raw.items():
        rng = entry.get("range") if isinstance(entry, dict) else None
        if (not isinstance(key, str) or not key.isidentifier()
                or not isinstance(rng, list | tuple) or len(rng) != 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool)
                           for v in rng)):
            raise _Failure(f"damper {name!r}: tunables[{key!r}] needs a keyword name and "
                           f"'range': [low, high] of two numbers with 0 < low <= high")
        low, high = _finite_range(rng, f"damper {name!r}: tunables[{key!r}]")
        if key in BUILD_KEYWORDS or (keywords is not None and key not in keywords):
            taken = ", ".join(keywords or []) or "none besides the build keywords"
            raise _Failure(f"damper {name!r}: tunables[{key!r}]: {cls.__name__}'s constructor "
                           f"does not take {key!r} as a damper argument (it takes: {taken})")
        out[key] = {"range": [low, high],
                    "unit": str(entry.get("unit", "-")), "zero": bool(entry.get("zero", False)),
                    "why": str(entry.get("why", ""))}
    return out


def _finite_range(rng: Any, where: str) -> tuple[float, float]:
    """A tunable's ``[low, high]`` as floats: finite, 0 < low <= high (it is log-spaced), at
    most :data:`MAX_TUNABLE_DECADES` decades; :class:`_Failure` naming ``where`` otherwise."""
    try:
        low, high = float(rng[0]), float(rng[1])
    except OverflowError:  # an integer beyond float's range
        low = high = math.inf
    if not (math.isfinite(low) and math.isfinite(high)):
        raise _Failure(f"{where}: 'range' must be finite numbers, got [{rng[0]!r:.30}, "
                       f"{rng[1]!r:.30}]")
    if not 0 < low <= high:
        raise _Failure(f"{where}: 'range' needs 0 < low <= high (a log-spaced grid), got "
                       f"[{low:g}, {high:g}]")
    decades = math.log10(high) - math.log10(low)  # high / low may overflow
    if decades > MAX_TUNABLE_DECADES:
        raise _Failure(f"{where}: 'range' [{low:g}, {high:g}] spans {decades:.3g} decades, "
                       f"more than {MAX_TUNABLE_DECADES:g}")
    return low, high


def _read_only(values: list[float]) -> Any:
    import numpy as np

    a = np.array(values, dtype=float)
    a.flags.writeable = False
    return a


def checked_torque(u: Any, t: float) -> list[float]:
    """The damper's torque as six finite real floats, else :class:`_Failure` with the reason
    (the messages of :func:`repro.loop.simulate._damper_output`, plus complex numbers)."""
    import numpy as np

    try:
        a = np.asarray(u)
    except Exception:  # noqa: BLE001 - whatever the object is, it is not a torque
        a = None
    if a is not None and a.dtype.kind == "c":
        raise _Failure(f"damper step returned complex torques at t = {t:.4f} s, expected "
                       f"real N m")
    if a is None or a.dtype.kind not in "biuf":
        raise _Failure(f"damper step returned {type(u).__name__} at t = {t:.4f} s, "
                       f"expected an array (6,) of N m")
    if a.shape != (6,):
        raise _Failure(f"damper step returned shape {a.shape} at t = {t:.4f} s, "
                       f"expected (6,) N m")
    values = [float(v) for v in a.astype(float)]
    if not all(map(math.isfinite, values)):
        raise _Failure(f"damper step returned a non-finite torque at t = {t:.4f} s: {values}")
    return values


def _checked_state(state: Any) -> dict[str, float]:
    if not isinstance(state, dict):
        raise _Failure(f"damper state() returned {type(state).__name__}, expected a dict of "
                       f"numbers")
    out = {}
    for k, v in state.items():
        if isinstance(v, complex) or getattr(getattr(v, "dtype", None), "kind", "") == "c":
            raise _Failure(f"damper state() entry {k!r} is complex")
        try:
            out[str(k)] = float(v)
        except (TypeError, ValueError):
            raise _Failure(f"damper state() entry {k!r} is {type(v).__name__}, expected a "
                           f"number") from None
    return out


class _Session:
    def __init__(self) -> None:
        self.cls: type | None = None
        self.damper: Any = None
        self.name = ""

    def handle(self, req: dict[str, Any]) -> dict[str, Any]:
        op = req.get("op")
        if op == "load":
            self.name = req["name"]
            self.cls, info = _load(self.name, list(req.get("sys_path", [])))
            return info
        if op == "build":
            import numpy as np

            from repro.control.deflection import DeflectionReference
            from repro.model.params import load_params_from_dict

            params = load_params_from_dict(req["params"])
            ts = float(req["sample_time"])
            signs = req.get("sign_matrix")
            uses = getattr(self.cls, "uses_sign_matrix", True)
            if uses and signs is None:
                raise _Failure(f"damper {self.name!r} needs the sign matrix of eq. 14 "
                               f"(repro.identify.signs.SignMatrices resolves it)")
            signs = np.array(signs, dtype=float) if uses else None
            if signs is not None and signs.shape != (6, 6):
                raise _Failure(f"sign matrix must be 6x6, got {signs.shape}")
            reference = DeflectionReference.from_params(params.damper, ts)
            self.damper = self.cls(params=params, sample_time=ts, sign_matrix=signs,
                                   reference=reference, **dict(req.get("kwargs") or {}))
            return {}
        if op == "reset":
            self.damper.reset()
            return {}
        if op == "step":
            from repro.model.signals import Reference, SampledMeasurement

            t = float(req["t"])
            m, r = req["m"], req["r"]
            meas = SampledMeasurement(t, _read_only(m[0:6]), _read_only(m[6:12]),
                                      _read_only(m[12:15]), _read_only(m[15:18]))
            ref = Reference(_read_only(r[0:6]), _read_only(r[6:12]), _read_only(r[12:18]))
            u = checked_torque(self.damper.step(meas, ref), t)
            return {"u": u, "state": _checked_state(self.damper.state())}
        raise _Failure(f"unknown request {op!r}")


def _watch_parent(parent: int) -> None:
    def watch() -> None:
        while True:
            time.sleep(PARENT_POLL)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="repro-parent-watchdog", daemon=True).start()


def main() -> None:
    # the protocol's pipes to private descriptors; 0 from /dev/null, 1 to the capture file (2)
    proto_in = os.fdopen(os.dup(0), "rb", buffering=0)
    proto_out = os.fdopen(os.dup(1), "wb", buffering=0)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    os.dup2(2, 1)
    sys.stdin = open(os.devnull)  # noqa: SIM115 - for the process's life
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and ends us
    parent = int(os.environ.get("REPRO_DAMPER_PARENT", os.getppid()))
    _watch_parent(parent)
    session = _Session()
    buffer = b""
    while True:
        while b"\n" not in buffer:
            chunk = proto_in.read(1 << 16)
            if not chunk:
                os._exit(0)  # the parent closed the pipe: done
            buffer += chunk
        line, buffer = buffer.split(b"\n", 1)
        req: dict[str, Any] = {}
        try:
            req = json.loads(line)
            answer = {"ok": True, **session.handle(req)}
        except _Failure as e:
            answer = {"ok": False, "error": str(e)}
        except BaseException as e:  # noqa: BLE001 - SystemExit, KeyboardInterrupt: the run's
            answer = {"ok": False, "error": f"damper {req.get('op', '?')} raised "
                                            f"{_one_line(e)}"}
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except BaseException:  # noqa: BLE001, S110 - the damper may have closed them
            pass
        try:
            data = json.dumps(answer).encode() + b"\n"
        except (TypeError, ValueError) as e:
            data = json.dumps({"ok": False, "error": f"unsendable answer ({e})"}).encode() + b"\n"
        proto_out.write(data)


if __name__ == "__main__":
    main()
