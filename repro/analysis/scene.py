"""The geometry of a stored run, frame by frame, for drawing it (``repro animate``); no plotting.

Everything here is a pure function of a stored run's columns (:data:`repro.runs.store.SIGNALS`) and
its stored config, through the plant's own kinematics (:func:`repro.model.plant.build_tree`, the
tree
:func:`repro.model.endpoint.end_effector_world` uses), in the plant's world frame {0} (origin at the
platform's rotation centre, z up), m:

- the arm as a stick figure through its DH frames (for joint i: the joint's origin, then along
  its z axis by d_i, then along x by a_i to the next joint; the last point is DH frame 6's
  origin, the end point of :func:`repro.model.endpoint.end_effector_world`);
- the X-shaped platform: its two arms along the x and z axes of the paper's platform frame {3},
  of half length ``sensors.arm_half_length`` (section IV.A; the placement study's arms);
- the three rope sensors: the rope's top at the platform point (S_xi, 0, S_zi) of {3} (eq. 4,
  moved as eq. 6 says) and its foot on the floor below the point's rest position (eq. 7).

Time sampling: frame k shows, for every run, the stored sample at or just before the frame's
time (no interpolation of the physics); an unstable run stays at its last stored sample.

Magnification: the deflection's change from its value at t = 0 (the closed loop's static
equilibrium, where the runs start) is multiplied by ``magnification`` before the kinematics,
``delta_drawn = delta(0) + magnification (delta - delta(0))``, so the vibration of a few mm and
mrad becomes visible while the static sag stays true to size. ``magnification = 1`` draws the
true pose: the end point is then the stored ``x_ee, y_ee, z_ee``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from repro.analysis.metrics import relative_reading
from repro.model.params import Params, ParamsError, load_params_from_dict
from repro.model.plant import N_ARM, N_BASE, Tree, build_tree, platform_point_local
from repro.runs.store import StoredRun

#: Stored columns the geometry needs: the true deflection and the joint angles (eq. 1's q).
DELTA_COLUMNS = ("gamma", "alpha", "beta")
THETA_COLUMNS = tuple(f"theta{i}" for i in range(1, N_ARM + 1))
#: Height of the floor the rope sensors stand on, m (world z). Drawing only: the floor is not
#: in the model (the sensors read only their rope's vertical change, eq. 8, so its length does
#: not matter); 0.4 m below the platform leaves room for the springs under the X.
FLOOR_Z = -0.4
#: Index of the plant tree's platform link (joint frame of beta, carrying frame {3}).
PLATFORM_LINK = N_BASE - 1
#: Slack (s) when comparing a frame's time with sample times k Ts, to absorb their rounding.
_TIME_EPS = 1e-9


class SceneError(ParamsError):
    """A run cannot be drawn (no samples, missing columns, unreadable config): one line."""


@dataclass(frozen=True)
class RunGeometry:
    """World coordinates (m) of one run at the samples ``index`` (one row per frame)."""

    index: np.ndarray       # (F,) stored sample shown by each frame
    t: np.ndarray           # (F,) its time, s
    arm: np.ndarray         # (F, 2 N_ARM + 1, 3) stick figure: base ... end point
    joints: np.ndarray      # (F, N_ARM, 3) joint origins theta1..theta6
    end_point: np.ndarray   # (F, 3) DH frame 6's origin (the end-effector position)
    platform: np.ndarray    # (F, 2, 2, 3) the X's two arms, each from end to end
    platform_ref: np.ndarray  # (2, 2, 3) the X at t = 0 (the magnification's reference)
    rope_top: np.ndarray    # (F, 3, 3) sensor i's attachment point on the platform
    rope_foot: np.ndarray   # (3, 3) sensor i's foot on the floor (fixed)


def run_params(config: Mapping[str, Any], name: str = "run") -> Params:
    """The parameter set a run was computed with, from its stored config (``params``)."""
    values = config.get("params") if isinstance(config, Mapping) else None
    if not isinstance(values, Mapping):
        raise SceneError(f"{name}: its stored config has no parameter set")
    try:
        return load_params_from_dict(dict(values))
    except ParamsError as e:
        raise SceneError(f"{name}: its stored parameters cannot be read ({e})") from None


def last_sample(frame: pd.DataFrame, name: str = "run") -> int:
    """Index of the last stored sample whose deflection and joint angles are all finite (an
    unstable run may end with a non-finite one); :class:`SceneError` if there is none."""
    missing = [c for c in ("t",) + DELTA_COLUMNS + THETA_COLUMNS if c not in frame.columns]
    if missing:
        raise SceneError(f"{name}: no column(s) {', '.join(missing)} to draw the arm from")
    values = frame[["t", *DELTA_COLUMNS, *THETA_COLUMNS]].to_numpy(dtype=float)
    finite = np.flatnonzero(np.all(np.isfinite(values), axis=1))
    if not len(finite):
        raise SceneError(f"{name}: no stored sample to draw")
    return int(finite[-1])


def frame_times(start: float, stop: float, fps: float) -> np.ndarray:
    """Frame times (s): ``start + k / fps`` up to ``stop``, and a last frame at ``stop`` itself
    when the rate does not land on it, so the last frame shows the last sample:
    ``ceil((stop - start) fps) + 1`` frames."""
    if not (math.isfinite(fps) and fps > 0):
        raise SceneError(f"fps: expected a positive number of frames per second, got {fps:g}")
    span = stop - start
    if not (math.isfinite(span) and span >= 0):
        raise SceneError(f"frame times: bad span [{start:g}, {stop:g}] s")
    n = math.ceil(span * fps - _TIME_EPS) + 1
    return np.minimum(start + np.arange(n) / fps, stop)


def sample_at(t: np.ndarray, times: np.ndarray, last: int | None = None) -> np.ndarray:
    """For each frame time, the index of the stored sample at or just before it (the first
    sample for times before it, ``last`` for times after it)."""
    last = len(t) - 1 if last is None else last
    idx = np.searchsorted(t[: last + 1], np.asarray(times) + _TIME_EPS, side="right") - 1
    return np.clip(idx, 0, last)


def magnified(delta: np.ndarray, factor: float) -> np.ndarray:
    """Deflections (N, 3) with their change from the first row multiplied by ``factor``."""
    delta = np.asarray(delta, dtype=float)
    return delta[:1] + factor * (delta - delta[:1])


def arm_geometry(params: Params, delta: np.ndarray, theta: np.ndarray,
                 tree: Tree | None = None) -> dict[str, np.ndarray]:
    """World geometry (m) at deflections ``delta`` (N, 3) (m, rad, rad; drawn as given) and
    joint angles ``theta`` (N, 6) (rad): keys ``arm``, ``joints``, ``end_point``, ``platform``,
    ``rope_top`` with the shapes of :class:`RunGeometry`, and ``rope_foot`` (3, 3)."""
    tree = tree if tree is not None else build_tree(params)
    delta, theta = np.atleast_2d(delta), np.atleast_2d(theta)
    n = len(delta)
    a, d = np.asarray(params.arm.dh_a, float), np.asarray(params.arm.dh_d, float)
    half = float(params.sensors.arm_half_length)
    sx, sz = np.asarray(params.sensors.sx, float), np.asarray(params.sensors.sz, float)
    # points of frame {3} in the platform link's coordinates: the X's ends, the sensors
    ends = np.array([[platform_point_local(-half, 0.0), platform_point_local(half, 0.0)],
                     [platform_point_local(0.0, -half), platform_point_local(0.0, half)]])
    sensors = np.array([platform_point_local(x, z) for x, z in zip(sx, sz, strict=True)])
    arm = np.empty((n, 2 * N_ARM + 1, 3))
    platform = np.empty((n, 2, 2, 3))
    rope_top = np.empty((n, 3, 3))
    for k in range(n):
        rots, origins, _ = tree.frames(np.concatenate([delta[k], theta[k]]))
        r_p, o_p = rots[PLATFORM_LINK], origins[PLATFORM_LINK]
        platform[k] = o_p + ends @ r_p.T
        rope_top[k] = o_p + sensors @ r_p.T
        for i in range(N_ARM):
            # joint frame i is right after Rz(theta_i); DH goes on with Tz(d_i) Tx(a_i), which
            # ends on joint i+1's origin (the tree's offset (a_i, 0, d_i))
            r, o = rots[N_BASE + i], origins[N_BASE + i]
            arm[k, 2 * i] = o
            arm[k, 2 * i + 1] = o + r[:, 2] * d[i]
        arm[k, -1] = arm[k, -2] + rots[N_BASE + N_ARM - 1][:, 0] * a[-1]
    joints = arm[:, 0:2 * N_ARM:2]
    rest = np.array([[-z, x, FLOOR_Z] for x, z in zip(sx, sz, strict=True)])  # eq. 7
    return {"arm": arm, "joints": joints, "end_point": arm[:, -1].copy(), "platform": platform,
            "rope_top": rope_top, "rope_foot": rest}


def run_geometry(frame: pd.DataFrame, params: Params, times: np.ndarray, magnification: float,
                 name: str = "run") -> RunGeometry:
    """The geometry of a stored run (columns ``frame``, parameters ``params``) at the frame
    ``times`` (s), deflection change from t = 0 drawn ``magnification`` times."""
    if not (math.isfinite(magnification) and magnification >= 0):
        raise SceneError(f"magnification: expected a number >= 0, got {magnification:g}")
    last = last_sample(frame, name)
    t = frame["t"].to_numpy(dtype=float)
    index = sample_at(t, times, last)
    delta_all = frame[list(DELTA_COLUMNS)].to_numpy(dtype=float)
    delta = magnified(delta_all, magnification)[index]
    theta = frame[list(THETA_COLUMNS)].to_numpy(dtype=float)[index]
    tree = build_tree(params)
    g = arm_geometry(params, delta, theta, tree)
    ref = arm_geometry(params, delta_all[:1], frame[list(THETA_COLUMNS)].to_numpy(float)[:1],
                       tree)["platform"][0]
    return RunGeometry(index=index, t=t[index], platform_ref=ref, **g)


def scene_bounds(geometries: Sequence[RunGeometry]) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper world corners (m) of everything drawn in all frames of all runs."""
    pts = np.concatenate([np.concatenate([g.arm.reshape(-1, 3), g.platform.reshape(-1, 3),
                                          g.rope_top.reshape(-1, 3), g.rope_foot])
                          for g in geometries])
    return pts.min(axis=0), pts.max(axis=0)


