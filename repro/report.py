"""``REPORT.md``: the reproduction's ReScience-style report, written from the stored runs.

The title is marked from the claims' verdicts: [Re] when every claim passes, [~Re] when some
do, [¬Re] when none does. The report holds what was reproduced and how, the figures (relative
links), the claims table, every assumed or calibrated parameter with its reason, the deviations
from the paper with what the data shows about them (computed here, so the numbers follow the
runs), the known modelling deviations, the studies beyond the paper (issue 7: the PD gain
sweep, the robustness Monte Carlo and the claim sensitivity map, read from the tables and
figures those studies wrote; a study not run is one line naming its command), the environment
and how to rerun. Writing the report never simulates: the runs must be stored (``repro run`` or
``repro reproduce``) and the studies run (``repro sweep pd-gains``, ``repro montecarlo``,
``repro sensitivity``).
"""

from __future__ import annotations

import math
import os
import platform
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from repro.analysis import metrics as mt
from repro.analysis.claims import ClaimResult, evaluate_claims, load_claims, settling_band
from repro.analysis.metric_registry import glossary_markdown, seeds_text
from repro.analysis.metric_registry import label as metric_label
from repro.analysis.metric_registry import name as metric_name
from repro.fileio import atomic_write_text
from repro.model.params import Params, load_params
from repro.runs.store import StoredRun

TITLE = ("Real-Time Vibration Control of an Industrial Manipulator Mounted on a Compliant "
         "Base")
AUTHORS = "H. Bassan, H.A. Talebi, R.V. Patel and M. Moallem"
#: Figures linked from the report, in order, with a one-line description.
FIGURE_FILES = (
    ("fig6", "Fig. 6: the trajectories T1 (slow and fast) and T2."),
    ("fig7", "Fig. 7: T1 (fast), sensors 2 and 3; dashed Kdp = Kdv = 0, solid Kdp = 8, Kdv = 0."),
    ("fig8", "Fig. 8: T1 (fast), sensors 2 and 3; solid NN damper, dashed inverse dynamics "
             "(Kdp = Kdv = 0)."),
    ("fig9", "Fig. 9: T2, sensors 2 and 3; solid NN damper, dashed inverse dynamics (Kdp = 4, "
             "Kdv = 0.25)."),
    ("fig10", "Fig. 10: T2 end point in the X-Z plane; desired (solid), with NN (dash), "
              "without NN (+); panel (c), not in the paper, the end-point error over time."),
)
def _percent_list(scales: Any) -> str:
    """The largest deviation of model scales from 1, in %, e.g. "5 %"."""
    return f"{max(abs(1.0 - float(x)) for x in np.ravel(scales)) * 100:.3g} %"


def _joints(values: Any, fmt: str = ".3g") -> str:
    return " / ".join(format(float(v), fmt) for v in values)


def model_statements(params: Params) -> dict[str, str]:
    """What the report says about the model, from the parameters (never written by hand):
    ``plant`` (links, motors, friction), ``motors``, ``control`` (the controller's model, its
    mismatch, Coulomb compensation), ``integrator`` and ``units`` (what the dampers' gains act
    on)."""
    from repro.model.puma import link_side_motors

    a, c, sim, d = params.arm, params.controller, params.simulation, params.damper
    m = link_side_motors(params)
    has_armature = bool(np.any(m["armature"] > 0))
    has_viscous = bool(np.any(m["viscous"] > 0))
    has_coulomb = bool(np.any(m["coulomb"] > 0))
    parts = []
    if has_armature:
        parts.append(f"the motors' armature Jm G^2 ({_joints(m['armature'])} kg m^2 at the "
                     f"links, `arm.motor_inertia`, `arm.gear_ratio`)")
    if has_viscous:
        parts.append(f"viscous friction B G^2 ({_joints(m['viscous'])} N m s/rad, "
                     f"`arm.motor_viscous`)")
    if has_coulomb:
        parts.append(f"Coulomb friction Tc |G| ({_joints(m['coulomb'])} N m, the mean of the "
                     f"two directions) regularised as Tc tanh(rate / zone) with a motor-shaft "
                     f"zone of {a.friction_zone:g} rad/s (`arm.friction_zone`)")
    if parts:
        motors = ("Motors (Corke & Armstrong-Helouvry 1994, published at the motor): "
                  + "; ".join(parts) + "; torques saturate at the motors' limits "
                  f"({_joints(a.torque_limit, 'g')} N m at the links), friction acting on top.")
    else:
        motors = ("No motors: the joints are driven by ideal torques, saturated at "
                  f"{_joints(a.torque_limit, 'g')} N m.")
    missing = [name for name, present in (("motor armature", has_armature),
                                          ("viscous friction", has_viscous),
                                          ("Coulomb friction", has_coulomb)) if not present]
    ctrl_parts = ["the PUMA on a fixed base"]
    if has_armature and np.any(np.asarray(c.model_armature_scale) > 0):
        ctrl_parts.append("with the armature")
    if has_viscous and np.any(np.asarray(c.model_viscous_scale) > 0):
        ctrl_parts.append("and viscous friction")
    ctrl_parts.append(f"Coulomb compensation {c.coulomb_compensation}")
    control = (" ".join(ctrl_parts[:-1]) + f" ({ctrl_parts[-1]}), with "
               f"mass errors up to {_percent_list(c.model_mass_scale)} and inertia errors up "
               f"to {_percent_list(c.model_inertia_scale)} against the plant "
               f"(`controller.model_*_scale`)")
    h = 1.0 / sim.sample_rate / sim.substeps
    integrator = (f"{sim.integrator} at h = Ts/{sim.substeps} = {h * 1e3:.2g} ms, the "
                  f"controller sampling at {sim.sample_rate:g} Hz with zero-order hold")
    units = ("m and rad" if d.delta_units == "SI" else
             " and ".join(d.delta_units.split("-"))) + \
        f" (`damper.delta_units` = \"{d.delta_units}\")"
    plant = ("the platform's heave gamma and tilts alpha, beta on linear springs with light "
             "damping, then the six joints of the PUMA 560 (standard DH, Corke & "
             "Armstrong-Helouvry 1994 link parameters), gravity on")
    sn = params.sensors
    noise = (f"Gaussian noise of {sn.position_noise_std * 1e6:.3g} um std"
             if sn.position_noise_std > 0 else "no noise")
    adc = (f"{sn.adc_bits}-bit quantisation over +-{sn.position_full_scale * 1e3:g} mm"
           if sn.adc_bits else "an ideal converter (no quantisation)")
    estimate = {"exact": "recovered by eq. 12", "newton": "recovered by the exact inverse of "
                "eq. 6 (Newton)", "linear": "estimated by the linear eq. 9",
                "true": "taken from the plant's state (sensing bypassed)"}[sn.estimator]
    sensing = (f"{noise} and {adc}, sampled at {sim.sample_rate:g} Hz; the deflections the "
               f"dampers see are {estimate} (`sensors.estimator` = \"{sn.estimator}\")")
    return {"plant": plant, "motors": motors, "control": control, "integrator": integrator,
            "units": units, "sensing": sensing, "missing": ", ".join(missing)}


def known_deviations(params: Params) -> list[str]:
    """Known modelling deviations from the paper's test-bed (by construction, from the
    parameters)."""
    s = model_statements(params)
    rigid = ("No joint flexibility: links and gears are rigid"
             + (f"; no {s['missing']} in the plant" if s["missing"] else "")
             + (". The Coulomb friction is symmetric, the mean of the published levels for the "
                "two directions (Exudyn's friction element is symmetric)"
                if "Coulomb friction" not in s["missing"] else "") + ".")
    return [
        rigid,
        "Lateral platform motions are neglected, as in the paper (section II): the base has "
        "only the heave gamma and the two tilts alpha, beta.",
        "The platform's mass, inertia, springs and damping are not in the paper; they are "
        "assumed (table below) for a steel X on four coil springs carrying a PUMA 560, so the "
        "platform's natural frequencies, and with them every vibration in Fig. 7-10, are the "
        "model's, not the test-bed's.",
        "The trajectories T1 and T2 are assumed (Fig. 6's curves are not in our copy of the "
        f"paper), as are the units the dampers' gains act on, here {s['units']}, and the "
        "NN's learning gains (calibrated on their own target, never on Fig. 7-10).",
        f"The controller's model of the arm is {s['control']} (section III's 'uncertainties in "
        "the dynamic parameters').",
    ]


@dataclass(frozen=True)
class ReportInputs:
    """Everything the report is written from."""

    runs: Mapping[str, Mapping[str, StoredRun]]   # {experiment: {label: run}}
    results: list[ClaimResult]
    params: Params
    figures_dir: Path
    report_dir: Path
    environment: Mapping[str, str]
    #: Where the studies of issue 7 wrote their tables (the run store's root); None: none
    #: are reported.
    data_dir: Path | None = None


def reproduction_mark(results: Iterable[ClaimResult]) -> str:
    """[Re] if every claim passes, [~Re] if some do, [¬Re] if none does; an "inconclusive"
    claim (within the sensors' noise) counts as not reproduced, as do fail and n/a."""
    verdicts = [r.verdict for r in results]
    passed = sum(v == "pass" for v in verdicts)
    if verdicts and passed == len(verdicts):
        return "[Re]"
    return "[~Re]" if passed else "[¬Re]"


