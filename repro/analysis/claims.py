"""The paper's claims (sections III.A and V), checked on the stored runs.

``experiments/claims.toml`` lists each claim: the sentence, the operational criterion (a metric
of :mod:`repro.analysis.metrics` on named runs of an experiment, a time window, a statistic, a
comparison
and a threshold) and why that threshold. :func:`evaluate_claims` measures every claim on the
runs and gives a verdict from the data alone: "pass", "fail", "inconclusive" when the comparison
sits within the sensors' noise (:data:`NOISE_MULTIPLE`), or "n/a" when the data cannot answer (a
window beyond a stable run's end, a metric that is not defined). A failing claim is reported as
failing. What an unstable run means is the claim's own ``if_unstable``; an unstable
or failed reference run, or a failed run, fails the claim.

:func:`check_claims` reads the runs from the store (never simulates) and returns the table rows
(claim, criterion, measured, threshold, verdict) that ``repro check`` prints.
"""

from __future__ import annotations

import dataclasses
import math
import operator
import tomllib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from repro.analysis import metrics as mt
from repro.analysis.grid import PointMetrics, SweepResult
from repro.analysis.metric_registry import REGISTRY, seeds_text
from repro.analysis.metric_registry import name as metric_name
from repro.model.params import EXPERIMENTS_DIR, ParamsError
from repro.runs.experiment import experiments_runs
from repro.runs.store import RunStore, StoredRun
from repro.text import format_table

#: The committed claims file.
CLAIMS_FILE = EXPERIMENTS_DIR / "claims.toml"
#: Possible verdicts.
VERDICTS = ("pass", "fail", "inconclusive", "n/a")
#: A vibration comparison (residual_rms, oscillation_rms, settling_time) is "inconclusive" on a
#: sensor when neither compared run (the run and its reference or band reference) rises above
#: this multiple of the reading's noise std (:func:`repro.analysis.metrics.reading_noise_rms`)
#: in the claim's window (RMS about the mean, noise included: pure noise reads 1). Reason, fixed
#: from the claims' thresholds before looking at any result: a run cannot read below the noise,
#: so with the larger run at k x noise a ratio can be measured only down to 1/k and up to k;
#: the claims' strongest thresholds are a halving and a doubling (0.5, 2.0), so k must exceed 2,
#: and 3 leaves a margin of 1.5 for the noise floor's spread and the vibration's own decay.
NOISE_MULTIPLE = 3.0
#: Metrics whose comparison the noise can decide (vibration of the rope sensors).
_NOISY_METRICS = ("residual_rms", "oscillation_rms", "settling_time")
#: Comparison operators of the criteria.
OPS: dict[str, Callable[[float, float], bool]] = {
    "<=": operator.le, "<": operator.lt, ">=": operator.ge, ">": operator.gt}
#: Metric key -> (display unit, factor from SI, printed name): the registry's
#: (:mod:`repro.analysis.metric_registry`), for the metrics a claims file may name.
METRICS: dict[str, tuple[str, float, str]] = {
    k: (REGISTRY[k].shown, REGISTRY[k].factor, REGISTRY[k].name)
    for k in ("residual_rms", "oscillation_rms", "settling_time", "joint_error_rms",
              "dynamic_joint_error_rms", "endpoint_error_rms")}
_KEYS = {"id", "figure", "section", "sentence", "experiment", "metric", "signals", "run",
         "reference", "statistic", "window", "op", "threshold", "combine", "if_unstable", "why",
         "cutoff", "band_reference", "band_fraction", "band_noise_factor"}
_REQUIRED = ("id", "figure", "section", "sentence", "experiment", "metric", "signals", "run",
             "statistic", "window", "op", "threshold", "why")


class ClaimsError(ParamsError):
    """The claims file is malformed (one-line message naming the file and the claim)."""