# ---------------------------------------------------------------------------------------------
# Runs to frames


#: Sensor traces shown by default: ropes 2 and 3, as the paper's Figs. 7-9.
DEFAULT_SENSORS = ("m2", "m3")
SENSOR_COLUMNS = ("m1", "m2", "m3")


@dataclass(frozen=True)
class RunView:
    """Everything drawn of one run: its geometry per frame and its sensor traces.

    ``trace_t`` (s) and ``traces`` (sensor column -> reading's change from t = 0, mm, as Figs.
    7-9) run over the stored samples up to the last one drawn; ``stopped`` (F,) says in which
    frames a run that did not finish ("unstable", "failed") has reached its last sample, and
    ``note`` is then shown (e.g. "unstable at t = 3.41 s").
    """

    name: str
    status: str
    note: str
    last_time: float
    geometry: RunGeometry
    trace_t: np.ndarray
    traces: dict[str, np.ndarray]
    stopped: np.ndarray
    title: str = ""             # what the run is, from its config (run_title)


def run_title(config: Mapping[str, Any]) -> str:
    """What a run is, in words, from its stored config: the damper (with its gains, the NN's
    seed or the LQR's weight) and the trajectory, e.g. "PD damper, K_dp = 8, K_dv = 0, T1-fast"
    (panel titles: a run key or file name says nothing)."""
    run = config.get("run", {}) or {}
    params = config.get("params", {}) or {}
    damper = str(run.get("damper", "?"))
    if damper == "none":
        text = "rigid-body control only"
    elif damper == "pd":
        kdp, kdv = run.get("kdp", math.nan), run.get("kdv", math.nan)
        text = ("inverse dynamics alone (K_dp = K_dv = 0)" if kdp == kdv == 0 else
                f"PD damper, K_dp = {kdp:g}, K_dv = {kdv:g}")
    elif damper == "nn":
        seed = (params.get("nn", {}) or {}).get("seed")
        text = "NN damper" + (f" (seed {seed})" if seed is not None else "")
    elif damper in ("lqr", "lqg"):
        rho = (params.get("lqr", {}) or {}).get("rho")
        text = f"{damper.upper()} damper" + (f" (rho = {rho:g})" if rho is not None else "")
    else:
        text = f"damper {damper.rsplit(':', 1)[-1]}"
    trajectory = run.get("trajectory")
    return f"{text}, {trajectory}" if trajectory else text


