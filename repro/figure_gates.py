"""CI figure-diff gates for Fig. 7-10: the plotted curves, and the rendered images.

Primary gate (:func:`check_curves`): the figure's plotted curves (:mod:`repro.figures.curves`),
from freshly regenerated runs, against the committed reference data
``data/reference/fig<n>.csv`` (every plotted sample, long format: panel, line, x, y), with an
explicit :class:`Tolerance` per panel. The curves must have the same samples (x within 1e-9)
and statuses, and y must agree pointwise (``|y - y_ref| <= atol + rtol |y_ref|``) and in RMS
(``rms(y - y_ref) <= rms_atol``).

Secondary gate (:func:`check_image`): the figure rendered text-free (:func:`strip_text`: no
titles, labels, tick labels or legends, so fonts and FreeType versions do not matter) in the
pinned style at :data:`GATE_DPI`, against the committed baseline ``figures/baseline/fig<n>.png``,
passing if the RMS pixel difference (0-255 scale, over the RGB channels) is at most
:data:`IMAGE_RMS_TOL`. On failure the actual image, the expected one and a difference image
are saved in the artifacts directory (``$REPRO_ARTIFACTS``, default a ``repro-figure-gates``
folder in the system's temporary directory).

:func:`update_baselines` regenerates both references on purpose (``make update-baselines``):
run it after a change that is meant to change the figures, and commit the result.
Command line: ``python -m repro.figure_gates check|update``.
"""

from __future__ import annotations

import io
import math
import os
import sys
import tempfile
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from PIL import Image

from repro.figures.curves import Curve, strip_text
from repro.figures.results import FIGURES, experiment_name, figure_curves, module
from repro.figures.style import style
from repro.fileio import atomic_write_bytes, atomic_write_text
from repro.runs.store import StoredRun

_ROOT = Path(__file__).resolve().parent.parent
#: Committed reference curves, one CSV per figure.
REFERENCE_DIR = _ROOT / "data" / "reference"
#: Committed text-free baseline PNGs, one per figure.
BASELINE_DIR = _ROOT / "figures" / "baseline"
#: Resolution of the gate's PNGs (dpi): 560 x 400 px at the pinned 7 x 5 in, small files.
GATE_DPI = 80
#: Largest RMS pixel difference (0-255) of the image gate. Text-free renderings by the same
#: matplotlib are identical (RMS 0); 2 leaves room for anti-aliasing changes between
#: matplotlib releases, while moving one curve by a few pixels gives RMS of 5 and more.
IMAGE_RMS_TOL = 2.0
#: Tolerance of sample times (s, or m for Fig. 10's paths: x must be the same samples).
X_ATOL = 1e-9


@dataclass(frozen=True)
class Tolerance:
    """Pointwise ``|y - y_ref| <= atol + rtol |y_ref|`` and ``rms(y - y_ref) <= rms_atol``, in
    the plotted unit of the panel (mm for the sensors, m for Fig. 10's paths)."""

    rtol: float
    atol: float
    rms_atol: float
    why: str = ""


#: The rope readings are quantised (1 LSB = 0.0244 mm, 12 bits over +-50 mm): a float difference
#: of 1e-12 between machines can flip one code, 0.0244 mm at one sample, and the dampers feed
#: the reading back. atol = 2 LSB lets a few such flips pass; rms_atol = 0.005 mm (a fifth of an
#: LSB) still catches any systematic change, e.g. a 5 % change of a curve's amplitude.
SENSOR_TOL = Tolerance(rtol=1e-3, atol=0.05, rms_atol=0.005, why="rope readings, mm")
#: End-point paths (m) are not quantised; 10 um pointwise, 2 um RMS, far below the mm-size
#: deviations Fig. 10 is about; no rtol: positions are about 1 m, so any rtol would dominate.
PATH_TOL = Tolerance(rtol=0.0, atol=1e-5, rms_atol=2e-6, why="end-point X-Z, m")
#: Fig. 10 (c), end-point error (mm): the same 10 um / 2 um as the paths.
ERROR_TOL = Tolerance(rtol=0.0, atol=0.01, rms_atol=0.002, why="end-point error, mm")
#: Tolerance per (figure, panel).
TOLERANCES: dict[tuple[int, str], Tolerance] = {
    **{(n, p): SENSOR_TOL for n in (7, 8, 9) for p in ("a", "b")},
    (10, "a"): PATH_TOL, (10, "b"): PATH_TOL, (10, "c"): ERROR_TOL}


