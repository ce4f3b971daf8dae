"""Per-worker caches of what a run builds from its parameters: build once, reuse across runs.

A study's runs mostly share a plant (the same platform, arm, gravity, integrator): the
parameter groups, the Pinocchio and Exudyn models, the trajectory and the closed loop's
equilibrium are then the same for every run, and a worker process builds them once. Each
cache (:class:`Memo`) belongs to the module that owns what it holds and is keyed by exactly
the parameter values that thing is built from (:func:`repro.model.params.params_key`); it is
a small LRU, one per thread (the models keep Pinocchio workspaces and Exudyn state that two
threads must not share). Set ``REPRO_MEMO=0`` (or use :func:`disabled`) to build everything
afresh, as before: the runs are the same to the bit either way (tests/test_memo.py).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import pickle
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterator
from typing import Any, TypeVar

import numpy as np

T = TypeVar("T")

#: Every cache, by name (for :func:`clear_all` and :func:`stats`).
_ALL: dict[str, Memo] = {}
#: Whether the caches are used (``REPRO_MEMO=0``: never; :func:`disabled` turns them off
#: for a block).
_ENABLED = [os.environ.get("REPRO_MEMO", "1") != "0"]


class Memo:
    """A bounded LRU of ``size`` entries per thread: :meth:`get` returns the value kept under
    ``key`` or builds it with ``build()`` (and keeps it). A build that raises keeps nothing.
    The values are shared by every caller in the thread: keep only what nobody mutates (or
    what is reset before each use)."""

    def __init__(self, name: str, size: int = 8) -> None:
        self.name = name
        self.size = size
        self._local = threading.local()
        _ALL[name] = self  # a module imported again replaces its caches

    def _entries(self) -> OrderedDict[Hashable, object]:
        entries = getattr(self._local, "entries", None)
        if entries is None:
            entries = self._local.entries = OrderedDict()
            self._local.hits = self._local.misses = 0
        return entries

    def get(self, key: Hashable, build: Callable[[], T]) -> T:
        """The value under ``key``, built by ``build()`` on a miss (or always, when the
        caches are disabled)."""
        if not _ENABLED[0]:
            return build()
        entries = self._entries()
        try:
            value = entries[key]
        except KeyError:
            self._local.misses += 1
            value = build()
            entries[key] = value
            if len(entries) > self.size:
                entries.popitem(last=False)
            return value  # type: ignore[return-value]
        self._local.hits += 1
        entries.move_to_end(key)
        return value  # type: ignore[return-value]

    def clear(self) -> None:
        """Forget this thread's entries and counts."""
        self._local.entries = OrderedDict()
        self._local.hits = self._local.misses = 0

    def counts(self) -> tuple[int, int]:
        """(hits, misses) in this thread since the last :meth:`clear`."""
        self._entries()
        return self._local.hits, self._local.misses


def clear_all() -> None:
    """Forget every cache's entries in this thread."""
    for memo in _ALL.values():
        memo.clear()


def stats() -> dict[str, tuple[int, int]]:
    """(hits, misses) of every cache in this thread, by name."""
    return {name: memo.counts() for name, memo in _ALL.items()}


@contextlib.contextmanager
def disabled() -> Iterator[None]:
    """Inside the block every cache builds afresh (and keeps nothing)."""
    old = _ENABLED[0]
    _ENABLED[0] = False
    try:
        yield
    finally:
        _ENABLED[0] = old


#: The attribute under which a parameter group keeps its key.
_KEY = "_memo_key"


def keep_key(group: Any, key: tuple[str, bytes]) -> None:
    """Keep ``key`` on an immutable parameter group (a frozen dataclass), as its
    :func:`group_key`: the parameters' loader sets the key of the plain values it built the
    group from."""
    object.__setattr__(group, _KEY, key)


def group_key(params: Any, name: str) -> tuple[str, bytes]:
    """The key of group ``name`` of a parameter set (:class:`repro.model.params.Params`):
    its name and the pickle of its plain values (exact to the bit: equal keys, equal values;
    equal values may, rarely, give two keys, which only costs a second build)."""
    group = getattr(params, name)
    key = getattr(group, _KEY, None)
    if key is None:
        # as held (a run config's partial group holds a sentinel where it has no value,
        # which getattr would refuse)
        values = {f.name: _plain(object.__getattribute__(group, f.name))
                  for f in dataclasses.fields(group)}
        key = (name, pickle.dumps(values, 5))
        keep_key(group, key)
    return key


def params_key(params: Any, *names: str) -> tuple[tuple[str, bytes], ...]:
    """The key of exactly the groups ``names`` of a parameter set: what a cache of something
    built from those groups alone is keyed by."""
    return tuple(group_key(params, name) for name in names)


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value