@dataclass(frozen=True)
class Window:
    """A time window: ``start`` s after the motion's end (``from_motion_end``) or after t = 0,
    lasting ``length`` s, or to the run's end if ``length`` is None."""

    start: float = 0.0
    from_motion_end: bool = False
    length: float | None = None

    def bounds(self, run: StoredRun) -> tuple[float, float]:
        """[start, stop] in s for ``run`` (its own motion end; its last sample for run_end)."""
        start = self.start + (run.motion_time if self.from_motion_end else 0.0)
        stop = run.end_time if self.length is None else start + self.length
        return start, stop

    def text(self) -> str:
        origin = "motion end" if self.from_motion_end else "0"
        start = origin if self.start == 0 else f"{origin} + {self.start:g} s"
        stop = "run end" if self.length is None else f"+{self.length:g} s"
        return f"[{start}, {stop}]"


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and its operational criterion (see ``experiments/claims.toml``)."""

    id: str
    figure: int
    section: str
    sentence: str
    experiment: str
    metric: str
    signals: tuple[str | int, ...]
    run: str
    statistic: str                  # "ratio" or "value"
    window: Window
    op: str
    threshold: float
    why: str
    reference: str | None = None
    combine: str = "all"
    if_unstable: str = "fail"
    cutoff: float = 1.0             # Hz, oscillation_rms
    band_reference: str | None = None
    band_fraction: float = 0.1
    band_noise_factor: float = 2.0

    @property
    def unit(self) -> str:
        """Unit of the compared statistic ("-" for a ratio)."""
        return "-" if self.statistic == "ratio" else METRICS[self.metric][0]

    def runs_needed(self) -> tuple[str, ...]:
        labels = [self.run, self.reference, self.band_reference]
        return tuple(dict.fromkeys(x for x in labels if x))

    def criterion(self) -> str:
        """The criterion in words, e.g. "residual RMS (...) of m2, m3 over [motion end, +2 s]:
        kdp8 / kd0 >= 0.8 on each"."""
        what = METRICS[self.metric][2]
        if self.metric == "oscillation_rms":
            what += f" high-passed at {self.cutoff:g} Hz"
        sig = ", ".join(_signal_name(s) for s in self.signals)
        if self.metric == "settling_time":
            band = (f"band max({self.band_fraction:g} x peak envelope of {self.band_reference}, "
                    f"{self.band_noise_factor:g} x reading noise)")
            head = f"{what} of {sig} ({band})"
        elif self.metric == "endpoint_error_rms":
            head = f"{what} over {self.window.text()}"
        else:
            head = f"{what} of {sig} over {self.window.text()}"
        lhs = f"{self.run} / {self.reference}" if self.statistic == "ratio" else self.run
        each = {"all": " on each", "any": " on at least one"}[self.combine]
        if len(self.signals) == 1:
            each = ""
        return f"{head}: {lhs} {self.op} {self.threshold_text()}{each}"

    def threshold_text(self) -> str:
        return f"{self.threshold:g}" + ("" if self.unit == "-" else f" {self.unit}")


@dataclass(frozen=True)
class GridClaim:
    """A claim checked on a grid of runs over the PD gains with the NN and rigid references
    (kinds ``gain-instability``, ``nn-vs-best-pd``, ``nn-vs-rigid``). ``thresholds``: the
    kind's numbers (``monotone_fraction`` and ``error_growth``, or ``max_ratio``), each with
    its reason in ``reasons``; ``trajectory``: the one the paper states it for."""

    id: str
    kind: str
    figure: int
    section: str
    sentence: str
    criterion_text: str
    trajectory: str
    thresholds: dict[str, float]
    reasons: dict[str, str] = field(default_factory=dict)

    @property
    def why(self) -> str:
        return "; ".join(f"{k}: {v}" for k, v in self.reasons.items())

    def criterion(self) -> str:
        return self.criterion_text


@dataclass(frozen=True)
class ClaimResult:
    """A claim's measurement: the statistic per signal, the raw metric values behind it
    (display units), the verdict and a note (why n/a or fail when not from the numbers)."""

    claim: Claim | GridClaim
    values: dict[str, float] = field(default_factory=dict)
    raw: dict[str, tuple[float, ...]] = field(default_factory=dict)
    verdict: str = "n/a"
    note: str = ""
    measured_text: str = ""     # grid kinds: the measurement in words
    threshold_text: str = ""    # grid kinds: the criterion's thresholds in words
    value: float = math.nan     # grid kinds: the claim's main number (for maps)
    trajectory: str = ""        # grid kinds: the trajectory of the grid
    noise: dict[str, float] = field(default_factory=dict)  # larger run's RMS / noise floor
    raw_note: str = ""          # what ``raw`` is when not one run's (e.g. medians over seeds)

    @property
    def id(self) -> str:
        return self.claim.id

    @property
    def holds(self) -> bool | None:
        """True for pass, False for fail, None for inconclusive and n/a."""
        return {"pass": True, "fail": False}.get(self.verdict)

    def threshold(self) -> str:
        """The criterion's comparison, e.g. ">= 0.8"."""
        if isinstance(self.claim, GridClaim):
            return self.threshold_text
        return f"{self.claim.op} {self.claim.threshold_text()}"

    def measured(self) -> str:
        """The measured statistic per signal, e.g. "m2 0.973, m3 0.987" (plus the note)."""
        if isinstance(self.claim, GridClaim):
            return self.measured_text
        unit = "" if self.claim.unit == "-" else f" {self.claim.unit}"
        text = ", ".join(f"{k} {_fmt(v)}{unit}" for k, v in self.values.items())
        if self.verdict == "inconclusive":
            within = ", ".join(f"{k} {v:.2f}" for k, v in self.noise.items()
                               if v < NOISE_MULTIPLE)
            text += (f" (within the noise: larger run {within} x noise floor < "
                     f"{NOISE_MULTIPLE:g})")
        if self.note:
            text = f"{text} ({self.note})" if text else self.note
        return text

    def details(self) -> str:
        """The raw metric values behind the statistic, in display units."""
        if isinstance(self.claim, GridClaim):
            return ""
        unit = METRICS[self.claim.metric][0]
        parts = []
        for k, vals in self.raw.items():
            if self.claim.metric == "settling_time":
                text = f"t_s {_fmt(vals[0])} s"
                if len(vals) > 1:
                    text += f" (band {_fmt(vals[1])} mm)"
            elif self.claim.statistic == "ratio":
                text = (f"{self.claim.run} {_fmt(vals[0])} {unit}, "
                        f"{self.claim.reference} {_fmt(vals[1])} {unit}")
            else:
                text = f"{_fmt(vals[0])} {unit}"
            parts.append(f"{k}: {text}")
        text = "; ".join(parts)
        return f"{text} ({self.raw_note})" if text and self.raw_note else text

    def row(self) -> dict[str, str]:
        """One row of the claims table."""
        return {"claim": self.claim.id, "figure": str(self.claim.figure),
                "section": self.claim.section, "sentence": self.claim.sentence,
                "criterion": self.claim.criterion(), "measured": self.measured(),
                "threshold": self.threshold(),
                "verdict": self.verdict, "details": self.details(), "why": self.claim.why}