@dataclass
class GateResult:
    """The outcome of one gate for one figure: passed, and why not."""

    figure: int
    gate: str                   # "curves" or "image"
    passed: bool = True
    messages: list[str] = field(default_factory=list)
    artifacts: list[Path] = field(default_factory=list)

    def fail(self, message: str) -> None:
        self.passed = False
        self.messages.append(message)

    def summary(self) -> str:
        head = f"Fig. {self.figure} {self.gate} gate: {'pass' if self.passed else 'FAIL'}"
        return "\n  ".join([head, *self.messages])


def artifacts_dir() -> Path:
    """Where failing gates save their images: ``$REPRO_ARTIFACTS`` or a temporary folder."""
    env = os.environ.get("REPRO_ARTIFACTS")
    return Path(env) if env else Path(tempfile.gettempdir()) / "repro-figure-gates"


# ---------------------------------------------------------------------------------------------
# Primary gate: curves
# ---------------------------------------------------------------------------------------------

def reference_path(figure: int, reference_dir: str | Path = REFERENCE_DIR) -> Path:
    return Path(reference_dir) / f"fig{figure}.csv"


def curves_csv(figure: int, curves: Iterable[Curve]) -> str:
    """The reference CSV of a figure's curves: comment lines (figure, units, statuses), then
    ``panel,line,x,y`` with every plotted sample (12 significant digits: far finer than any
    tolerance)."""
    curves = list(curves)
    lines = [f"# Fig. {figure} plotted curves, reference of the CI curve gate "
             f"(repro.figure_gates); regenerate with make update-baselines"]
    for c in curves:
        lines.append(f"# curve {c.key}: x = {c.x_name}, y = {c.y_name}, status = {c.status}")
    lines.append("panel,line,x,y")
    for c in curves:
        lines += [f"{c.panel},{c.line},{x:.12g},{y:.12g}" for x, y in zip(c.x, c.y, strict=True)]
    return "\n".join(lines) + "\n"


def read_reference(path: str | Path) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]],
                                              dict[str, str]]:
    """The curves of a reference CSV by key ("<panel>/<line>") and their statuses."""
    path = Path(path)
    statuses = {}
    for line in path.read_text().splitlines():
        if not line.startswith("#"):
            break
        if line.startswith("# curve ") and "status = " in line:
            key = line[len("# curve "):].split(":", 1)[0]
            statuses[key] = line.rsplit("status = ", 1)[1].strip()
    df = pd.read_csv(path, comment="#", dtype={"panel": str, "line": str})
    out = {}
    for (panel, line), g in df.groupby(["panel", "line"], sort=False):
        out[f"{panel}/{line}"] = (g["x"].to_numpy(float), g["y"].to_numpy(float))
    return out, statuses


def compare_curves(figure: int, curves: Iterable[Curve],
                   reference: Mapping[str, tuple[np.ndarray, np.ndarray]],
                   statuses: Mapping[str, str] | None = None) -> GateResult:
    """The curve gate on given curves and reference data."""
    result = GateResult(figure, "curves")
    got = {c.key: c for c in curves}
    for key in sorted(set(reference) - set(got)):
        result.fail(f"{key}: in the reference, not plotted")
    for key in sorted(set(got) - set(reference)):
        result.fail(f"{key}: plotted, not in the reference")
    for key in [k for k in got if k in reference]:
        c = got[key]
        x_ref, y_ref = reference[key]
        if statuses and statuses.get(key, c.status) != c.status:
            result.fail(f"{key}: status {c.status!r}, reference {statuses[key]!r}")
        if len(c.x) != len(x_ref):
            result.fail(f"{key}: {len(c.x)} samples, reference {len(x_ref)}")
            continue
        if not np.allclose(c.x, x_ref, rtol=0.0, atol=X_ATOL):
            result.fail(f"{key}: x differs (max {np.max(np.abs(c.x - x_ref)):.3g})")
            continue
        tol = TOLERANCES.get((figure, c.panel), SENSOR_TOL)
        diff = np.abs(c.y - y_ref)
        allowed = tol.atol + tol.rtol * np.abs(y_ref)
        bad = ~(diff <= allowed)  # NaN fails
        rms = float(np.sqrt(np.mean(diff**2))) if len(diff) else 0.0
        if np.any(bad):
            i = int(np.argmax(np.where(bad, diff - allowed, -np.inf)))
            result.fail(f"{key}: {int(bad.sum())} of {len(diff)} samples beyond atol "
                        f"{tol.atol:g} + rtol {tol.rtol:g} |ref| ({tol.why}); worst at x = "
                        f"{c.x[i]:.4g}: {c.y[i]:.6g} vs {y_ref[i]:.6g}")
        if not rms <= tol.rms_atol:
            result.fail(f"{key}: RMS difference {rms:.3g} > rms_atol {tol.rms_atol:g} "
                        f"({tol.why})")
    return result


