"""The platform's modes from the rope sensors, against the model's, and the shapers designed from
them (issue 26 items 1-2): ``repro resonance``.

- :func:`run_resonance`: at each pose of ``experiments/resonance.toml`` a pulse on joints 2 and 3
  with the servo holding the pose (:func:`repro.identify.modes.pulse_record`, sensors with their
  noise and quantisation, as on the rig), and the record after a rigid-only T1-fast (its free
  decay at the rest pose after the motion): the matrix pencil's three dominant modes
  (:func:`repro.identify.modes.identify_modes`) beside the sampled closed loop's linearised
  platform modes at the pose (:func:`repro.identify.modes.model_modes`), and the difference.
- The spread: the model's modes at ``spread_points`` poses along T1's out move and along T2, the
  range each mode's frequency covers while the arm moves.
- The shapers (:mod:`repro.loop.shaping`) designed from the modes identified at the rest pose
  (``trajectories.shaper_frequencies`` holds them for the runs; the study prints the numbers it
  found): impulse times and amplitudes, duration, the residual left on each identified mode and
  the worst over each mode's spread, and the sensitivity curves V(f) for the figure.

The study simulates a few seconds per pose and linearises the loop at about 10 poses (a minute
on one core); nothing is cached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from repro.analysis.metric_registry import name as metric_name
from repro.fileio import atomic_write_text
from repro.identify.modes import Mode, identify_modes, match_modes, model_modes, pulse_record
from repro.loop import shaping
from repro.loop.poses import POSES, pose_of
from repro.loop.trajectories import make_trajectory, sample
from repro.model.params import EXPERIMENTS_DIR, Params, ParamsError
from repro.studies.study_file import number, read_study_file

#: The study's file.
RESONANCE_FILE = EXPERIMENTS_DIR / "resonance.toml"
#: Output tables (under the data folder).
MODES_TABLE = "resonance.csv"
SHAPERS_TABLE = "shapers.csv"
CURVES_TABLE = "shaper_curves.csv"
#: The poses a pulse may be given at.
#: Hz: the sensitivity curves' range and resolution.
CURVE_RANGE = (1.5, 5.5)
CURVE_POINTS = 801


@dataclass(frozen=True)
class ResonanceSpec:
    params: Params
    record: float
    poses: tuple[str, ...]
    spread_points: int
    max_order: int
    frequency_tolerance: float = 0.01  # -, relative
    damping_tolerance: float = 0.01    # -, absolute
    path: Path = RESONANCE_FILE


def load_resonance_spec(path: str | Path = RESONANCE_FILE) -> ResonanceSpec:
    """Read ``experiments/resonance.toml`` (one-line :class:`ParamsError` on bad input)."""
    params, v, path = read_study_file(path, "resonance")
    where = f"{path}: resonance"
    record = number(v, "record", where, minimum=1.0)
    if record > 60.0:
        raise ParamsError(f"{where}.record: at most 60 s, got {record:g}")
    poses = v.get("poses")
    if not (isinstance(poses, list) and poses and all(p in POSES for p in poses)):
        raise ParamsError(f"{where}.poses: expected a list of {', '.join(POSES)}")
    points = v.get("spread_points")
    if not (isinstance(points, int) and not isinstance(points, bool) and 2 <= points <= 50):
        raise ParamsError(f"{where}.spread_points: expected an integer in 2 .. 50")
    order = v.get("max_order")
    if not (isinstance(order, int) and not isinstance(order, bool) and 3 <= order <= 100):
        raise ParamsError(f"{where}.max_order: expected an integer in 3 .. 100")
    f_tol = number(v, "frequency_tolerance", where, minimum=0.0)
    z_tol = number(v, "damping_tolerance", where, minimum=0.0)
    return ResonanceSpec(params, record, tuple(poses), points, order, f_tol, z_tol, path)


def spread_poses(params: Params, points: int) -> dict[str, np.ndarray]:
    """(points, 6) poses along T1's out move and along T2 (each from the rest pose), by name."""
    plain = params.replace(**{"trajectories.shaper": "none"})
    rest = np.array(params.arm.rest_pose, dtype=float)
    far = rest + np.asarray(params.trajectories.t1_move, dtype=float)
    s = np.linspace(0.0, 1.0, points)
    t2 = make_trajectory(plain, "T2")
    # T2 at equal steps of its angle: its time law is monotonic, so of its time too; the last
    # point is the rest pose again, so take the points of the open interval's end instead
    times = np.linspace(0.0, t2.motion_time, points + 1)[:-1]
    return {"T1": rest + s[:, None] * (far - rest), "T2": sample(t2, times)[0]}