@dataclass(frozen=True)
class Scene:
    """The frames of an animation: their times (s), each run's view, the magnification of the
    deflection, the shown sensors, the time span (s) of the traces' axes and the world box (m)
    that holds every frame."""

    times: np.ndarray
    runs: tuple[RunView, ...]
    magnification: float
    sensors: tuple[str, ...]
    span: tuple[float, float]
    lower: np.ndarray
    upper: np.ndarray

    @property
    def frames(self) -> int:
        return len(self.times)


def _runs(runs: Sequence[Any]) -> list[Any]:
    out = []
    for i, r in enumerate(runs):
        if not isinstance(r, StoredRun):
            raise SceneError(f"run {i + 1}: expected a stored run, got a {type(r).__name__}")
        out.append(r if r.label else r.with_label(f"run {i + 1}"))
    if not out:
        raise SceneError("no run to animate")
    for r in out:
        if r.status == "failed" or not len(r.to_pandas()):
            why = f" ({r.reason})" if r.reason else ""
            raise SceneError(f"{r.label}: the run {r.status}{why} and has no samples to draw")
    return out


def animation_times(runs: Sequence[Any], fps: float, duration: float | None = None
                    ) -> np.ndarray:
    """Frame times (s) at ``fps`` from the first sample to the latest last sample of ``runs``
    (:class:`repro.runs.store.StoredRun`), or for at most
    ``duration`` s."""
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise SceneError(f"duration: expected a positive number of seconds, got {duration:g}")
    rs = _runs(runs)
    ends = [float(r.t[last_sample(r.to_pandas(), r.label)]) for r in rs]
    start = min(float(r.t[0]) for r in rs)
    stop = max(ends) if duration is None else min(max(ends), start + duration)
    return frame_times(start, stop, fps)


