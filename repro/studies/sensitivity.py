"""Claim map over the assumed parameters (issue 7): where the verdicts of the sweep claims hold
and where they fail as the unknowns of the reproduction vary.

The paper gives no platform mass, spring rates, damping, servo gains (Kp, Kv of eq. 2) or
trajectory speeds; ``experiments/base.toml`` assumes them. This study varies them one at a time
(and pairs, for the cheap claims) over the plausible ranges of ``experiments/sensitivity.toml``
and, at each setting, runs a PD gain grid (eq. 13) with the NN damper and rigid-body control
alone, then checks the grid claims of ``experiments/claims.toml``
(:mod:`repro.analysis.claims`). Its
summary says, per claim, whether the verdict at the nominal assumptions survives every setting
(robust) or flips somewhere (hinges on that assumption).

Factors (how a value is applied):

- ``platform_frequency`` f (-): ``platform.stiffness`` x f^2, so every natural frequency of the
  platform scales by about f (its mass is unchanged).
- ``damping_ratio`` z (-): ``platform.damping_ratio`` = z on gamma, alpha, beta.
- ``servo_bandwidth`` w (rad/s): ``controller.kp`` = w^2, ``kv`` = 2 zeta w (nominal zeta).
- ``servo_damping`` zeta (-): ``controller.kv`` = 2 zeta sqrt(kp).
- ``move_time_scale`` s (-): the trajectory's move time (``trajectories.t1_fast_move_time``,
  ``t1_slow_move_time`` or ``t2_duration``) x s.

Every run is a stored point: cache and resume as for the sweep; on a cluster,
``repro sensitivity --address tcp://SCHEDULER:8786``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from repro.analysis.claims import GridClaim, evaluate_claims, load_claims
from repro.analysis.grid import SweepResult, sweep_result
from repro.fileio import atomic_write_text
from repro.identify.signs import SignMatrices
from repro.model.params import EXPERIMENTS_DIR, Params, ParamsError
from repro.runs.executors import Executor, PointsReport, ProgressState, run_points
from repro.runs.experiment import stored_signs
from repro.runs.store import RunStore
from repro.studies.study_file import read_study_file
from repro.studies.sweep import grid_configs, load_sweep_spec

SENSITIVITY_FILE = EXPERIMENTS_DIR / "sensitivity.toml"
_MOVE_TIME = {"T1-fast": "t1_fast_move_time", "T1-slow": "t1_slow_move_time",
              "T2": "t2_duration"}
#: Factor name -> (label with unit, how it is applied).
FACTORS: dict[str, str] = {
    "platform_frequency": "platform natural frequencies / nominal (-)",
    "damping_ratio": "platform damping ratio (-)",
    "servo_bandwidth": "servo bandwidth omega_n of eq. 2 (rad/s)",
    "servo_damping": "servo damping zeta of eq. 2 (-)",
    "move_time_scale": "move time / nominal (-)",
}


def nominal_value(params: Params, factor: str, trajectory: str) -> float:
    """The value of ``factor`` that reproduces ``params`` (see the module docstring)."""
    c = params.controller
    if factor in ("platform_frequency", "move_time_scale"):
        return 1.0
    if factor == "damping_ratio":
        z = np.asarray(params.platform.damping_ratio)
        return float(z[0]) if np.all(z == z[0]) else float(np.mean(z))
    if factor == "servo_bandwidth":
        return float(math.sqrt(c.kp[0]))
    if factor == "servo_damping":
        return float(c.kv[0] / (2 * math.sqrt(c.kp[0]))) if c.kp[0] > 0 else 1.0
    raise ParamsError(f"unknown sensitivity factor {factor!r} (known: {', '.join(FACTORS)})")


def apply_factor(params: Params, factor: str, value: float, trajectory: str) -> Params:
    """``params`` with one factor set to ``value``."""
    p = params
    if factor == "platform_frequency":
        return p.replace(**{"platform.stiffness":
                            (np.asarray(p.platform.stiffness) * value**2).tolist()})
    if factor == "damping_ratio":
        return p.replace(**{"platform.damping_ratio": [float(value)] * 3})
    if factor == "servo_bandwidth":
        kp = np.asarray(p.controller.kp, dtype=float)
        zeta = np.asarray(p.controller.kv) / (2 * np.sqrt(np.where(kp > 0, kp, 1.0)))
        return p.replace(**{"controller.kp": [float(value) ** 2] * 6,
                            "controller.kv": (2 * zeta * value).tolist()})
    if factor == "servo_damping":
        kp = np.asarray(p.controller.kp, dtype=float)
        return p.replace(**{"controller.kv": (2 * value * np.sqrt(kp)).tolist()})
    if factor == "move_time_scale":
        key = _MOVE_TIME.get(trajectory)
        if key is None:
            raise ParamsError(f"move_time_scale: no move time for trajectory {trajectory!r}")
        return p.replace(**{f"trajectories.{key}": getattr(p.trajectories, key) * value})
    raise ParamsError(f"unknown sensitivity factor {factor!r} (known: {', '.join(FACTORS)})")


@dataclass(frozen=True)
class Pair:
    """Two factors varied together over their values, for ``claims``."""

    x: str
    y: str
    claims: tuple[str, ...]


@dataclass(frozen=True)
class SensitivitySpec:
    """The study: nominal parameters, trajectory and duration (s), the PD grid (gains in
    ``damper.delta_units``), the claims, the factors' values and the pairs."""

    params: Params
    trajectory: str
    duration: float
    kdp: tuple[float, ...]
    kdv: tuple[float, ...]
    claims: tuple[str, ...]
    factors: dict[str, tuple[float, ...]]
    pairs: tuple[Pair, ...] = ()
    path: Path = SENSITIVITY_FILE


