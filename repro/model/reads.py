"""What a computation reads of a parameter set: recording views of its groups (issue 34).

A run's config holds of the groups in :data:`repro.model.params.PARTIAL_GROUPS` only the
entries its run reads, so that its key (:func:`repro.runs.store.config_hash`) changes with
them and with nothing else: a trajectory's entries
(:func:`repro.loop.trajectories.trajectory_reads`) and a damper's
(:func:`repro.control.registry.damper_reads`) are recorded by building the object over
:class:`ReadingView` s of the groups. What is read can depend on the values (a branch reads
what decides it): the entries that decide a branch are read too, so equal records mean equal
objects. A read made later, from a group the config then holds in part, is the
:class:`repro.model.params.ParamsError` of :data:`repro.model.params.NOT_STORED`, never a
silent default.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from repro.model.params import Params


class ReadingView:
    """A parameter group that records the names of the entries read through it, and refuses
    reads once closed (an object that read its group later would make the record incomplete:
    ``hint`` says where the reads belong)."""

    def __init__(self, group: Any, name: str, hint: str) -> None:
        self._group = group
        self._name = name
        self._hint = hint
        self.read: set[str] = set()
        self.closed = False

    def __getattr__(self, name: str) -> Any:
        if self.closed:
            raise RuntimeError(f"{self._name}.{name} read after it was recorded: {self._hint}")
        value = getattr(self._group, name)
        self.read.add(name)
        return value


def plain(value: Any) -> Any:
    """A parameter's value as plain data (lists for arrays)."""
    return value.tolist() if isinstance(value, np.ndarray) else value


def recorded_reads(params: Params, groups: Sequence[str], build: Callable[[Params], Any],
                   hint: str) -> tuple[Any, dict[str, dict[str, Any]]]:
    """``build(view)``'s result and the entries of ``groups`` it read while building, by group,
    ``{group: {entry: plain value}}`` (a group it read nothing of is left out); ``view`` is
    ``params`` with those groups recording (:class:`ReadingView`), closed after ``build``."""
    views = {g: ReadingView(getattr(params, g), g, hint) for g in groups}
    made = build(dataclasses.replace(params, **views))
    for view in views.values():
        view.closed = True
    return made, {g: {k: plain(getattr(getattr(params, g), k)) for k in sorted(view.read)}
                  for g, view in views.items() if view.read}