@dataclass
class ResonanceStudy:
    spec: ResonanceSpec
    modes: pd.DataFrame    # one row per record and mode
    spread: pd.DataFrame   # per motion and mode: min and max model frequency over its poses
    shapers: pd.DataFrame  # one row per shaper
    curves: pd.DataFrame   # f_hz and one column per shaper (V on the rest pose's first mode)
    designed: tuple[list[Mode], list[Mode]]  # (identified, model) at the rest pose


def _mode_rows(source: str, pose: str, found: list[Mode], model: list[Mode]) -> list[dict]:
    rows = []
    for k, (m, ref) in enumerate(zip(match_modes(found, model), model, strict=True)):
        nan = math.nan
        rows.append({"record": source, "pose": pose, "mode": k + 1,
                     "identified_hz": m.natural_frequency if m else nan,
                     "model_hz": ref.natural_frequency,
                     "difference_pct": (100 * (m.natural_frequency / ref.natural_frequency - 1)
                                        if m else nan),
                     "identified_zeta": m.damping if m else nan, "model_zeta": ref.damping,
                     "model_platform_share": ref.platform_share,
                     "energy_m2": m.energy if m else nan})
    return rows


def _free_decay_after_t1(params: Params, record: float) -> np.ndarray:
    """(3, N) rope readings (m) over ``record`` s after a rigid-only T1-fast ends (rest pose)."""
    from repro.loop.simulate import simulate

    motion = make_trajectory(params, "T1-fast")
    r = simulate(params, motion, motion.motion_time + record)
    if r.status != "ok":
        raise RuntimeError(f"rigid-only T1-fast: {r.reason}")
    return r.m[r.t >= motion.motion_time - 1e-9].T


def run_resonance(spec: ResonanceSpec | None = None) -> ResonanceStudy:
    """Identify, compare, design (see the module docstring)."""
    spec = spec if spec is not None else load_resonance_spec()
    params = spec.params.replace(**{"trajectories.shaper": "none"})
    ts = 1.0 / params.simulation.sample_rate
    rows: list[dict] = []
    designed: tuple[list[Mode], list[Mode]] | None = None
    for name in spec.poses:
        pose = pose_of(params, name)
        _, readings, _ = pulse_record(params, pose, spec.record)
        found = identify_modes(readings, ts, max_order=spec.max_order)
        model = model_modes(params, pose)
        rows += _mode_rows("pulse", name, found, model)
        if name == "rest":
            designed = (found, model)
    readings = _free_decay_after_t1(params, spec.record)
    rest_model = model_modes(params)
    rows += _mode_rows("after T1-fast", "rest", identify_modes(readings, ts,
                                                                max_order=spec.max_order),
                       rest_model)
    if designed is None:
        designed = (identify_modes(pulse_record(params, pose_of(params, "rest"),
                                                spec.record)[1], ts), rest_model)

    spread_rows = []
    for motion, poses in spread_poses(params, spec.spread_points).items():
        freqs = np.array([[m.natural_frequency for m in model_modes(params, p)] for p in poses])
        for k in range(freqs.shape[1]):
            spread_rows.append({"motion": motion, "mode": k + 1, "min_hz": freqs[:, k].min(),
                                "max_hz": freqs[:, k].max()})
    spread = pd.DataFrame(spread_rows)

    found = designed[0]
    f = np.array([m.natural_frequency for m in found])
    z = np.array([m.damping for m in found])
    tol = params.trajectories.shaper_tolerance
    grid = np.linspace(*CURVE_RANGE, CURVE_POINTS)
    curves = {"f_hz": grid}
    shaper_rows = []
    for kind in shaping.SHAPERS[1:]:
        s = shaping.design_shaper(kind, f, z, tol)
        assert s is not None
        curves[kind] = shaping.residual(s, grid, float(z[0]))
        row: dict = {"shaper": kind, "duration_s": s.duration, "impulses": len(s.times),
                     "times_s": " ".join(f"{t:.4f}" for t in s.times),
                     "amplitudes": " ".join(f"{a:.4f}" for a in s.amplitudes)}
        for k in range(len(f)):
            row[f"V_mode{k + 1}"] = float(shaping.residual(s, f[k], float(z[k])))
            span = spread[spread["mode"] == k + 1]
            lo, hi = float(span.min_hz.min()), float(span.max_hz.max())
            band = np.linspace(min(lo, f[k]), max(hi, f[k]), 401)
            row[f"V_mode{k + 1}_worst_over_poses"] = float(
                shaping.residual(s, band, float(z[k])).max())
        shaper_rows.append(row)
    return ResonanceStudy(spec, pd.DataFrame(rows), spread, pd.DataFrame(shaper_rows),
                          pd.DataFrame(curves), designed)


