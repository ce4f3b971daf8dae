"""Build the dampers of a parameter set by name: "none", "pd" (eq. 13) or "nn" (section III.A)."""

from __future__ import annotations

from repro.control.base import Damper
from repro.control.deflection import DeflectionReference
from repro.control.nn_damper import NNDamper
from repro.control.pd_damper import PDDamper
from repro.identify.signs import sign_matrix
from repro.model.params import Params

DAMPERS = ("none", "pd", "nn")


def make_damper(params: Params, kind: str) -> Damper | None:
    """The damper ``kind`` with the parameter set's gains, sign matrix and deflection reference
    (None for "none": rigid-body control only)."""
    if kind not in DAMPERS:
        raise ValueError(f"unknown damper {kind!r} (known: {', '.join(DAMPERS)})")
    if kind == "none":
        return None
    ts = 1.0 / params.simulation.sample_rate
    reference = DeflectionReference.from_params(params.damper, ts)
    signs = sign_matrix(params)
    if kind == "pd":
        return PDDamper(params.damper.kdp, params.damper.kdv, signs, reference)
    return NNDamper(params.nn, signs, reference, ts)
