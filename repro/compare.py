"""Overlay digitized published curves on the reproduced ones and score them (Fig. 7-10).

The paper's figure images are not in our copy, but a reader who holds the original can
digitize its curves (e.g. with WebPlotDigitizer) and compare them with ``repro compare FIGURE
CSV...``.

CSV format, one file per digitized line::

    # panel: a
    # line: nn
    t_s,value_mm
    0.0,0.0
    0.05,0.12
    ...

- Columns: ``t_s,value_mm`` for Fig. 7-9 (time in s; the sensor reading relative to its value
  at t = 0, in mm, as the reproduced figures plot it) or ``x_m,z_m`` for Fig. 10 (world X and
  Z of the end point, m). A file without a header row (the first row numeric, as
  WebPlotDigitizer exports) is read as these two columns.
- Panel: ``a`` or ``b`` (Fig. 7-9: sensor 2 or sensor 3; Fig. 10: with or without the NN).
  Line: a run label of the figure's experiment (``experiments/fig<n>.toml``: e.g. ``kd0``,
  ``kdp8``, ``nn``, ``kdp4-kdv0.25``) or ``desired`` (Fig. 10). Both come from ``# panel:`` and
  ``# line:`` comment lines, else from the file name ``<anything>_<panel>_<line>.csv``, e.g.
  ``fig8_a_nn.csv`` or ``fig10_b_kdp4-kdv0.25.csv``.

Scores (:class:`Score`), for Fig. 7-9: the RMS difference (mm) after time alignment (the shift
within +-:data:`MAX_SHIFT` s that minimises it, reported as ``shift_s``: reproduced(t + shift)
matches digitized(t)), the peak amplitude ratio (peak-to-peak of the digitized curve over that of
the reproduced one on the same time span), the dominant frequency of each (Hz) and the decay
rate of each after the motion (1/s, :func:`repro.analysis.metrics.decay_rate`). For Fig. 10: the RMS
distance (mm) from the digitized points to the reproduced path and the ratio of the paths'
extents; frequency and decay do not apply (NaN).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from repro.analysis import metrics as mt
from repro.analysis.metric_registry import label
from repro.figures.curves import Curve
from repro.figures.results import figure_curves, module
from repro.figures.style import FORMATS, new_figure, save_figure, style
from repro.model.params import ParamsError

#: Largest time shift (s) tried when aligning a digitized curve: a digitizing offset of the time
#: axis is a small fraction of the plotted span (1 % of 8 s = 0.08 s); below half a period of
#: the platform's lowest mode (0.2 s at 2.5 Hz), so the alignment cannot jump a whole period.
MAX_SHIFT = 0.15
#: Step (s) of the shift search: a quarter of the 64 Hz sample interval.
SHIFT_STEP = 1.0 / 256.0
#: Expected columns per figure.
COLUMNS = {7: ("t_s", "value_mm"), 8: ("t_s", "value_mm"), 9: ("t_s", "value_mm"),
           10: ("x_m", "z_m")}
#: Panels that can be compared (Fig. 10's panel c is not in the paper).
PANELS = ("a", "b")
#: Most samples a digitized time curve may take once resampled on its uniform grid (its span
#: over its median time step, :func:`repro.analysis.metrics.uniform_length`), for its
#: frequency and decay: 2**18 is 8.7 min at 2 ms steps, far beyond any digitized figure (a
#: reproduced run is at most 600 s at 64 Hz, 38 401 samples), while the spectrum's 8x
#: zero-padded FFT stays within about 100 MB. Times a microsecond apart would need millions.
MAX_RESAMPLED = 2**18
#: s. Shortest span of a digitized time curve: one period of the platform's lowest mode
#: (2.5 Hz, the reproduced figures' slowest oscillation: MAX_SHIFT's reason), over which a
#: dominant frequency and an amplitude can be read at all; a shorter curve's scores say
#: nothing (a 1e-300 s span gave a "frequency" of 7.8e298 Hz).
MIN_TIME_SPAN = 0.4
#: m. Smallest extent (bounding box diagonal) of a digitized Fig. 10 path: 1 mm, under a
#: pixel of any digitization of the paper's figure (its axes span tenths of a metre: T2's
#: circle); points closer together than that are one point, not a path to score.
MIN_PATH_EXTENT = 1e-3
#: Largest block (elements) of the point-to-path distance matrix of Fig. 10 held at once.
_DISTANCE_BLOCK = 2**22


class CompareError(ParamsError):
    """A digitized file cannot be read or matched to a reproduced curve (one-line message)."""


@dataclass(frozen=True)
class Digitized:
    """One digitized published line."""

    path: Path
    panel: str
    line: str
    x: np.ndarray   # s (Fig. 7-9) or m (Fig. 10)
    y: np.ndarray   # mm (Fig. 7-9) or m (Fig. 10)


@dataclass(frozen=True)
class Score:
    """How one digitized line compares with its reproduced curve (units in the field names)."""

    file: str
    panel: str
    line: str
    points: int
    rms_mm: float              # RMS difference after alignment (Fig. 10: RMS distance)
    shift_s: float             # time shift of the best alignment (NaN for Fig. 10)
    amplitude_ratio: float     # digitized / reproduced peak-to-peak (Fig. 10: path extent)
    freq_digitized_hz: float
    freq_reproduced_hz: float
    decay_digitized_1_s: float
    decay_reproduced_1_s: float

    def row(self) -> dict[str, str]:
        """The score as table cells."""
        def f(v: float) -> str:
            return "nan" if math.isnan(v) else f"{v:.4g}"
        return {"file": self.file, "panel": self.panel, "line": self.line,
                "points": str(self.points), label("compare_rms"): f(self.rms_mm),
                label("compare_shift"): f(self.shift_s),
                label("compare_ratio"): f(self.amplitude_ratio),
                f"published {label('dominant_frequency')}": f(self.freq_digitized_hz),
                f"reproduced {label('dominant_frequency')}": f(self.freq_reproduced_hz),
                f"published {label('decay_rate')}": f(self.decay_digitized_1_s),
                f"reproduced {label('decay_rate')}": f(self.decay_reproduced_1_s)}


@dataclass(frozen=True)
class Comparison:
    """The scores of every digitized line and the overlay figure's files."""

    scores: list[Score]
    paths: list[Path]


