"""A grid of runs over the PD damper's gains (K_dp, K_dv of eq. 13) with the NN and rigid-body
references: the measures of each run and the grid's stability boundary and best point, what
the gain-sweep claims (:mod:`repro.analysis.claims`) are checked on. Built from stored runs;
never simulates.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from repro.analysis.metrics import reading_noise_rms, residual_vibration, window_mask
from repro.runs.store import StoredRun


def gain_label(kdp: float, kdv: float) -> str:
    """Run label of a grid point, e.g. ``kdp1000-kdv10`` (the pattern of fig9's
    ``kdp4-kdv0.25``)."""
    return f"kdp{kdp:g}-kdv{kdv:g}"


@dataclass(frozen=True)
class PointMetrics:
    """Measures of one stored run. Lengths m, angles rad, times s; NaN where undefined (e.g. no
    sample after the motion in an unstable run)."""

    status: str
    reason: str
    residual_m2: float      # RMS of m2 about its mean after the motion, m
    residual_m3: float
    vibration: float        # sqrt((r2^2 + r3^2) / 2 - noise^2), m
    noise_floor: float      # std of one reading's noise and quantisation, m
    joint_error: float      # RMS of theta_des - theta over joints 2 and 3 and the run, rad
    stop_time: float        # last sample, s
    wall_time: float        # s
    key: str

    @property
    def stable(self) -> bool:
        return self.status == "ok"


_COLUMNS = ["t", "m2", "m3", "theta2", "theta3", "theta_des2", "theta_des3"]


def point_metrics(stored: StoredRun) -> PointMetrics:
    """The measures of one stored run (reads only the columns it needs):
    :func:`repro.analysis.metrics.residual_vibration` after the motion and the RMS joint-2/3
    error over the run."""
    floor = reading_noise_rms(stored.config)
    status, reason = stored.status, stored.reason
    wall = float(stored.metadata.get("wall_time", math.nan))
    nan = math.nan
    if status == "failed":
        return PointMetrics(status, reason, nan, nan, nan, floor, nan, nan, wall, stored.key)
    run = stored.replaced(frame=stored.to_pandas(columns=_COLUMNS))
    t = run.t
    after = window_mask(t, stored.motion_time, math.inf)
    if status != "ok" or after.sum() < 2:
        r2 = r3 = vib = nan
    else:
        vib, r2, r3 = residual_vibration(run, stored.motion_time, math.inf)
    errors = np.concatenate([run.column(f"theta_des{j}") - run.column(f"theta{j}")
                             for j in (2, 3)])
    err = float(np.sqrt(np.mean(errors**2))) if len(errors) else nan
    return PointMetrics(status, reason, r2, r3, vib, floor, err,
                        float(t[-1]) if len(t) else nan, wall, stored.key)


# ---------------------------------------------------------------------------------------------
# One sweep's result


@dataclass
class SweepResult:
    """The grid of one trajectory. ``table``: one row per (kdp, kdv) with ``status``,
    ``reason``, ``vibration_m``, ``residual_m2_m``, ``residual_m3_m``, ``joint_error_rad``,
    ``stop_time_s``, ``wall_time_s``, ``key``; ``nn``/``rigid``: the reference runs."""

    trajectory: str
    kdp: np.ndarray
    kdv: np.ndarray
    table: pd.DataFrame
    nn: PointMetrics
    rigid: PointMetrics
    tracking_tolerance: float
    delta_units: str = "SI"
    #: The grid claims' results (:class:`repro.analysis.claims.ClaimResult`; claims imports
    #: this module, so the type is not imported here: one direction only).
    claims: list[Any] = field(default_factory=list)

    def grid(self, column: str) -> np.ndarray:
        """``column`` as a (len(kdv), len(kdp)) array: rows K_dv, columns K_dp."""
        numeric = pd.api.types.is_numeric_dtype(self.table[column])
        out = np.full((len(self.kdv), len(self.kdp)), np.nan if numeric else "",
                      dtype=float if numeric else object)
        ip = {v: i for i, v in enumerate(self.kdp)}
        iv = {v: i for i, v in enumerate(self.kdv)}
        for _, row in self.table.iterrows():
            out[iv[row["kdv"]], ip[row["kdp"]]] = row[column]
        return out

    @property
    def zero_gain_error(self) -> float:
        """RMS joint error (rad) at K_dp = K_dv = 0 (the rigid run if 0 is not on the grid)."""
        z = self.table[(self.table.kdp == 0) & (self.table.kdv == 0)]
        return float(z.joint_error_rad.iloc[0]) if len(z) else self.rigid.joint_error

    @property
    def tracking_limit(self) -> float:
        """Largest RMS joint error (rad) the best point may have."""
        return self.tracking_tolerance * self.rigid.joint_error

    def best(self, constrained: bool = True) -> pd.Series | None:
        """The best PD point: least vibration among stable points (with ``constrained``: whose
        RMS joint error is within ``tracking_tolerance`` x rigid's); ties to less joint error."""
        ok = self.table[(self.table.status == "ok") & self.table.vibration_m.notna()]
        if constrained:
            ok = ok[ok.joint_error_rad <= self.tracking_limit]
        if not len(ok):
            return None
        return ok.sort_values(["vibration_m", "joint_error_rad"]).iloc[0]

    def boundary(self) -> dict[str, list[tuple[float, float | None]]]:
        """The stability boundary: for every K_dv the smallest unstable K_dp (None: all
        stable), and for every K_dp the smallest unstable K_dv."""
        bad = self.table[self.table.status == "unstable"]
        by_kdv = [(float(v), _min_or_none(bad[bad.kdv == v].kdp)) for v in self.kdv]
        by_kdp = [(float(p), _min_or_none(bad[bad.kdp == p].kdv)) for p in self.kdp]
        return {"kdp_at_kdv": by_kdv, "kdv_at_kdp": by_kdp}

    def boundary_text(self) -> str:
        """One line: where instability starts along each axis and the largest stable gains."""
        b = self.boundary()
        at_zero_v = dict(b["kdp_at_kdv"]).get(0.0, "n/a")
        at_zero_p = dict(b["kdv_at_kdp"]).get(0.0, "n/a")
        st = self.table[self.table.status == "ok"]

        def largest_stable(axis: str, other: str) -> str:
            sel = st[st[other] == 0.0][axis]
            return f"{sel.max():g}" if len(sel) else "none"

        def fmt(v: Any) -> str:
            return "none on the grid" if v is None else (v if isinstance(v, str) else f"{v:g}")

        n_bad = int((self.table.status == "unstable").sum())
        return (f"{n_bad} of {len(self.table)} points unstable; at K_dv = 0 unstable from "
                f"K_dp = {fmt(at_zero_v)} (largest stable {largest_stable('kdp', 'kdv')}); "
                f"at K_dp = 0 unstable from K_dv = {fmt(at_zero_p)} (largest stable "
                f"{largest_stable('kdv', 'kdp')}) [{self.delta_units} units]")


def _min_or_none(values: pd.Series) -> float | None:
    return float(values.min()) if len(values) else None


TABLE_COLUMNS = ["kdp", "kdv", "status", "reason", "vibration_m", "residual_m2_m", "residual_m3_m",
          "joint_error_rad", "stop_time_s", "wall_time_s", "key"]


def sweep_result(trajectory: str, kdp: Sequence[float], kdv: Sequence[float],
                 runs: Mapping[str, StoredRun], tracking_tolerance: float, prefix: str = "",
                 delta_units: str = "SI") -> SweepResult:
    """Assemble a :class:`SweepResult` from stored runs keyed as :func:`grid_configs` does."""
    rows = []
    for p in kdp:
        for v in kdv:
            m = point_metrics(runs[f"{prefix}{trajectory}/{gain_label(p, v)}"])
            rows.append({"kdp": float(p), "kdv": float(v), "status": m.status,
                         "reason": m.reason, "vibration_m": m.vibration,
                         "residual_m2_m": m.residual_m2, "residual_m3_m": m.residual_m3,
                         "joint_error_rad": m.joint_error, "stop_time_s": m.stop_time,
                         "wall_time_s": m.wall_time, "key": m.key})
    return SweepResult(trajectory=trajectory, kdp=np.array(kdp, float),
                       kdv=np.array(kdv, float), table=pd.DataFrame(rows, columns=TABLE_COLUMNS),
                       nn=point_metrics(runs[f"{prefix}{trajectory}/nn"]),
                       rigid=point_metrics(runs[f"{prefix}{trajectory}/none"]),
                       tracking_tolerance=tracking_tolerance, delta_units=delta_units)