def _fmt(v: float) -> str:
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if math.isnan(v):
        return "nan"
    return f"{v:.3g}"


def _signal_name(s: str | int) -> str:
    if isinstance(s, int):
        return f"joint {s}"
    return "X-Z" if s == "xz" else s


# ---------------------------------------------------------------------------------------------
# Reading the file
# ---------------------------------------------------------------------------------------------

def load_claims(path: str | Path | None = None, evidence: str | None = None
                ) -> list[Claim | GridClaim]:
    """Read and validate the claims file (default ``experiments/claims.toml``); with
    ``evidence`` ("runs" or "grid", :data:`CRITERIA`) only the claims checked on it."""
    path = Path(path) if path is not None else CLAIMS_FILE
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ClaimsError(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as e:
        raise ClaimsError(f"{path}: invalid TOML ({e})") from None
    entries = data.get("claims")
    if not isinstance(entries, list) or not entries:
        raise ClaimsError(f"{path}: claims: expected at least one [[claims]] table")
    claims = []
    for i, e in enumerate(entries):
        at = f"{path}: claims[{i}]"
        if not isinstance(e, dict):
            raise ClaimsError(f"{at}: expected a table")
        kind = e.get("kind", "metric")
        if kind not in CRITERIA:
            raise ClaimsError(f"{at}.kind: unknown kind {kind!r} (known: {', '.join(CRITERIA)})")
        claims.append(CRITERIA[kind].parse(e, at))
    ids = [c.id for c in claims]
    dupes = sorted({i for i in ids if ids.count(i) > 1})
    if dupes:
        raise ClaimsError(f"{path}: claims: duplicate id {dupes[0]!r}")
    if evidence is not None:
        claims = [c for c in claims if CRITERIA[_kind(c)].evidence == evidence]
    return claims


def _kind(claim: Claim | GridClaim) -> str:
    return claim.kind if isinstance(claim, GridClaim) else "metric"


def _parse_grid_claim(e: Any, at: str) -> GridClaim:
    keys = {"id", "kind", "figure", "section", "sentence", "criterion", "trajectory"}
    kind = e["kind"]
    need = CRITERIA[kind].thresholds
    for key in (*keys - {"trajectory"}, *need):
        if key not in e:
            raise ClaimsError(f"{at}.{key}: missing")
    unknown = sorted(set(e) - keys - set(need))
    if unknown:
        raise ClaimsError(f"{at}.{unknown[0]}: unknown key")
    at = f"{at} ({e['id']})"
    values, reasons = {}, {}
    for key in need:
        entry = e[key]
        if not (isinstance(entry, dict) and isinstance(entry.get("reason"), str)
                and entry["reason"]):
            raise ClaimsError(f"{at}.{key}: expected {{ value, unit, reason }}")
        v = entry.get("value")
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ClaimsError(f"{at}.{key}.value: expected a number")
        values[key], reasons[key] = float(v), entry["reason"]
    return GridClaim(id=str(e["id"]), kind=kind, figure=int(e["figure"]),
                     section=str(e["section"]), sentence=str(e["sentence"]),
                     criterion_text=str(e["criterion"]),
                     trajectory=str(e.get("trajectory", "")), thresholds=values,
                     reasons=reasons)


def _parse_claim(e: Any, at: str) -> Claim:
    if not isinstance(e, dict):
        raise ClaimsError(f"{at}: expected a table")
    unknown = sorted(set(e) - _KEYS - {"kind"})
    if unknown:
        raise ClaimsError(f"{at}.{unknown[0]}: unknown key")
    for key in _REQUIRED:
        if key not in e:
            raise ClaimsError(f"{at}.{key}: missing")
    at = f"{at} ({e['id']})"
    if e["metric"] not in METRICS:
        raise ClaimsError(f"{at}.metric: unknown metric {e['metric']!r} "
                          f"(known: {', '.join(METRICS)})")
    if e["statistic"] not in ("ratio", "value"):
        raise ClaimsError(f"{at}.statistic: must be 'ratio' or 'value'")
    if e["statistic"] == "ratio" and not e.get("reference"):
        raise ClaimsError(f"{at}.reference: a ratio needs a reference run")
    if e["op"] not in OPS:
        raise ClaimsError(f"{at}.op: must be one of {', '.join(OPS)}")
    if e.get("combine", "all") not in ("all", "any"):
        raise ClaimsError(f"{at}.combine: must be 'all' or 'any'")
    if e.get("if_unstable", "fail") not in ("pass", "fail"):
        raise ClaimsError(f"{at}.if_unstable: must be 'pass' or 'fail'")
    signals = e["signals"]
    if not isinstance(signals, list) or not signals:
        raise ClaimsError(f"{at}.signals: expected a non-empty list")
    for key in ("threshold", "cutoff", "band_fraction", "band_noise_factor"):
        v = e.get(key, 1.0)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ClaimsError(f"{at}.{key}: expected a number")
    if e["metric"] == "settling_time" and not e.get("band_reference"):
        raise ClaimsError(f"{at}.band_reference: a settling time needs the run that sets its "
                          f"band")
    return Claim(id=str(e["id"]), figure=int(e["figure"]), section=str(e["section"]),
                 sentence=str(e["sentence"]), experiment=str(e["experiment"]),
                 metric=e["metric"], signals=tuple(signals), run=str(e["run"]),
                 statistic=e["statistic"], window=_parse_window(e["window"], f"{at}.window"),
                 op=e["op"], threshold=float(e["threshold"]), why=str(e["why"]),
                 reference=e.get("reference"), combine=e.get("combine", "all"),
                 if_unstable=e.get("if_unstable", "fail"), cutoff=float(e.get("cutoff", 1.0)),
                 band_reference=e.get("band_reference"),
                 band_fraction=float(e.get("band_fraction", 0.1)),
                 band_noise_factor=float(e.get("band_noise_factor", 2.0)))


def _parse_window(w: Any, at: str) -> Window:
    if not isinstance(w, dict) or "start" not in w:
        raise ClaimsError(f"{at}: expected {{ start = ..., length = ... | stop = 'run_end' }}")
    start = w["start"]
    if start == "motion_end":
        offset, from_end = float(w.get("offset", 0.0)), True
    elif isinstance(start, int | float) and not isinstance(start, bool):
        offset, from_end = float(start), False
    else:
        raise ClaimsError(f"{at}.start: 'motion_end' or a time in s")
    if "length" in w:
        length = w["length"]
        if isinstance(length, bool) or not isinstance(length, int | float) or length <= 0:
            raise ClaimsError(f"{at}.length: a positive time in s")
        return Window(offset, from_end, float(length))
    if w.get("stop") != "run_end":
        raise ClaimsError(f"{at}: needs length (s) or stop = 'run_end'")
    return Window(offset, from_end, None)


# ---------------------------------------------------------------------------------------------
# Evaluation
# ---------------------------------------------------------------------------------------------

def _metric(claim: Claim, run: StoredRun, signal: str | int, band: float = math.nan) -> float:
    """The claim's metric of one signal of ``run`` in SI units."""
    start, stop = claim.window.bounds(run)
    if claim.metric == "residual_rms":
        return mt.residual_rms(run, str(signal), start, stop)
    if claim.metric == "oscillation_rms":
        return mt.oscillation_rms(run, str(signal), start, stop, claim.cutoff)
    if claim.metric == "settling_time":
        return mt.settling_time(run, str(signal), start, band)
    if claim.metric == "joint_error_rms":
        return mt.joint_error_rms(run, int(signal), start, stop)
    if claim.metric == "dynamic_joint_error_rms":
        return mt.dynamic_joint_error_rms(run, (int(signal),), start, stop)
    if claim.metric == "endpoint_error_rms":
        return mt.endpoint_error_rms(run, start, stop)
    raise AssertionError(claim.metric)


def settling_band(claim: Claim, run: StoredRun, band_run: StoredRun, signal: str) -> float:
    """The settling band (m) of a settling-time claim for one sensor: ``band_fraction`` times
    the band reference's largest post-motion envelope, at least ``band_noise_factor`` times the
    reading's noise std (:func:`repro.analysis.metrics.reading_noise_rms`)."""
    peak = mt.peak_envelope(band_run, signal, band_run.motion_time)
    noise = mt.reading_noise_rms(run.config)
    return max(claim.band_fraction * peak, claim.band_noise_factor * noise)


#: Fraction of the seeds that must agree with the verdict on their median for it to stand;
#: below it the verdict is "inconclusive": a verdict that flips on one seed in five is not a
#: property of the damper but of its random start (issue 13).
SEED_AGREEMENT = 0.8


def _seed_runs(claim: Claim, exp_runs: Mapping[str, StoredRun]) -> list[str]:
    """The labels of ``claim.run`` and its extra network seeds (``<run>.s1``, ... as
    :data:`repro.runs.experiment.SEED_LABEL` names them) present in ``exp_runs``."""
    prefix = f"{claim.run}.s"
    extra = sorted((lb for lb in exp_runs if lb.startswith(prefix) and lb[len(prefix):].isdigit()),
                   key=lambda lb: int(lb[len(prefix):]))
    return [claim.run, *extra]


def _metric_claim(claim: Claim, runs: Mapping[str, Mapping[str, StoredRun]]) -> ClaimResult:
    """Measure one metric claim on ``runs[experiment][label]``. Where the claim's run has
    several network seeds the statistic is measured on each and the verdict is the one on
    their median (an unstable or failed seed counts on the side its verdict puts it), with
    p10-p90 and the fraction of seeds passing in the note; "inconclusive" if fewer than
    :data:`SEED_AGREEMENT` of the seeds agree with it."""
    exp_runs = runs.get(claim.experiment, {})
    labels = _seed_runs(claim, exp_runs) if claim.run in exp_runs else [claim.run]
    if len(labels) == 1:
        one = _metric_claim_one(claim, runs)
        if claim.run in exp_runs and _seeded(exp_runs[claim.run]):
            note = f"{one.note}; 1 seed" if one.note else "1 seed"
            return dataclasses.replace(one, note=note)
        return one
    each = [_metric_claim_one(claim, {**runs, claim.experiment: {**exp_runs,
                                                                 claim.run: exp_runs[lb]}})
            for lb in labels]
    decided = [r for r in each if r.verdict in ("pass", "fail")]
    if len(decided) * 2 <= len(each):
        return ClaimResult(claim, note=f"{len(each) - len(decided)} of {len(each)} seeds "
                                       f"cannot be measured")
    worst = math.inf if claim.op in ("<=", "<") else -math.inf
    values: dict[str, float] = {}
    spread: list[str] = []
    for name in (next(r for r in decided if r.values).values if any(r.values for r in decided)
                 else {}):
        per_seed = [r.values.get(name, worst if r.verdict == "fail" else -worst)
                    if r.values else (worst if r.verdict == "fail" else -worst)
                    for r in decided]
        values[name] = float(np.median(per_seed))
        finite = [v for v in per_seed if math.isfinite(v)]
        if finite:
            spread.append(f"{name} p10-p90 {_fmt(float(np.percentile(finite, 10)))}-"
                          f"{_fmt(float(np.percentile(finite, 90)))}")
    passed = sum(r.verdict == "pass" for r in decided)
    if values:
        test = OPS[claim.op]
        ok = [test(v, claim.threshold) for v in values.values()]
        verdict = "pass" if (all(ok) if claim.combine == "all" else any(ok)) else "fail"
    else:  # every seed unstable: the claim's own rule for an unstable run decides
        verdict = "pass" if passed * 2 > len(decided) else "fail"
    agree = (passed if verdict == "pass" else len(decided) - passed) / len(decided)
    note = (f"median of {len(each)} seeds; {'; '.join(spread)}; " if spread else
            f"{len(each)} seeds; ") + f"{passed}/{len(decided)} seeds pass"
    if agree < SEED_AGREEMENT:
        note += f"; only {agree:.0%} agree with the median's {verdict}"
        verdict = "inconclusive"
    return ClaimResult(claim, values, _median_raw(decided), verdict, note,
                       raw_note=f"medians over the {len(decided)} seeds measured")


def _seeded(run: StoredRun) -> bool:
    """Whether ``run``'s damper depends on a network seed (the NN): its values then say how
    many seeds they stand for."""
    return run.config.get("run", {}).get("damper") == "nn"


def _median_raw(results: list[ClaimResult]) -> dict[str, tuple[float, ...]]:
    """Per signal, the element-wise median over ``results`` of their raw values (the run's
    value and the reference's, or the settling time and its band), where all have them."""
    out: dict[str, tuple[float, ...]] = {}
    with_raw = [r.raw for r in results if r.raw]
    for name in (with_raw[0] if with_raw else {}):
        rows = [raw[name] for raw in with_raw if name in raw]
        n = min(len(x) for x in rows)
        out[name] = tuple(float(np.nanmedian([x[i] for x in rows])) for i in range(n))
    return out


def _metric_claim_one(claim: Claim, runs: Mapping[str, Mapping[str, StoredRun]]
                      ) -> ClaimResult:
    """Measure one metric claim on ``runs[experiment][label]`` (one seed)."""
    exp_runs = runs.get(claim.experiment)
    if exp_runs is None:
        return ClaimResult(claim, note=f"experiment {claim.experiment!r} not run")
    missing = [lb for lb in claim.runs_needed() if lb not in exp_runs]
    if missing:
        return ClaimResult(claim, note=f"no run {', '.join(map(repr, missing))} in "
                                       f"{claim.experiment}")
    data = {lb: exp_runs[lb] for lb in claim.runs_needed()}
    run = data[claim.run]
    others = [data[lb] for lb in claim.runs_needed() if lb != claim.run]
    for other in others:
        if other.status != "ok":
            return ClaimResult(claim, verdict="fail",
                               note=f"reference {other.label} {other.stop_note}")
    if run.status == "failed":
        return ClaimResult(claim, verdict="fail", note=f"{run.label} {run.stop_note}")
    if run.status == "unstable":
        return ClaimResult(claim, verdict=claim.if_unstable, note=f"{run.label} "
                           f"{run.stop_note}; an unstable run {claim.if_unstable}s this claim")
    for r in data.values():
        _, stop = claim.window.bounds(r)
        if stop > r.end_time + 1e-9:
            return ClaimResult(claim, note=f"window ends at {stop:g} s, after run {r.label} "
                                           f"(t_end = {r.end_time:g} s)")
    unit_factor = METRICS[claim.metric][1]
    values: dict[str, float] = {}
    raw: dict[str, tuple[float, ...]] = {}
    for signal in claim.signals:
        name = _signal_name(signal)
        band = math.nan
        if claim.metric == "settling_time":
            band = settling_band(claim, run, data[claim.band_reference], str(signal))
        value = _metric(claim, run, signal, band)
        if claim.statistic == "ratio":
            ref = _metric(claim, data[claim.reference], signal)
            values[name] = value / ref if ref > 0 else math.nan
            raw[name] = (value * unit_factor, ref * unit_factor)
        else:
            # in the metric's display unit (Claim.unit), the unit its threshold is written in
            # (mm, mrad, s): the SI value against a threshold in mm would be 1000x off
            values[name] = value * unit_factor
            raw[name] = ((values[name],) if math.isnan(band)
                         else (values[name], band * 1e3))
    if any(math.isnan(v) for v in values.values()):
        return ClaimResult(claim, values, raw, "n/a", "metric not defined on this data")
    noise = noise_levels(claim, data)
    test = OPS[claim.op]
    ok = {k: test(v, claim.threshold) for k, v in values.items()}
    clear = {k: noise.get(k, math.inf) >= NOISE_MULTIPLE for k in values}
    return ClaimResult(claim, values, raw, combine_verdict(ok, clear, claim.combine),
                       noise=noise)


def noise_levels(claim: Claim, data: Mapping[str, StoredRun]) -> dict[str, float]:
    """Per sensor of a vibration claim (:data:`_NOISY_METRICS`): the larger, over the compared
    runs (the run and its reference or band reference), of the RMS about the mean in the claim's
    window in units of the reading's noise std; empty for other metrics or with no compared
    run."""
    others = [lb for lb in (claim.reference, claim.band_reference) if lb]
    if claim.metric not in _NOISY_METRICS or not others:
        return {}
    out = {}
    for signal in claim.signals:
        levels = []
        for lb in dict.fromkeys([claim.run, *others]):
            r = data[lb]
            floor = mt.reading_noise_rms(r.config)
            start, stop = claim.window.bounds(r)
            rms = mt.residual_rms(r, str(signal), start, stop)
            levels.append(rms / floor if floor > 0 else math.inf)
        out[_signal_name(signal)] = max(levels)
    return out


def combine_verdict(ok: Mapping[str, bool], clear: Mapping[str, bool], combine: str) -> str:
    """A claim's verdict from each signal's comparison (``ok``) and whether it rises above the
    noise (``clear``): "all" fails on any clear failure, is inconclusive if a signal within
    the noise remains, else passes; "any" passes on any clear pass, is inconclusive if a signal
    within the noise remains, else fails."""
    if combine == "all":
        if any(not ok[k] and clear[k] for k in ok):
            return "fail"
        return "inconclusive" if not all(clear.values()) else "pass"
    if any(ok[k] and clear[k] for k in ok):
        return "pass"
    return "inconclusive" if not all(clear.values()) else "fail"


def _evaluate_grid_claim(claim: GridClaim, result: SweepResult) -> ClaimResult:
    """A grid kind's evaluator on one grid (a trajectory's sweep)."""
    measured, threshold, ok, value = _GRID_EVALUATORS[claim.kind](result, claim)
    return ClaimResult(claim, verdict=_verdict(ok), measured_text=measured,
                       threshold_text=threshold, value=value, trajectory=result.trajectory)


def _verdict(ok: bool | str | None) -> str:
    if isinstance(ok, str):  # "inconclusive"
        return ok
    return "n/a" if ok is None else ("pass" if ok else "fail")


def grid_noise_level(vibrations: Iterable[float], floor: float) -> float:
    """The larger of grid points' raw residual RMS (noise included: sqrt(vibration^2 +
    floor^2); ``vibrations`` m, noise removed, as :class:`PointMetrics` holds them) in units of
    the noise floor ``floor`` (m; inf without noise)."""
    if not floor > 0:
        return math.inf
    return max(math.hypot(v, floor) for v in vibrations) / floor


def _within_noise(measured: str, ok: bool, point: PointMetrics, other_vibration: float
                  ) -> tuple[str, bool | str]:
    """A ratio claim of two grid points: inconclusive when neither rises above
    :data:`NOISE_MULTIPLE` x the noise floor (as for the metric kind)."""
    level = grid_noise_level((point.vibration, other_vibration), point.noise_floor)
    if level >= NOISE_MULTIPLE:
        return measured, ok
    return (f"{measured} (within the noise: larger run {level:.2f} x noise floor < "
            f"{NOISE_MULTIPLE:g})", "inconclusive")


def _eval_unstable(r: SweepResult, c: GridClaim) -> tuple[str, str, bool | None, float]:
    t = r.table
    bad = t[t.status == "unstable"]
    status = {(row.kdp, row.kdv): row.status for row in t.itertuples()}
    monotone = 0
    for row in bad.itertuples():
        above = [s for (p, v), s in status.items() if p >= row.kdp and v >= row.kdv]
        monotone += all(s == "unstable" for s in above)
    frac = monotone / len(bad) if len(bad) else math.nan
    stable = t[t.status == "ok"]
    base = r.zero_gain_error
    growth = float(stable.joint_error_rad.max() / base) if len(stable) and base > 0 else math.nan
    if len(stable):
        worst = stable.loc[stable.joint_error_rad.idxmax()]
        where = f" at K_dp = {worst.kdp:g}, K_dv = {worst.kdv:g}"
    else:
        where = ""
    need_f, need_g = c.thresholds["monotone_fraction"], c.thresholds["error_growth"]
    # (c) on the paper's gain scale: instability within paper_scale x the paper's gains
    box_p = c.thresholds["paper_scale"] * c.thresholds["paper_kdp"]
    box_v = c.thresholds["paper_scale"] * c.thresholds["paper_kdv"]
    near = bad[(bad.kdp <= box_p) & (bad.kdv <= box_v)]
    smallest = (f"; unstable from K_dp = {bad.kdp.min():g} / K_dv = {bad.kdv.min():g}"
                if len(bad) else "")
    measured = (f"{len(bad)} unstable of {len(t)}; {frac:.2f} of them monotone; joint error "
                f"up to {growth:.2f}x the K_d = 0 value{where}; {len(near)} unstable within "
                f"K_dp <= {box_p:g}, K_dv <= {box_v:g}{smallest}")
    threshold = (f"unstable points exist, monotone >= {need_f:g}, growth >= {need_g:g}x, "
                 f"one unstable within {c.thresholds['paper_scale']:g}x the paper's gains")
    if not len(stable):
        return measured, threshold, None, growth
    ok = bool(len(bad)) and frac >= need_f and growth >= need_g and bool(len(near))
    return measured, threshold, ok, growth


def _eval_nn_best(r: SweepResult, c: GridClaim) -> tuple[str, str, bool | None, float]:
    best = r.best()
    limit = c.thresholds["max_ratio"]
    threshold = (f"NN stable, NN joint error <= {r.tracking_tolerance:g}x rigid, "
                 f"NN / best PD < {limit:g}")
    if best is None:
        return "no stable PD point within the tracking tolerance", threshold, None, math.nan
    ratio = _ratio(r.nn.vibration, best.vibration_m)
    nn_track = r.nn.joint_error <= r.tracking_limit
    measured = (f"{metric_name('residual_vibration')}: NN {seeds_text(1)} "
                f"{fmt_mm(r.nn.vibration)} vs best PD {fmt_mm(best.vibration_m)} mm at "
                f"K_dp = {best.kdp:g}, K_dv = {best.kdv:g} (ratio {ratio:.2f}); NN "
                f"{metric_name('joint_error')} {r.nn.joint_error / r.rigid.joint_error:.2f}x "
                f"rigid's")
    if not r.nn.stable:
        return f"NN run {r.nn.status}", threshold, False, math.nan
    if not nn_track:
        return measured, threshold, False, ratio
    measured, ok = _within_noise(measured, bool(ratio < limit), r.nn,
                                 float(best.vibration_m))
    return measured, threshold, ok, ratio


def _eval_nn_rigid(r: SweepResult, c: GridClaim) -> tuple[str, str, bool | None, float]:
    limit = c.thresholds["max_ratio"]
    threshold = f"NN stable, NN / rigid <= {limit:g}"
    if not r.rigid.stable:
        return f"rigid run {r.rigid.status}", threshold, None, math.nan
    if not r.nn.stable:
        return f"NN run {r.nn.status}", threshold, False, math.nan
    ratio = _ratio(r.nn.vibration, r.rigid.vibration)
    measured = (f"{metric_name('residual_vibration')}: NN {seeds_text(1)} "
                f"{fmt_mm(r.nn.vibration)} vs rigid {fmt_mm(r.rigid.vibration)} mm "
                f"(ratio {ratio:.2f})")
    measured, ok = _within_noise(measured, bool(ratio <= limit), r.nn, r.rigid.vibration)
    return measured, threshold, ok, ratio


def _ratio(a: float, b: float) -> float:
    if b > 0:
        return float(a / b)
    return 1.0 if a == b == 0 else math.inf


def fmt_mm(x: float) -> str:
    """A length in m as mm with 4 decimals ("nan" if undefined)."""
    return f"{1e3 * x:.4f}" if x == x else "nan"


_GRID_EVALUATORS: dict[str, Callable[[SweepResult, GridClaim],
                                     tuple[str, str, bool | str | None, float]]] = {
    "gain-instability": _eval_unstable,
    "nn-vs-best-pd": _eval_nn_best,
    "nn-vs-rigid": _eval_nn_rigid,
}


@dataclass(frozen=True)
class Criterion:
    """A kind of claim: what it is checked on (``evidence``: "runs", the stored runs of
    experiments by ``{experiment: {label: run}}``, or "grid", a
    :class:`repro.analysis.grid.SweepResult`), how its file entry is read, how it is evaluated,
    and (grid kinds) the names of its thresholds."""

    evidence: str
    parse: Callable[[Any, str], Any]
    evaluate: Callable[[Any, Any], ClaimResult]
    thresholds: tuple[str, ...] = ()


#: The kinds of claims, by the ``kind`` of their file entries.
CRITERIA: dict[str, Criterion] = {
    "metric": Criterion("runs", _parse_claim, _metric_claim),
    "gain-instability": Criterion("grid", _parse_grid_claim, _evaluate_grid_claim,
                                  ("monotone_fraction", "error_growth", "paper_scale",
                                   "paper_kdp", "paper_kdv")),
    "nn-vs-best-pd": Criterion("grid", _parse_grid_claim, _evaluate_grid_claim, ("max_ratio",)),
    "nn-vs-rigid": Criterion("grid", _parse_grid_claim, _evaluate_grid_claim, ("max_ratio",)),
}


def evaluate_claim(claim: Claim | GridClaim, evidence: Any) -> ClaimResult:
    """The verdict of one claim on its evidence (:class:`Criterion`)."""
    return CRITERIA[_kind(claim)].evaluate(claim, evidence)


def evaluate_claims(claims: Iterable[Claim | GridClaim], evidence: Any) -> list[ClaimResult]:
    """:func:`evaluate_claim` of every claim on the same evidence."""
    return [evaluate_claim(c, evidence) for c in claims]


def claims_rows(results: Iterable[ClaimResult]) -> list[dict[str, str]]:
    """The claims table: one dict per claim with keys claim, figure, section, sentence,
    criterion, measured, threshold, verdict, details, why."""
    return [r.row() for r in results]


#: The columns ``repro check`` prints.
TABLE_COLUMNS = ["claim", "criterion", "measured", "threshold", "verdict"]
#: Characters per line of a cell of the claims table before it wraps.
TABLE_CELL_WIDTH = 44


def claims_table(rows: list[dict[str, str]]) -> str:
    """The claims table as plain text (``repro check``, ``data/claims.txt``): every column
    whole, long cells wrapped onto more lines rather than cut."""
    return format_table(rows, TABLE_COLUMNS, width=TABLE_CELL_WIDTH, wrap=True)


def check_claims(store: RunStore, path: str | Path | None = None
                 ) -> tuple[list[ClaimResult], list[dict[str, str]]]:
    """Evaluate the claims of the claims file checked on experiments' runs on the stored runs
    of ``store`` (never simulates; a missing run raises ``LookupError``): the results and the
    table rows (:data:`TABLE_COLUMNS` and more)."""
    claims = load_claims(path, evidence="runs")
    runs = experiments_runs([c.experiment for c in claims], store)
    results = evaluate_claims(claims, runs)
    return results, claims_rows(results)