def load_sensitivity_spec(path: str | Path = SENSITIVITY_FILE, *,
                          factors: Sequence[str] | None = None, pairs: bool = True,
                          duration: float | None = None) -> SensitivitySpec:
    """The study of a file (default ``experiments/sensitivity.toml``); ``factors`` restricts it
    to some factors, ``pairs=False`` drops the two-factor maps."""
    import tomllib

    params, v, path = read_study_file(path, "sensitivity")
    where = f"{path}: sensitivity"
    raw = tomllib.loads(Path(path).read_text())["sensitivity"]
    known = {c.id for c in load_claims(evidence="grid")}
    claims = tuple(v.get("claims", sorted(known)))
    for c in claims:
        if c not in known:
            raise ParamsError(f"{where}.claims: unknown claim {c!r} (known: {', '.join(known)})")
    facs: dict[str, tuple[float, ...]] = {}
    for i, f in enumerate(raw.get("factors", [])):
        name = f.get("name")
        if name not in FACTORS:
            raise ParamsError(f"{where}.factors[{i}].name: unknown factor {name!r} (known: "
                              f"{', '.join(FACTORS)})")
        values = f.get("values", {})
        values = values.get("value") if isinstance(values, dict) else values
        if (not isinstance(values, list) or not values
                or not all(isinstance(x, int | float) and x > 0 for x in values)):
            raise ParamsError(f"{where}.factors[{i}].values: expected positive numbers")
        facs[name] = tuple(float(x) for x in values)
    if factors:
        unknown = [f for f in factors if f not in facs]
        if unknown:
            raise ParamsError(f"{where}: factor {unknown[0]!r} is not in the study (known: "
                              f"{', '.join(facs)})")
        facs = {f: facs[f] for f in factors}
    prs = []
    for i, pr in enumerate(raw.get("pairs", []) if pairs else []):
        x, y = pr.get("x"), pr.get("y")
        if x not in facs or y not in facs:
            if factors:
                continue  # a restricted study keeps only the pairs of its factors
            raise ParamsError(f"{where}.pairs[{i}]: x and y must be factors of the study")
        pc = pr.get("claims", {})
        pc = pc.get("value") if isinstance(pc, dict) else pc
        for c in pc or []:
            if c not in known:
                raise ParamsError(f"{where}.pairs[{i}].claims: unknown claim {c!r}")
        pair_claims = tuple(pc or claims)
        if not set(pair_claims) <= set(claims):
            raise ParamsError(f"{where}.pairs[{i}].claims: must be among sensitivity.claims")
        prs.append(Pair(x, y, pair_claims))
    dur = duration if duration is not None else v.get("duration")
    if isinstance(dur, bool) or not isinstance(dur, int | float) or not dur > 0:
        raise ParamsError(f"{where}.duration: expected a positive number of s")
    return SensitivitySpec(params=params, trajectory=str(v.get("trajectory", "T1-fast")),
                           duration=float(dur),
                           kdp=tuple(float(x) for x in v.get("kdp", [0.0])),
                           kdv=tuple(float(x) for x in v.get("kdv", [0.0])),
                           claims=claims, factors=facs, pairs=tuple(prs), path=path)


# ---------------------------------------------------------------------------------------------
# Settings and their runs


@dataclass(frozen=True)
class Setting:
    """One point of the study: factor values replacing the nominal ones (empty: nominal), its
    kind ("nominal", "one-at-a-time", "pair") and the claims checked there (the PD grid is run
    only if one of them needs it)."""

    values: tuple[tuple[str, float], ...]
    kind: str
    claims: tuple[str, ...]

    @property
    def id(self) -> str:
        return ",".join(f"{k}={v:g}" for k, v in self.values) or "nominal"

    @property
    def grid(self) -> bool:
        return any(c != "nn-damps-vs-rigid" for c in self.claims)