def peak_time(runs: Sequence[Any], stop: float | None = None) -> float:
    """The time (s, up to ``stop``) of the largest change from t = 0 of any rope reading
    m1..m3 in any run, where the platform is furthest from its start: a default instant for a
    still frame that shows the deflection."""
    best, when = -1.0, 0.0
    for r in _runs(runs):
        last = last_sample(r.to_pandas(), r.label)
        t = r.t[: last + 1]
        keep = t <= (stop if stop is not None else math.inf) + _TIME_EPS
        for c in SENSOR_COLUMNS:
            if c not in r.to_pandas().columns:
                continue
            x = np.abs(relative_reading(r, c)[: last + 1][keep])
            if len(x) and np.nanmax(x) > best:
                best, when = float(np.nanmax(x)), float(t[keep][int(np.nanargmax(x))])
    return when


def build_scene(runs: Sequence[Any], times: np.ndarray, magnification: float,
                sensors: Sequence[str] = DEFAULT_SENSORS,
                span: tuple[float, float] | None = None) -> Scene:
    """The scene of ``runs`` (:class:`repro.runs.store.StoredRun`, each
    with its stored config) at the frame ``times`` (s), deflection change drawn
    ``magnification`` times; names are the runs' labels. ``span`` (s): the traces' time axis,
    by default from the first frame to the last (or, for one frame, the runs' whole time)."""
    bad = [c for c in sensors if c not in SENSOR_COLUMNS]
    if bad or not sensors:
        raise SceneError(f"sensors: expected some of {', '.join(SENSOR_COLUMNS)}, got "
                         f"{', '.join(bad) or 'none'}")
    times = np.asarray(times, dtype=float)
    views = []
    for r in _runs(runs):
        params = run_params(r.config, r.label)
        last = last_sample(r.to_pandas(), r.label)
        missing = [c for c in sensors if c not in r.to_pandas().columns]
        if missing:
            raise SceneError(f"{r.label}: no sensor column(s) {', '.join(missing)}")
        geometry = run_geometry(r.to_pandas(), params, times, magnification, r.label)
        t_last = float(r.t[last])
        done = r.status != "ok"
        views.append(RunView(
            name=r.label, status=r.status,
            note=f"{r.status} at t = {t_last:.2f} s" if done else "",
            last_time=t_last, geometry=geometry, trace_t=r.t[: last + 1],
            traces={c: relative_reading(r, c)[: last + 1] * 1e3 for c in sensors},  # m -> mm
            stopped=(times >= t_last - _TIME_EPS) & done, title=run_title(r.config)))
    lower, upper = scene_bounds([v.geometry for v in views])
    if span is None:
        span = ((float(times[0]), float(times[-1])) if len(times) > 1 else
                (min(float(v.trace_t[0]) for v in views), max(v.last_time for v in views)))
    return Scene(times=times, runs=tuple(views), magnification=float(magnification),
                 sensors=tuple(sensors), span=(float(span[0]), float(span[1])), lower=lower,
                 upper=upper)