def environment() -> dict[str, str]:
    """Python, platform, the recorded packages' versions
    (:func:`repro.runs.store.package_versions`),
    matplotlib and click, and the git commit."""
    from repro.runs.store import git_commit, package_versions

    env = {"python": sys.version.split()[0], "platform": platform.platform()}
    env.update(package_versions())
    for name in ("matplotlib", "click"):
        try:
            env[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            env[name] = "not installed"
    env["git commit"] = git_commit()
    return env


# ---------------------------------------------------------------------------------------------
# Sections
# ---------------------------------------------------------------------------------------------

def _cell(text: Any) -> str:
    """A markdown table cell: pipes escaped, newlines flattened."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _table(header: list[str], rows: Iterable[Iterable[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _value(v: Any) -> str:
    if isinstance(v, list):
        flat = np.asarray(v, dtype=float).ravel() if v and not isinstance(v[0], str) else v
        return "[" + ", ".join(f"{x:g}" if isinstance(x, float) else str(x) for x in flat) + "]"
    return f"{v:g}" if isinstance(v, float) else str(v)


def _claims_section(results: list[ClaimResult]) -> str:
    rows = []
    for r in results:
        c = r.claim
        rows.append([f"`{c.id}` (Fig. {c.figure}, sec. {c.section})", f"\"{c.sentence}\"",
                     c.criterion(), r.measured(), f"{c.op} {c.threshold_text()}",
                     f"**{r.verdict}**"])
    out = [_table(["claim", "sentence", "criterion", "measured", "threshold", "verdict"], rows)]
    out.append("\nWhy each criterion and threshold (from `experiments/claims.toml`), and the "
               "raw values behind each statistic:\n")
    for r in results:
        raw = r.details()
        out.append(f"- `{r.claim.id}`: {r.claim.why}" + (f" Raw values: {raw}." if raw else
                                                           f" No raw values: {r.measured()}."))
    return "\n".join(out)


def _assumed_section(params: Params) -> str:
    rows = [[f"`{row['name']}`", _value(row["value"]), row["unit"], row["source"]]
            for row in params.rows()
            if row["source"].startswith(("assumed", "calibrated"))]
    return _table(["parameter", "value", "unit", "reason"], rows)


def _runs_section(runs: Mapping[str, Mapping[str, StoredRun]]) -> str:
    rows = []
    for exp, by_label in runs.items():
        for label, r in by_label.items():
            run = r.config.get("run", {})
            rows.append([exp, label, run.get("damper", "?"), _value(run.get("kdp", math.nan)),
                         _value(run.get("kdv", math.nan)), run.get("trajectory", "?"),
                         f"{r.motion_time:g}", f"{r.end_time:g}",
                         r.status + (f" ({r.reason})" if r.reason else "")])
    return _table(["experiment", "run", "damper", "Kdp", "Kdv", "trajectory",
                   "motion ends (s)", "last sample (s)", "status"], rows)


def _figures_section(figures_dir: Path, report_dir: Path) -> str:
    out = []
    for stem, caption in FIGURE_FILES:
        png = figures_dir / f"{stem}.png"
        rel = Path(os.path.relpath(png, report_dir)).as_posix()
        svg = Path(os.path.relpath(figures_dir / f"{stem}.svg", report_dir)).as_posix()
        if png.exists():
            out.append(f"![{caption}]({rel})\n\n*{caption}* ([SVG]({svg}))\n")
        else:
            out.append(f"- {caption} Not drawn yet: `{rel}` is missing (run `repro {stem}`).\n")
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------
# Deviations: what the data shows (numbers computed from the runs)
# ---------------------------------------------------------------------------------------------

def _runs_of(result: ClaimResult, runs: Mapping[str, Mapping[str, StoredRun]]
             ) -> dict[str, StoredRun]:
    by_label = runs.get(result.claim.experiment, {})
    return {lb: by_label[lb] for lb in result.claim.runs_needed() if lb in by_label}


def _noise_note(result: ClaimResult, involved: Mapping[str, StoredRun]) -> str:
    """A caveat if a compared sensor RMS is within twice the reading noise."""
    c = result.claim
    if c.metric not in ("residual_rms", "oscillation_rms") or not involved:
        return ""
    noise = max(mt.reading_noise_rms(r.config) for r in involved.values()) * 1e3  # mm
    if noise <= 0:
        return ""
    low = [f"{c.run if i == 0 else c.reference} on {k} ({v:.3g} mm)"
           for k, vals in result.raw.items() for i, v in enumerate(vals) if v < 2 * noise]
    if not low:
        return ""
    return (f"Near the noise floor: {', '.join(low)} within twice the rope reading's noise "
            f"std ({noise:.3g} mm), so the ratio measures sensor noise as much as vibration "
            f"and is pulled towards 1.")


def _damper_share(run: StoredRun, joint: int) -> tuple[float, float, float]:
    """RMS damper torque (N m), its share of the RMS computed torque (%), and the mean damper
    torque over the run's last second (N m), for one joint."""
    ud, uc = run.column(f"u_d{joint}"), run.column(f"u_c{joint}")
    rms_d = float(np.sqrt(np.mean(ud**2)))
    rms_c = float(np.sqrt(np.mean(uc**2)))
    last = run.t >= run.end_time - 1.0
    return rms_d, (100 * rms_d / rms_c if rms_c > 0 else math.nan), float(np.mean(ud[last]))


def _final_joint_offset(run: StoredRun, joint: int) -> float:
    """Mean tracking error theta_d - theta (mrad) of a joint over the run's last second."""
    last = run.t >= run.end_time - 1.0
    err = run.column(f"theta_des{joint}") - run.column(f"theta{joint}")
    return float(np.mean(err[last])) * 1e3


def _weak_damper_note(involved: Mapping[str, StoredRun]) -> str:
    """A caveat if a PD run with non-zero gains added under 1 % of the computed torque."""
    weak = []
    for r in involved.values():
        spec = r.config.get("run", {})
        if spec.get("damper") != "pd" or not (spec.get("kdp") or spec.get("kdv")):
            continue
        if "u_d2" not in r.to_pandas().columns or not len(r.t):
            continue
        shares = [_damper_share(r, j)[1] for j in (2, 3)]
        if max(shares) < 1.0:
            weak.append(f"`{r.label}`'s PD torque is only {shares[0]:.2g} / {shares[1]:.2g} % "
                        f"of the computed torque on joints 2 / 3")
    if not weak:
        return ""
    return ("; ".join(weak) + " (the gains act on delta in the units of damper.delta_units), "
            "so the PD damper barely acts at all.")


def damper_summary(run: StoredRun) -> str:
    """How much torque a damper run added on joints 2 and 3, against the computed torque."""
    if not len(run.t) or "u_d2" not in run.to_pandas().columns:
        return ""
    parts = []
    for j in (2, 3):
        rms_d, share, last = _damper_share(run, j)
        parts.append(f"joint {j} RMS u_d {rms_d:.3g} N m ({share:.2g} % of the RMS computed "
                     f"torque), mean over the last second {last:+.3g} N m")
    text = "; ".join(parts) + "."
    if "nn_weight_norm" in run.to_pandas().columns:
        w = run.column("nn_weight_norm")
        text += f" NN weight norm {w[0]:.3g} at the start, {w[-1]:.3g} at the end."
    return text


def _vibration_cause(result: ClaimResult, involved: Mapping[str, StoredRun]) -> list[str]:
    """Likely causes of a failed vibration claim, from the measured numbers."""
    c = result.claim
    out = []
    run = involved.get(c.run)
    if c.statistic == "ratio":
        worse = [k for k, v in result.values.items() if v > 1.0]
        if worse and run is not None and run.config.get("run", {}).get("damper") == "nn":
            out.append(f"On {', '.join(worse)} the NN run vibrates more than `{c.reference}` "
                       f"(ratio above 1): likely cause, the damper's learned torque excites "
                       f"the platform there instead of damping it (the sign matrix and the "
                       f"calibrated learning gains K1, K2 are this model's).")
        elif not worse:
            out.append("The damper reduces the vibration, but by less than the criterion "
                       "asks.")
    if c.metric == "settling_time" and c.band_reference and c.band_reference in involved:
        ref = involved[c.band_reference]
        if run is not None and ref is not run:
            times = []
            for sig in c.signals:
                band = settling_band(c, run, ref, str(sig))
                times.append(f"{sig} {mt.settling_time(ref, str(sig), ref.motion_time, band):.3g}"
                             f" s")
            out.append(f"`{ref.label}` settles into the same band in {', '.join(times)}.")
    return out


def _tracking_cause(result: ClaimResult, involved: Mapping[str, StoredRun]) -> list[str]:
    run = involved.get(result.claim.run)
    if run is None or "u_d2" not in run.to_pandas().columns:
        return []
    worse = [k for k, v in result.values.items() if v > result.claim.threshold]
    shares = []
    for k in worse:
        j = int(k.split()[-1])
        shares.append(f"{k}: {_damper_share(run, j)[1]:.2g} %")
    if not shares:
        return []
    return [f"Likely cause: computed torque (eq. 2) sees the damper's torque as an unmodelled "
            f"disturbance, and the damper's RMS torque is a sizeable share of the computed "
            f"torque ({', '.join(shares)})."]


def _endpoint_cause(result: ClaimResult, involved: Mapping[str, StoredRun]) -> list[str]:
    out = []
    errs = {}
    for r in involved.values():
        if not len(r.t):
            continue
        err = mt.endpoint_error(r) * 1e3
        during, after = r.t <= r.motion_time, r.t > r.motion_time
        errs[r.label] = (float(np.sqrt(np.mean(err[during] ** 2))),
                         float(np.sqrt(np.mean(err[after] ** 2))) if np.any(after) else math.nan)
        x0 = r.column("x_ee")[0] - r.column("x_ee_des")[0]
        z0 = r.column("z_ee")[0] - r.column("z_ee_des")[0]
        out.append(f"`{r.label}`: end-point error RMS {errs[r.label][0]:.3g} mm during the "
                   f"motion, {errs[r.label][1]:.3g} mm after it (static offset at t = 0 of "
                   f"{math.hypot(x0, z0) * 1e3:.3g} mm removed).")
    c = result.claim
    run = involved.get(c.run)
    if c.run in errs and c.reference in errs and run is not None:
        (d_run, a_run), (d_ref, a_ref) = errs[c.run], errs[c.reference]
        if a_run > a_ref:
            offs = {lb: [_final_joint_offset(involved[lb], j) for j in (2, 3)]
                    for lb in (c.run, c.reference)}
            text = (f"After the motion the joints settle off their targets: mean theta_d - "
                    f"theta over the last second {offs[c.run][0]:+.3g} / {offs[c.run][1]:+.3g} "
                    f"mrad (joints 2 / 3) with `{c.run}`, {offs[c.reference][0]:+.3g} / "
                    f"{offs[c.reference][1]:+.3g} mrad with `{c.reference}`")
            if "u_d2" in run.to_pandas().columns:
                last = [_damper_share(run, j)[2] for j in (2, 3)]
                text += (f"; `{c.run}`'s damper still applies {last[0]:+.3g} / {last[1]:+.3g} "
                         f"N m then, which the computed torque, having no integral action, "
                         f"balances only with a joint error")
            out.append(text + ".")
        out.append(_compare_errors(c.run, c.reference, (d_run, d_ref), (a_run, a_ref)))
    return out


#: Relative difference below which two end-point errors are called about equal in words.
SAME_ERROR = 0.05


def _compare_errors(run: str, ref: str, during: tuple[float, float],
                    after: tuple[float, float]) -> str:
    """``run``'s end-point error against ``ref``'s during and after the motion, in words with
    the numbers (RMS, mm): "larger", "smaller" or "about equal" (within ``SAME_ERROR``)."""
    def word(a: float, b: float) -> str:
        if not (math.isfinite(a) and math.isfinite(b)):
            return "not comparable"
        if abs(a - b) <= SAME_ERROR * max(abs(a), abs(b)):
            return "about equal"
        return "larger" if a > b else "smaller"

    parts = []
    for when, (a, b) in (("during the motion", during), ("after it", after)):
        parts.append(f"{when} {word(a, b)} ({a:.3g} against {b:.3g} mm)")
    text = f"`{run}`'s end-point error against `{ref}`'s: " + ", ".join(parts) + "."
    if word(*during) == "larger":
        text += (f" During the motion `{run}`'s torque disturbs the computed-torque tracking "
                 f"more than it removes vibration.")
    return text


def deviation_notes(results: Iterable[ClaimResult],
                    runs: Mapping[str, Mapping[str, StoredRun]]) -> list[str]:
    """One paragraph per claim that is not reproduced, with what the data shows and the likely
    cause, and a caveat for passing claims whose numbers sit at the sensor noise floor."""
    notes = []
    for r in results:
        involved = _runs_of(r, runs)
        c = r.claim
        noise = _noise_note(r, involved)
        weak = _weak_damper_note(involved)
        if r.verdict == "pass":
            caveats = " ".join(x for x in (noise, weak) if x)
            if caveats:
                notes.append(f"- `{c.id}` passes, with a caveat. {caveats}")
            continue
        head = (f"- `{c.id}` ({r.verdict}): measured {r.measured()} against "
                f"{c.op} {c.threshold_text()}.")
        obs = [x for x in (noise, weak) if x]
        for x in involved.values():
            if x.status != "ok":
                obs.append(f"Run `{x.label}` is {x.stop_note}: the instability itself is the "
                           f"result here, not a crash.")
        if r.verdict == "fail" and all(x.status == "ok" for x in involved.values()):
            if c.metric == "endpoint_error_rms":
                obs += _endpoint_cause(r, involved)
            elif c.metric == "joint_error_rms":
                obs += _tracking_cause(r, involved)
            else:
                obs += _vibration_cause(r, involved)
        notes.append(" ".join([head, *obs]))
    return notes


def damper_notes(runs: Mapping[str, Mapping[str, StoredRun]]) -> list[str]:
    """:func:`damper_summary` of every damper run (PD with a non-zero gain, or NN), once per
    distinct run."""
    seen = set()
    out = []
    for exp, by_label in runs.items():
        for label, r in by_label.items():
            spec = r.config.get("run", {})
            key = (label, spec.get("trajectory"), spec.get("damper"), spec.get("kdp"),
                   spec.get("kdv"))
            active = spec.get("damper") == "nn" or (spec.get("damper") == "pd" and (
                spec.get("kdp", 0) or spec.get("kdv", 0)))
            if key in seen or not active:
                continue
            seen.add(key)
            text = damper_summary(r)
            if text:
                out.append(f"- `{label}` ({exp}, {spec.get('trajectory')}): {text}")
    return out


# ---------------------------------------------------------------------------------------------
# Beyond the paper: the studies of issue 7 (read from their tables, never simulated)
# ---------------------------------------------------------------------------------------------

#: The studies' commands, as the report names them.
SWEEP_COMMAND = "repro sweep pd-gains"
MONTECARLO_COMMAND = "repro montecarlo"
SENSITIVITY_COMMAND = "repro sensitivity"
UNITS_COMMAND = "repro units"


def _rel(path: Path, report_dir: Path) -> str:
    return Path(os.path.relpath(Path(path).resolve(), report_dir)).as_posix()


def _figure(png: Path, caption: str, report_dir: Path, command: str) -> str:
    """A figure linked relative to the report (with its SVG if drawn), or one line saying it
    is missing and which command draws it."""
    rel = _rel(png, report_dir)
    if not png.exists():
        return f"- {caption} Not drawn here: `{rel}` is missing (run `{command}`)."
    svg = png.with_suffix(".svg")
    link = f" ([SVG]({_rel(svg, report_dir)}))" if svg.exists() else ""
    return f"![{caption}]({rel})\n\n*{caption}*{link}"


def _animation_section(figures_dir: Path, report_dir: Path) -> str:
    """Fig. 8's two runs animated (``repro.pipeline``: poster frame and its MP4 or GIF)."""
    stem = figures_dir / "animation-fig8"
    head = "### Fig. 8 animated"
    poster = stem.with_suffix(".png")
    videos = [v for v in (stem.with_suffix(".mp4"), stem.with_suffix(".gif")) if v.exists()]
    if not poster.exists() or not videos:
        return (f"{head}\n\n- Not rendered here (run `repro animate fig8:nn fig8:kd0 -o "
                f"{_rel(stem.with_suffix('.mp4'), report_dir)}`).")
    links = ", ".join(f"[{v.suffix[1:].upper()}]({_rel(v, report_dir)})" for v in videos)
    return (f"{head}\n\nThe arm and the platform of Fig. 8's NN run (left) and its run "
            f"without a damper (right), drawn from the stored joint angles and deflections "
            f"(the platform's deflection magnified, as the frame says), beside sensors 2 and 3 "
            f"with a moving cursor: {links}.\n\n"
            f"![Fig. 8 animated: poster frame]({_rel(poster, report_dir)})")


def _not_run(command: str, what: str) -> str:
    return f"- Not run here: `{command}` (no {what})."


def _unreadable(command: str, what: str, error: Exception) -> str:
    return f"- Cannot read {what} ({_cell(error)}); run `{command}` again."


def _fmt(v: Any, digits: int = 3) -> str:
    """A table number: ``digits`` significant digits, "n/a" for NaN; text as is."""
    if isinstance(v, str):
        return v
    if v is None or v is pd.NA:
        return "n/a"
    if isinstance(v, bool | np.bool_):
        return str(v)
    if isinstance(v, int | np.integer):
        return str(v)
    if isinstance(v, float | np.floating):
        return "n/a" if math.isnan(v) else f"{v:.{digits}g}"
    return str(v)


def _frame_table(frame: Any) -> str:
    return _table([str(c) for c in frame.columns],
                  [[_fmt(v) for v in row] for row in frame.itertuples(index=False)])


def _gains(values: Iterable[float]) -> str:
    return "{" + ", ".join(f"{v:g}" for v in values) + "}"


def _mm(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{1e3 * x:.4f} mm"


def _mrad(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{1e3 * x:.2f} mrad"


def best_pd_criterion(r: Any) -> str:
    """The best PD point's criterion (:meth:`repro.studies.sweep.SweepResult.best`) in words."""
    floor = r.rigid.noise_floor
    noise = f"noise floor {1e3 * floor:.4f} mm removed" if floor == floor else (
        "noise floor removed")
    return (f"least {metric_name('residual_vibration')} ({noise}) among stable points whose "
            f"{metric_name('joint_error')} is at most {r.tracking_tolerance:g}x rigid-only "
            f"control's {_mrad(r.rigid.joint_error)}")


def _nn_against_best(r: Any) -> str:
    """The NN's values against the best PD point and rigid-only control, and the verdict of
    ``nn-beats-best-pd`` as the sweep's claims table gives it."""
    best = r.best()
    nn, rigid = r.nn, r.rigid
    text = (f"NN damper {seeds_text(1)} ({nn.status}): {metric_name('residual_vibration')} "
            f"{_mm(nn.vibration)}, {metric_name('joint_error')} {_mrad(nn.joint_error)}")
    if rigid.joint_error > 0:
        text += f" ({nn.joint_error / rigid.joint_error:.2f}x rigid's)"
    if best is not None and best.vibration_m > 0 and nn.vibration == nn.vibration:
        ratio = nn.vibration / best.vibration_m
        than = "less" if ratio < 1 else ("more" if ratio > 1 else "as much")
        text += (f"; {ratio:.2f}x the best PD point's {metric_name('residual_vibration')}: "
                 f"the NN vibrates {than} than with the best PD gains")
    elif best is None:
        text += "; no PD point qualifies as best, so there is nothing to beat"
    verdict = next((c.verdict for c in r.claims if c.id == "nn-beats-best-pd"), None)
    if verdict is not None:
        text += f" (claim `nn-beats-best-pd`: **{verdict}**)"
    return (text + f". Rigid only: {metric_name('residual_vibration')} "
            f"{_mm(rigid.vibration)}, {metric_name('joint_error')} {_mrad(rigid.joint_error)}.")


def _sweep_trajectory(r: Any, tag: str, table: Path, figures_dir: Path,
                      report_dir: Path) -> str:
    from repro.figures.sweep_maps import figure_name

    best = r.best()
    grid = (f"{len(r.kdp)} x {len(r.kdv)} grid, K_dp in {_gains(r.kdp)} and K_dv in "
            f"{_gains(r.kdv)} ({r.delta_units} units of damper.delta_units), "
            f"`{_rel(table, report_dir)}`")
    if best is None:
        best_text = f"none qualifies. Criterion: {best_pd_criterion(r)}."
    else:
        best_text = (f"K_dp = {best.kdp:g}, K_dv = {best.kdv:g}: "
                     f"{metric_name('residual_vibration')} {_mm(best.vibration_m)}, "
                     f"{metric_name('joint_error')} {_mrad(best.joint_error_rad)}. "
                     f"Criterion: {best_pd_criterion(r)}.")
    command = SWEEP_COMMAND + (f" --tag {tag}" if tag else "")
    caption = (f"PD gain sweep on {r.trajectory}{f' (tag {tag})' if tag else ''}: residual "
               f"vibration, RMS joint error and stability over (K_dp, K_dv), the best PD point "
               f"and the NN's value.")
    return "\n".join([
        f"#### {r.trajectory}" + (f", tag `{tag}`" if tag else ""), "",
        f"- Grid: {grid}.",
        f"- Stability boundary: {r.boundary_text()}.",
        f"- Best PD point: {best_text}",
        f"- {_nn_against_best(r)}", "",
        _figure(figures_dir / f"{figure_name(r.trajectory, tag)}.png", caption, report_dir,
                command)])


def sweep_claims_table(results: Iterable[Any], claims_file: str | Path | None = None) -> str:
    """The sweep claims' table: claim, trajectory, criterion, measured, threshold, verdict (as
    the sweep's claims file recorded them)."""
    stated = {c.id: c for c in load_claims(claims_file, evidence="grid")}
    rows = []
    for r in results:
        for c in r.claims:
            claim = stated.get(c.id, c.claim)
            paper = claim.trajectory or c.trajectory
            where = c.trajectory if paper == c.trajectory else (
                f"{c.trajectory} (stated for {paper})")
            rows.append([f"`{c.id}` (sec. {claim.section}): \"{claim.sentence}\"", where,
                         claim.criterion(), c.measured(), c.threshold(), f"**{c.verdict}**"])
    if not rows:
        return "- No sweep claims recorded (the claims table is missing or empty)."
    return _table(["claim", "trajectory", "criterion", "measured", "threshold", "verdict"],
                  rows)


def _sweep_tags(data_dir: Path | None) -> list[str]:
    from repro.studies.sweep import sweep_tags

    return sweep_tags(data_dir) if data_dir is not None and Path(data_dir).is_dir() else []


def sweep_part(data_dir: Path | None, figures_dir: Path, report_dir: Path) -> str:
    """The PD gain sweep: per trajectory (and tag) the grid, stability boundary, best PD point
    and its criterion, the NN against it, the map; then the sweep claims' table."""
    from repro.studies.sweep import read_sweep_tables, sweep_table_paths

    what = "`sweep_pd_<trajectory>.csv` in the data directory"
    tags = _sweep_tags(data_dir)
    if not tags:
        return _not_run(SWEEP_COMMAND, what)
    out = []
    for tag in tags:
        command = SWEEP_COMMAND + (f" --tag {tag}" if tag else "")
        try:
            results = read_sweep_tables(data_dir, tag)
        except (OSError, ValueError, KeyError) as e:
            out.append(_unreadable(command, "the sweep's tables", e))
            continue
        paths = sweep_table_paths(data_dir, tag)
        if tag:
            out.append(f"A further sweep written with `--tag {tag}` (`{command}` with its own "
                       f"grid options):")
        for traj, r in results.items():
            out.append(_sweep_trajectory(r, tag, paths[traj], figures_dir, report_dir))
        out.append(f"Sweep claims{f' (tag `{tag}`)' if tag else ''} "
                   f"(the grid claims of `experiments/claims.toml`, evaluated by "
                   f"`repro.analysis.claims.evaluate_claims`; verdicts as the data give "
                   f"them):\n\n"
                   + sweep_claims_table(results.values()))
    return "\n\n".join(out)


def montecarlo_part(data_dir: Path | None, figures_dir: Path, report_dir: Path,
                    sweep_best: Mapping[str, tuple[float, float]] | None = None) -> str:
    """The robustness Monte Carlo: what was drawn, the summary table, the paired comparisons,
    the figure. ``sweep_best``: the best PD point of the (untagged) sweep per trajectory, to
    say whether the study used it."""
    from repro.figures.montecarlo import FIGURE_NAME
    from repro.studies.montecarlo import CONTROLLERS, read_montecarlo_tables

    what = "`montecarlo_summary.csv` in the data directory"
    if data_dir is None or not (Path(data_dir) / "montecarlo_summary.csv").is_file():
        return _not_run(MONTECARLO_COMMAND, what)
    try:
        mc = read_montecarlo_tables(data_dir)
    except (OSError, ValueError, KeyError) as e:
        return _unreadable(MONTECARLO_COMMAND, "the Monte Carlo's tables", e)
    on = f" on {mc.trajectory}" if mc.trajectory else ""
    each = f", {mc.duration:g} s each" if mc.duration else ""
    if mc.pd_gains is None:
        gains = "gains not known here (their run files are not in the data directory)"
    else:
        gains = f"K_dp = {mc.pd_gains[0]:g}, K_dv = {mc.pd_gains[1]:g}"
        best = (sweep_best or {}).get(mc.trajectory or "")
        if best is None:
            gains += " (by default the nominal sweep's best point; --kdp/--kdv override it)"
        elif tuple(best) == tuple(mc.pd_gains):
            gains += " (the best point of the sweep above)"
        else:
            gains += (f" (not the best point of the sweep above, K_dp = {best[0]:g}, K_dv = "
                      f"{best[1]:g}: set by --kdp/--kdv, or the sweep was rerun since)")
    head = (f"{mc.n_samples} perturbed plants x {len(CONTROLLERS)} controllers ("
            f"{', '.join(CONTROLLERS.values())}){on}{each}; PD gains fixed at {gains}. "
            f"Each sample perturbs the "
            f"platform's spring rates and mass, adds an end-effector payload, detunes the "
            f"controller's model masses and scales the sensor noise, over the ranges of "
            f"`experiments/montecarlo.toml`; the three controllers share each plant and its "
            f"seeds. Tables: `{_rel(Path(data_dir) / 'montecarlo_summary.csv', report_dir)}`, "
            f"`montecarlo_paired.csv`, `montecarlo_samples.csv`.")
    caption = ("Robustness Monte Carlo: residual vibration and RMS joint error per controller "
               "over the perturbed plants, and the paired ratios per sample.")
    return "\n\n".join([
        head,
        "Summary per controller (vibration and joint error over the stable runs):\n\n"
        + _frame_table(mc.summary),
        "Paired comparisons per sample, and the sweep claims checked on each sample (the PD "
        "grid reduced to the fixed best point):\n\n" + _frame_table(mc.paired),
        _figure(figures_dir / f"{FIGURE_NAME}.png", caption, report_dir, MONTECARLO_COMMAND)])


def sensitivity_part(data_dir: Path | None, figures_dir: Path, report_dir: Path) -> str:
    """The claim map over the assumed parameters: robust or hinging on which assumption, the
    study's own summary, the figures."""
    from repro.figures.sensitivity import FIGURE_NAME, PAIRS_FIGURE_NAME
    from repro.studies.sensitivity import read_sensitivity_tables, robustness

    what = "`sensitivity.csv` and `sensitivity_summary.txt` in the data directory"
    d = Path(data_dir) if data_dir is not None else None
    if d is None or not ((d / "sensitivity.csv").is_file()
                         and (d / "sensitivity_summary.txt").is_file()):
        return _not_run(SENSITIVITY_COMMAND, what)
    try:
        table, lines = read_sensitivity_tables(d)
        verdicts = robustness(table)
    except (OSError, ValueError, KeyError, AttributeError) as e:
        return _unreadable(SENSITIVITY_COMMAND, "the sensitivity study's tables", e)
    robust = [v for v in verdicts if v["robust"]]
    hinges = [v for v in verdicts if not v["robust"]]

    def name(v: dict[str, Any]) -> str:
        return f"`{v['claim']}` ({v['nominal']} at the nominal assumptions)"

    statement = []
    if robust:
        statement.append("robust over every one-at-a-time setting: "
                         + ", ".join(name(v) for v in robust))
    if hinges:
        statement.append("hinging on an assumption: " + "; ".join(
            f"{name(v)} on {', '.join(v['differs'])}" for v in hinges))
    rows = []
    for v in verdicts:
        flips = "; ".join(f"{f} = " + ", ".join(f"{x:g} ({vd})" for x, vd in vals)
                          for f, vals in v["differs"].items())
        rows.append([f"`{v['claim']}`", f"**{v['nominal']}**", v["settings"], flips or "none",
                     "robust" if v["robust"] else f"hinges on {', '.join(v['differs'])}"])
    n = {k: len(table[table.kind == k].setting.unique())
         for k in ("nominal", "one-at-a-time", "pair")}
    head = (f"The sweep claims checked at the nominal setting, {n['one-at-a-time']} "
            f"one-at-a-time and {n['pair']} two-factor settings of the assumed parameters "
            f"(`experiments/sensitivity.toml`; table `{_rel(d / 'sensitivity.csv', report_dir)}`"
            f"). The reproduction's verdicts are "
            + ("; ".join(statement) if statement else "not evaluated (no nominal setting)")
            + ".")
    out = [head]
    if rows:
        out.append(_table(["claim", "nominal verdict", "one-at-a-time settings",
                           "verdict differs at", "over the assumptions"], rows))
    out.append("The study's own summary (`sensitivity_summary.txt`):\n\n"
               + ("\n".join(f"- {_cell(x)}" for x in lines) or "- (empty)"))
    caption = ("Claim map: each claim's number against each assumed parameter, with its "
               "threshold; settings marked pass / fail / n/a.")
    out.append(_figure(figures_dir / f"{FIGURE_NAME}.png", caption, report_dir,
                       SENSITIVITY_COMMAND))
    pairs_png = figures_dir / f"{PAIRS_FIGURE_NAME}.png"
    if pairs_png.exists() or (table.kind == "pair").any():
        out.append(_figure(pairs_png, "Claim map over two assumed parameters at once.",
                           report_dir, SENSITIVITY_COMMAND))
    return "\n\n".join(out)


def units_part(data_dir: Path | None, figures_dir: Path, report_dir: Path) -> str:
    """The units study (issue 13 section 3, :mod:`repro.studies.units`): the answer, the table,
    the grid figure and, at a scale where all three statements hold, Figs. 7 and 9 at that
    reading; read from ``units_study.csv`` and the figures (never simulates)."""
    from repro.figures.units import CIRCULARITY
    from repro.figures.units import FIGURE_NAME as UNITS_FIGURE
    from repro.studies.units import TABLE_NAME, load_units_spec, read_units_table

    if data_dir is None or not (Path(data_dir) / TABLE_NAME).is_file():
        return _not_run(UNITS_COMMAND, f"`{TABLE_NAME}` in the data directory")
    try:
        t = read_units_table(data_dir)
        spec = load_units_spec()
    except (OSError, ValueError, KeyError) as e:
        return _unreadable(UNITS_COMMAND, "the units study's table", e)
    passing = [str(x) for x in t[t.all_three == "pass"].scale]
    answer = (f"**All three hold at: {', '.join(passing)}.**" if passing
              else "**At no scale do the three statements hold together.**")
    by = {name: [str(x) for x in t[t[f"{name}_verdict"] == "pass"].scale]
          for name in ("negligible", "best", "larger")}
    pairs = []
    for a, b, text in (("negligible", "larger", "(1) and (3)"), ("negligible", "best",
                                                                "(1) and (2)")):
        both = [x for x in by[a] if x in by[b]]
        pairs.append(f"{text} hold together at {', '.join(both) if both else 'no scale'}")
    amplified = t[(t.negligible_verdict == "pass") & (t.negligible_value > 1 / 0.8)]
    notes = [f"Statement by statement: (1) holds at {', '.join(by['negligible']) or 'none'}; "
             f"(2) at {', '.join(by['best']) or 'none'}; (3) at "
             f"{', '.join(by['larger']) or 'none'}; " + "; ".join(pairs) + "."]
    if len(amplified):
        notes.append("Where (1) holds with a ratio above 1.25 ("
                     + ", ".join(f"{r.scale} {r.negligible_value:.2g}"
                                 for r in amplified.itertuples())
                     + "), K_dp = 8 *increases* the residual vibration: the claims file's "
                     "criterion is one-sided (no suppression), so it counts as 'negligible "
                     "suppression', though the effect is not negligible.")
    rows = [[r.scale, f"{_fmt(r.negligible_value)} {r.negligible_verdict}",
             f"{_fmt(r.best_value)} {r.best_verdict}", f"{_fmt(r.larger_value)} "
             f"{r.larger_verdict}", f"{r.holding}", r.all_three] for r in t.itertuples()]
    table = _table(["scale (lengths-angles)", "(1) kdp8/kd0, least of m2, m3",
                    f"(2) least / {gain_label_text(spec.best_point)}",
                    f"(3) unstable of {len(spec.larger)}", "holding", "all three"], rows)
    kdp, kdv = _gains(spec.best_kdp), _gains(spec.best_kdv)
    out = [
        "The paper gives K_dp and K_dv without units. In SI (delta in m and rad) its gains "
        "produce a tiny fraction of the computed torque (issue 13: about 0.03 %), so its PD "
        "statements pass by construction. This study asks at which scale of delta "
        "(`damper.delta_units`: lengths m, cm, mm by angles rad, mrad, deg) its three PD "
        "statements are true together: "
        "(1) K_dp = 8, K_dv = 0 has an almost negligible effect on T1-fast (Fig. 7; the claims "
        f"file's `{spec.negligible_claim}` criterion, ratio >= 0.8 on m2 and m3); (2) K_dp = "
        f"{spec.best_point[0]:g}, K_dv = {spec.best_point[1]:g} is the best combination on "
        f"{spec.best_trajectory} (Fig. 9): on the grid K_dp in {kdp} x K_dv in {kdv} it is "
        f"stable and no stable point has a residual vibration (m2/m3 after the motion, noise "
        f"floor removed) below {spec.best_tolerance:g} times its own, the claims file's "
        f"'less than 20 % is not visible on a plot'; (3) at least one of the larger gains "
        f"{', '.join(f'({p:g}, {v:g})' for p, v in spec.larger)} (2x and 4x the paper's) is "
        f"unstable on {spec.larger_trajectory}. The criteria and grids were fixed in "
        f"`experiments/units.toml` before the runs. Zero-gain runs are run once, in SI (the "
        f"units multiply nothing there).",
        f"*{CIRCULARITY} A scale where the three hold would be the units under which the "
        f"paper's text is consistent with this model, not evidence that the authors used "
        f"them.*",
        answer, table, *notes,
        _figure(figures_dir / f"{UNITS_FIGURE}.png", "The units study: the scales of delta "
                "coloured by how many of the three statements hold. " + CIRCULARITY,
                report_dir, UNITS_COMMAND)]
    if passing:
        for n in (7, 9):
            out.append(_figure(figures_dir / f"fig{n}_units.png",
                               f"Fig. {n} at the reading {passing[0]} (alternative panel; "
                               f"the main figure stays in SI). {CIRCULARITY}", report_dir,
                               UNITS_COMMAND))
    else:
        out.append("No scale satisfies all three, so Figs. 7 and 9 are not redrawn at an "
                   "alternative reading.")
    return "\n\n".join(out)


def gain_label_text(gains: tuple[float, float]) -> str:
    """``(K_dp, K_dv)`` as text, e.g. "(4, 0.25)"."""
    return f"({gains[0]:g}, {gains[1]:g})"


def studies_section(data_dir: Path | None, figures_dir: Path, report_dir: Path) -> str:
    """The "Beyond the paper" section's body: the PD gain sweep, the robustness Monte Carlo
    and the claim sensitivity map of issue 7, read from the tables the studies wrote in
    ``data_dir`` and their figures in ``figures_dir`` (linked relative to ``report_dir``).
    Never simulates; a study whose tables are missing is one line naming its command."""
    where = f"`{_rel(Path(data_dir), report_dir)}/`" if data_dir is not None else "the data dir"
    best = {}
    if data_dir is not None and "" in _sweep_tags(data_dir):
        from repro.studies.sweep import read_sweep_tables

        try:
            for traj, r in read_sweep_tables(data_dir).items():
                point = r.best()
                best[traj] = (0.0, 0.0) if point is None else (float(point.kdp),
                                                               float(point.kdv))
        except (OSError, ValueError, KeyError):
            best = {}
    return "\n\n".join([
        "The paper shows one gain pair per figure; these studies (issue 7) test its sentences "
        "on many: a grid of PD gains with the NN on the same axes, perturbed plants, and the "
        "claims' verdicts over the parameters the paper does not give. They are read from the "
        f"tables the studies wrote in {where} (the report never simulates). Their claims are "
        "not counted in the title's mark, which the paper's claims table above decides.",
        "### PD gain sweep (`" + SWEEP_COMMAND + "`)",
        sweep_part(data_dir, figures_dir, report_dir),
        "### Robustness Monte Carlo (`" + MONTECARLO_COMMAND + "`)",
        montecarlo_part(data_dir, figures_dir, report_dir, best),
        "### Claim sensitivity map (`" + SENSITIVITY_COMMAND + "`)",
        sensitivity_part(data_dir, figures_dir, report_dir),
        "### The units of the PD gains (`" + UNITS_COMMAND + "`)",
        units_part(data_dir, figures_dir, report_dir),
    ])


CONTEST_COMMAND = "repro contest"
RESONANCE_COMMAND = "repro resonance"


def resonance_section(data_dir: Path | None, figures_dir: Path, report_dir: Path,
                      params: Params) -> str:
    """The platform's modes identified from the rope sensors against the linearised model's
    at T1's and T2's poses, the model's spread over the motions' poses, the shapers designed
    from them and whether ``params``' design numbers are the identification's (issue 26;
    read from ``resonance.csv`` and ``shapers.csv``, never simulates)."""
    from repro.figures.shapers import FIGURE_NAME as SHAPERS_FIGURE
    from repro.studies.resonance import MODES_TABLE, SHAPERS_TABLE, load_resonance_spec

    if data_dir is None or not (Path(data_dir) / MODES_TABLE).is_file():
        return _not_run(RESONANCE_COMMAND, f"`{MODES_TABLE}` in the data directory")
    try:
        table = pd.read_csv(Path(data_dir) / MODES_TABLE)
        shapers = pd.read_csv(Path(data_dir) / SHAPERS_TABLE)
        spec = load_resonance_spec()
        modes = table[table.record.notna()]
        spread = table[table.motion.notna()]
        rows = [[r.record, r.pose, int(r.mode), _fmt(r.identified_hz, 5), _fmt(r.model_hz, 5),
                 "n/a" if math.isnan(r.difference_pct) else f"{r.difference_pct:+.2f} %",
                 _fmt(r.identified_zeta), _fmt(r.model_zeta)] for r in modes.itertuples()]
        srows = [[r.motion, int(r.spread_mode), f"{r.min_hz:.3f} .. {r.max_hz:.3f}"]
                 for r in spread.itertuples()]
        n = sum(1 for c in shapers.columns if c.startswith("V_mode") and "worst" not in c)
        hrows = [[r["shaper"], f"{r['duration_s']:.3f}", int(r["impulses"]),
                  *[f"{r[f'V_mode{k + 1}']:.3f} ({r[f'V_mode{k + 1}_worst_over_poses']:.3f})"
                    for k in range(n)]] for r in shapers.to_dict("records")]
        rest = modes[(modes.record == "pulse") & (modes.pose == "rest")].sort_values("mode")
    except (OSError, ValueError, KeyError, AttributeError) as e:
        return _unreadable(RESONANCE_COMMAND, "the resonance study's tables", e)
    seen = modes.difference_pct.dropna().abs()
    missed = int(modes.identified_hz.isna().sum())
    tr = params.trajectories
    found_f, found_z = list(rest.identified_hz), list(rest.identified_zeta)
    agree = (len(found_f) == len(tr.shaper_frequencies) == len(tr.shaper_damping) and all(
        abs(f / g - 1) <= spec.frequency_tolerance and abs(z - y) <= spec.damping_tolerance
        for f, g, z, y in zip(tr.shaper_frequencies, found_f, tr.shaper_damping, found_z,
                              strict=True)))
    design = ("`trajectories.shaper_frequencies` = "
              + ", ".join(f"{f:g}" for f in tr.shaper_frequencies) + " Hz and "
              "`shaper_damping` = " + ", ".join(f"{z:g}" for z in tr.shaper_damping)
              + " in `experiments/base.toml`, the shapers' design numbers the shaped runs use, "
              + ("agree with this identification at the rest pose (within "
                 f"{100 * spec.frequency_tolerance:g} % and {spec.damping_tolerance:g} in "
                 "damping, the study file's tolerances; `repro resonance --write` writes them)."
                 if agree else "**differ from this identification** at the rest pose beyond "
                 f"the study file's tolerances ({100 * spec.frequency_tolerance:g} %, "
                 f"{spec.damping_tolerance:g} in damping): the shapers are designed on stale "
                 "modes; `repro resonance --write` writes the identified ones."))
    headline = (f"Of {len(modes)} modes sought, {len(seen)} were identified, the largest "
                f"frequency difference to the linearised model {seen.max():.2f} % (median "
                f"{seen.median():.2f} %)" if len(seen) else "No mode was identified")
    headline += (f"; {missed} not seen in its record."
                 if missed else ".")
    return "\n\n".join([
        "What a user would do on the real rig: record the rope sensors (with their noise and "
        "quantisation) while the platform rings, after a short pulse on joints 2 and 3 with "
        "the servo holding a pose of T1 or T2, or after a rigid-only T1-fast, and fit the "
        "record with a sum of damped sinusoids (the matrix pencil, "
        "`repro/identify/modes.py`, which says why it and not a PSD peak). The model's "
        "modes: the sampled closed loop linearised at the same pose. " + headline,
        _table(["record", "pose", "mode", "identified (Hz)", "model (Hz)", "difference",
                "identified zeta", "model zeta"], rows),
        "The model's frequency of each mode over the poses each motion passes through (a "
        "shaper designed at one pose meets these):",
        _table(["motion", "mode", "model frequency (Hz)"], srows),
        "The shapers designed from the rest pose's identified modes (`repro/loop/shaping.py`): "
        "added duration, impulses, and the residual vibration each leaves on each identified "
        "mode relative to the unshaped motion (in brackets the worst over the mode's spread "
        "above):",
        _table(["shaper", "added (s)", "impulses", *[f"mode {k + 1}" for k in range(n)]],
               hrows),
        design,
        _figure(figures_dir / f"{SHAPERS_FIGURE}.png", "The shapers' sensitivity curves: "
                "residual vibration against frequency, the identified modes and their spread "
                "over the motions' poses marked.", report_dir, RESONANCE_COMMAND),
    ])


def _contest_tables(data_dir: Path | None) -> dict[str, pd.DataFrame] | None:
    from repro.studies.contest import READINGS_TABLE, read_contest_tables

    if data_dir is None or not (Path(data_dir) / READINGS_TABLE).is_file():
        return None
    try:
        return read_contest_tables(data_dir)
    except (OSError, ValueError) as e:  # a damaged table: the section says so
        raise ValueError(str(e)) from None


def _verdict_counts(counts: pd.DataFrame, cid: str, b: float, nn: str = "tuned") -> str:
    """``holds in h, fails in f and ties in t of n`` of one claim (from ``claim_counts``)."""
    row = counts[(counts.claim == cid) & (counts.nn == nn) & (counts.budget == b)]
    if not len(row):
        return "was not judged"
    r = row.iloc[0]
    parts = [f"{label} in {int(r[col])}" for col, label in
             (("holds", "holds"), ("fails", "fails"), ("ties", "ties")) if r[col]]
    if r.undecided:
        parts.append(f"cannot be judged in {int(r.undecided)}")
    if not parts:
        return f"was judged in none of {int(r.conditions)}"
    text = parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]
    return f"{text} of {int(r.conditions)}"


def contest_verdict_numbers(tables: Mapping[str, pd.DataFrame]) -> dict[str, Any]:
    """Every number of the report's first paragraph, from the contest's tables (so that a test
    can recompute each one): conditions, budgets, held-out realisations, the conditions where
    the tuned NN's whole interval is below the just-visible 0.8 of rigid-body control's, the
    claims' counts, and each damper's span of held-out median ratios at the first budget."""
    from repro.studies.contest import VISIBLE_REDUCTION, claim_counts

    readings, claims = tables["readings"], tables["claims"]
    names = list(dict.fromkeys(readings.condition))
    budgets = sorted(readings.budget.unique())
    at0 = readings[readings.budget == budgets[0]]
    nn0 = at0[at0.damper == "nn"]
    counts = claim_counts(claims)
    spans = {}
    for d in dict.fromkeys(at0.damper):
        x = at0[at0.damper == d].vibration_ratio.dropna()
        spans[d] = (float(x.min()), float(x.max()), len(x)) if len(x) else None
    grids = tables.get("grids", pd.DataFrame())
    per = grids.drop_duplicates(["condition", "damper"]) if len(grids) else grids
    return {"conditions": names, "budgets": budgets, "searches": len(per),
            "converged": int(per.converged.astype(bool).sum()) if len(per) else 0,
            "holdout": int(nn0.realisations.max()) if len(nn0) else 0,
            "visible": int((nn0.vibration_ratio_hi < VISIBLE_REDUCTION).sum()),
            "counts": counts, "spans": spans}


def contest_verdict(data_dir: Path | None) -> str:
    """The report's first paragraph (issue 32 item 5, about 120 words): in plain words what
    holds, fails and ties, from the contest's tables (empty without them)."""
    try:
        tables = _contest_tables(data_dir)
    except ValueError:
        return ""
    if tables is None or tables["claims"].empty:
        return ""
    x = contest_verdict_numbers(tables)
    n, (b0, b1), counts = len(x["conditions"]), (x["budgets"][0], x["budgets"][-1]), x["counts"]

    def span(d: str) -> str:
        sp = x["spans"].get(d)
        if sp is None:
            return "no reading within it"
        lo, hi, k = sp
        return (f"{lo:.2f}-{hi:.2f}" if lo != hi else f"{lo:.2f}") + (
            f" (in {k} of {n})" if k < n else "")

    searches = (f" ({x['converged']} of {x['searches']} searches converged)"
                if x["searches"] else "")
    return (
        f"**In plain words.** Each damper was tuned by the same search{searches} and read on "
        f"{x['holdout']} fresh noise realisations in {n} conditions, at {b0:g}x and {b1:g}x "
        "rigid-body control's tracking error, with 90 % intervals. The tuned NN cuts "
        "rigid-body control's vibration by a fifth or more in "
        f"{x['visible']} of {n} conditions; the paper's claim that it halves it "
        f"{_verdict_counts(counts, 'fig8-damped-rms', b0)}. \"NN beats the best PD\" "
        f"{_verdict_counts(counts, 'nn-beats-best-pd', b0)} at {b0:g}x, "
        f"{_verdict_counts(counts, 'nn-beats-best-pd', b1)} at {b1:g}x. At {b0:g}x, "
        f"vibration over rigid-body control's: PD {span('pd')}, NN {span('nn')}, best static "
        f"gain {span('sof')}, LQG {span('lqg')}, all-information LQR {span('lqr')}.")


def _reading_cell(r: Any) -> str:
    """A readings table cell: held-out median [interval] @ point, error ratio, marks."""
    from repro.studies.contest.words import shown_point

    marks = [m for m, on in (("at the edge", bool(r.at_edge)),
                             ("outside the budget", not bool(r.within_budget)),
                             ("not converged", not bool(r.converged))) if on]
    member = f" ({r.member}'s)" if isinstance(r.member, str) and r.member else ""
    flag = " **beats its bound**" if isinstance(r.beats_bound, str) and r.beats_bound else ""
    return (f"{r.vibration_ratio:.2f} [{r.vibration_ratio_lo:.2f}-{r.vibration_ratio_hi:.2f}] "
            f"@ {shown_point(r)}{member}, err {r.error_ratio:.2f}x"
            + (f" ({', '.join(marks)})" if marks else "") + flag)


def contest_section(data_dir: Path | None, figures_dir: Path, report_dir: Path) -> str:
    """The contest of issues 22 and 32 (:mod:`repro.studies.contest`), from its tables: the
    rule, the held-out readings at each budget with intervals, the search's effort and
    convergence, the transfer, the claims per condition, the convergence check, the figure."""
    from repro.figures.contest import FIGURE_NAME

    try:
        tables = _contest_tables(data_dir)
    except ValueError as e:
        return _unreadable(CONTEST_COMMAND, "the contest's tables", e)
    if tables is None:
        return _not_run(CONTEST_COMMAND, "`contest_readings.csv` in the data directory")
    readings, transfer, claims = tables["readings"], tables["transfer"], tables["claims"]
    dampers = list(dict.fromkeys(readings.damper))
    rows = []
    for (cond, b), grp in readings.groupby(["condition", "budget"], sort=False):
        r0 = grp.iloc[0]
        cells = [cond, f"{b:g}x ({_mrad(r0.rigid_error_rad)})", _mm(r0.rigid_vibration_m)]
        for d in dampers:
            x = grp[grp.damper == d]
            ok = len(x) and isinstance(x.iloc[0].point, str) and x.iloc[0].point \
                and not math.isnan(x.iloc[0].vibration_ratio)
            cells.append(_reading_cell(x.iloc[0]) if ok else "none within")
        rows.append(cells)
    windows = _window_rows(readings, dampers)
    flags = [f"[{r.condition}] {r.damper} at {r.budget:g}x: {r.beats_bound}"
             for r in readings.itertuples() if isinstance(r.beats_bound, str) and r.beats_bound]
    conds = list(dict.fromkeys(readings.condition))
    b0 = float(readings.budget.min())
    png = figures_dir / f"{FIGURE_NAME}.png"
    return "\n\n".join([*_contest_body(readings, rows, dampers, _search_rows(tables["grids"]),
                                        windows, _window_cut(readings, data_dir),
                                        _transfer_rows(transfer, conds, b0), conds, b0,
                                        transfer, _claim_rows(claims), flags,
                                        tables.get("convergence", pd.DataFrame()), png,
                                        report_dir),
                         *_motions_part(tables.get("motions", pd.DataFrame()), figures_dir,
                                        report_dir),
                         *_robustness_part(tables.get("robustness", pd.DataFrame()))])


def _window_rows(readings: pd.DataFrame, dampers: list[str]) -> list[list[str]]:
    """Per condition and budget, each damper's held-out window ratios (issue 32 item 4):
    vibration during the motion, post-motion error, end-point error, over rigid-body
    control's."""
    from repro.studies.contest.tables import WINDOWS

    if not all(f"{w}_ratio" in readings.columns for w in WINDOWS):
        return []
    rows = []
    for (cond, b), grp in readings.groupby(["condition", "budget"], sort=False):
        cells = [cond, f"{b:g}x"]
        for d in dampers:
            x = grp[grp.damper == d]
            if not len(x) or math.isnan(x.iloc[0].motion_vibration_ratio):
                cells.append("-")
                continue
            r = x.iloc[0]
            cells.append(" / ".join(f"{r[f'{w}_ratio']:.2f}" for w in WINDOWS))
        rows.append(cells)
    return rows


def _window_cut(readings: pd.DataFrame, data_dir: Path | None) -> str:
    """Whether the residual window holds 3 decay time constants of the slowest mode, from the
    readings (each condition's window) and ``resonance.csv`` (the rest pose's identified modes);
    the cut stated where it does not."""
    if "residual_window_s" not in readings.columns:
        return ""
    spans = readings.groupby("condition", sort=False).residual_window_s.first()
    path = Path(data_dir) / "resonance.csv" if data_dir is not None else None
    if path is None or not path.is_file():
        return (f"- The residual window (the motion's end to the run's end) is "
                f"{spans.min():.2f}-{spans.max():.2f} s; the modes' decay times are not "
                "identified here (`repro resonance`).")
    modes = pd.read_csv(path)
    rest = modes[(modes.record == "pulse") & (modes.pose == "rest")].dropna(
        subset=["identified_zeta"])
    if not len(rest):
        return ""
    tau = 1.0 / (rest.identified_zeta * 2 * math.pi * rest.identified_hz)
    slow = rest.loc[tau.idxmax()]
    t_max = float(tau.max())
    held = spans / t_max
    verdict = ("holds at least 3 of them in every condition" if (held >= 3).all() else
               f"holds {held.min():.1f}-{held.max():.1f} of them, fewer than 3: the readings "
               "cut the decay of rigid-body control's vibration short, and a damper's ratio "
               "is read over the same cut")
    return (f"- The residual window (the motion's end to the run's end) is "
            f"{spans.min():.2f}-{spans.max():.2f} s; the slowest-decaying mode identified at "
            f"rest (mode {int(slow['mode'])}, {slow.identified_hz:.2f} Hz, zeta "
            f"{slow.identified_zeta:.4f}, `repro resonance`) has a decay time constant "
            f"1 / (zeta 2 pi f) = {t_max:.2f} s; the window {verdict}.")


def _search_rows(grids: pd.DataFrame) -> list[list[Any]]:
    """Per damper over the conditions: points evaluated, runs, refinement rounds, searches
    converged, the largest last change."""
    if grids is None or grids.empty:
        return []
    per = grids.drop_duplicates(["condition", "damper"])
    out = []
    for d, g in per.groupby("damper", sort=False):
        out.append([d, int(g.evaluations.sum()), int(g.runs.sum()),
                    "-".join(f"{int(x)}" for x in (g.rounds.min(), g.rounds.max()))
                    if g.rounds.min() != g.rounds.max() else f"{int(g.rounds.min())}",
                    f"{int(g.converged.astype(bool).sum())} of {len(g)}",
                    f"{g.last_change.max():.3f}" if g.last_change.notna().any() else "-"])
    return out


def _transfer_rows(transfer: pd.DataFrame, conds: list[str], b0: float) -> list[list[str]]:
    from repro.studies.contest.words import shown_point

    trows: list[list[str]] = []
    if transfer is None or transfer.empty:
        return trows
    first = transfer[transfer.budget == b0]
    for (d, src), grp in first.groupby(["damper", "tuned_in"], sort=False):
        cells = [d, src, shown_point(grp.iloc[0])]
        for dst in conds:
            x = grp[grp.run_in == dst]
            if not len(x):
                cells.append("")
                continue
            r = x.iloc[0]
            there = "unstable" if math.isnan(r.vibration_ratio) else \
                f"{r.vibration_ratio:.2f}" + ("" if r.within_budget else "*")
            own = "-" if math.isnan(r.own_vibration_ratio) else f"{r.own_vibration_ratio:.2f}"
            cells.append(f"{there} ({own})")
        trows.append(cells)
    return trows


def _claim_rows(claims: pd.DataFrame) -> list[list[str]]:
    crows: list[list[str]] = []
    if claims is None or claims.empty:
        return crows
    for (cid, b, nn), grp in claims.groupby(["claim", "budget", "nn"], sort=False):
        per = "; ".join(
            f"{r.condition}: {r.verdict}" + (
                f" {r.value:.2f} [{r.value_lo:.2f}-{r.value_hi:.2f}] {r.op} {r.threshold:g}"
                if isinstance(r.op, str) and r.op and math.isfinite(r.value) else "")
            for r in grp.itertuples())
        holds = int((grp.verdict == "holds").sum())
        ties = int((grp.verdict == "tie").sum())
        crows.append([cid, f"{b:g}x", nn, f"{holds} of {len(grp)}", f"{ties}", per])
    return crows


def _robustness_part(robustness: pd.DataFrame) -> list[str]:
    """The motion variants on the Monte Carlo's perturbed plants (the contest's
    ``robustness_plants``, ``repro contest --robustness N``), when run; nothing otherwise."""
    from repro.studies.contest import robustness_lines

    if robustness is None or robustness.empty:
        return []
    n = robustness.plant.nunique()
    return ["### Shapers and dampers on perturbed plants",
            f"The motion variants on {n} of the Monte Carlo's perturbed plants "
            "(`experiments/montecarlo.toml`'s draws), the shapers designed on the nominal "
            "modes and the PD and NN at their nominal tuned points; "
            f"{metric_name('vibration_ratio')} (each plant's own rigid-body control on "
            "the unshaped motion):",
            "\n".join(f"- {line}" for line in robustness_lines(robustness))]


def _motions_part(motions: pd.DataFrame, figures_dir: Path, report_dir: Path) -> list[str]:
    """Issue 26's axis in the contest's section: residual vibration against move time for
    every motion variant and damper (``contest_motions.csv``)."""
    from repro.figures.contest import MOTIONS_FIGURE
    from repro.studies.contest import motion_lines

    if motions is None or motions.empty:
        return ["### Shaping the motion\n\n- No motion variants were run (the study file's "
                "`motions_in` and `[[motions]]`)."]
    dampers = list(dict.fromkeys(motions.damper))
    rows = []
    for (cond, motion), grp in motions.groupby(["condition", "motion"], sort=False):
        cells = [cond, motion, f"{grp.move_time_s.iloc[0]:.2f} s"]
        for d in dampers:
            x = grp[grp.damper == d]
            if not len(x) or math.isnan(x.iloc[0].vibration_ratio):
                cells.append("unstable" if len(x) else "")
                continue
            r = x.iloc[0]
            cells.append(f"{r.vibration_ratio:.2f}"
                         + ("" if r.within_budget or d == "none" else "*"))
        rows.append(cells)
    names = {"none": "rigid"}
    return [
        "### Shaping the motion (issue 26)",
        "The industrial answer to a motion that excites the base is feedforward: shape the "
        "command so it does not excite the modes (input shapers designed from the modes "
        "`repro resonance` identifies in the rope sensors' record, or a jerk-limited `ruckig` "
        "motion). Every damper runs each motion variant at the point it is read at on the "
        "unshaped motion at the first budget (tuned once, then the motion shaped). "
        f"{metric_name('vibration_ratio')}; * where the damper tracks "
        "the shaped motion worse than the budget times rigid-body control on it:",
        _table(["condition", "motion", "move time", *[names.get(d, d) for d in dampers]],
               rows),
        "\n".join(f"- {line}" for line in motion_lines(motions)),
        _figure(figures_dir / f"{MOTIONS_FIGURE}.png", "Residual vibration against move time: "
                "each motion variant with every damper at its tuned point.", report_dir,
                CONTEST_COMMAND),
    ]


def _contest_body(readings: pd.DataFrame, rows: list[list[str]], dampers: list[str],
                  search: list[list[Any]], windows: list[list[str]], window_cut: str,
                  trows: list[list[str]], conds: list[str], b0: float,
                  transfer: pd.DataFrame, crows: list[list[str]], flags: list[str],
                  convergence: pd.DataFrame, png: Path, report_dir: Path) -> list[str]:
    from repro.studies.contest import carry_over_lines, convergence_lines

    return [
        "The verdict on the paper's central claim must come from the dampers, not from how "
        "each was set up. Every damper declares its tunable parameters and their ranges "
        "(`repro.control.registry`: PD K_dp, K_dv; NN eta K1, eta K2; the bounds rho), and one "
        "search tunes all of them in every condition (stated with its reason in "
        "`experiments/contest.toml`): a log grid of one point per decade, extended upwards "
        "until instability bounds it, then refinement rounds around each budget's reading (a "
        "compass search in log space; each reading's step is kept after a round that improves "
        "it beyond its own interval and halved after any other) until a round moves no "
        "reading beyond its own interval, at most the same number of rounds for every damper. "
        "Every evaluated point runs on the same realisations (sensor-noise seed i, and network "
        "seed i for the NN), so dampers meet identical noise and every ratio to rigid-body "
        "control is paired realisation by realisation. Each damper's front is the Pareto set "
        "of median residual vibration (sensors 2 and 3 after the motion, noise floor removed) "
        "against median dynamic joint-2/3 error (RMS of E - E(0)); it is read at each budget "
        "(the least median vibration among the points whose error interval lies wholly "
        "within the budget times rigid-body control's error: a point chosen by its median at "
        "the budget's edge is within it on fresh noise only about half the time), and that "
        "point is read again on fresh realisations the search never saw: the held-out median "
        "with its 90 % order-statistic interval is the reading. The bounds are named by what "
        "they know: the best static gain on the same signal (`sof`, whose family holds its "
        "linear-optimal gains and the PD's own points), the LQG on the same signal (`lqg`, a "
        "Kalman filter and the LQR's gain on the rest pose's linear model), and the full-state "
        "LQR with all information (`lqr`, which also feeds back the exact errors of all six "
        "joints, with the initial-rest deflection reference it was designed for). A damper "
        "that beats a bound there is flagged, with the reason the bound's model allows it.",
        f"Readings: per damper its held-out {metric_name('vibration_ratio')}, median [90 % "
        "interval], at the point named, and err = its held-out "
        f"{metric_name('error_ratio')}; 'at the edge' where the budget lies inside the error's "
        "interval, 'outside the budget' where the held-out median error exceeds it:",
        _table(["condition", f"budget (rigid's {metric_name('dynamic_error')})",
                f"rigid's {metric_name('residual_vibration')}", *dampers], rows),
        "Windows beside the whole-run error, each over rigid-body control's on the same "
        f"held-out realisation (median): {metric_name('motion_vibration')} / "
        f"{metric_name('post_motion_error')} / {metric_name('endpoint_error')}, so that "
        "tracking worse and moving the arm to damp the base can be told apart:",
        _table(["condition", "budget", *dampers], windows) if windows
        else "- No window readings.",
        window_cut or "- The residual window is not in the readings.",
        ("Bounds beaten:\n" + "\n".join(f"- {f}" for f in flags)) if flags
        else "- No damper beats one of its bounds beyond its interval.",
        "The search, over all conditions: points evaluated, runs, refinement rounds, searches "
        "converged (a round moved no reading beyond its interval), the largest change of a "
        "reading in the last round:",
        _table(["damper", "points", "runs", "rounds", "converged", "last change"], search)
        if search else "- No search table.",
        "\n".join(f"  - {line.strip()}" if line.startswith("  ") else f"- {line}"
                  for line in convergence_lines(convergence)),
        f"Transfer at the {b0:g}x budget: the point each damper is read at in one condition "
        f"(a row), run in every condition (a column) on the held-out realisations: its "
        f"{metric_name('vibration_ratio')} there, * where it tracks worse than the budget "
        "there, and in brackets the damper's own reading there (every budget in "
        "`contest_transfer.csv`):",
        _table(["damper", "tuned in", "point", *conds], trows)
        if trows else "- No transfer runs.",
        "\n".join(f"- {line}" for line in carry_over_lines(transfer)) or "- No transfer.",
        "The claims that compare dampers, judged in every condition at every budget on the "
        "held-out realisations, paired (their criteria in `experiments/claims.toml`; the NN "
        "tuned = its reading at the budget, calibrated = base.toml's gains): holds where the "
        "claim's statistic's whole 90 % interval meets the threshold, fails where the whole "
        "interval misses it, tie otherwise:",
        _table(["claim", "budget", "NN", "holds in", "ties", "per condition: median "
                "[interval]"], crows) if crows else "- No claims judged.",
        _figure(png, "The contest: each damper's front in each condition (medians and 90 % "
                "intervals over the search's realisations), rigid-body control, the NN's "
                "calibrated point and the budgets.", report_dir, CONTEST_COMMAND),
    ]


# ---------------------------------------------------------------------------------------------
# The report
# ---------------------------------------------------------------------------------------------

def excitation_section(runs: Mapping[str, Mapping[str, StoredRun]], data_dir: Path | None,
                       figures_dir: Path, report_dir: Path) -> str:
    """The excitation study's figure and table (``repro excitation``, read from
    ``<data_dir>/excitation.csv``) and each figure's undamped run in units of the noise floor
    (:func:`repro.studies.excitation.undamped_excitation`)."""
    import pandas as pd

    from repro.analysis.claims import NOISE_MULTIPLE
    from repro.studies.excitation import TABLE_NAME, undamped_excitation

    tr_text = ("The motions are designed from the arm's limits (`repro trajectories --design`, "
               "values and sources in `experiments/base.toml`), never from a damper result. "
               "Each figure's undamped run (Fig. 9 and 10 have none: their PD baseline), its "
               "largest 1 Hz high-passed reading over the run (peak) and its residual RMS over "
               "the 2 s after the motion (noise included, so pure noise reads 1), in units of "
               "one reading's noise std. A claim comparing runs that both stay below "
               f"{NOISE_MULTIPLE:g} x the noise is reported inconclusive.\n\n")
    try:
        rows = undamped_excitation(runs)
    except LookupError as e:
        rows, tr_text = [], tr_text + f"({e})\n\n"
    table = _table(["figure", "run", "trajectory", "what", metric_label("noise_floor"),
                    metric_label("peak_oscillation"), metric_label("peak_to_noise"),
                    metric_label("excitation_rms"), metric_label("excitation_to_noise")],
                   [[r["figure"], f"`{r['run']}`", r["trajectory"], r["what"],
                     _fmt(r.get("noise_mm", math.nan), 3),
                     _fmt(r.get("peak_mm", math.nan), 3),
                     _fmt(r.get("peak_to_noise", math.nan), 3),
                     _fmt(r.get("residual_raw_mm", math.nan), 3),
                     _fmt(r.get("residual_to_noise", math.nan), 3)] for r in rows])
    out = [tr_text + table]
    path = data_dir / TABLE_NAME if data_dir is not None else None
    if path is not None and path.is_file():
        t = pd.read_csv(path, keep_default_na=False, na_values=[""])
        fig = figures_dir / "excitation.png"
        link = (f"![excitation]({os.path.relpath(fig, report_dir)})\n\n" if fig.is_file()
                else "")
        out.append("The excitation study (`repro excitation`, `data/excitation.csv`): T1 "
                   "under rigid-body control only for each velocity profile and move time, the "
                   "residual RMS after the motion against the noise floor; a reader sees "
                   "whether an experiment sits at a notch of its profile's spectrum.\n\n"
                   + link + _table(["profile", "move time (s)",
                                    metric_label("excitation_vibration"),
                                    metric_label("excitation_to_noise"),
                                    metric_label("peak_to_noise"), "status", "designed"],
                                  [[r.profile, _fmt(r.move_time_s, 4), _fmt(r.residual_mm, 3),
                                    _fmt(r.residual_to_noise, 3), _fmt(r.peak_to_noise, 3),
                                    r.status, r.designed if isinstance(r.designed, str) else ""]
                                   for r in t.itertuples()]))
    return "\n\n".join(out)


def render_report(inputs: ReportInputs) -> str:
    """The report's markdown."""
    results = inputs.results
    mark = reproduction_mark(results)
    passed = sum(r.verdict == "pass" for r in results)
    unsure = sum(r.verdict == "inconclusive" for r in results)
    scope = {"[Re]": "full", "[~Re]": "partial", "[¬Re]": "failed"}[mark]
    figs = _figures_section(inputs.figures_dir, inputs.report_dir)
    notes = deviation_notes(results, inputs.runs)
    model = model_statements(inputs.params)
    env_rows = [[k, v] for k, v in inputs.environment.items()]
    sections = [
        f"# {mark} {TITLE}",
        *([verdict] if (verdict := contest_verdict(inputs.data_dir)) else []),
        f"A simulation reproduction of {AUTHORS}, \"{TITLE}\". Result: **{scope} "
        f"reproduction**, {passed} of {len(results)} claims reproduced (the claims table "
        f"below decides the mark: [Re] all, [~Re] some, [¬Re] none)"
        + (f"; {unsure} claim{'s' * (unsure != 1)} inconclusive (the comparison sits within "
           f"the sensors' noise) and counted as not reproduced" if unsure else "") + ".",
        "## What was reproduced and how",
        "The paper's test-bed (a PUMA 560 on an X-shaped platform supported by four springs) is "
        "replaced by a simulation; every number the simulation uses is in "
        "`experiments/base.toml` with its unit and source.\n\n"
        f"- Plant (section II, eq. 1): an Exudyn kinematic tree in minimal coordinates, "
        f"{model['plant']}. {model['motors']} Integrated by explicit {model['integrator']}.\n"
        f"- Sensing (section IV.A): three vertical rope sensors read the z of three platform "
        f"points (eq. 8); {model['sensing']}.\n"
        f"- Control (sections III and V): computed torque (eq. 2) on {model['control']}, plus "
        "either the PD damper of eq. 13 with the sign matrix of eq. 14/15 or the online neural "
        "damper of section III.A (6 sigmoid hidden neurons, 2 linear outputs on joints 2 and "
        "3, steepest descent on J with the sign of the plant Jacobian); the dampers' gains act "
        f"on delta in {model['units']}.\n"
        "- Experiments (section V): one file per figure (`experiments/fig7.toml` ... "
        "`fig10.toml`) names the runs; each run is simulated once and stored as a Parquet file "
        "with its full configuration and provenance. Figures, claims and this report are "
        "computed from the stored runs only.\n\n"
        "Runs used here:\n\n" + _runs_section(inputs.runs),
        "## Figures",
        "Sensor readings are plotted relative to their value at t = 0 (the noise-free reading "
        "of the closed loop's static equilibrium at the start), in mm. An unstable run ends "
        "with a red cross.\n\n"
        + figs,
        _animation_section(inputs.figures_dir, inputs.report_dir),
        "## How strongly the experiments excite the platform",
        excitation_section(inputs.runs, inputs.data_dir, inputs.figures_dir, inputs.report_dir),
        "## The paper's claims, checked",
        "Each claim is the paper's sentence, an operational criterion on the stored data, the "
        "measured value and a verdict from the data. Thresholds were fixed by the reasoning "
        "given, before the results, and are not tuned; a failing claim is reported as "
        "failing.\n\n" + _claims_section(results),
        "## Deviations from the paper and their likely causes",
        "For each claim that was not reproduced, what the data shows and the likely cause; "
        "for passing claims, caveats (numbers computed from the runs when this report was "
        "written):\n\n"
        + ("\n".join(notes) if notes else "- Every claim was reproduced, without caveats.")
        + "\n\nWhat the dampers did (torque on joints 2 and 3, the only joints they drive):"
        "\n\n" + ("\n".join(damper_notes(inputs.runs)) or "- No damper run.")
        + "\n\nKnown modelling deviations (by construction):\n\n"
        + "\n".join(f"- {d}" for d in known_deviations(inputs.params)),
        "## Beyond the paper",
        studies_section(inputs.data_dir, inputs.figures_dir, inputs.report_dir),
        "## The platform's modes from the sensors, and the shapers (`" + RESONANCE_COMMAND
        + "`)",
        resonance_section(inputs.data_dir, inputs.figures_dir, inputs.report_dir,
                          inputs.params),
        "## One fair contest between dampers (`" + CONTEST_COMMAND + "`)",
        contest_section(inputs.data_dir, inputs.figures_dir, inputs.report_dir),
        "## Glossary of the numbers",
        glossary_markdown(),
        "## Assumed and calibrated parameters",
        "Every parameter whose value is not from the paper or the PUMA 560 literature, with the "
        "reason for its value (`repro params` prints them all):\n\n"
        + _assumed_section(inputs.params),
        "## Environment",
        _table(["item", "version"], env_rows),
        "## How to rerun",
        "```\n"
        "make reproduce            # every experiment, figures 6-10, the claims and this report\n"
        "repro run fig8            # one experiment (stored runs are reused)\n"
        "repro fig8                # redraw one figure from the stored runs\n"
        "repro check               # the claims table\n"
        "repro trajectories --design  # the durations from the torque limits (base.toml lines)\n"
        "repro excitation          # residual vibration against move time, per profile\n"
        "repro report              # this file\n"
        "repro compare fig8 a.csv ...  # overlay digitized published curves and score them\n"
        "repro sweep pd-gains      # beyond the paper: the PD gain sweep and its claims\n"
        "repro montecarlo          # the robustness Monte Carlo (after the sweep)\n"
        "repro sensitivity         # the claim map over the assumed parameters (slow)\n"
        "repro resonance           # the platform's modes from the sensors, the shapers\n"
        "repro contest             # every damper tuned by one rule, read at equal error\n"
        "make update-baselines     # regenerate the CI figure references on purpose\n"
        "```\n\n"
        "Comparison with the published curves (`repro compare FIGURE CSV...`): one CSV file per "
        "digitized line (e.g. from WebPlotDigitizer), two columns with a header naming them, "
        "`t_s,value_mm` for Fig. 7-9 (time in s, the sensor reading relative to its start in "
        "mm) or `x_m,z_m` for Fig. 10 (world X and Z in m). Optional comment lines name the "
        "panel and line, e.g. `# panel: a` (sensor 2; b = sensor 3) and `# line: nn`; "
        "otherwise they are read from the file name `<anything>_<panel>_<line>.csv`, e.g. "
        "`fig8_a_nn.csv`. Lines are the run labels of the figure's experiment (and `desired` "
        "for Fig. 10). See `repro/compare.py`.",
    ]
    return "\n\n".join(sections) + "\n"


def report_inputs(store: Any = None, figures_dir: str | Path = "figures",
                  report_path: str | Path = "REPORT.md", claims_file: str | Path | None = None,
                  params: Params | None = None,
                  data_dir: str | Path | None = None) -> ReportInputs:
    """Gather the report's inputs from the stored runs (raises ``LookupError`` if a run the
    claims or figures need is not stored). ``data_dir``: where the studies of issue 7 wrote
    their tables (default: the store's root, ``data/``)."""
    from repro.figures.results import FIGURES, experiment_name
    from repro.runs.experiment import experiments_runs

    claims = load_claims(claims_file, evidence="runs")
    names = [experiment_name(n) for n in FIGURES] + [c.experiment for c in claims]
    runs = experiments_runs(names, store)
    return ReportInputs(runs=runs, results=evaluate_claims(claims, runs),
                        params=params if params is not None else load_params(),
                        figures_dir=Path(figures_dir),
                        report_dir=Path(report_path).resolve().parent,
                        environment=environment(),
                        data_dir=Path(data_dir) if data_dir is not None else _store_root(store))


def _store_root(store: Any) -> Path:
    """The run store's root (``RunStore.root``; ``data/`` for the default store)."""
    from repro.runs.store import DEFAULT_ROOT

    return Path(getattr(store, "root", None) or DEFAULT_ROOT)


def write_report(path: str | Path = "REPORT.md", store: Any = None,
                 figures_dir: str | Path = "figures",
                 claims_file: str | Path | None = None, params: Params | None = None,
                 data_dir: str | Path | None = None) -> Path:
    """Write ``REPORT.md`` (atomically) from the runs in ``store`` (default ``data/``), linking
    the figures in ``figures_dir`` relative to the report; the "Beyond the paper" section reads
    the studies' tables in ``data_dir`` (default: the store's root). Returns its path. Never
    simulates: raises ``LookupError`` if a run is missing."""
    path = Path(path)
    inputs = report_inputs(store, Path(figures_dir).resolve(), path, claims_file, params,
                           data_dir)
    return atomic_write_text(path, render_report(inputs))
