"""The sensor-placement study of paper section IV.A: minimise cond(A) of eq. 10.

The paper chooses S_xi, S_zi so that cond(A) is minimal and states the result
S_x1 = S_z2 = S_z3 = S_x3 = 0 without the constraints or units behind it. Here cond(A) is
minimised under three sets of allowed positions, each with lengths in m and in mm:

* ``half-arms``: on one half of each of the X's two perpendicular arms (the frame-{3} x and z
  axes), 0 <= s <= ``sensors.arm_half_length`` (an L, e.g. sensors reachable from one side);
* ``arms``: anywhere on the two arms, |s| <= arm half-length;
* ``disk``: anywhere within ``sensors.platform_radius`` of the centre.

Known optima used as checks: in the disk, cond(A) >= sqrt(3 / (sum |p_i|^2 / 2)) >= sqrt(2)/R
(the gamma column has norm sqrt(3); the two angle columns share sum |p_i|^2 <= 3 R^2), reached by
the equilateral triangle of radius R when R <= sqrt(2) in the chosen length unit (and cond = 1
at radius sqrt(2) otherwise). On the full arms, eigenvalue interlacing with the (beta, gamma)
block gives the T layout (two sensors at +-u on one arm, one at v = min(a, sqrt 3) on the other).

cond(A) mixes metres with radians, so it changes with the units: in mm the "optimal" sensors
shrink to within a few mm of the centre, which makes the angle estimates worse, not better. The
Monte Carlo of each layout measures what matters physically: the RMS error of gamma, alpha,
beta under the configured sensor noise and ADC.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import minimize

from repro.fileio import atomic_write, atomic_write_text
from repro.model.params import Params, Sensors
from repro.model.sensors import (
    Adc,
    Layout,
    condition_number,
    corrupt,
    design_matrix,
    effective_noise_std,
    estimate_eq12,
    estimate_linear,
    estimate_newton,
    exact_readings,
)

#: Allowed-position sets of the study, in the order they are reported.
CONSTRAINTS = ("half-arms", "arms", "disk")
#: Length units cond(A) is minimised in: size of the unit in m^-1.
LENGTH_UNITS = {"m": 1.0, "mm": 1000.0}
#: File names of the study's outputs (under data/).
TABLE_NAME = "placement.csv"
SUMMARY_NAME = "placement.txt"

# Numerical settings of the optimisers (not physical parameters).
_GRID = 13            # linear and geometric grid points per arm half for the line search
_GRID_SMALLEST = 1e-4  # smallest geometric grid point, relative to the arm length
_REFINE = 4           # best grid or sampled candidates refined locally, per search
_DISK_SAMPLES = 20000  # random layouts sampled before the disk search is refined
_TIE = 1e-10          # relative cond(A) difference treated as a tie
_OPTIMAL = 1e-6       # relative margin within which a layout counts as optimal

# Which sensors lie on the frame-{3} z axis (the others on the x axis). Relabelling sensors
# permutes A's rows and swapping the two arms permutes/reflects its columns, so up to symmetry
# these two assignments are all that can be non-singular (three on one line are collinear).
_LINE_ASSIGNMENTS = (np.array([True, True, False]), np.array([True, False, False]))


def _cond_batch(sx: np.ndarray, sz: np.ndarray) -> np.ndarray:
    """cond(A) for stacked layouts (..., 3); inf where A is singular."""
    a = np.stack([-sz, -sx, np.ones_like(sx)], axis=-1)
    s = np.linalg.svd(a, compute_uv=False)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = s[..., 0] / s[..., 2]
    return np.where(np.isfinite(c), c, np.inf)


def _cond1(sx: np.ndarray, sz: np.ndarray) -> float:
    """:func:`_cond_batch` of one layout (3,), for the optimisers' thousands of scalar calls:
    the same SVD of the same matrix, without the batch's stacking and masking."""
    s = np.linalg.svd(np.array([[-sz[i], -sx[i], 1.0] for i in range(3)]), compute_uv=False)
    if not s[2] > 0.0:  # singular (or not finite)
        return math.inf
    c = float(s[0] / s[2])
    return c if math.isfinite(c) else math.inf