def check_curves(figure: int, runs: Mapping[str, Any],
                 reference_dir: str | Path = REFERENCE_DIR) -> GateResult:
    """Primary gate: the curves of Fig. ``figure`` from ``runs`` against the reference CSV."""
    path = reference_path(figure, reference_dir)
    if not path.is_file():
        result = GateResult(figure, "curves")
        result.fail(f"no reference {path} (make update-baselines)")
        return result
    reference, statuses = read_reference(path)
    return compare_curves(figure, figure_curves(figure, runs), reference, statuses)


# ---------------------------------------------------------------------------------------------
# Secondary gate: images
# ---------------------------------------------------------------------------------------------

def render_gate_png(figure: int, runs: Mapping[str, Any]) -> bytes:
    """Fig. ``figure`` rendered text-free in the pinned style at :data:`GATE_DPI`, as PNG bytes
    without software metadata."""
    with style():
        fig = module(figure).plot(runs)
        strip_text(fig)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=GATE_DPI, metadata={"Software": None})
    return buf.getvalue()


def _pixels(png: bytes) -> np.ndarray:
    with Image.open(io.BytesIO(png)) as im:
        return np.asarray(im.convert("RGB"), dtype=np.int16)


def image_rms(expected: bytes, actual: bytes) -> float:
    """RMS difference of two PNGs' RGB values (0-255); inf if their sizes differ."""
    a, b = _pixels(expected), _pixels(actual)
    if a.shape != b.shape:
        return math.inf
    return float(np.sqrt(np.mean((a - b).astype(float) ** 2)))


def diff_png(expected: bytes, actual: bytes) -> bytes:
    """A difference image: white where equal, darker where the pixels differ (x4 stretched)."""
    a, b = _pixels(expected), _pixels(actual)
    if a.shape != b.shape:
        h, w = max(a.shape[0], b.shape[0]), max(a.shape[1], b.shape[1])
        pad = [np.full((h, w, 3), 255, np.int16) for _ in range(2)]
        pad[0][: a.shape[0], : a.shape[1]] = a
        pad[1][: b.shape[0], : b.shape[1]] = b
        a, b = pad
    d = np.abs(a - b).max(axis=2)
    img = (255 - np.clip(4 * d, 0, 255)).astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(img, mode="L").save(buf, format="png")
    return buf.getvalue()


def compare_image(figure: int, actual: bytes, expected: bytes,
                  artifacts: str | Path | None = None,
                  tol: float = IMAGE_RMS_TOL) -> GateResult:
    """The image gate on given PNG bytes; on failure saves ``fig<n>-actual.png``,
    ``fig<n>-expected.png`` and ``fig<n>-diff.png`` under ``artifacts``."""
    result = GateResult(figure, "image")
    rms = image_rms(expected, actual)
    if rms <= tol:
        return result
    out = Path(artifacts) if artifacts is not None else artifacts_dir()
    stem = f"fig{figure}"
    result.artifacts = [atomic_write_bytes(out / f"{stem}-actual.png", actual),
                        atomic_write_bytes(out / f"{stem}-expected.png", expected),
                        atomic_write_bytes(out / f"{stem}-diff.png", diff_png(expected, actual))]
    size = "sizes differ" if math.isinf(rms) else f"RMS pixel difference {rms:.3g}"
    result.fail(f"{size} > tolerance {tol:g}; images saved: "
                + ", ".join(str(p) for p in result.artifacts))
    return result