def _pair_values(spec: SensitivitySpec, pr: Pair, x: float, y: float
                 ) -> tuple[tuple[str, float], ...]:
    nominal = {f: nominal_value(spec.params, f, spec.trajectory) for f in (pr.x, pr.y)}
    return tuple((k, v) for k, v in ((pr.x, x), (pr.y, y)) if not math.isclose(v, nominal[k]))


def settings(spec: SensitivitySpec) -> list[Setting]:
    """The nominal setting, every one-factor setting, and the pairs' settings with both factors
    off nominal (the others are one-factor settings already)."""
    out = [Setting((), "nominal", spec.claims)]
    for f, values in spec.factors.items():
        nominal = nominal_value(spec.params, f, spec.trajectory)
        out += [Setting(((f, v),), "one-at-a-time", spec.claims) for v in values
                if not math.isclose(v, nominal)]
    for pr in spec.pairs:
        for x in spec.factors[pr.x]:
            for y in spec.factors[pr.y]:
                vals = _pair_values(spec, pr, x, y)
                if len(vals) == 2:
                    out.append(Setting(vals, "pair", pr.claims))
    return out


def setting_params(spec: SensitivitySpec, setting: Setting) -> Params:
    """The parameters of one setting."""
    p = spec.params
    for factor, value in setting.values:
        p = apply_factor(p, factor, value, spec.trajectory)
    return p


def sensitivity_configs(spec: SensitivitySpec, signs: SignMatrices | None = None
                        ) -> dict[str, dict[str, Any]]:
    """Every run config of the study, keyed ``<setting id>/<trajectory>/<label>``."""
    signs = signs if signs is not None else SignMatrices()
    out: dict[str, dict[str, Any]] = {}
    for s in settings(spec):
        kdp, kdv = (spec.kdp, spec.kdv) if s.grid else ((), ())
        out.update(grid_configs(setting_params(spec, s), spec.trajectory, spec.duration, kdp,
                                kdv, prefix=f"{s.id}/", signs=signs))
    return out


# ---------------------------------------------------------------------------------------------
# The study


@dataclass
class SensitivityResult:
    """``table``: one row per (setting, claim): ``setting``, ``kind``, one column per factor
    (its value; NaN where nominal), ``claim``, ``verdict``, ``value`` (the claim's number),
    ``measured``, ``threshold``. ``results``: the sweep of each setting by id; ``summary``: the
    text verdicts."""

    spec: SensitivitySpec
    table: pd.DataFrame
    results: dict[str, SweepResult]
    summary: list[str] = field(default_factory=list)
    report: PointsReport | None = None

    def pair_grid(self, pair: Pair, claim: str, column: str = "verdict") -> np.ndarray:
        """``column`` of ``claim`` over a pair's values: rows y, columns x."""
        xs, ys = self.spec.factors[pair.x], self.spec.factors[pair.y]
        out = np.empty((len(ys), len(xs)), dtype=object)
        t = self.table[self.table.claim == claim].set_index("setting")
        for i, y in enumerate(ys):
            for j, x in enumerate(xs):
                sid = Setting(_pair_values(self.spec, pair, x, y), "", ()).id
                out[i, j] = t.loc[sid, column] if sid in t.index else None
        return out


def run_sensitivity(spec: SensitivitySpec | None = None, store: RunStore | None = None,
                    executor: Executor | None = None, *, force: bool = False,
                    retry_failed: bool = False,
                    progress: Callable[[ProgressState], None] | None = None
                    ) -> SensitivityResult:
    """Run (what is not stored of) the study and evaluate its claims at every setting."""
    spec = spec if spec is not None else load_sensitivity_spec()
    store = store if store is not None else RunStore()
    configs = sensitivity_configs(spec, stored_signs(store))
    report = run_points(configs, store, executor, force=force, retry_failed=retry_failed,
                        progress=progress)
    report.raise_if_lost("study")
    claims = {c.id: c for c in load_claims(evidence="grid")}
    tol = load_sweep_spec().tracking_tolerance
    rows, results = [], {}
    for s in settings(spec):
        kdp, kdv = (spec.kdp, spec.kdv) if s.grid else ((), ())
        r = sweep_result(spec.trajectory, kdp, kdv, report.runs, tol, prefix=f"{s.id}/",
                         delta_units=spec.params.damper.delta_units)
        r.claims = evaluate_claims([claims[c] for c in s.claims], r)
        results[s.id] = r
        for v in r.claims:
            row: dict[str, Any] = {"setting": s.id, "kind": s.kind}
            row.update({f: math.nan for f in spec.factors})
            row.update(dict(s.values))
            row.update({"claim": v.id, "verdict": v.verdict, "value": v.value,
                        "measured": v.measured(), "threshold": v.threshold()})
            rows.append(row)
    out = SensitivityResult(spec=spec, table=pd.DataFrame(rows), results=results,
                            report=report)
    out.summary = summarise(out)
    return out


