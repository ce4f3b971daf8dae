"""How strongly the experiments' motions excite the platform (issue 12 section 2):
``repro excitation``.

- :func:`run_excitation`: T1 under rigid-body control only (no damper) for each velocity
  profile and move time of ``experiments/excitation.toml``; the one vibration metric
  (:func:`repro.analysis.metrics.residual_vibration`, rope sensors m2 and m3) over the claims'
  window after the motion, beside the sensors' noise floor
  (:func:`repro.analysis.metrics.reading_noise_rms`). Runs go through the one runner
  (:func:`repro.runs.executors.run_points`), so they are stored and cached.
- :func:`undamped_excitation`: for each figure's undamped run (Fig. 7 and 8: ``kd0``; Fig. 9
  and 10 have none, so their PD baseline ``kdp4-kdv0.25``), the peak oscillation and the
  residual vibration in units of the noise floor.

Ratios to the noise use the raw RMS of the readings (noise included), so pure noise reads 1.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from repro.analysis import metrics as mt
from repro.analysis.metric_registry import name as metric_name
from repro.analysis.metric_registry import value_text
from repro.fileio import atomic_write_text
from repro.model.params import EXPERIMENTS_DIR, Params, ParamsError
from repro.runs.executors import Executor, PointsReport, ProgressState, run_points
from repro.runs.experiment import Experiment, RunSpec, run_config
from repro.runs.store import RunStore, StoredRun
from repro.studies.study_file import number, read_study_file

#: The study's file.
EXCITATION_FILE = EXPERIMENTS_DIR / "excitation.toml"
#: Output table (under the data folder).
TABLE_NAME = "excitation.csv"
#: The runs whose excitation the report states, by figure: (experiment, label, what it is).
UNDAMPED_RUNS = (("fig7", "kd0", "rigid-body control only (T1-fast)"),
                 ("fig7", "kd0-slow", "rigid-body control only (T1-slow)"),
                 ("fig8", "kd0", "rigid-body control only (T1-fast)"),
                 ("fig9", "kdp4-kdv0.25", "PD baseline, no undamped run (T2)"),
                 ("fig10", "kdp4-kdv0.25", "PD baseline, no undamped run (T2)"))


@dataclass(frozen=True)
class ExcitationSpec:
    """The study's numbers: move times (s) per profile, the window after the motion (s)."""

    params: Params
    factors: tuple[float, ...]
    profiles: tuple[str, ...]
    window: float
    path: Path = EXCITATION_FILE

    @property
    def move_times(self) -> tuple[float, ...]:
        fast = self.params.trajectories.t1_fast_move_time
        return tuple(round(f * fast, 6) for f in self.factors)


def load_excitation_spec(path: str | Path = EXCITATION_FILE) -> ExcitationSpec:
    """Read ``experiments/excitation.toml`` (one-line :class:`ParamsError` on bad input)."""
    params, v, path = read_study_file(path, "excitation")
    where = f"{path}: excitation"
    factors = v.get("factors")
    if not (isinstance(factors, list) and factors
            and all(isinstance(f, int | float) and not isinstance(f, bool) and 0 < f <= 100
                    for f in factors)):
        raise ParamsError(f"{where}.factors: expected a list of numbers in (0, 100]")
    profiles = v.get("profiles")
    from repro.loop.trajectories import PROFILES
    if not (isinstance(profiles, list) and profiles and all(p in PROFILES for p in profiles)):
        raise ParamsError(f"{where}.profiles: expected a list of {', '.join(PROFILES)}")
    window = number(v, "window", where, minimum=0.1)
    return ExcitationSpec(params, tuple(float(f) for f in factors), tuple(profiles), window,
                          path)


def _label(profile: str, move_time: float) -> str:
    return f"{profile}/T{move_time:.3f}"