def check_image(figure: int, runs: Mapping[str, Any], baseline_dir: str | Path = BASELINE_DIR,
                artifacts: str | Path | None = None, tol: float = IMAGE_RMS_TOL) -> GateResult:
    """Secondary gate: Fig. ``figure`` rendered text-free against its baseline PNG."""
    path = Path(baseline_dir) / f"fig{figure}.png"
    actual = render_gate_png(figure, runs)
    if not path.is_file():
        result = GateResult(figure, "image")
        out = Path(artifacts) if artifacts is not None else artifacts_dir()
        result.artifacts = [atomic_write_bytes(out / f"fig{figure}-actual.png", actual)]
        result.fail(f"no baseline {path} (make update-baselines)")
        return result
    return compare_image(figure, actual, path.read_bytes(), artifacts, tol)


# ---------------------------------------------------------------------------------------------
# Regenerating runs, checking, updating
# ---------------------------------------------------------------------------------------------

def regenerate_runs(store: Any = None, figures: Iterable[int] = FIGURES,
                    progress: Callable[[str], None] | None = None
                    ) -> dict[int, dict[str, StoredRun]]:
    """Simulate the runs of each figure's experiment into ``store`` (default: a temporary store,
    deleted afterwards, so nothing cached is reused) and return them, read into memory, by
    figure and label."""
    from repro.runs.experiment import load_experiment, run_experiment
    from repro.runs.store import RunStore

    if store is None:
        with tempfile.TemporaryDirectory(prefix="repro-gate-runs-") as tmp:
            return regenerate_runs(RunStore(tmp), figures, progress)
    out = {}
    for n in figures:
        if progress:
            progress(f"Fig. {n}: runs of {experiment_name(n)}")
        stored = run_experiment(load_experiment(experiment_name(n)), store)
        # in-memory copies: the default store is a temporary folder, deleted on return, and a
        # stored run reads its columns lazily
        out[n] = {label: r.replaced() for label, r in stored.items()}
    return out


def check_all(store: Any = None, reference_dir: str | Path = REFERENCE_DIR,
              baseline_dir: str | Path = BASELINE_DIR, artifacts: str | Path | None = None,
              runs: Mapping[int, Mapping[str, Any]] | None = None) -> list[GateResult]:
    """Both gates for Fig. 7-10 on regenerated runs (or the given ``runs`` by figure)."""
    runs = runs if runs is not None else regenerate_runs(store)
    results = []
    for n in FIGURES:
        results.append(check_curves(n, runs[n], reference_dir))
        results.append(check_image(n, runs[n], baseline_dir, artifacts))
    return results


def update_baselines(store: Any = None, reference_dir: str | Path = REFERENCE_DIR,
                     baseline_dir: str | Path = BASELINE_DIR,
                     runs: Mapping[int, Mapping[str, Any]] | None = None) -> list[Path]:
    """Regenerate the runs and rewrite both references: ``data/reference/fig<n>.csv`` and
    ``figures/baseline/fig<n>.png``; returns the files written. Deliberate: commit them."""
    runs = runs if runs is not None else regenerate_runs(store)
    paths = []
    for n in FIGURES:
        paths.append(atomic_write_text(reference_path(n, reference_dir),
                                       curves_csv(n, figure_curves(n, runs[n]))))
        paths.append(atomic_write_bytes(Path(baseline_dir) / f"fig{n}.png",
                                        render_gate_png(n, runs[n])))
    return paths


def main(argv: list[str] | None = None) -> int:
    """``python -m repro.figure_gates check|update``: exit 0 if every gate passes (check) or
    after writing the references (update), 1 if a gate fails, 2 on bad usage."""
    args = sys.argv[1:] if argv is None else argv
    if args not in (["check"], ["update"]):
        print("usage: python -m repro.figure_gates check|update", file=sys.stderr)
        return 2
    if args == ["update"]:
        for p in update_baselines(None):
            print(f"wrote {p}")
        return 0
    results = check_all()
    for r in results:
        print(r.summary())
    return 0 if all(r.passed for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
