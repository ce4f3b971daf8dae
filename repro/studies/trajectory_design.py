"""The experiments' move durations designed from the arm's limits (issue 12 section 2):
``repro trajectories --design``.

Rule: T1-fast is the shortest move of the chosen profile (``trajectories.profile``) whose peak
|torque| on joints 2 and 3 stays within ``trajectories.design_torque_fraction`` of their limits
(``arm.torque_limit``), for this and every longer move; T1-slow is ``slow_factor`` times it; T2's
traversal time follows the same rule as T1-fast. The torque is the fixed-base inverse dynamics
of the nominal arm (:func:`repro.model.puma.inverse_dynamics` on ``ArmModel.from_params``: the
links, the motors' armature, viscous and, switched on here, the regularised Coulomb friction:
what the motors must deliver to follow the motion exactly). The platform is not included: its
motion is the response the experiments measure (millimetres of deflection), and the torque
fraction left free is for it and the feedback. No damper result enters.

Durations are rounded up to :data:`RESOLUTION` so that the written value keeps the peak within
the fraction.
"""

from __future__ import annotations

import errno
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from repro.fileio import atomic_write_text, is_read_only, read_for_rewrite, write_target
from repro.loop.trajectories import make_trajectory, sample
from repro.model.params import BASE_FILE, Params, ParamsError
from repro.model.puma import ArmModel, inverse_dynamics

#: s. Durations are written to 1 ms, far below the 15.6 ms sample of the 64 Hz loop.
RESOLUTION = 1e-3
#: Samples of a motion on which the peak torque is taken: at the ~1 ms spacing of a 3 s motion
#: the trapezoid's peak (at an acceleration step) is missed by under 0.1 % of the limit.
SAMPLES = 4001
#: Joints (0-based) the rule constrains: 2 and 3, the joints that move in T1 and T2.
JOINTS = (1, 2)
#: s. Search range of the fast durations: 20 ms (far beyond any limit) to 20 s (gravity alone).
SEARCH = (0.02, 20.0)
#: The parameter each designed motion sets.
KEYS = {"T1-fast": "t1_fast_move_time", "T1-slow": "t1_slow_move_time", "T2": "t2_duration"}


@dataclass(frozen=True)
class DesignedMotion:
    """One designed motion: its duration (s; a T1 move's or T2's traversal), the peak |torque|
    (N m) and the fraction of the limit on joints 2 and 3."""

    name: str
    key: str
    duration: float
    peak_torque: tuple[float, float]
    peak_fraction: tuple[float, float]
    rule: str

    def toml_line(self, profile: str) -> str:
        """The ``base.toml`` line of this motion, with the command as its source."""
        t2, t3 = self.peak_torque
        f2, f3 = (100 * f for f in self.peak_fraction)
        source = (f"repro trajectories --design (issue 12): {self.rule}; {profile} profile; "
                  f"peak |torque| {t2:.1f} / {t3:.1f} N m = {f2:.1f} % / {f3:.1f} % of the "
                  f"limits on joints 2 / 3 (fixed-base inverse dynamics of the nominal arm: "
                  f"links, armature, viscous and Coulomb friction; platform not included)")
        return (f'{self.key} = {{ value = {self.duration:.3f}, unit = "s", '
                f'source = "{source}" }}')


