"""Controllers of section III: computed torque (eq. 2) and, later, the vibration dampers.

The names below are imported when first used (PEP 562), so that importing one module of the
package (``repro.control.registry``, ``repro.control.contain``) does not load the arm's
dynamics (Pinocchio) that computed torque needs."""

from __future__ import annotations

from typing import Any

__all__ = ["ComputedTorque", "Controller", "Reference", "SampledMeasurement"]

#: Each public name's module.
_HOMES = {"Controller": "repro.control.base", "ComputedTorque": "repro.control.computed_torque",
          "Reference": "repro.model.signals", "SampledMeasurement": "repro.model.signals"}


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module 'repro.control' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(_HOMES[name]), name)