# ---------------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------------

_COMMENT = re.compile(r"^#\s*(\w+)\s*:\s*(.+?)\s*$")


def read_digitized(path: str | Path, figure: int) -> Digitized:
    """Read one digitized line (format in the module docstring)."""
    path = Path(path)
    if figure not in COLUMNS:
        raise CompareError(f"no comparison for figure {figure} (known: 7, 8, 9, 10)")
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise CompareError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise CompareError(f"{path}: cannot read ({e})") from None
    tags: dict[str, str] = {}
    rows: list[list[str]] = []
    for raw in text.splitlines():
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            m = _COMMENT.match(line)
            if m:
                tags[m.group(1).lower()] = m.group(2)
            continue
        rows.append([c.strip() for c in line.split(",")])
    want = COLUMNS[figure]
    if rows and not _numeric(rows[0]):
        header = tuple(c.lower() for c in rows[0])
        if header != want:
            raise CompareError(f"{path}: header {','.join(rows[0])!r} is not "
                               f"{','.join(want)!r} (Fig. {figure})")
        rows = rows[1:]
    if len(rows) < 2:
        raise CompareError(f"{path}: fewer than 2 data rows")
    try:
        data = np.array([[float(c) for c in r] for r in rows])
    except ValueError:
        raise CompareError(f"{path}: non-numeric data row") from None
    if data.ndim != 2 or data.shape[1] != 2:
        raise CompareError(f"{path}: expected 2 columns ({','.join(want)})")
    if not np.all(np.isfinite(data)):
        raise CompareError(f"{path}: non-finite value")
    panel, line = tags.get("panel"), tags.get("line")
    if panel is None or line is None:
        from_name = _name_tags(path.stem)
        if from_name is None:
            raise CompareError(f"{path}: no '# panel:' and '# line:' comments and the file "
                               f"name is not <anything>_<panel>_<line>.csv")
        panel, line = panel or from_name[0], line or from_name[1]
    panel = panel.lower()
    if panel not in PANELS:
        raise CompareError(f"{path}: panel {panel!r} is not one of {', '.join(PANELS)}")
    x, y = data[:, 0], data[:, 1]
    if figure != 10:  # time series: in time order, each time once
        order = np.argsort(x, kind="stable")
        x, y = x[order], y[order]
        if x[0] == x[-1]:
            raise CompareError(f"{path}: t_s is constant ({x[0]:g} s): not a time series")
        repeated = np.flatnonzero(np.diff(x) == 0)
        if repeated.size:
            raise CompareError(f"{path}: t_s = {x[repeated[0]]:g} s appears more than once "
                               f"(a time series needs one value per time)")
        if x[-1] - x[0] < MIN_TIME_SPAN:
            raise CompareError(f"{path}: its time span {x[-1] - x[0]:.3g} s is shorter than "
                               f"{MIN_TIME_SPAN:g} s (one period of the platform's lowest "
                               f"mode): nothing to score")
        n = mt.uniform_length(x)
        if n > MAX_RESAMPLED:
            step = float(np.median(np.diff(x)))
            raise CompareError(f"{path}: its median time step {step:.3g} s over a span of "
                               f"{x[-1] - x[0]:.4g} s would resample to {n} samples (at most "
                               f"{MAX_RESAMPLED}): digitize it with times further apart")
    else:  # a path: more than one point
        extent = math.hypot(np.ptp(x), np.ptp(y))
        if not extent >= MIN_PATH_EXTENT:
            raise CompareError(f"{path}: its points span {extent:.3g} m (less than "
                               f"{MIN_PATH_EXTENT * 1e3:g} mm): a point, not a path to score")
    return Digitized(path, panel, line, x, y)