def excitation_configs(spec: ExcitationSpec) -> dict[str, dict[str, Any]]:
    """The study's run configs by label ``<profile>/T<move time>``: T1-fast with the move time
    and profile set, rigid-body control only, simulated to the window's end."""
    from repro.loop.trajectories import make_trajectory

    out = {}
    for profile in spec.profiles:
        for move_time in spec.move_times:
            params = spec.params.replace(**{"trajectories.profile": profile,
                                            "trajectories.t1_fast_move_time": move_time})
            motion = make_trajectory(params, "T1-fast").motion_time
            exp = Experiment(name="excitation", path=spec.path, figure=0,
                             title="excitation study", params=params, runs=())
            label = _label(profile, move_time)
            run = RunSpec(label=label, damper="none", kdp=0.0, kdv=0.0, trajectory="T1-fast",
                          duration=round(motion + spec.window, 6), seed=params.sensors.seed,
                          source="repro excitation (issue 12)")
            out[label] = run_config(exp, run)
    return out


def vibration_to_noise(run: StoredRun, window: float = 2.0) -> dict[str, float]:
    """A run's excitation: noise floor (m), residual vibration after the motion (m, the one
    metric, noise removed), its raw RMS over [motion end, + ``window`` s] and the largest
    1 Hz high-passed reading during the whole run, both in units of the noise floor."""
    start, stop = run.motion_time, run.motion_time + window
    combined, *per = mt.residual_vibration(run, start, stop)
    raw = math.sqrt(sum(r * r for r in per) / len(per))
    floor = mt.reading_noise_rms(run.config)
    rate = mt.sample_rate(run)
    peak = max(float(np.max(np.abs(mt.highpass(run.column(c), rate, 1.0))))
               for c in mt.VIBRATION_SENSORS)
    return {"noise_m": floor, "residual_m": combined, "residual_raw_m": raw,
            "residual_to_noise": raw / floor if floor > 0 else math.inf, "peak_m": peak,
            "peak_to_noise": peak / floor if floor > 0 else math.inf}


@dataclass
class ExcitationStudy:
    spec: ExcitationSpec
    table: pd.DataFrame
    report: PointsReport


def run_excitation(spec: ExcitationSpec | None = None, store: RunStore | None = None,
                   executor: Executor | None = None, *, force: bool = False,
                   retry_failed: bool = False,
                   progress: Callable[[ProgressState], None] | None = None) -> ExcitationStudy:
    """Run (what is not stored of) the study and tabulate it: one row per profile and move
    time (profile, move_time_s, move_s: each move's own duration, motion_time_s, status,
    noise_mm, residual_mm (the registry's ``excitation_vibration``, noise removed),
    residual_raw_mm (``excitation_rms``, noise included), residual_to_noise, peak_to_noise,
    designed: "T1-fast" / "T1-slow" / "")."""
    spec = spec if spec is not None else load_excitation_spec()
    store = store if store is not None else RunStore()
    configs = excitation_configs(spec)
    report = run_points(configs, store, executor, force=force, retry_failed=retry_failed,
                        progress=progress)
    report.raise_if_lost("excitation study")
    tr = spec.params.trajectories
    designed = {round(tr.t1_fast_move_time, 6): "T1-fast", round(tr.t1_slow_move_time, 6):
                "T1-slow"}
    rows = []
    for profile in spec.profiles:
        for move_time in spec.move_times:
            run = report.runs[_label(profile, move_time)]
            # each move's own duration: the ruckig move lasts longer than the move time whose
            # trapezoid limits it takes (T1 is two moves and a dwell)
            own = 0.5 * (run.motion_time - spec.params.trajectories.t1_dwell)
            row = {"profile": profile, "move_time_s": move_time, "move_s": round(own, 6),
                   "motion_time_s": run.motion_time, "status": run.status,
                   "designed": designed.get(move_time, "") if profile == tr.profile else ""}
            if run.status == "ok":
                v = vibration_to_noise(run, spec.window)
                row.update(noise_mm=1e3 * v["noise_m"], residual_mm=1e3 * v["residual_m"],
                           residual_raw_mm=1e3 * v["residual_raw_m"],
                           residual_to_noise=v["residual_to_noise"],
                           peak_to_noise=v["peak_to_noise"])
            else:
                row.update(noise_mm=math.nan, residual_mm=math.nan, residual_raw_mm=math.nan,
                           residual_to_noise=math.nan, peak_to_noise=math.nan)
            rows.append(row)
    return ExcitationStudy(spec, pd.DataFrame(rows), report)


