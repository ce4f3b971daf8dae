"""The one list of dampers (u_d of section III), by the name experiment files and the CLI use.

Every damper is built the same way, from what the closed loop gives it at design time: the
parameter set, the sample time Ts (s), the sign matrix of eq. 14 (6 x 6, resolved above the loop
by :mod:`repro.identify.signs` and stored in the run's configuration) and the deflection
reference (:class:`repro.control.deflection.DeflectionReference`: what it regulates, in
``damper.delta_units``). It must then provide ``reset()``, ``step(measurement, reference) ->
u_d (6,) N m`` and ``state() -> dict`` (:class:`repro.control.base.Damper`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from repro.control.base import Damper
from repro.control.deflection import DeflectionReference
from repro.control.nn_damper import NNDamper
from repro.control.pd_damper import PDDamper
from repro.model.params import Params

#: build(params, sample time s, sign matrix (6, 6), deflection reference) -> damper
DamperFactory = Callable[[Params, float, np.ndarray, DeflectionReference], Damper]


@dataclass(frozen=True)
class DamperKind:
    """A registered damper: its name, how to build it (None: no damper, rigid-body control
    only), whether it needs the sign matrix, and one line for ``--help``."""

    name: str
    build: DamperFactory | None
    uses_sign_matrix: bool
    description: str


def _pd(params: Params, ts: float, signs: np.ndarray, ref: DeflectionReference) -> Damper:
    return PDDamper(params.damper.kdp, params.damper.kdv, signs, ref)


def _nn(params: Params, ts: float, signs: np.ndarray, ref: DeflectionReference) -> Damper:
    return NNDamper(params.nn, signs, ref, ts)


#: The dampers, by name.
DAMPERS: dict[str, DamperKind] = {k.name: k for k in (
    DamperKind("none", None, False, "no damper: rigid-body (computed-torque) control only"),
    DamperKind("pd", _pd, True, "PD damper of eq. 13 with damper.kdp, damper.kdv"),
    DamperKind("nn", _nn, True, "online neural damper of section III.A (params [nn])"),
)}


def damper_names() -> tuple[str, ...]:
    """The registered dampers' names, in order."""
    return tuple(DAMPERS)


def damper_kind(name: str) -> DamperKind:
    """The registered damper ``name``; ValueError naming the known ones otherwise."""
    if name not in DAMPERS:
        raise ValueError(f"unknown damper {name!r} (known: {', '.join(DAMPERS)})")
    return DAMPERS[name]


def make_damper(params: Params, kind: str, sign_matrix: np.ndarray | None = None
                ) -> Damper | None:
    """The damper ``kind`` for a parameter set, or None for "none". ``sign_matrix`` (6, 6) is
    required by the dampers that use it (see :mod:`repro.identify.signs`)."""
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
    ts = 1.0 / params.simulation.sample_rate
    reference = DeflectionReference.from_params(params.damper, ts)
    return entry.build(params, ts, sign_matrix, reference)