def peak_torque(params: Params, name: str, duration: float | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """(6,) peak |torque| (N m) over the motion ``name`` ("T1-fast", "T1-slow", "T2"), with its
    duration parameter set to ``duration`` s if given, and (6,) the fraction of
    ``arm.torque_limit``."""
    if duration is not None:
        params = params.replace(**{f"trajectories.{KEYS[name]}": float(duration)})
    motion = make_trajectory(params, name)
    model = ArmModel.from_params(params, coulomb_compensation=True)
    times = np.linspace(0.0, motion.motion_time, SAMPLES)
    q, qd, qdd = sample(motion, times)
    tau = np.array([inverse_dynamics(model, a, b, c) for a, b, c in zip(q, qd, qdd, strict=True)])
    peak = np.max(np.abs(tau), axis=0)
    return peak, peak / np.asarray(params.arm.torque_limit, dtype=float)


def _fraction(params: Params, name: str, duration: float) -> float:
    return float(np.max(peak_torque(params, name, duration)[1][list(JOINTS)]))


def shortest_duration(params: Params, name: str, fraction: float) -> float:
    """The shortest duration (s) of motion ``name`` from which on every longer one keeps the
    peak torque fraction on joints 2 and 3 at or below ``fraction``: a scan down from the
    longest duration of :data:`SEARCH` to the first one beyond it, then bisection; rounded up
    to :data:`RESOLUTION`. Raises :class:`ParamsError` if even the longest exceeds it."""
    grid = np.geomspace(SEARCH[0], SEARCH[1], 24)[::-1]
    if _fraction(params, name, grid[0]) > fraction:
        raise ParamsError(f"trajectories.design_torque_fraction: {name} needs more than "
                          f"{fraction:g} of the torque limits even at {grid[0]:g} s")
    ok, bad = float(grid[0]), None
    for d in grid[1:]:
        if _fraction(params, name, float(d)) > fraction:
            bad = float(d)
            break
        ok = float(d)
    if bad is None:
        return math.ceil(ok / RESOLUTION) * RESOLUTION
    while ok - bad > 0.1 * RESOLUTION:
        mid = 0.5 * (ok + bad)
        if _fraction(params, name, mid) > fraction:
            bad = mid
        else:
            ok = mid
    return round(math.ceil(ok / RESOLUTION - 1e-9) * RESOLUTION, 6)


def design_motions(params: Params) -> list[DesignedMotion]:
    """T1-fast, T1-slow and T2 designed by the rule of the module docstring."""
    tr = params.trajectories
    frac = tr.design_torque_fraction
    fast = shortest_duration(params, "T1-fast", frac)
    slow = round(math.ceil(tr.slow_factor * fast / RESOLUTION - 1e-9) * RESOLUTION, 6)
    t2 = shortest_duration(params, "T2", frac)
    pct = f"{100 * frac:g} %"
    rules = {"T1-fast": (fast, f"the shortest move within {pct} of the torque limits"),
             "T1-slow": (slow, f"trajectories.slow_factor = {tr.slow_factor:g} x T1-fast"),
             "T2": (t2, f"the shortest traversal within {pct} of the torque limits")}
    out = []
    for name, (duration, rule) in rules.items():
        peak, fr = peak_torque(params, name, duration)
        j2, j3 = JOINTS
        out.append(DesignedMotion(name, KEYS[name], duration, (float(peak[j2]), float(peak[j3])),
                                  (float(fr[j2]), float(fr[j3])), rule))
    return out


def design_lines(params: Params) -> list[str]:
    """The ``[trajectories]`` lines of ``base.toml`` that :func:`design_motions` gives."""
    return [m.toml_line(params.trajectories.profile) for m in design_motions(params)]


def _with_lines(text: str, lines: list[str], path: Path) -> str:
    """``text`` with the ``[trajectories]`` lines of ``lines``' keys replaced by ``lines``;
    :class:`ParamsError` naming ``path`` if the table or one such line is not there."""
    head, sep, rest = text.partition("\n[trajectories]\n")
    if not sep:
        keys = ", ".join(f"trajectories.{line.split(' = ', 1)[0]}" for line in lines)
        raise ParamsError(f"{path}: no [trajectories] table holding {keys} (their lines "
                          f"are replaced in place)")
    end = rest.find("\n[")
    table, tail = (rest, "") if end < 0 else (rest[:end], rest[end:])
    for line in lines:
        key = line.split(" = ", 1)[0]
        table, n = re.subn(rf"^{re.escape(key)} = .*$", lambda _m, x=line: x, table,
                           flags=re.M)
        if n != 1:
            raise ParamsError(f"{path}: trajectories.{key}: expected one line, found {n}")
    return head + sep + table + tail


def check_design_target(keys: tuple[str, ...] | list[str], path: str | Path) -> None:
    """Whether :func:`write_design` of lines for ``keys`` into ``path`` would succeed, checked
    before anything is computed: a regular file of bounded size (links followed,
    :func:`repro.fileio.read_for_rewrite`), not read-only, with one line of each key in its
    ``[trajectories]`` table (an inheriting file without them is refused: the lines belong
    in the file the values come from). Raises :class:`ParamsError` / ``OSError`` (one line)."""
    path = Path(path)
    _with_lines(read_for_rewrite(path), [f"{k} = 0" for k in keys], path)
    if is_read_only(write_target(path)):
        raise PermissionError(errno.EACCES, "read-only file, not rewritten", str(path))


def write_design(lines: list[str], path: str | Path = BASE_FILE) -> Path:
    """Replace the designed keys' lines of the ``[trajectories]`` table of ``path`` by
    ``lines`` (each ``key = {...}``), keeping the file's mode. Raises :class:`ParamsError` if a
    key is not there, ``PermissionError`` (the file untouched) if ``path`` is read-only."""
    path = Path(path)
    text = _with_lines(read_for_rewrite(path), lines, path)  # regular, bounded, links followed
    # a read-only parameter file is the user's "do not change": refused, one line, exit 2
    return atomic_write_text(path, text, refuse_read_only=True)


#: The designed durations' source begins with this (a hand-set value is no designed one).
DESIGNED_SOURCE = "repro trajectories --design"
_CHECKED: dict[str, list[str]] = {}  # design_rule_violations' answers by their inputs' text


def design_rule_violations(params: Params) -> list[str]:
    """The designed durations (those whose source is :data:`DESIGNED_SOURCE`) that no longer
    meet their rule after an edit, one sentence each naming the rule and the number that
    would: T1-fast and T2 the shortest within ``design_torque_fraction`` of the torque limits
    (over it at the value, or under it still :data:`RESOLUTION` shorter), T1-slow
    ``slow_factor`` times T1-fast. Four peak-torque evaluations, memoised on the inputs."""
    import json

    full = params.to_dict()
    designed = [n for n, key in KEYS.items()
                if params.sources.get(f"trajectories.{key}", "").startswith(DESIGNED_SOURCE)]
    memo = json.dumps([designed, full["trajectories"], full["arm"], full["gravity"]],
                      sort_keys=True)
    if memo in _CHECKED:
        return list(_CHECKED[memo])
    tr = params.trajectories
    frac = tr.design_torque_fraction
    pct = f"{100 * frac:g} %"
    out = []
    for name in ("T1-fast", "T2"):
        if name not in designed:
            continue
        key = KEYS[name]
        value = float(getattr(tr, key))
        rule = (f"{name}: trajectories.{key} = {value:g} s no longer meets its design rule "
                f"(the shortest {'move' if name != 'T2' else 'traversal'} of the "
                f"{tr.profile} profile within {pct} of the torque limits on joints 2 and 3, "
                f"trajectories.design_torque_fraction)")
        at = _fraction(params, name, value)
        if at > frac:
            out.append(f"{rule}: its peak is {100 * at:.1f} %; repro trajectories --design "
                       f"--write redesigns it")
        elif value - RESOLUTION > 0 and _fraction(params, name, value - RESOLUTION) <= frac:
            out.append(f"{rule}: {value - RESOLUTION:g} s also keeps within it (peak "
                       f"{100 * at:.1f} % at {value:g} s); repro trajectories --design --write "
                       f"redesigns it")
    if "T1-slow" in designed:
        fast = float(tr.t1_fast_move_time)
        slow = round(math.ceil(tr.slow_factor * fast / RESOLUTION - 1e-9) * RESOLUTION, 6)
        if abs(float(tr.t1_slow_move_time) - slow) > 0.5 * RESOLUTION:
            out.append(f"T1-slow: trajectories.t1_slow_move_time = {tr.t1_slow_move_time:g} s "
                       f"no longer meets its design rule (trajectories.slow_factor = "
                       f"{tr.slow_factor:g} x trajectories.t1_fast_move_time = {slow:g} s); "
                       f"repro trajectories --design --write redesigns it")
    _CHECKED[memo] = out
    return list(out)
