"""The metric registry (issue 24): every number the pipeline prints or plots is one named
metric, defined here once, with its formula, window, signals, noise handling and unit.

A metric's ``name`` is printed beside each of its values (command lines, table column names,
figure axis labels, REPORT.md); two numbers that are computed differently have different
names, and a name always means the same number. The glossary of README.md and REPORT.md is
generated from :data:`REGISTRY` (:func:`glossary_markdown`). The metrics of a run with a fixed
window are computed through :func:`measure`, so every command reads them from the same
function of :mod:`repro.analysis.metrics`.

Names carry no comma or semicolon (they sit inside lists of values); a value is printed as
``<name> <value> <unit>`` (:func:`value_text`), a column or an axis as ``<name> (<unit>)``
(:func:`label`). A value of the NN damper is a median over seeds or one seed's, and says
which (:func:`seeds_text`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from repro.analysis import metrics as mt
from repro.runs.store import StoredRun


@dataclass(frozen=True)
class Metric:
    """One named number: ``key`` (identifier: claims files' ``metric``, the code's name),
    ``name`` (printed beside every value), ``formula``, ``window``, ``signals``, ``noise`` (how
    the sensors' noise floor enters), ``unit`` (SI, what the code holds), ``shown`` (the unit
    printed) with ``factor`` (shown = factor x SI), ``shown_by`` (the commands that show it)
    and ``compute`` (the function of a stored run, for the metrics with a fixed window)."""

    key: str
    name: str
    formula: str
    window: str
    signals: str
    noise: str
    unit: str
    shown: str
    factor: float
    shown_by: str
    compute: Callable[[StoredRun], float] | None = None

    def label(self, unit: str | None = None) -> str:
        """``<name> (<unit>)``: a table column's or a figure axis's label."""
        return f"{self.name} ({unit or self.shown})"

    def value_text(self, value: float, digits: int = 4, seeds: int | None = None) -> str:
        """``<name> <value> <unit>`` (value in SI; ``seeds``: the NN's seed count, stated)."""
        v = self.factor * value
        text = "nan" if not math.isfinite(v) else f"{v:.{digits}f}"
        unit = "" if self.shown == "-" else f" {self.shown}"
        return f"{self.name}{'' if seeds is None else ' ' + seeds_text(seeds)} {text}{unit}"

    def describe(self) -> str:
        """The metric in words: name, formula, window, signals, noise handling."""
        return (f"{self.name}: {self.formula} over {self.window} of {self.signals} "
                f"({self.noise})")


def _vibration(run: StoredRun) -> float:
    return mt.residual_vibration(run, run.motion_time, math.inf)[0]


def _joint_error(run: StoredRun) -> float:
    return mt.joint_error_rms_over(run, (2, 3), 0.0, math.inf)


def _dynamic_error(run: StoredRun) -> float:
    return mt.dynamic_joint_error_rms(run)


def _motion_vibration(run: StoredRun) -> float:
    return mt.motion_vibration(run)


def _post_motion_error(run: StoredRun) -> float:
    return mt.dynamic_joint_error_rms(run, (2, 3), run.motion_time, math.inf)


def _endpoint_error(run: StoredRun) -> float:
    return mt.endpoint_error_rms(run, 0.0, math.inf)


def _noise_floor(run: StoredRun) -> float:
    return mt.reading_noise_rms(run.config)


_M = "m"
_ROPES = "rope sensors m2 and m3 (eq. 8)"
_NOISE_REMOVED = "the reading noise floor removed in quadrature (clipped at 0)"
_NOISE_INCLUDED = "noise included: pure noise reads the noise floor"
_ONE_SENSOR = "each rope sensor the claim names (m1 .. m3)"
_CLAIM_WINDOW = "the claim's window (printed in its criterion)"

#: Every metric, by key.
REGISTRY: dict[str, Metric] = {m.key: m for m in (
    Metric("residual_vibration", "residual vibration m2+m3 to run end (noise removed)",
           "sqrt(max((r2^2 + r3^2) / 2 - noise^2, 0)), r_i the RMS of m_i about its mean",
           "the motion's end to the run's end", _ROPES, _NOISE_REMOVED, _M, "mm", 1e3,
           "contest, frontier, sweep, montecarlo, units, sensitivity, check (grid claims)",
           _vibration),
    Metric("excitation_vibration",
           "residual vibration m2+m3 over the excitation window (noise removed)",
           "sqrt(max((r2^2 + r3^2) / 2 - noise^2, 0)), r_i the RMS of m_i about its mean",
           "the motion's end to the motion's end + excitation.window "
           "(experiments/excitation.toml)", _ROPES, _NOISE_REMOVED, _M, "mm", 1e3,
           "excitation (table)"),
    Metric("excitation_rms", "residual RMS m2+m3 over the excitation window (noise included)",
           "sqrt((r2^2 + r3^2) / 2), r_i the RMS of m_i about its mean",
           "the motion's end to the motion's end + excitation.window", _ROPES,
           _NOISE_INCLUDED, _M, "mm", 1e3, "excitation (figure, undamped runs), REPORT"),
    Metric("excitation_to_noise",
           "residual RMS m2+m3 over the excitation window / noise floor",
           "excitation_rms / noise_floor", "the motion's end to the motion's end + "
           "excitation.window", _ROPES, _NOISE_INCLUDED, "-", "-", 1.0,
           "excitation, REPORT, README"),
    Metric("peak_oscillation", "peak 1 Hz high-passed reading m2/m3 over the run",
           "max over m2 and m3 of |m_i high-passed at 1 Hz (zero-phase Butterworth)|",
           "the whole run", _ROPES, _NOISE_INCLUDED, _M, "mm", 1e3, "excitation, REPORT"),
    Metric("peak_to_noise", "peak 1 Hz high-passed reading / noise floor",
           "peak_oscillation / noise_floor", "the whole run", _ROPES, _NOISE_INCLUDED, "-",
           "-", 1.0, "excitation, REPORT, README"),
    Metric("noise_floor", "noise floor of one rope reading",
           "sqrt(sensors.position_noise_std^2 + LSB^2 / 12)", "one sample",
           "one rope sensor", "the noise itself", _M, "mm", 1e3,
           "excitation, sweep, check", _noise_floor),
    Metric("sensor_residual", "residual RMS to run end (noise included)",
           "RMS of the reading about its mean", "the motion's end to the run's end",
           "one rope sensor (m2 or m3)", _NOISE_INCLUDED, _M, "mm", 1e3,
           "run, sweep (table columns)"),
    Metric("residual_rms", "residual RMS (noise included)",
           "RMS of the reading about its mean", _CLAIM_WINDOW, _ONE_SENSOR, _NOISE_INCLUDED,
           _M, "mm", 1e3, "check (claims.toml)"),
    Metric("oscillation_rms", "oscillation RMS (noise included)",
           "RMS of the reading high-passed at the claim's cutoff over the whole run",
           _CLAIM_WINDOW, _ONE_SENSOR, _NOISE_INCLUDED, _M, "mm", 1e3, "check (claims.toml)"),
    Metric("settling_time", "settling time after the motion",
           "time from the motion's end after which the 0.5 s moving RMS about the mean stays "
           "within the claim's band (band_fraction x the band reference's peak envelope, at "
           "least band_noise_factor x noise floor)", "the motion's end to the run's end",
           _ONE_SENSOR, "the band is at least a multiple of the noise floor", "s", "s", 1.0,
           "check (claims.toml)"),
    Metric("residual_deflection", "residual deflection RMS to run end (true state)",
           "RMS of the platform's true deflection (gamma m, alpha and beta rad) about its mean",
           "the motion's end to the run's end", "the simulated deflection gamma, alpha, beta",
           "noise-free: the plant's state, not a sensor", "m or rad", "mm or mrad", 1e3,
           "simulate"),
    Metric("joint_error", "joint-2/3 error over the run",
           "RMS of E = theta_des - theta over joints 2 and 3 and all samples",
           "the whole run", "joints 2 and 3", "noise-free (joint encoders)", "rad", "mrad",
           1e3, "run, sweep, frontier, montecarlo", _joint_error),
    Metric("dynamic_error", "dynamic joint-2/3 error over the run",
           "RMS of E - E(0) over joints 2 and 3 and all samples (the start pose's static "
           "offset removed)", "the whole run", "joints 2 and 3",
           "noise-free (joint encoders)", "rad", "mrad", 1e3, "contest, frontier",
           _dynamic_error),
    Metric("motion_vibration", "vibration m2+m3 during the motion (noise removed)",
           "sqrt(max((o2^2 + o3^2) / 2 - noise^2, 0)), o_i the RMS of m_i high-passed at 1 Hz "
           "(zero-phase Butterworth, over the whole run)", "the run's start to the motion's "
           "end", _ROPES, _NOISE_REMOVED, _M, "mm", 1e3, "contest (readings)",
           _motion_vibration),
    Metric("post_motion_error", "dynamic joint-2/3 error after the motion",
           "RMS of E - E(0) over joints 2 and 3 (the start pose's static offset removed)",
           "the motion's end to the run's end", "joints 2 and 3",
           "noise-free (joint encoders)", "rad", "mrad", 1e3, "contest (readings)",
           _post_motion_error),
    Metric("endpoint_error", "X-Z end-point error over the run",
           "RMS of the X-Z distance between the desired end point and the true one shifted by "
           "its offset at t = 0", "the whole run", "the end point (x_ee, z_ee)",
           "noise-free (the simulated end point)", _M, "mm", 1e3, "contest (readings)",
           _endpoint_error),
    Metric("joint_error_each", "RMS joint error over the run",
           "RMS of E = theta_des - theta per joint", "the whole run", "each joint 1 .. 6",
           "noise-free (joint encoders)", "rad", "mrad", 1e3, "simulate"),
    Metric("joint_error_rms", "RMS joint error",
           "RMS of E = theta_des - theta", _CLAIM_WINDOW, "the claim's joint",
           "noise-free (joint encoders)", "rad", "mrad", 1e3, "check (claims.toml)"),
    Metric("dynamic_joint_error_rms", "RMS dynamic joint error",
           "RMS of E - E(0)", _CLAIM_WINDOW, "the claim's joint",
           "noise-free (joint encoders)", "rad", "mrad", 1e3, "check (claims.toml)"),
    Metric("endpoint_error_rms", "RMS X-Z end-point error",
           "RMS of the X-Z distance between the desired end point and the true one shifted by "
           "its offset at t = 0", _CLAIM_WINDOW, "the end point (x_ee, z_ee)",
           "noise-free (the simulated end point)", _M, "mm", 1e3, "check (claims.toml)"),
    Metric("vibration_ratio", "vibration ratio to rigid",
           "residual_vibration / rigid-body control's residual_vibration in the same "
           "condition on the condition's own (unshaped) motion and the same plant (a shaped "
           "motion's ratio includes what the shaping removes)",
           "the motion's end to the run's end", _ROPES, _NOISE_REMOVED, "-", "-",
           1.0, "contest (readings, transfer, motions, robustness, --add)"),
    Metric("error_ratio", "error ratio to rigid",
           "dynamic_error / rigid-body control's dynamic_error in the same condition",
           "the whole run", "joints 2 and 3", "noise-free (joint encoders)", "-", "-", 1.0,
           "contest"),
    Metric("calibration_ratio", "elastic RMS ratio NN / none (calibration pulses)",
           "mean over the pulse scenarios of RMS sqrt(d' K d) with the NN / without a damper, "
           "d = delta - delta(0), K the springs' rates", "t = 1 s to 5 s of each pulse scenario "
           "(repro.studies.calibration.WINDOW)", "the simulated deflection gamma, alpha, beta",
           "noise-free: the plant's state", "-", "-", 1.0, "calibrate-nn"),
    Metric("shaper_residual", "shaper residual V (model)",
           "|sum_i A_i exp(zeta w (t_i - t_n)) exp(j w_d t_i)|: the shaped impulse's residual "
           "amplitude on a mode over the unshaped impulse's (Singer & Seering 1990)",
           "after the shaper's last impulse", "one mode of given frequency and damping",
           "noise-free: a model, no sensor", "-", "-", 1.0, "resonance (lines, figure)"),
    Metric("compare_rms", "RMS difference to the published curve after alignment",
           "RMS of digitized(t) - reproduced(t + shift) at the shift that minimises it (Fig. 10: "
           "RMS distance of the digitized points to the reproduced path)",
           "the digitized curve's span", "one digitized line and its reproduced signal",
           "the reproduced signal as stored (noise included)", _M, "mm", 1e3, "compare"),
    Metric("compare_shift", "alignment time shift",
           "the time shift of the reproduced curve that minimises compare_rms",
           "the digitized curve's span", "one digitized line", "-", "s", "s", 1.0, "compare"),
    Metric("compare_ratio", "peak-to-peak ratio published / reproduced",
           "peak-to-peak of the digitized curve / that of the reproduced one (Fig. 10: the "
           "paths' extents)", "the digitized curve's span", "one digitized line",
           "the reproduced signal as stored (noise included)", "-", "-", 1.0, "compare"),
    Metric("dominant_frequency", "dominant frequency",
           "the largest peak above 0.5 Hz of the Hann-windowed amplitude spectrum, "
           "parabolically refined", "the digitized curve's span", "one curve",
           "the signal as given", "Hz", "Hz", 1.0, "compare"),
    Metric("decay_rate", "decay rate after the motion",
           "minus the slope of log(peak) against time over the consecutive peaks above 3x the "
           "last quarter's RMS", "the motion's end to the curve's end", "one curve",
           "peaks within 3x the tail's RMS (noise) are left out", "1/s", "1/s", 1.0, "compare"),
    Metric("peak_damper_torque", "peak damper torque",
           "max |u_d| of one joint (or all joints)", "the whole run", "the damper's torque",
           "-", "N m", "N m", 1.0, "simulate, frontier"),
)}


#: The study tables' columns (CSV files under the data directory) that hold each metric, in
#: SI units unless the column's name ends in its unit (``_mm``); the glossary lists them.
TABLE_COLUMNS: dict[str, str] = {
    "residual_vibration": "vibration_m (sweep_pd_*.csv, frontier.csv, montecarlo_samples.csv, "
                          "contest_points.csv, contest_added.csv); rigid_vibration_m "
                          "(contest_readings.csv)",
    "excitation_vibration": "residual_mm (excitation.csv)",
    "excitation_rms": "residual_raw_mm (excitation.csv)",
    "excitation_to_noise": "residual_to_noise (excitation.csv)",
    "peak_to_noise": "peak_to_noise (excitation.csv)",
    "noise_floor": "noise_mm (excitation.csv); noise_floor_m (montecarlo_samples.csv)",
    "sensor_residual": "residual_m2_m, residual_m3_m (sweep_pd_*.csv)",
    "joint_error": "joint_error_rad (sweep_pd_*.csv, frontier.csv, montecarlo_samples.csv)",
    "dynamic_error": "dynamic_error_rad (frontier.csv, contest_points.csv, contest_added.csv); "
                     "rigid_error_rad (contest_readings.csv)",
    "vibration_ratio": "vibration_ratio (contest_readings.csv, contest_transfer.csv, "
                       "contest_motions.csv, contest_robustness.csv, contest_added.csv)",
    "error_ratio": "error_ratio (contest_readings.csv, contest_transfer.csv, "
                   "contest_motions.csv, contest_added.csv)",
    "motion_vibration": "motion_vibration_ratio (contest_readings.csv, over rigid-body "
                        "control's on the same realisation)",
    "post_motion_error": "post_motion_error_ratio (contest_readings.csv, over rigid-body "
                         "control's on the same realisation)",
    "endpoint_error": "endpoint_error_ratio (contest_readings.csv, over rigid-body control's "
                      "on the same realisation)",
    "peak_damper_torque": "peak_ud2_Nm, peak_ud3_Nm (frontier.csv)",
    "shaper_residual": "V_mode<k>, V_mode<k>_worst_over_poses (shapers.csv)",
}


def metric(key: str) -> Metric:
    """The registered metric ``key`` (KeyError naming the known keys if none)."""
    try:
        return REGISTRY[key]
    except KeyError:
        raise KeyError(f"unknown metric {key!r} (known: {', '.join(REGISTRY)})") from None


def name(key: str) -> str:
    """The printed name of metric ``key``."""
    return metric(key).name


def label(key: str, unit: str | None = None) -> str:
    """``<name> (<unit>)`` of metric ``key``: a column's or an axis's label."""
    return metric(key).label(unit)


def value_text(key: str, value: float, digits: int = 4, seeds: int | None = None) -> str:
    """``<name> <value> <unit>`` of metric ``key`` (value in SI units)."""
    return metric(key).value_text(value, digits, seeds)


def measure(key: str, run: StoredRun) -> float:
    """Metric ``key`` of a stored run (SI units), for the metrics with a fixed window."""
    m = metric(key)
    if m.compute is None:
        raise ValueError(f"metric {key!r} has no fixed window: it is computed where its "
                         f"window is known ({m.shown_by})")
    return m.compute(run)


def paired_rows(keys: tuple[str, ...], first: StoredRun, second: StoredRun
                ) -> list[dict[str, Any]]:
    """The metrics ``keys`` of two runs of one config side by side (e.g. a batch run and the
    same config in real time, issue 33): per metric its label and both values and their
    difference ``second - first`` in the shown unit (NaN where a run has no value: not "ok"
    or "degraded", or the metric's window is empty)."""
    rows = []
    for key in keys:
        m = metric(key)
        a, b = (_value_or_nan(key, r) for r in (first, second))
        rows.append({"metric": m.label(), "first": m.factor * a, "second": m.factor * b,
                     "difference": m.factor * (b - a)})
    return rows


def _value_or_nan(key: str, run: StoredRun) -> float:
    # an empty window (the motion not over by the run's end) is NaN by the metric itself
    if run.status not in ("ok", "degraded") or not len(run.t):
        return math.nan
    return float(measure(key, run))


def seeds_text(n: int) -> str:
    """How many NN seeds a value stands for: "(1 seed)" or "(median of n seeds)"."""
    return "(1 seed)" if n == 1 else f"(median of {n} seeds)"


def glossary_rows() -> list[dict[str, str]]:
    """One row per metric: name, key, formula, window, signals, noise, unit, shown by, table
    columns."""
    return [{"name": m.name, "key": m.key, "formula": m.formula, "window": m.window,
             "signals": m.signals, "noise": m.noise, "unit": m.shown,
             "shown by": m.shown_by, "table columns": TABLE_COLUMNS.get(m.key, "")}
            for m in REGISTRY.values()]


def glossary_markdown() -> str:
    """The glossary as a markdown table (README.md's generated block, REPORT.md's section)."""
    rows = glossary_rows()
    head = list(rows[0])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        lines.append("| " + " | ".join(r[h].replace("|", "\\|") for h in head) + " |")
    return ("Every number the commands print or plot is one of these metrics, printed beside "
            "its name (`repro.analysis.metric_registry`). A value of the NN damper says whether "
            "it is one seed's or a median over seeds.\n\n" + "\n".join(lines))


#: The markers of README.md's generated glossary block.
GLOSSARY_START = ("<!-- glossary: generated from repro/analysis/metric_registry.py by "
                  "`repro glossary --write`; tests/test_metric_registry.py checks it -->")
GLOSSARY_END = "<!-- glossary end -->"


def with_glossary(text: str) -> str:
    """``text`` (README.md's) with the block between :data:`GLOSSARY_START` and
    :data:`GLOSSARY_END` replaced by :func:`glossary_markdown` (ValueError if a marker is
    missing)."""
    start, end = text.find(GLOSSARY_START), text.find(GLOSSARY_END)
    if start < 0 or end < start:
        raise ValueError("no glossary block (its start and end markers) in the text")
    head = text[:start + len(GLOSSARY_START)]
    return f"{head}\n{glossary_markdown()}\n{text[end:]}"