def write_resonance_tables(study: ResonanceStudy, data_dir: str | Path) -> list[Path]:
    """``resonance.csv`` (modes), ``shapers.csv``, ``shaper_curves.csv`` under ``data_dir``."""
    d = Path(data_dir)
    spread = study.spread.rename(columns={"mode": "spread_mode"})
    modes = pd.concat([study.modes, spread], ignore_index=True) if len(spread) else study.modes
    return [atomic_write_text(d / MODES_TABLE, modes.to_csv(index=False, float_format="%.6g")),
            atomic_write_text(d / SHAPERS_TABLE,
                              study.shapers.to_csv(index=False, float_format="%.6g")),
            atomic_write_text(d / CURVES_TABLE,
                              study.curves.to_csv(index=False, float_format="%.6g"))]


def resonance_lines(study: ResonanceStudy) -> list[str]:
    """The study in words, for the command line."""
    out = ["modes: identified by the matrix pencil from the rope sensors (noise on) against the "
           "sampled closed loop linearised at the pose (Coulomb slope at rest)"]
    for r in study.modes.itertuples():
        if not math.isfinite(r.identified_hz):
            out.append(f"  {r.record:13s} {r.pose:8s} mode {r.mode}: not seen in the record "
                       f"(model {r.model_hz:.4f} Hz, zeta {r.model_zeta:.4f})")
            continue
        out.append(f"  {r.record:13s} {r.pose:8s} mode {r.mode}: {r.identified_hz:.4f} Hz "
                   f"(model {r.model_hz:.4f} Hz, {r.difference_pct:+.2f} %), zeta "
                   f"{r.identified_zeta:.4f} (model {r.model_zeta:.4f})")
    out.append("model's frequency spread over the motions' poses:")
    for r in study.spread.itertuples():
        out.append(f"  {r.motion} mode {r.mode}: {r.min_hz:.4f} .. {r.max_hz:.4f} Hz")
    out.append(f"shapers designed from the rest pose's identified modes (per mode: "
               f"{metric_name('shaper_residual')}; worst: over the mode's spread):")
    n = sum(1 for c in study.shapers.columns if c.startswith("V_mode") and "worst" not in c)
    for r in study.shapers.to_dict("records"):
        vs = ", ".join(f"mode {k + 1} {r[f'V_mode{k + 1}']:.3f} (worst "
                       f"{r[f'V_mode{k + 1}_worst_over_poses']:.3f})" for k in range(n))
        out.append(f"  {r['shaper']:5s} +{r['duration_s']:.4f} s, {r['impulses']} impulses: "
                   f"{vs}")
    found = study.designed[0]
    out.append("trajectories.shaper_frequencies = ["
               + ", ".join(f"{m.natural_frequency:.4f}" for m in found) + "] Hz, "
               "shaper_damping = [" + ", ".join(f"{m.damping:.4f}" for m in found) + "]")
    if not all(math.isfinite(m.natural_frequency) for m in found):
        out.append("warning: a mode was not found")
    return out + design_check(study)


