"""Desired joint motions theta_d(t) for the closed loop (paper section V, Fig. 6).

A trajectory is a callable ``t -> Reference`` (rad, rad/s, rad/s^2) with continuous velocity.
Each move follows one of two time laws (:data:`PROFILES`, ``trajectories.profile``): minimum
jerk (a quintic, continuous acceleration, so eq. 2's feed-forward term never jumps) or the
trapezoidal velocity of industrial controllers (linear segments with parabolic blends: constant
acceleration for the blend fraction ``trajectories.trapezoid_blend`` of the move, constant
speed, constant deceleration; its acceleration steps). The experiments' trajectories
(:func:`make_trajectory`) also tell when their motion ends (``motion_time``, s); after it they
hold still.

- T1 (Figs. 7 and 8): joints 2 and 3, the joints that dominate the platform's vibration
  (section V), move out from the rest pose by ``trajectories.t1_move``, dwell and move back, each
  move with the time law ``trajectories.profile``. "T1-slow" and "T1-fast" follow the same path
  at different speeds (section V: rigid-body control suffices for the slow one and degrades
  on the fast one).
- T2 (Figs. 9 and 10): the end-effector origin goes once round a circle in the arm's vertical
  x-z plane that starts and ends at the rest pose's end-effector position (so no approach move is
  needed), its angle about the centre the profile's function of time; joints 2 and 3 follow by
  the analytic inverse kinematics of :func:`repro.model.puma.inverse_kinematics_xz`, the other
  joints
  stay at the rest pose.

Fig. 6's curves are not available: shapes and sizes are the assumptions of the
``[trajectories]`` parameter group, with their reasons in ``experiments/base.toml``; the
durations are designed from the arm's torque limits by ``repro trajectories --design``
(:mod:`repro.studies.trajectory_design`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from repro.model.memo import Memo, params_key
from repro.model.params import Params, ParamsError
from repro.model.puma import (
    ArmModel,
    inverse_kinematics_xz,
    inverse_kinematics_xz_rates,
    planar_position,
)
from repro.model.signals import Reference

#: Most loops of the T2 circle: every loop is checked against the joint limits on a 1001-point
#: grid, so more loops than this would blur the check; one loop is the paper's contour.
_MAX_T2_LOOPS = 10


class JointTrajectory(Protocol):
    def __call__(self, t: float) -> Reference: ...


def minimum_jerk(s: float) -> tuple[float, float, float]:
    """Quintic 10 s^3 - 15 s^4 + 6 s^5 on s in [0, 1]: value, d/ds, d2/ds2 (zero velocity and
    acceleration at both ends)."""
    s = min(max(s, 0.0), 1.0)
    s2, s3 = s * s, s * s * s
    return (10 * s3 - 15 * s3 * s + 6 * s3 * s2,
            30 * s2 - 60 * s3 + 30 * s2 * s2,
            60 * s - 180 * s2 + 120 * s3)


#: The time laws of a move, by ``trajectories.profile``.
PROFILES = ("minimum-jerk", "trapezoidal", "ruckig")


def trapezoidal(s: float, blend: float) -> tuple[float, float, float]:
    """Trapezoidal velocity (linear segment with parabolic blends) on s in [0, 1]: value, d/ds,
    d2/ds2. Constant acceleration 1 / (b (1 - b)) for s in [0, b], peak speed 1 / (1 - b) to
    1 - b, constant deceleration to rest at s = 1 (``blend`` b in (0, 0.5]; 0.5 is the
    triangle). Value and velocity are continuous, the acceleration steps at 0, b, 1 - b, 1; at
    rest (zero acceleration) for s <= 0 and s >= 1, so the step lies just after the start and
    just before the end."""
    if not 0.0 < blend <= 0.5:
        raise ValueError(f"trapezoid blend must be in (0, 0.5], got {blend!r}")
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    v = 1.0 / (1.0 - blend)
    a = v / blend
    if s < blend:
        return 0.5 * a * s * s, a * s, a
    if s <= 1.0 - blend:
        return 0.5 * a * blend * blend + v * (s - blend), v, 0.0
    r = 1.0 - s
    return 1.0 - 0.5 * a * r * r, a * r, -a


@functools.lru_cache(maxsize=256)
def _ruckig_plan(blend: float, jerk: float) -> tuple[object, float]:
    """Ruckig's time-optimal jerk-limited move of s from 0 to 1 at rest (time in units of the
    move time T of the trapezoid of ``blend``): velocity limit 1 / (1 - b) and acceleration
    limit 1 / (b (1 - b)), the trapezoid's peaks, jerk limit the acceleration limit over
    ``jerk`` (the ramp time / T). Returns (ruckig.Trajectory, its duration in units of T)."""
    from ruckig import InputParameter, Result, Ruckig
    from ruckig import Trajectory as RuckigTrajectory

    v = 1.0 / (1.0 - blend)
    a = v / blend
    inp = InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [1.0]
    inp.current_velocity, inp.target_velocity = [0.0], [0.0]
    inp.current_acceleration, inp.target_acceleration = [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [a / jerk]
    out = RuckigTrajectory(1)
    result = Ruckig(1).calculate(inp, out)
    if result != Result.Working:
        raise ValueError(f"ruckig: no trajectory for blend {blend!r}, jerk fraction {jerk!r}: "
                         f"{result}")
    return out, float(out.duration)


def ruckig_stretch(blend: float, jerk: float) -> float:
    """How much longer the ruckig move is than the trapezoid whose limits it takes (its duration
    over the trapezoid's move time T; ``jerk``: the acceleration ramp time / T)."""
    if not 0.0 < blend <= 0.5:
        raise ValueError(f"trapezoid blend must be in (0, 0.5], got {blend!r}")
    if not jerk > 0.0:
        raise ValueError(f"ruckig jerk fraction must be > 0, got {jerk!r}")
    return _ruckig_plan(float(blend), float(jerk))[1]


def ruckig_law(s: float, blend: float, jerk: float) -> tuple[float, float, float]:
    """The ruckig move (:func:`_ruckig_plan`) on its own normalised time s in [0, 1]: value,
    d/ds, d2/ds2; at rest before 0 and after 1."""
    plan, duration = _ruckig_plan(float(blend), float(jerk))
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    p, v, a = plan.at_time(s * duration)  # type: ignore[attr-defined]
    return float(p[0]), float(v[0]) * duration, float(a[0]) * duration * duration


def time_law(profile: str, blend: float = 1.0 / 3.0,  # noqa: ANN201 - a callable s -> triple
             jerk: float = 0.1):
    """The normalised time law ``s -> (value, d/ds, d2/ds2)`` of ``profile`` (:data:`PROFILES`;
    ``blend``: the trapezoid's acceleration-time fraction; ``jerk``: the ruckig profile's
    acceleration ramp time over the trapezoid's move time). Raises ``ValueError``."""
    if profile == "minimum-jerk":
        return minimum_jerk
    if profile == "trapezoidal":
        if not 0.0 < blend <= 0.5:
            raise ValueError(f"trapezoid blend must be in (0, 0.5], got {blend!r}")
        return lambda s: trapezoidal(s, blend)
    if profile == "ruckig":
        ruckig_stretch(blend, jerk)  # the checks, and the plan cached
        return lambda s: ruckig_law(s, blend, jerk)
    raise ValueError(f"unknown profile {profile!r} (known: {', '.join(PROFILES)})")


def time_law_many(profile: str, blend: float = 1.0 / 3.0,  # noqa: ANN201 - arrays -> triple
                  jerk: float = 0.1):
    """:func:`time_law` on an array of s at once: (value, d/ds, d2/ds2) arrays, the very
    numbers of the scalar law at each s (the same operations in the same order, elementwise:
    IEEE arithmetic rounds them alike). For the closed loop's sample instants and the
    joint-limit check's grid, where one Python call per point cost more than the rest."""
    law1 = time_law(profile, blend, jerk)  # the same checks and errors
    if profile == "ruckig":
        def ruckig_many(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            rows = np.array([law1(float(x)) for x in np.atleast_1d(s)]).reshape(-1, 3)
            return rows[:, 0], rows[:, 1], rows[:, 2]

        return ruckig_many
    if profile == "minimum-jerk":
        def law(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            s = np.asarray(s, dtype=float)
            # min(max(s, 0.0), 1.0) as Python evaluates it (a -0.0 stays -0.0, as in the
            # scalar law; np.maximum would return +0.0)
            s = np.where(0.0 > s, 0.0, s)
            s = np.where(1.0 < s, 1.0, s)
            s2, s3 = s * s, s * s * s
            return (10 * s3 - 15 * s3 * s + 6 * s3 * s2,
                    30 * s2 - 60 * s3 + 30 * s2 * s2,
                    60 * s - 180 * s2 + 120 * s3)

        return law

    def trapezoid(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = np.asarray(s, dtype=float)
        v = 1.0 / (1.0 - blend)
        a = v / blend
        r = 1.0 - s
        accelerating, cruising = s < blend, s <= 1.0 - blend
        value = np.where(accelerating, 0.5 * a * s * s,
                         np.where(cruising, 0.5 * a * blend * blend + v * (s - blend),
                                  1.0 - 0.5 * a * r * r))
        rate = np.where(accelerating, a * s, np.where(cruising, v, a * r))
        accel = np.where(accelerating, a, np.where(cruising, 0.0, -a))
        before, after = s <= 0.0, s >= 1.0  # at rest: these win, as in the scalar law
        value = np.where(before, 0.0, np.where(after, 1.0, value))
        rate = np.where(before | after, 0.0, rate)
        accel = np.where(before | after, 0.0, accel)
        return value, rate, accel

    return trapezoid


@dataclass(frozen=True)
class Hold:
    """Stay at ``theta`` (rad)."""

    theta: np.ndarray

    def __call__(self, t: float) -> Reference:
        z = np.zeros(6)
        return Reference(np.array(self.theta, dtype=float), z, z)

    def samples(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """theta (rad), theta_dot, theta_ddot (zero) at ``times`` (s), each (N, 6)."""
        n = len(np.atleast_1d(times))
        theta = np.empty((n, 6))
        theta[:] = np.asarray(self.theta, dtype=float)
        return theta, np.zeros((n, 6)), np.zeros((n, 6))

    @property
    def motion_time(self) -> float:
        """No motion: 0 s."""
        return 0.0


@dataclass(frozen=True)
class MinimumJerkMoves:
    """Alternate minimum-jerk moves between ``start`` and ``start + move`` (rad), each of
    ``move_time`` s, ``moves`` times, then hold."""

    start: np.ndarray
    move: np.ndarray
    move_time: float
    moves: int

    def __call__(self, t: float) -> Reference:
        k = int(t // self.move_time)
        if k >= self.moves:
            # an odd number of moves ends out at start + move, an even one back at start
            end = self.start + self.move if self.moves % 2 else self.start
            z = np.zeros(6)
            return Reference(np.array(end, dtype=float), z, z)
        s = (t - k * self.move_time) / self.move_time
        value, ds, dds = minimum_jerk(s)
        sign = 1.0 if k % 2 == 0 else -1.0
        origin = self.start if k % 2 == 0 else self.start + self.move
        theta = origin + sign * value * self.move
        return Reference(theta, sign * ds / self.move_time * self.move,
                         sign * dds / self.move_time**2 * self.move)

    def samples(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """theta (rad), theta_dot (rad/s), theta_ddot (rad/s^2) at ``times`` (s), each (N, 6):
        the numbers of calling the moves at every time (the same operations in the same
        order, elementwise), vectorised."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        k = np.floor_divide(times, self.move_time)  # Python's t // move_time
        held = k >= self.moves
        odd = k % 2 == 1
        s = (times - k * self.move_time) / self.move_time
        value, ds, dds = time_law_many("minimum-jerk")(s)
        sign = np.where(odd, -1.0, 1.0)
        origin = np.where(odd[:, None], self.start + self.move, self.start)
        theta = origin + (sign * value)[:, None] * self.move
        theta_dot = (sign * ds / self.move_time)[:, None] * self.move
        theta_ddot = (sign * dds / self.move_time**2)[:, None] * self.move
        theta[held] = self.start + self.move if self.moves % 2 else self.start
        theta_dot[held] = 0.0
        theta_ddot[held] = 0.0
        return theta, theta_dot, theta_ddot

    @property
    def motion_time(self) -> float:
        """Time (s) at which the last move ends."""
        return self.moves * self.move_time


def bench_motion(params: Params) -> MinimumJerkMoves:
    """The benchmark's fast joint-2/3 motion (``params.bench``) from the rest pose."""
    b = params.bench
    return MinimumJerkMoves(start=np.array(params.arm.rest_pose), move=np.array(b.move),
                            move_time=b.move_time, moves=b.moves)


# ---------------------------------------------------------------------------------------------
# T1: point-to-point segments through joint-space waypoints
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SegmentPath:
    """Point-to-point segments through joint-space waypoints (rad), each with the time law of
    ``profile`` (:data:`PROFILES`, trapezoid blend fraction ``blend``), then hold at the last
    one.

    Segment k goes from ``waypoints[k]`` to ``waypoints[k + 1]`` in ``durations[k]`` s (a
    repeated waypoint is a dwell). The velocity is zero at every waypoint (and so is the
    acceleration for minimum jerk, whose acceleration is then continuous across segments).
    """

    waypoints: np.ndarray  # (n + 1, 6) rad
    durations: np.ndarray  # (n,) s
    profile: str = "minimum-jerk"
    blend: float = 1.0 / 3.0  # trapezoid: acceleration time / move time
    jerk: float = 0.1  # ruckig: acceleration ramp time / the trapezoid's move time
    _ends: np.ndarray = field(init=False, repr=False, compare=False)
    _law: object = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        w = np.array(self.waypoints, dtype=float)
        d = np.array(self.durations, dtype=float)
        if w.ndim != 2 or w.shape[1] != 6 or len(w) < 2 or d.shape != (len(w) - 1,):
            raise ValueError("SegmentPath: need waypoints (n+1, 6) and durations (n,), n >= 1")
        if not np.all(d > 0.0):
            raise ValueError("SegmentPath: durations must be > 0")
        object.__setattr__(self, "_law", time_law(self.profile, self.blend, self.jerk))
        for name, arr in (("waypoints", w), ("durations", d)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "_ends", np.cumsum(d))

    def __call__(self, t: float) -> Reference:
        k = int(np.searchsorted(self._ends, t, side="right"))
        if k >= len(self.durations):
            z = np.zeros(6)
            return Reference(self.waypoints[-1].copy(), z, z)
        k = max(k, 0)
        length = float(self.durations[k])
        start = float(self._ends[k]) - length
        value, ds, dds = self._law((t - start) / length)  # type: ignore[operator]
        move = self.waypoints[k + 1] - self.waypoints[k]
        return Reference(self.waypoints[k] + value * move, ds / length * move,
                         dds / length**2 * move)

    def samples(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """theta (rad), theta_dot (rad/s), theta_ddot (rad/s^2) at ``times`` (s), each (N, 6):
        the same numbers as calling the path at every time (the same operations in the same
        order), the segments' arithmetic vectorised."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        n = len(self.durations)
        k = np.searchsorted(self._ends, times, side="right")
        held = k >= n
        k = np.clip(k, 0, n - 1)
        length = self.durations[k]
        start = self._ends[k] - length
        value, ds, dds = time_law_many(self.profile, self.blend, self.jerk)(
            (times - start) / length)
        move = self.waypoints[k + 1] - self.waypoints[k]
        theta = self.waypoints[k] + value[:, None] * move
        theta_dot = (ds / length)[:, None] * move
        theta_ddot = (dds / length**2)[:, None] * move
        theta[held] = self.waypoints[-1]
        theta_dot[held] = 0.0
        theta_ddot[held] = 0.0
        return theta, theta_dot, theta_ddot

    @property
    def motion_time(self) -> float:
        """Time (s) at which the last segment ends."""
        return float(self._ends[-1])


def ruckig_timing(params: Params, move_time: float) -> tuple[float, float]:
    """(duration s, jerk fraction) of a move designed to take ``move_time`` s: unchanged (and
    the default fraction) for the trapezoidal and minimum-jerk profiles; for ``ruckig`` the
    time-optimal jerk-limited move under the limits of the trapezoid of that move time (its
    peak speed and acceleration, the ones the 90 % torque rule of ``repro trajectories
    --design`` sets) and the jerk limit acceleration / ``trajectories.ruckig_jerk_time``: the
    fraction is the ramp time over ``move_time`` and the duration the ruckig move's."""
    tr = params.trajectories
    if tr.profile != "ruckig":
        return move_time, 0.1
    jerk = tr.ruckig_jerk_time / move_time
    return move_time * ruckig_stretch(tr.trapezoid_blend, jerk), jerk


def ruckig_limits(params: Params, name: str) -> dict[str, np.ndarray]:
    """The ruckig profile's limits on each joint (rad/s, rad/s^2, rad/s^3; (6,) each) for the
    T1 moves ("T1-fast", "T1-slow"): the trapezoid's peaks of its move time and the jerk
    limit from ``trajectories.ruckig_jerk_time``; joints that do not move have zero limits."""
    tr = params.trajectories
    move_time = {"T1-fast": tr.t1_fast_move_time, "T1-slow": tr.t1_slow_move_time}[name]
    b = tr.trapezoid_blend
    move = np.abs(np.asarray(tr.t1_move, dtype=float))
    v = move / ((1.0 - b) * move_time)
    a = v / (b * move_time)
    return {"velocity": v, "acceleration": a, "jerk": a / tr.ruckig_jerk_time}


def t1(params: Params, speed: str) -> SegmentPath:
    """Trajectory T1 (section V, Fig. 6a), ``speed`` "slow" or "fast": out from the rest pose by
    ``trajectories.t1_move`` (rad), dwell ``t1_dwell`` s, back, each move taking
    ``t1_slow_move_time`` or ``t1_fast_move_time`` s with the time law ``profile``."""
    tr = params.trajectories
    # only the speed's own duration is read (trajectory_reads: a T1-fast run's key does not
    # hold T1-slow's move time)
    times = {"slow": lambda: tr.t1_slow_move_time, "fast": lambda: tr.t1_fast_move_time}
    if speed not in times:
        raise ValueError(f"T1 speed must be 'slow' or 'fast', got {speed!r}")
    rest = np.array(params.arm.rest_pose, dtype=float)
    far = rest + np.asarray(tr.t1_move, dtype=float)
    move_time, jerk = ruckig_timing(params, times[speed]())
    if tr.t1_dwell > 0.0:
        path = SegmentPath(np.array([rest, far, far, rest]),
                           np.array([move_time, tr.t1_dwell, move_time]), tr.profile,
                           tr.trapezoid_blend, jerk)
    else:
        path = SegmentPath(np.array([rest, far, rest]), np.array([move_time, move_time]),
                           tr.profile, tr.trapezoid_blend, jerk)
    try:
        _check_joint_limits(params, path, f"T1-{speed}")
    except ValueError as e:
        raise ParamsError(f"trajectories.t1_move: {e}") from None
    return path


# ---------------------------------------------------------------------------------------------
# T2: a closed contour in the x-z plane, by inverse kinematics
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class CircleContour:
    """A circle in the arm's vertical plane (x, z in m; the base frame's x-z when theta_1 = 0)
    traversed from the angle ``start_angle`` (rad, about the centre, from +x towards +z) through
    ``sweep`` rad in ``duration`` s with the time law of ``profile`` (:data:`PROFILES`): at rest
    at both ends."""

    centre: np.ndarray  # (2,) m
    radius: float       # m
    start_angle: float  # rad
    sweep: float        # rad; +-2 pi k closes the contour
    duration: float     # s
    profile: str = "minimum-jerk"
    blend: float = 1.0 / 3.0  # trapezoid: acceleration time / traversal time
    jerk: float = 0.1  # ruckig: acceleration ramp time / the trapezoid's traversal time

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position (m), velocity (m/s) and acceleration (m/s^2) in the plane, each (2,)."""
        s, ds, dds = time_law(self.profile, self.blend, self.jerk)(t / self.duration)
        phi = self.start_angle + self.sweep * s
        w = self.sweep * ds / self.duration
        wd = self.sweep * dds / self.duration**2
        e = np.array([math.cos(phi), math.sin(phi)])
        e_perp = np.array([-e[1], e[0]])
        r = self.radius
        return (np.asarray(self.centre) + r * e, r * w * e_perp, r * wd * e_perp - r * w * w * e)


@dataclass(frozen=True)
class ContourTrajectory:
    """Joint-space trajectory whose end-effector origin follows a planar ``contour`` (T2).

    Joints 2 and 3 come from :func:`repro.model.puma.inverse_kinematics_xz` on the elbow branch of
    ``rest``; theta_dot and theta_ddot from the planar Jacobian and its derivative. Joint 1 and
    the wrist stay at ``rest`` (the end-effector origin does not depend on the wrist).
    """

    model: ArmModel
    rest: np.ndarray  # (6,) rad
    contour: CircleContour
    _elbow: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        rest = np.array(self.rest, dtype=float)
        rest.setflags(write=False)
        object.__setattr__(self, "rest", rest)
        # the IK branch of the rest pose: the sign of sin(theta3 + phi), phi = atan2(d4, a3)
        phi = math.atan2(float(self.model.dh_d[3]), float(self.model.dh_a[2]))
        object.__setattr__(self, "_elbow", 1.0 if math.sin(rest[2] + phi) >= 0 else -1.0)
        # raises ValueError for a model not of the PUMA's structure, once: the calls below
        # skip that test (it would cost more than the inverse kinematics at every sample)
        planar_position(self.model, rest[1], rest[2])

    def __call__(self, t: float) -> Reference:
        p, pd, pdd = self.contour(t)
        t2, t3 = inverse_kinematics_xz(self.model, p[0], p[1], elbow=self._elbow, check=False)
        theta = self.rest.copy()
        # the branch of the angle nearest the rest pose: continuous along any contour that stays
        # within +-pi of it, whatever the rest pose's own wrapping
        theta[1] = self.rest[1] + _wrap(float(t2) - self.rest[1])
        theta[2] = self.rest[2] + _wrap(float(t3) - self.rest[2])
        rates, accels = inverse_kinematics_xz_rates(self.model, theta[1], theta[2], pd, pdd,
                                                    check=False)
        theta_dot = np.zeros(6)
        theta_ddot = np.zeros(6)
        theta_dot[1:3] = rates
        theta_ddot[1:3] = accels
        return Reference(theta, theta_dot, theta_ddot)

    def samples(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """theta (rad), theta_dot (rad/s), theta_ddot (rad/s^2) at ``times`` (s), each (N, 6):
        the numbers of calling the trajectory at every time to round-off (numpy's vectorised
        sin, cos and arctan2 may differ from the scalar ones in the last bit), in one vectorised
        pass (the joint-limit check's 1001-point grid; the closed loop's sample instants)."""
        c = self.contour
        s, ds, dds = time_law_many(c.profile, c.blend, c.jerk)(
            np.atleast_1d(np.asarray(times, dtype=float)) / c.duration)
        phi = c.start_angle + c.sweep * s
        w = c.sweep * ds / c.duration
        wd = c.sweep * dds / c.duration**2
        e = np.stack([np.cos(phi), np.sin(phi)], axis=-1)
        e_perp = np.stack([-e[:, 1], e[:, 0]], axis=-1)
        r = c.radius
        p = np.asarray(c.centre) + r * e
        pd = r * w[:, None] * e_perp
        pdd = (r * wd)[:, None] * e_perp - (r * w * w)[:, None] * e
        t2, t3 = inverse_kinematics_xz(self.model, p[:, 0], p[:, 1], elbow=self._elbow,
                                       check=False)
        theta = np.tile(self.rest, (len(s), 1))
        theta[:, 1] = self.rest[1] + _wrap(t2 - self.rest[1])
        theta[:, 2] = self.rest[2] + _wrap(t3 - self.rest[2])
        rates, accels = inverse_kinematics_xz_rates(self.model, theta[:, 1], theta[:, 2], pd,
                                                    pdd, check=False)
        theta_dot = np.zeros_like(theta)
        theta_ddot = np.zeros_like(theta)
        theta_dot[:, 1:3] = rates
        theta_ddot[:, 1:3] = accels
        return theta, theta_dot, theta_ddot

    @property
    def motion_time(self) -> float:
        """Time (s) at which the contour's traversal ends."""
        return self.contour.duration

    def desired_xz(self, times: np.ndarray) -> np.ndarray:
        """(N, 2) desired end-effector (x, z) in the arm's vertical plane, m (Fig. 10's desired
        path; base frame x-z when theta_1 = 0)."""
        return np.array([self.contour(float(t))[0] for t in np.atleast_1d(times)])


def _wrap(a):  # noqa: ANN001, ANN202 - a float or an array of them
    """Angle(s) wrapped into (-pi, pi] (float or array; Python's % and numpy's mod agree)."""
    if isinstance(a, np.ndarray):
        return np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    return math.pi - (math.pi - a) % (2.0 * math.pi)


def t2(params: Params) -> ContourTrajectory:
    """Trajectory T2 (section V, Fig. 6b): one closed circle of ``trajectories.t2_radius`` m in
    the arm's x-z plane, starting and ending at the rest pose's end-effector position, its centre
    in the direction ``t2_centre_direction`` from there, swept through ``t2_sweep`` rad in
    ``t2_duration`` s with the time law ``profile``; raises :class:`ParamsError` (a
    ``ValueError``) naming the key if it does not close or leaves the workspace or the joint
    limits."""
    tr = params.trajectories
    if abs(tr.t2_sweep) < 1e-9 or abs(math.remainder(tr.t2_sweep, 2 * math.pi)) > 1e-9:
        raise ParamsError(f"trajectories.t2_sweep: T2: {tr.t2_sweep} rad does not close the "
                          f"contour (need a non-zero multiple of 2 pi)")
    if abs(tr.t2_sweep) > _MAX_T2_LOOPS * 2 * math.pi:
        raise ParamsError(f"trajectories.t2_sweep: T2: {tr.t2_sweep:g} rad is more than "
                          f"{_MAX_T2_LOOPS} loops")
    model = ArmModel.from_params(params)
    rest = np.array(params.arm.rest_pose, dtype=float)
    x0, z0 = planar_position(model, rest[1], rest[2])
    direction = tr.t2_centre_direction
    centre = np.array([float(x0), float(z0)]) + tr.t2_radius * np.array(
        [math.cos(direction), math.sin(direction)])
    duration, jerk = ruckig_timing(params, tr.t2_duration)
    contour = CircleContour(centre=centre, radius=tr.t2_radius, start_angle=direction + math.pi,
                            sweep=tr.t2_sweep, duration=duration, profile=tr.profile,
                            blend=tr.trapezoid_blend, jerk=jerk)
    traj = ContourTrajectory(model=model, rest=rest, contour=contour)
    try:
        _check_joint_limits(params, traj, "T2")
    except ValueError as e:  # out of reach or singular on the way, or beyond a joint limit
        raise ParamsError(f"trajectories.t2_radius: T2 (radius {tr.t2_radius:g} m, centre "
                          f"direction {tr.t2_centre_direction:g} rad): {e}") from None
    return traj


# ---------------------------------------------------------------------------------------------
# Lookup and sampling
# ---------------------------------------------------------------------------------------------

class Trajectory(JointTrajectory, Protocol):
    """A trajectory of the experiments: callable, and tells when its motion ends."""

    @property
    def motion_time(self) -> float: ...


#: Names accepted by :func:`make_trajectory`.
TRAJECTORY_NAMES = ("T1-slow", "T1-fast", "T2", "hold")


def make_trajectory(params: Params, name: str) -> Trajectory:
    """The trajectory called ``name`` (one of :data:`TRAJECTORY_NAMES`) for a parameter set.

    "hold" stays at the rest pose (motion_time 0). Raises ``ValueError`` for an unknown name.
    Designed and checked once per thread for the same name and values of ``trajectories``,
    ``arm`` and ``gravity`` (the trajectories are immutable).
    """
    return _TRAJECTORIES.get((name, params_key(params, "trajectories", "arm", "gravity")),
                             lambda: _make_trajectory(params, name))


#: Trajectories by name and the values they are designed from.
_TRAJECTORIES = Memo("trajectories", size=16)


def _make_trajectory(params: Params, name: str) -> Trajectory:
    if name in ("T1-slow", "T1-fast", "T2"):
        motion = t1(params, name[3:]) if name != "T2" else t2(params)
        return shaped(params, motion)
    if name == "hold":
        return Hold(np.array(params.arm.rest_pose, dtype=float))
    raise ValueError(f"unknown trajectory {name!r} (known: {', '.join(TRAJECTORY_NAMES)})")


def trajectory_reads(params: Params, name: str) -> tuple[Trajectory, dict[str, Any]]:
    """The trajectory ``name`` (:func:`make_trajectory`) and the ``trajectories`` entries it
    read while being built, ``{entry: plain value}``: all a run's motion depends on of the
    group (with ``arm``, which the config holds whole). What is read depends on the values
    (``ruckig_jerk_time`` only for the ruckig profile, the shaper's entries only with a
    shaper): the entries that decide those branches are read too, so equal records mean equal
    motions."""
    from repro.model.reads import recorded_reads

    # built afresh, not through make_trajectory's memo: its key would read every entry
    motion, reads = recorded_reads(params, ("trajectories",),
                                   lambda view: _make_trajectory(view, name),
                                   "make_trajectory must read its parameters while building")
    return motion, reads.get("trajectories", {})


def shaped(params: Params, motion: Trajectory) -> Trajectory:
    """``motion`` convolved with the input shaper of ``trajectories.shaper`` (designed from
    ``shaper_frequencies``, ``shaper_damping``, ``shaper_tolerance``;
    :mod:`repro.loop.shaping`), or ``motion`` itself for "none". A convex combination of
    delayed copies of a motion stays within the joint limits the motion keeps."""
    from repro.loop.shaping import ShapedTrajectory, design_shaper

    tr = params.trajectories
    if tr.shaper == "none":
        return motion
    try:
        shaper = design_shaper(tr.shaper, tr.shaper_frequencies, tr.shaper_damping,
                               tr.shaper_tolerance)
    except ValueError as e:
        raise ParamsError(f"trajectories.shaper: {e}") from None
    return ShapedTrajectory(motion, shaper)  # type: ignore[return-value]


def sample(trajectory: JointTrajectory, times: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                    np.ndarray]:
    """theta (rad), theta_dot (rad/s), theta_ddot (rad/s^2) at ``times`` (s), each (N, 6)
    (vectorised where the trajectory has ``samples``, else one call per time)."""
    if hasattr(trajectory, "samples"):
        return trajectory.samples(np.atleast_1d(np.asarray(times, dtype=float)))
    refs = [trajectory(float(t)) for t in np.atleast_1d(times)]
    return (np.array([r.theta for r in refs]), np.array([r.theta_dot for r in refs]),
            np.array([r.theta_ddot for r in refs]))


def _check_joint_limits(params: Params, trajectory: Trajectory, name: str,
                        samples: int = 1001) -> None:
    """Raise ``ValueError`` if the trajectory leaves the joint limits (checked on a fine grid;
    the moves are monotonic or smooth, so the grid's extremes are the true ones to ~1e-6)."""
    times = np.linspace(0.0, trajectory.motion_time, samples)
    theta, _, _ = sample(trajectory, times)
    lower, upper = params.arm.joint_lower, params.arm.joint_upper
    bad = np.flatnonzero(np.any(theta < lower, axis=0) | np.any(theta > upper, axis=0))
    if bad.size:
        j = int(bad[0])
        raise ValueError(f"{name}: joint {j + 1} leaves its limits [{lower[j]:.4f}, "
                         f"{upper[j]:.4f}] rad (reaches {theta[:, j].min():.4f} .. "
                         f"{theta[:, j].max():.4f})")
