"""A damper's point in a condition, read on realisations paired with rigid-body control's, its
front and its reading at a budget (issue 32 item 2).

Every number of a point is per realisation first: realisation i of a point and of rigid-body
control in the same condition differ only in their damper (same sensor-noise seed i), so the
ratio vibration_i / rigid vibration_i is a paired ratio. A point's reading is the median over
its realisations with the order-statistic interval of :mod:`repro.analysis.intervals`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from repro.analysis.intervals import Interval, median_interval, paired_ratios
from repro.analysis.metric_registry import REGISTRY
from repro.analysis.metric_registry import measure as measure_metric
from repro.analysis.metrics import reading_noise_rms
from repro.runs.store import StoredRun

#: The metrics every point is read by, in words (printed beside every number): the
#: registry's (:mod:`repro.analysis.metric_registry`).
VIBRATION_METRIC = REGISTRY["residual_vibration"].describe()
ERROR_METRIC = REGISTRY["dynamic_error"].describe()


@dataclass(frozen=True)
class Measure:
    """One run's reading: status, residual vibration (m), dynamic joint-2/3 error (rad) and the
    reading's noise floor (m)."""

    status: str
    vibration: float
    error: float
    noise_floor: float


def measure(run: StoredRun) -> Measure:
    """The contest's two numbers of a run (:data:`VIBRATION_METRIC`, :data:`ERROR_METRIC`);
    NaN for a run that did not end "ok"."""
    floor = reading_noise_rms(run.config)
    if run.status != "ok":
        return Measure(run.status, math.nan, math.nan, floor)
    return Measure("ok", measure_metric("residual_vibration", run),
                   measure_metric("dynamic_error", run), floor)


@dataclass(frozen=True)
class Point:
    """A damper's point in a condition on its realisations (``realisations``: their indices):
    per realisation its vibration (m), error (rad) and their ratios to rigid-body control's on
    the same realisation (NaN where a run did not end "ok"); ``stable`` only if every
    realisation is."""

    condition: str
    damper: str
    label: str
    values: dict[str, float]
    realisations: tuple[int, ...]
    statuses: tuple[str, ...]
    vibrations: np.ndarray = field(repr=False, compare=False)
    errors: np.ndarray = field(repr=False, compare=False)
    vibration_ratios: np.ndarray = field(repr=False, compare=False)
    error_ratios: np.ndarray = field(repr=False, compare=False)
    runs: tuple[StoredRun, ...] = field(default=(), repr=False, compare=False)

    @property
    def seeds(self) -> int:
        return len(self.realisations)

    @property
    def stable_seeds(self) -> int:
        return sum(s == "ok" for s in self.statuses)

    @property
    def stable(self) -> bool:
        return self.seeds > 0 and self.stable_seeds == self.seeds

    def interval(self, what: str) -> Interval:
        """The median and interval of ``vibration``, ``error`` (SI), ``vibration_ratio`` or
        ``error_ratio`` over the realisations."""
        x = {"vibration": self.vibrations, "error": self.errors,
             "vibration_ratio": self.vibration_ratios, "error_ratio": self.error_ratios}[what]
        return median_interval(x)

    def _median(self, x: np.ndarray) -> float:
        """The median over the realisations; NaN for a point that is not stable in all."""
        return float(np.median(x)) if self.stable else math.nan

    @property
    def vibration(self) -> float:
        """Median vibration (m)."""
        return self._median(self.vibrations)

    @property
    def error(self) -> float:
        """Median dynamic error (rad)."""
        return self._median(self.errors)

    @property
    def vibration_ratio(self) -> float:
        """Median over realisations of vibration / rigid-body control's."""
        return self._median(self.vibration_ratios)

    @property
    def error_ratio(self) -> float:
        """Median over realisations of error / rigid-body control's."""
        return self._median(self.error_ratios)


def aggregate(condition: str, damper: str, label: str, values: Mapping[str, float],
              realisations: Sequence[int], runs: Sequence[StoredRun],
              measures: Sequence[Measure], rigid: Sequence[Measure] | None = None) -> Point:
    """A :class:`Point` of its realisations' runs and measures, paired with ``rigid``'s
    measures on the same realisations (None: the point is rigid-body control itself)."""
    v = np.array([m.vibration for m in measures], dtype=float)
    e = np.array([m.error for m in measures], dtype=float)
    rv = v if rigid is None else np.array([m.vibration for m in rigid], dtype=float)
    re = e if rigid is None else np.array([m.error for m in rigid], dtype=float)
    return Point(condition, damper, label, dict(values), tuple(realisations),
                 tuple(m.status for m in measures), v, e, paired_ratios(v, rv),
                 paired_ratios(e, re), tuple(runs))


def pareto(points: Iterable[Point]) -> list[Point]:
    """The stable points no other stable point beats on both median vibration ratio and median
    error ratio, by increasing error; of points equal on both, the first by label."""
    out: list[Point] = []
    best = math.inf
    ranked = sorted((p for p in points if p.stable),
                    key=lambda p: (p.error_ratio, p.vibration_ratio, p.label))
    for p in ranked:
        if p.vibration_ratio < best:
            out.append(p)
            best = p.vibration_ratio
    return out


def reading(points: Iterable[Point], budget: float) -> Point | None:
    """The point a damper is read at: least median vibration ratio among its stable points
    whose error ratio's interval lies within ``budget`` (x rigid-body control's: its upper
    end at most the budget); ties to the smaller error, then the label; None if no point is
    within.

    Why the interval's upper end, not the median: a point chosen by its median at the
    budget's edge is within it on fresh realisations only about half the time (the error's
    winner's curse, which the held-out reading exposes but cannot undo); a point whose
    whole interval is within is within on fresh noise with about the interval's confidence
    (issue 32: held-out errors of 1.0000-1.0011 x at 1.0x were read "outside")."""
    within = [p for p in points if p.stable and p.interval("error_ratio").hi <= budget]
    if not within:
        return None
    return min(within, key=lambda p: (p.vibration_ratio, p.error_ratio, p.label))