def summarise(result: SensitivityResult) -> list[str]:
    """Per claim: the nominal verdict, the one-at-a-time settings where it differs, the pairs'
    share of the nominal verdict, and whether it is robust or hinges on an assumption."""
    t = result.table
    lines = []
    for claim in result.spec.claims:
        c = t[t.claim == claim]
        nominal = c[c.kind == "nominal"]
        if not len(nominal):
            continue
        nv = nominal.verdict.iloc[0]
        one = c[c.kind == "one-at-a-time"]
        flips, hinges = [], []
        for f in result.spec.factors:
            sel = one[one[f].notna()]
            bad = sel[sel.verdict != nv]
            if len(bad):
                hinges.append(f)
                flips.append(f"{f} = " + ", ".join(f"{x:g} ({v})" for x, v
                                                   in zip(bad[f], bad.verdict, strict=True)))
        pair_note = ""
        for pr in result.spec.pairs:
            if claim in pr.claims:
                g = result.pair_grid(pr, claim).ravel()
                g = [v for v in g if v is not None]
                same = sum(v == nv for v in g)
                pair_note += (f"; {pr.x} x {pr.y}: {same}/{len(g)} settings give the nominal "
                              f"verdict")
        if hinges:
            lines.append(f"{claim}: nominal {nv.upper()}; differs at " + "; ".join(flips)
                         + f" -> hinges on {', '.join(hinges)}{pair_note}")
        else:
            lines.append(f"{claim}: nominal {nv.upper()}; the same at all {len(one)} "
                         f"one-at-a-time settings -> robust{pair_note}")
    return lines


def write_sensitivity_tables(result: SensitivityResult, data_dir: str | Path) -> list[Path]:
    """``sensitivity.csv`` (one row per setting and claim) and ``sensitivity_summary.txt``."""
    d = Path(data_dir)
    return [atomic_write_text(d / "sensitivity.csv", result.table.to_csv(index=False)),
            atomic_write_text(d / "sensitivity_summary.txt", "\n".join(result.summary) + "\n")]


def thresholds(claim: GridClaim) -> list[float]:
    """The threshold lines of a claim's number
    (:attr:`repro.analysis.claims.ClaimResult.value`)."""
    if claim.kind == "gain-instability":
        return [claim.thresholds["error_growth"]]
    return [claim.thresholds["max_ratio"]]


# ---------------------------------------------------------------------------------------------
# Reading the written tables back (repro.report: never simulates)


def read_sensitivity_tables(data_dir: str | Path) -> tuple[pd.DataFrame, list[str]]:
    """``sensitivity.csv`` and the lines of ``sensitivity_summary.txt`` under ``data_dir``
    (as :func:`write_sensitivity_tables` wrote them). Raises ``FileNotFoundError`` if missing."""
    d = Path(data_dir)
    table = pd.read_csv(d / "sensitivity.csv",
                        dtype={"setting": str, "kind": str, "claim": str, "verdict": str,
                               "measured": str, "threshold": str})
    for col in ("measured", "threshold"):
        if col in table:
            table[col] = table[col].fillna("")
    lines = [x for x in (d / "sensitivity_summary.txt").read_text().splitlines() if x.strip()]
    return table, lines


def robustness(table: pd.DataFrame) -> list[dict[str, Any]]:
    """Per claim of a ``sensitivity.csv`` table, in order: ``claim``, ``nominal`` verdict,
    ``settings`` (one-at-a-time settings checked), ``differs`` (``{factor: [(value, verdict),
    ...]}`` where the verdict differs from the nominal one) and ``robust`` (no one-at-a-time
    setting differs), as :func:`summarise` decides (the pairs are in its text only)."""
    factors = [f for f in FACTORS if f in table.columns]
    out = []
    for claim in dict.fromkeys(table.claim):
        c = table[table.claim == claim]
        nominal = c[c.kind == "nominal"]
        if not len(nominal):
            continue
        nv = str(nominal.verdict.iloc[0])
        one = c[c.kind == "one-at-a-time"]
        differs = {}
        for f in factors:
            bad = one[one[f].notna() & (one.verdict != nv)]
            if len(bad):
                differs[f] = [(float(x), str(v)) for x, v in zip(bad[f], bad.verdict,
                                                                 strict=True)]
        out.append({"claim": claim, "nominal": nv, "settings": len(one), "differs": differs,
                    "robust": not differs})
    return out
