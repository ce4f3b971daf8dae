"""The run config of a contest point: a damper at a point of its tunables, in a condition, on
one realisation (sensor-noise seed ``sensors.seed + i``, network seed ``nn.seed + i``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from repro.control.registry import DAMPER_ARGS, damper_kind
from repro.identify.signs import SignMatrices
from repro.model.params import Params
from repro.runs.experiment import Experiment, RunSpec, run_config
from repro.studies.contest.search import point_label, realisation_label
from repro.studies.contest.spec import Condition, ContestSpec

#: The dampers that keep their own deflection reference instead of the contest's one signal:
#: the all-information LQR runs with the reference its gain was designed for
#: (``lqr.deflection_reference``, initial-rest: base.toml says why the high-pass falsifies the
#: state its gain assumes; issue 32 item 3).
OWN_REFERENCE = frozenset({"lqr"})
#: The label of the NN's calibrated point (base.toml's nn.k1, nn.k2): the paper-faithful,
#: untuned reference, labelled as in the experiments so that its runs are theirs.
CALIBRATED = "nn"


def _with_value(params: Params, key: str, value: float) -> dict[str, Any]:
    """The override setting ``key`` to ``value`` (every entry of a vector parameter)."""
    group, _, name = key.partition(".")
    current = getattr(getattr(params, group), name)
    if isinstance(current, np.ndarray | list | tuple):
        return {key: [float(value)] * len(current)}
    return {key: float(value)}


def point_config(spec: ContestSpec, cond: Condition, damper: str, point: Mapping[str, float],
                 realisation: int, signs: SignMatrices, label: str | None = None
                 ) -> dict[str, Any]:
    """The run config of one point of one damper in one condition on realisation
    ``realisation`` (0: the parameter set's own seeds, so that a config equals the sweep's or
    an experiment's where they agree)."""
    kind = damper_kind(damper) if damper != "none" else None
    params = cond.params
    changes: dict[str, Any] = {}
    if kind is not None and damper not in OWN_REFERENCE:
        # one deflection signal for every damper (issue 22 section 5), set only where it
        # differs
        ref = cond.deflection_reference or spec.deflection_reference
        if params.damper.deflection_reference != ref:
            changes["damper.deflection_reference"] = ref
    kdp = kdv = 0.0
    args: list[tuple[str, Any]] = []
    for key, value in point.items():
        if key == "damper.kdp":
            kdp = float(value)
        elif key == "damper.kdv":
            kdv = float(value)
        elif key.startswith(f"{DAMPER_ARGS}."):  # a user's class's keyword argument
            args.append((key[len(DAMPER_ARGS) + 1:], float(value)))
        else:
            changes.update(_with_value(params, key, value))
    if changes:
        params = params.replace(**changes)
    if label is None:
        label = "none" if kind is None else point_label(damper, kind, point)
    nn_seed = params.nn.seed + realisation if realisation else None
    exp = Experiment(name="contest", path=spec.path, figure=0, title="contest", params=params,
                     runs=())
    run = RunSpec(label=realisation_label(label, realisation), damper=damper, kdp=kdp, kdv=kdv,
                  trajectory=cond.trajectory, duration=cond.duration,
                  seed=params.sensors.seed + realisation, source="repro contest",
                  nn_seed=nn_seed, damper_args=tuple(sorted(args)))
    return run_config(exp, run, signs)