def _cond_on_lines(s: np.ndarray, on_z: np.ndarray) -> np.ndarray:
    s = np.asarray(s, dtype=float)
    return _cond_batch(np.where(on_z, 0.0, s), np.where(on_z, s, 0.0))


def _canonical_lines(s: np.ndarray, on_z: np.ndarray) -> Layout:
    """Label a two-line layout like the paper: sensor 2 alone on the x arm, sensor 1 the farther
    of the pair on the z arm (S_z1 > 0), sensor 3 the other; reflections keep cond(A)."""
    if on_z.sum() == 1:  # pair on the x arm: swap the arms (a reflection: alpha <-> beta)
        on_z = ~on_z
    pair = np.flatnonzero(on_z)
    pair = pair[np.argsort(-np.abs(s[pair]), kind="stable")]
    single = int(np.flatnonzero(~on_z)[0])
    sz = np.array([s[pair[0]], 0.0, s[pair[1]]])
    sx = np.array([0.0, s[single], 0.0])
    if sz[0] < 0:
        sz = -sz
    if sx[1] < 0:
        sx = -sx
    return Layout(sx + 0.0, sz + 0.0)  # + 0.0 turns -0.0 into 0.0


def optimise_on_arms(half_length: float, both_sides: bool = True,
                     length_scale: float = 1.0) -> tuple[Layout, float]:
    """Minimise cond(A) (eq. 10) with the sensors on the X's two perpendicular arms.

    ``half_length`` in m; ``both_sides``: |s| <= half_length, else 0 <= s <= half_length (one
    half of each arm); cond is computed with lengths in units of 1/``length_scale`` m. Returns
    the layout (in m, labelled like the paper's) and its cond(A) in that unit. A grid (linear
    and geometric, to catch optima far below the arm length) is refined by Nelder-Mead; among
    equally conditioned layouts sensors are moved to the arm ends or the centre.
    """
    top = half_length * length_scale
    pos = np.unique(np.concatenate([np.linspace(0.0, top, _GRID),
                                    top * np.geomspace(_GRID_SMALLEST, 1.0, _GRID)]))
    values = np.unique(np.concatenate([-pos, pos])) if both_sides else pos
    low = -top if both_sides else 0.0
    grid = np.stack(np.meshgrid(values, values, values, indexing="ij"), axis=-1).reshape(-1, 3)
    best = (math.inf, grid[0], _LINE_ASSIGNMENTS[0])
    for on_z in _LINE_ASSIGNMENTS:
        conds = _cond_on_lines(grid, on_z)
        for i in np.argsort(conds, kind="stable")[:_REFINE]:
            res = minimize(lambda s, on_z=on_z: _cond1(np.where(on_z, 0.0, s),
                                                       np.where(on_z, s, 0.0)), grid[i],
                           method="Nelder-Mead", bounds=[(low, top)] * 3,
                           options={"xatol": 1e-12 * top, "fatol": 1e-14, "maxiter": 4000})
            s, c = (np.clip(res.x, low, top), float(res.fun)) if res.fun < conds[i] \
                else (grid[i], float(conds[i]))
            if c < best[0]:
                best = (c, s, on_z)
    c, s, on_z = best
    # Ties (cond(A) is flat along some directions, e.g. the spread of the T layout's pair):
    # move as many sensors as the tie allows to the arm ends (the longer lever arms, smaller
    # angle errors), else to the centre; candidates are tried jointly since a pair must move
    # together to keep cond(A).
    snapped = (s, 0)
    for choice in itertools.product((0, 1, 2), repeat=3):  # 0 keep, 1 arm end, 2 centre
        trial = np.array([s[i] if k == 0 else (math.copysign(top, s[i]) if k == 1 else 0.0)
                          for i, k in enumerate(choice)])
        score = sum(2 if k == 1 else 1 if k == 2 else 0 for k in choice)
        if score > snapped[1] and float(_cond_on_lines(trial, on_z)) <= c * (1.0 + _TIE):
            snapped = (trial, score)
    s = snapped[0]
    layout = _canonical_lines(s, on_z).scaled(1.0 / length_scale)
    return layout, condition_number(layout, length_scale)


