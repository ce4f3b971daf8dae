"""The one list of dampers (u_d of section III), by the name experiment files and the CLI use.

Every damper is built the same way, from what the closed loop gives it at design time: the
parameter set, the sample time Ts (s), the sign matrix of eq. 14 (6 x 6, resolved above the loop
by :mod:`repro.identify.signs` and stored in the run's configuration) and the deflection
reference (:class:`repro.control.deflection.DeflectionReference`: what it regulates, in
``damper.delta_units``). It must then provide ``reset()``, ``step(measurement, reference) ->
u_d (6,) N m`` and ``state() -> dict`` (:class:`repro.control.base.Damper`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from repro.control.base import Damper
from repro.control.deflection import DeflectionReference
from repro.control.lqr_damper import LQRDamper
from repro.control.nn_damper import NNDamper
from repro.control.pd_damper import PDDamper
from repro.model.params import Params

#: build(params, sample time s, sign matrix (6, 6), deflection reference) -> damper
DamperFactory = Callable[[Params, float, np.ndarray, DeflectionReference], Damper]


@dataclass(frozen=True)
class DamperKind:
    """A registered damper: its name, how to build it (None: no damper, rigid-body control
    only), whether it needs the sign matrix, and one line for ``--help``. ``design``: the keys
    of the run's ``config["design"]`` it takes besides the sign matrix (resolved above the loop,
    e.g. the LQR gain by :mod:`repro.identify.lqr_design`), passed to ``build`` by keyword."""

    name: str
    build: DamperFactory | None
    uses_sign_matrix: bool
    description: str
    design: tuple[str, ...] = ()


def _pd(params: Params, ts: float, signs: np.ndarray, ref: DeflectionReference) -> Damper:
    return PDDamper(params.damper.kdp, params.damper.kdv, signs, ref)


def _nn(params: Params, ts: float, signs: np.ndarray, ref: DeflectionReference) -> Damper:
    return NNDamper(params.nn, signs, ref, ts)


def _lqr(params: Params, ts: float, signs: np.ndarray, ref: DeflectionReference, *,
         lqr_gain: Any) -> Damper:
    # the gain is in SI units (m, rad): the deflections reach it unscaled
    si = DeflectionReference(params.lqr.deflection_reference, params.damper.highpass_cutoff, ts,
                             "SI")
    return LQRDamper(np.array(lqr_gain, dtype=float), si)


#: The dampers, by name.
DAMPERS: dict[str, DamperKind] = {k.name: k for k in (
    DamperKind("none", None, False, "no damper: rigid-body (computed-torque) control only"),
    DamperKind("pd", _pd, True, "PD damper of eq. 13 with damper.kdp, damper.kdv"),
    DamperKind("nn", _nn, True, "online neural damper of section III.A (params [nn])"),
    DamperKind("lqr", _lqr, False, "optimal linear damper: discrete LQR about the rest pose "
               "(params [lqr], issue 13)", design=("lqr_gain",)),
)}


def damper_names() -> tuple[str, ...]:
    """The registered dampers' names, in order."""
    return tuple(DAMPERS)


def damper_kind(name: str) -> DamperKind:
    """The registered damper ``name``; ValueError naming the known ones otherwise."""
    if name not in DAMPERS:
        raise ValueError(f"unknown damper {name!r} (known: {', '.join(DAMPERS)})")
    return DAMPERS[name]


def make_damper(params: Params, kind: str, sign_matrix: np.ndarray | None = None,
                design: Mapping[str, Any] | None = None) -> Damper | None:
    """The damper ``kind`` for a parameter set, or None for "none". ``sign_matrix`` (6, 6) is
    required by the dampers that use it (see :mod:`repro.identify.signs`), ``design`` (the
    run's ``config["design"]``) by those with design numbers (``DamperKind.design``)."""
    entry = damper_kind(kind)
    if entry.build is None:
        return None
    if entry.uses_sign_matrix:
        if sign_matrix is None:
            raise ValueError(f"damper {kind!r} needs the sign matrix of eq. 14 "
                             f"(repro.identify.signs.SignMatrices resolves it)")
        sign_matrix = np.array(sign_matrix, dtype=float)
        if sign_matrix.shape != (6, 6):
            raise ValueError(f"sign matrix must be 6x6, got {sign_matrix.shape}")
    missing = [k for k in entry.design if k not in (design or {})]
    if missing:
        raise ValueError(f"damper {kind!r} needs {', '.join(missing)} in the run's design "
                         f"(repro.runs.experiment.run_config resolves it)")
    numbers = {k: design[k] for k in entry.design} if design else {}
    ts = 1.0 / params.simulation.sample_rate
    reference = DeflectionReference.from_params(params.damper, ts)
    return entry.build(params, ts, sign_matrix, reference, **numbers)