#: The ``[trajectories]`` keys of ``base.toml`` the identification sets (``--write``).
DESIGN_KEYS = ("shaper_frequencies", "shaper_damping")


def design_lines(study: ResonanceStudy) -> list[str]:
    """The ``base.toml`` lines of the shapers' design numbers (Hz; -), 4 decimals, from the
    rest pose's identified modes, with this command and the record as their source."""
    found = study.designed[0]
    where = (f"the {len(found)} modes the rope sensors see, identified by the matrix pencil "
             f"from a {study.spec.record:g} s free decay after a pulse on joints 2 and 3 at the "
             "rest pose (T1's and T2's start and end, where the residual vibration is "
             "measured), sensors with their noise and quantisation; ascending")
    freqs = ", ".join(f"{m.natural_frequency:.4f}" for m in found)
    damps = ", ".join(f"{m.damping:.4f}" for m in found)
    return [f'shaper_frequencies = {{ value = [{freqs}], unit = "Hz", source = "repro resonance '
            f'--write (issue 26): {where}" }}',
            f'shaper_damping = {{ value = [{damps}], unit = "-", source = "repro resonance '
            f'--write (issue 26): the identified modes\' damping ratios (same record as '
            f'shaper_frequencies)" }}']


def write_design(study: ResonanceStudy, path: str | Path) -> Path:
    """Write :func:`design_lines` over their lines in ``path``'s ``[trajectories]`` table,
    keeping the rest of the file and its mode (:func:`repro.studies.trajectory_design.
    write_design`: a missing key is a :class:`ParamsError`, a read-only file refused)."""
    from repro.studies.trajectory_design import write_design as write_lines

    if not all(math.isfinite(m.natural_frequency) for m in study.designed[0]):
        raise ParamsError(f"{path}: a mode was not identified; nothing written")
    return write_lines(design_lines(study), path)


def design_check(study: ResonanceStudy) -> list[str]:
    """``warning:`` lines where the parameter set's ``trajectories.shaper_frequencies`` /
    ``shaper_damping`` (what the shaped runs use) differ from this identification by more than
    the study file's ``frequency_tolerance`` (relative) / ``damping_tolerance`` (absolute), or
    hold another number of modes; no lines when they agree."""
    tr = study.spec.params.trajectories
    freqs, damps = list(tr.shaper_frequencies), list(tr.shaper_damping)
    found = study.designed[0]
    fix = "`repro resonance --write` writes the identified ones into base.toml"
    if len(freqs) != len(found) or len(damps) != len(found):
        return [f"warning: trajectories.shaper_frequencies / shaper_damping hold {len(freqs)} / "
                f"{len(damps)} modes, the identification {len(found)}: {fix}"]
    f_tol, z_tol = study.spec.frequency_tolerance, study.spec.damping_tolerance
    out = []
    for k, (m, f, z) in enumerate(zip(found, freqs, damps, strict=True)):
        if not math.isfinite(m.natural_frequency):
            continue  # resonance_lines says a mode was not found
        df = f / m.natural_frequency - 1.0
        if abs(df) > f_tol:
            out.append(f"warning: trajectories.shaper_frequencies[{k}] = {f:g} Hz is "
                       f"{100 * df:+.2f} % off the identified {m.natural_frequency:.4f} Hz "
                       f"(tolerance {100 * f_tol:g} %): the shapers are designed on stale "
                       f"modes; {fix}")
        if abs(z - m.damping) > z_tol:
            out.append(f"warning: trajectories.shaper_damping[{k}] = {z:g} differs from the "
                       f"identified {m.damping:.4f} by {z - m.damping:+.4f} (tolerance "
                       f"{z_tol:g}); {fix}")
    return out