def write_excitation_table(study: ExcitationStudy, data_dir: str | Path) -> Path:
    """``<data_dir>/excitation.csv``."""
    return atomic_write_text(Path(data_dir) / TABLE_NAME,
                             study.table.to_csv(index=False, float_format="%.6g"))


def undamped_excitation(runs: Mapping[str, Mapping[str, StoredRun]] | RunStore,
                        window: float = 2.0) -> list[dict[str, Any]]:
    """:func:`vibration_to_noise` of each figure's undamped run (:data:`UNDAMPED_RUNS`), from
    ``runs[experiment][label]`` or a run store (never simulates; a missing run raises
    ``LookupError``). Rows: figure, run, what, trajectory, status, noise_mm, peak_mm,
    peak_to_noise, residual_raw_mm (noise included), residual_to_noise."""
    if isinstance(runs, RunStore):
        from repro.runs.experiment import experiments_runs

        runs = experiments_runs(dict.fromkeys(e for e, _, _ in UNDAMPED_RUNS), runs)
    rows = []
    for exp, label, what in UNDAMPED_RUNS:
        if exp not in runs or label not in runs[exp]:
            raise LookupError(f"no stored run {exp}:{label} (run the experiments first)")
        run = runs[exp][label]
        row: dict[str, Any] = {"figure": exp, "run": label, "what": what,
                               "trajectory": run.config["run"]["trajectory"],
                               "status": run.status}
        if run.status == "ok":
            v = vibration_to_noise(run, window)
            row.update(noise_mm=1e3 * v["noise_m"], peak_mm=1e3 * v["peak_m"],
                       peak_to_noise=v["peak_to_noise"],
                       residual_raw_mm=1e3 * v["residual_raw_m"],
                       residual_to_noise=v["residual_to_noise"])
        rows.append(row)
    return rows


def excitation_lines(study: ExcitationStudy) -> list[str]:
    """The table in words, for the command line and the pipeline's log."""
    out = [value_text("noise_floor", 1e-3 * study.table.noise_mm.dropna().iloc[0])
           if study.table.noise_mm.notna().any() else "no stable run"]
    out.append(f"per move time: {metric_name('excitation_vibration')} (mm); "
               f"{metric_name('excitation_to_noise')}; {metric_name('peak_to_noise')} "
               f"(window {study.spec.window:g} s)")
    for r in study.table.itertuples():
        mark = f"  <- {r.designed}" if r.designed else ""
        own = f" (lasts {r.move_s:.3f} s)" if abs(r.move_s - r.move_time_s) > 1e-6 else ""
        out.append(f"{r.profile:13s} move {r.move_time_s:6.3f} s{own}: "
                   f"{r.residual_mm:.4f} mm; {r.residual_to_noise:5.2f}; {r.peak_to_noise:6.1f}"
                   f" ({r.status}){mark}")
    return out


def undamped_lines(runs: Mapping[str, Mapping[str, StoredRun]] | RunStore) -> list[str]:
    """:func:`undamped_excitation` in words."""
    out = ["undamped runs (Fig. 9/10: PD baseline), in units of one reading's noise std:"]
    for r in undamped_excitation(runs):
        if r["status"] != "ok":
            out.append(f"{r['figure']}:{r['run']} {r['status']}")
            continue
        out.append(f"{r['figure']:5s} {r['run']:13s} {r['trajectory']:8s} "
                   f"{value_text('peak_oscillation', 1e-3 * r['peak_mm'])} = "
                   f"{r['peak_to_noise']:6.1f} x noise, "
                   f"{value_text('excitation_rms', 1e-3 * r['residual_raw_mm'])} = "
                   f"{r['residual_to_noise']:5.2f} x noise")
    return out