def optimise_in_disk(radius: float, length_scale: float = 1.0,
                     seed: int = 0) -> tuple[Layout, float]:
    """Minimise cond(A) (eq. 10) with the sensors anywhere within ``radius`` (m) of the centre.

    Lengths in units of 1/``length_scale`` m. Sensor 1 is fixed on the frame-{3} z arm (a
    rotation about the centre leaves cond(A) unchanged); a seeded random sample of layouts
    (radii uniform over the disk's area and log-uniform, to reach optima far inside the disk)
    seeds Nelder-Mead then Powell polishes. Radii r = R sin^2(u) keep the search unconstrained,
    since bounded simplex steps stall on the rim where the optimum often lies.
    """
    top = radius * length_scale
    rng = np.random.default_rng(seed)
    n = _DISK_SAMPLES
    r = np.concatenate([top * np.sqrt(rng.uniform(0.0, 1.0, (n // 2, 3))),
                        top * _GRID_SMALLEST ** rng.uniform(0.0, 1.0, (n - n // 2, 3))])
    phi = rng.uniform(-math.pi, math.pi, (n, 3))
    phi[:, 0] = 0.0

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return top * np.sin(x[:3]) ** 2, np.concatenate([[0.0], x[3:]])

    def cond(x: np.ndarray) -> float:
        rr, pp = unpack(x)
        return _cond1(rr * np.sin(pp), rr * np.cos(pp))

    conds = _cond_batch(r * np.sin(phi), r * np.cos(phi))
    best = None
    for i in np.argsort(conds, kind="stable")[:_REFINE]:
        x = np.concatenate([np.arcsin(np.sqrt(r[i] / top)), phi[i, 1:]])
        res = minimize(cond, x, method="Nelder-Mead",
                       options={"xatol": 1e-10, "fatol": 1e-13, "maxiter": 2000,
                                "adaptive": True})
        res = minimize(cond, res.x, method="Powell", options={"xtol": 1e-10, "ftol": 1e-13})
        if best is None or res.fun < best.fun:
            best = res
    r, phi = unpack(best.x)
    phi = np.mod(phi, 2 * math.pi)
    order = np.argsort(phi, kind="stable")
    r, phi = r[order], phi[order]
    layout = Layout(r * np.sin(phi) + 0.0, r * np.cos(phi)).scaled(1.0 / length_scale)
    return layout, condition_number(layout, length_scale)


def optimise(constraint: str, config: Sensors, length_scale: float = 1.0,
             seed: int = 0) -> tuple[Layout, float]:
    """Optimum of cond(A) under one of :data:`CONSTRAINTS`, with the geometry of ``config``."""
    if constraint == "half-arms":
        return optimise_on_arms(config.arm_half_length, False, length_scale)
    if constraint == "arms":
        return optimise_on_arms(config.arm_half_length, True, length_scale)
    if constraint == "disk":
        return optimise_in_disk(config.platform_radius, length_scale, seed)
    raise ValueError(f"unknown placement constraint {constraint!r} (known: "
                     f"{', '.join(CONSTRAINTS)})")


# ---------------------------------------------------------------------------------------------
# Estimation error of a layout


@dataclass(frozen=True)
class EstimationErrors:
    """RMS errors [gamma, alpha, beta] (m, rad, rad) of one layout."""

    estimator: str            # the exact estimator used: "eq12" (paper form) or "newton"
    exact: np.ndarray         # Monte Carlo, exact estimator
    linear: np.ndarray        # Monte Carlo, linear estimator (eq. 9)
    predicted: np.ndarray     # linear theory: sqrt(diag(sigma^2 (A^T A)^-1))


def predicted_rms(layout: Layout, config: Sensors) -> np.ndarray:
    """RMS error of the eq. 9 estimate for white reading errors of the configured noise plus
    quantisation (sigma^2 = std^2 + LSB^2/12): sqrt(diag(sigma^2 (A^T A)^-1)), [gamma, alpha,
    beta] (m, rad, rad). Residual offsets are not included."""
    layout.check()
    sigma = effective_noise_std(config.position_noise_std,
                                Adc(config.adc_bits, config.position_full_scale))
    a = design_matrix(layout)
    cov = sigma**2 * np.linalg.inv(a.T @ a)
    return np.sqrt(np.diag(cov))[[2, 0, 1]]


def monte_carlo(layout: Layout, config: Sensors, samples: int, seed: int) -> EstimationErrors:
    """Seeded Monte Carlo of the deflection-estimation error of ``layout``.

    True deflections are drawn uniformly within +- ``sensors.placement_deflection``; readings
    get the configured noise, offset and ADC. The exact estimator is eq. 12 for the paper's
    form and Newton on eq. 6 otherwise. The same seed gives every layout the same draws
    (common random numbers), so the layouts' errors differ by their geometry only.
    """
    layout.check()
    if samples < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    rng = np.random.default_rng(seed)
    delta = rng.uniform(-1.0, 1.0, (samples, 3)) * config.placement_deflection
    adc = Adc(config.adc_bits, config.position_full_scale)
    m = corrupt(exact_readings(layout, delta), rng, config.position_noise_std, adc,
                config.offset)
    paper = layout.is_paper_form()
    exact = estimate_eq12(layout, m) if paper else estimate_newton(layout, m)

    def rms(estimate: np.ndarray) -> np.ndarray:
        return np.sqrt(np.mean((estimate - delta) ** 2, axis=0))

    return EstimationErrors("eq12" if paper else "newton", rms(exact),
                            rms(estimate_linear(layout, m)), predicted_rms(layout, config))


# ---------------------------------------------------------------------------------------------
# The study


@dataclass(frozen=True)
class PlacementStudy:
    """The study's table (one row per layout) and its conclusions, one sentence per line."""

    table: pd.DataFrame
    verdicts: tuple[str, ...]

    def display_rows(self) -> list[dict[str, str]]:
        """The table's main columns formatted for printing (errors in um and urad)."""
        rows = []
        for r in self.table.itertuples():
            rows.append({
                "layout": r.layout,
                "Sx (m)": _vec(r.sx1_m, r.sx2_m, r.sx3_m),
                "Sz (m)": _vec(r.sz1_m, r.sz2_m, r.sz3_m),
                "cond m": f"{r.cond_m:.4g}",
                "cond mm": f"{r.cond_mm:.4g}",
                "cond m,deg": f"{r.cond_m_deg:.4g}",
                "estimator": r.estimator,
                "rms gamma um": f"{r.rms_gamma_m * 1e6:.3g}",
                "rms alpha urad": f"{r.rms_alpha_rad * 1e6:.3g}",
                "rms beta urad": f"{r.rms_beta_rad * 1e6:.3g}",
            })
        return rows


def _vec(*v: float) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"


def _row(name: str, constraint: str, unit: str, layout: Layout, config: Sensors,
         samples: int, seed: int) -> dict[str, object]:
    err = monte_carlo(layout, config, samples, seed)
    row: dict[str, object] = {"layout": name, "constraint": constraint, "unit": unit,
                              "paper_form": layout.is_paper_form()}
    for i in range(3):
        row[f"sx{i + 1}_m"] = float(layout.sx[i])
    for i in range(3):
        row[f"sz{i + 1}_m"] = float(layout.sz[i])
    row["cond_m"] = condition_number(layout, LENGTH_UNITS["m"])
    row["cond_mm"] = condition_number(layout, LENGTH_UNITS["mm"])
    row["cond_m_deg"] = condition_number(layout, LENGTH_UNITS["m"], angle_scale=180.0 / math.pi)
    row["estimator"] = err.estimator
    for kind, values in (("rms", err.exact), ("rms_linear", err.linear),
                         ("predicted", err.predicted)):
        for name_, unit_, v in zip(("gamma", "alpha", "beta"), ("m", "rad", "rad"), values,
                                   strict=True):
            row[f"{kind}_{name_}_{unit_}"] = float(v)
    row["samples"] = samples
    row["seed"] = seed
    row["arm_half_length_m"] = config.arm_half_length
    row["platform_radius_m"] = config.platform_radius
    return row


def placement_study(params: Params, samples: int | None = None, seed: int | None = None,
                    progress: Callable[[int, int, str], None] | None = None) -> PlacementStudy:
    """Run the section IV.A study: optimise cond(A) under each constraint and unit, and Monte
    Carlo the estimation error of the paper's layout, the configured one and every optimum.

    ``samples`` and ``seed`` default to ``sensors.placement_samples`` and ``sensors.seed``;
    ``progress(done, total, label)`` is called before each step.
    """
    config = params.sensors
    samples = config.placement_samples if samples is None else samples
    seed = config.seed if seed is None else seed
    a = config.arm_half_length
    paper = Layout.paper(a, a)
    configured = Layout.from_config(config)
    configured.check()
    layouts: list[tuple[str, str, str, Layout]] = [("paper", "paper", "m", paper)]
    if not (np.array_equal(configured.sx, paper.sx) and np.array_equal(configured.sz, paper.sz)):
        layouts.append(("configured", "configured", "m", configured))
    jobs = [(c, u) for u in LENGTH_UNITS for c in CONSTRAINTS]
    total = len(jobs) + len(layouts) + len(jobs)
    done = 0

    def step(label: str) -> None:
        nonlocal done
        if progress is not None:
            progress(done, total, label)
        done += 1

    optima: dict[tuple[str, str], tuple[Layout, float]] = {}
    for constraint, unit in jobs:
        step(f"optimise cond(A): {constraint}, {unit}")
        optima[constraint, unit] = optimise(constraint, config, LENGTH_UNITS[unit], seed)
        layouts.append((f"{constraint} ({unit})", constraint, unit,
                        optima[constraint, unit][0]))
    rows = []
    for name, constraint, unit, layout in layouts:
        step(f"Monte Carlo: {name}")
        rows.append(_row(name, constraint, unit, layout, config, samples, seed))
    if progress is not None:
        progress(total, total, "done")
    table = pd.DataFrame(rows)
    return PlacementStudy(table, tuple(_verdicts(paper, a, optima)))


def _verdicts(paper: Layout, a: float,
              optima: dict[tuple[str, str], tuple[Layout, float]]) -> list[str]:
    out = []
    for (constraint, unit), (layout, best) in optima.items():
        c = condition_number(paper, LENGTH_UNITS[unit])
        optimal = c <= best * (1.0 + _OPTIMAL)
        form = "has" if layout.is_paper_form() else "does not have"
        out.append(f"{constraint}, lengths in {unit}: the paper's layout (Sz1 = Sx2 = {a:g} m) "
                   f"has cond(A) = {c:.5g}, the optimum {best:.5g}: "
                   f"{'optimal' if optimal else 'not optimal'}; the optimum {form} the paper's "
                   f"form (sx = {_vec(*layout.sx)} m, sz = {_vec(*layout.sz)} m)")
    out.append(f"cond(A) of the paper's layout depends on the units: {condition_number(paper):.5g}"
               f" (m, rad), {condition_number(paper, LENGTH_UNITS['mm']):.5g} (mm, rad), "
               f"{condition_number(paper, angle_scale=180.0 / math.pi):.5g} (m, deg)")
    return out


def write_study(study: PlacementStudy, data_dir: str | Path) -> tuple[Path, Path]:
    """Save the table (CSV) and the conclusions (text) under ``data_dir``; returns both paths."""
    data_dir = Path(data_dir)
    table = atomic_write(data_dir / TABLE_NAME,
                         lambda tmp: study.table.to_csv(tmp, index=False, float_format="%.10g"))
    summary = atomic_write_text(data_dir / SUMMARY_NAME, "\n".join(study.verdicts) + "\n")
    return table, summary