def _numeric(row: Sequence[str]) -> bool:
    try:
        [float(c) for c in row]
    except ValueError:
        return False
    return True


def _name_tags(stem: str) -> tuple[str, str] | None:
    tokens = stem.split("_")
    for i in range(len(tokens) - 2, -1, -1):
        if tokens[i].lower() in PANELS and i + 1 < len(tokens):
            return tokens[i].lower(), "_".join(tokens[i + 1:])
    return None


# ---------------------------------------------------------------------------------------------
# Scoring
# ---------------------------------------------------------------------------------------------

def align(t: np.ndarray, y: np.ndarray, t_ref: np.ndarray, y_ref: np.ndarray,
          max_shift: float = MAX_SHIFT, step: float = SHIFT_STEP) -> tuple[float, float]:
    """The shift s (within +-``max_shift``) minimising the RMS of y(t) - y_ref(t + s) over the
    points whose shifted time lies inside the reference's span; returns (s, that RMS), (NaN,
    inf) if no shift overlaps enough, and (s, inf) if every overlapping RMS overflows."""
    best = (math.nan, math.inf)
    k = int(math.floor(max_shift / step + 1e-9))
    for s in step * np.arange(-k, k + 1):  # 0 is on the grid
        inside = (t + s >= t_ref[0]) & (t + s <= t_ref[-1])
        if inside.sum() < max(2, len(t) // 2):  # most of the curve must overlap
            continue
        rms = float(np.sqrt(np.mean((y[inside] - np.interp(t[inside] + s, t_ref, y_ref)) ** 2)))
        # an overlap whose RMS overflows (huge values) is kept, so the score says so
        if rms < best[1] - 1e-15 or (math.isnan(best[0]) and not math.isfinite(rms)):
            best = (float(s), rms)
    return best


def score_time_curve(dig: Digitized, rep: Curve, motion_time: float) -> Score:
    """Score a digitized sensor line (t in s, mm) against the reproduced one."""
    shift, rms = align(dig.x, dig.y, rep.x, rep.y)
    if math.isnan(shift):
        raise CompareError(f"{dig.path}: its time span {dig.x[0]:g} .. {dig.x[-1]:g} s does not "
                           f"overlap the reproduced run's {rep.x[0]:g} .. {rep.x[-1]:g} s (at "
                           f"least half of its points must fall inside, after a shift of up to "
                           f"+-{MAX_SHIFT:g} s)")
    lo, hi = max(dig.x[0], rep.x[0]), min(dig.x[-1], rep.x[-1])
    span_d = (dig.x >= lo) & (dig.x <= hi)
    span_r = (rep.x >= lo) & (rep.x <= hi)
    ptp_d = float(np.ptp(dig.y[span_d])) if span_d.sum() > 1 else math.nan
    ptp_r = float(np.ptp(rep.y[span_r])) if span_r.sum() > 1 else math.nan
    ratio = ptp_d / ptp_r if ptp_r and ptp_r > 0 else math.nan
    f_d = mt.dominant_frequency(dig.x[span_d], dig.y[span_d])
    f_r = mt.dominant_frequency(rep.x[span_r], rep.y[span_r])
    after_d, after_r = dig.x >= motion_time, rep.x >= motion_time
    decay_d = mt.decay_rate(dig.x[after_d], dig.y[after_d]) if after_d.sum() > 8 else math.nan
    decay_r = mt.decay_rate(rep.x[after_r], rep.y[after_r]) if after_r.sum() > 8 else math.nan
    return Score(dig.path.name, dig.panel, dig.line, len(dig.x), rms, shift, ratio, f_d, f_r,
                 decay_d, decay_r)


def score_path(dig: Digitized, rep: Curve, refine: int = 10) -> Score:
    """Score a digitized X-Z path (m) against the reproduced one: RMS distance (mm) from each
    digitized point to the reproduced path (densified ``refine`` times by linear
    interpolation), and the ratio of the paths' extents (diagonal of the bounding box)."""
    s = np.arange(len(rep.x))
    fine = np.linspace(0, len(rep.x) - 1, refine * (len(rep.x) - 1) + 1)
    px, pz = np.interp(fine, s, rep.x), np.interp(fine, s, rep.y)
    rows = max(1, _DISTANCE_BLOCK // len(px))  # memory bounded whatever the file's length
    nearest = np.concatenate([
        ((dig.x[i:i + rows, None] - px[None, :]) ** 2
         + (dig.y[i:i + rows, None] - pz[None, :]) ** 2).min(axis=1)
        for i in range(0, len(dig.x), rows)])
    rms = float(np.sqrt(np.mean(nearest))) * 1e3
    extent_d = math.hypot(np.ptp(dig.x), np.ptp(dig.y))
    extent_r = math.hypot(np.ptp(rep.x), np.ptp(rep.y))
    ratio = extent_d / extent_r if extent_r > 0 else math.nan
    nan = math.nan
    return Score(dig.path.name, dig.panel, dig.line, len(dig.x), rms, nan, ratio, nan, nan, nan,
                 nan)


def _finite(score: Score, path: Path) -> Score:
    """``score`` if its RMS is finite and no other number is infinite (NaN marks what does
    not apply); else :class:`CompareError` naming the file (e.g. values so large that their
    squares overflow)."""
    numbers = {"rms": score.rms_mm, "shift": score.shift_s,
               "amplitude ratio": score.amplitude_ratio,
               "digitized frequency": score.freq_digitized_hz,
               "reproduced frequency": score.freq_reproduced_hz,
               "digitized decay": score.decay_digitized_1_s,
               "reproduced decay": score.decay_reproduced_1_s}
    bad = [name for name, v in numbers.items()
           if math.isinf(v) or (name == "rms" and not math.isfinite(v))]
    if bad:
        raise CompareError(f"{path}: its {', '.join(bad)} score is not a finite number "
                           f"(values too large or degenerate; check the CSV's units)")
    return score


def _match(figure: int, dig: Digitized, curves: Iterable[Curve]) -> Curve:
    by_key = {c.key: c for c in curves if c.panel in PANELS}
    key = f"{dig.panel}/{dig.line}"
    if key not in by_key:
        known = ", ".join(sorted({c.line for c in by_key.values()}))
        raise CompareError(f"{dig.path}: Fig. {figure} has no line {dig.line!r} in panel "
                           f"{dig.panel!r} (lines: {known})")
    return by_key[key]


# ---------------------------------------------------------------------------------------------
# The comparison
# ---------------------------------------------------------------------------------------------

def compare_figure(figure: int, csv_paths: Sequence[str | Path], runs: Mapping[str, Any],
                   out_dir: str | Path | None = "figures",
                   formats: tuple[str, ...] = FORMATS) -> Comparison:
    """Score each digitized CSV against the reproduced curve it names and, if ``out_dir`` is
    given, write the overlay figure ``<out_dir>/compare_fig<n>.<format>``. ``runs``: the
    figure's experiment's stored runs by label. Raises :class:`CompareError` on bad input."""
    module(figure)  # unknown figure -> ValueError
    if figure not in COLUMNS:
        raise CompareError(f"no comparison for figure {figure}")
    if not csv_paths:
        raise CompareError("no digitized CSV file given")
    runs = dict(runs)
    curves = figure_curves(figure, runs)
    digitized = [read_digitized(p, figure) for p in csv_paths]
    scores = []
    for dig in digitized:
        rep = _match(figure, dig, curves)
        if figure == 10:
            score = score_path(dig, rep)
        else:
            score = score_time_curve(dig, rep, motion_time=runs[rep.line].motion_time)
        scores.append(_finite(score, dig.path))
    paths: list[Path] = []
    if out_dir is not None:
        with style():
            fig = plot_overlay(figure, curves, digitized)
            paths = save_figure(fig, out_dir, f"compare_fig{figure}", formats)
    return Comparison(scores, paths)


def plot_overlay(figure: int, curves: Sequence[Curve], digitized: Sequence[Digitized]) -> Figure:
    """Reproduced curves (lines) with the digitized ones (markers) on top, panels a and b."""
    fig = new_figure()
    axes = fig.subplots(2, 1) if figure != 10 else fig.subplots(1, 2)
    for ax, panel in zip(axes, PANELS, strict=True):
        shown = [c for c in curves if c.panel == panel]
        for i, c in enumerate(shown):
            ax.plot(c.x, c.y, "-", color=f"C{i}", linewidth=1.0, label=f"reproduced {c.line}")
        lines = [c.line for c in shown]
        for d in (d for d in digitized if d.panel == panel):
            color = f"C{lines.index(d.line)}" if d.line in lines else "k"
            ax.plot(d.x, d.y, "o", color=color, markersize=2.5, markerfacecolor="none",
                    label=f"digitized {d.line} ({d.path.name})")
        if shown:
            ax.set_xlabel(shown[0].x_name)
            ax.set_ylabel(shown[0].y_name)
        if figure == 10:
            ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"Fig. {figure} ({panel}): reproduced vs digitized")
        ax.legend(loc="best", fontsize=6)
    return fig
