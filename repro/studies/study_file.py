"""The studies' own files (``experiments/sweep.toml``, ``montecarlo.toml``, ``sensitivity.toml``):
a parameter file to start from and a table of the study's numbers, each with its unit and
source."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from repro.model.params import Params, ParamsError, load_params, read_toml


def read_study_file(path: str | Path, table: str) -> tuple[Params, dict[str, Any], Path]:
    """A study file: ``params = "<parameter file>"`` (relative to it) and a ``[table]`` of
    entries ``{ value, unit, source }`` (or plain values). Returns the parameters, the table's
    plain values (sub-tables kept as dicts of plain values) and the path. Errors are one-line
    :class:`ParamsError`."""
    path = Path(path)
    data = read_toml(path)  # missing, unreadable, binary (not UTF-8) or malformed: one line
    ref = data.get("params", "base.toml")
    if not isinstance(ref, str):
        raise ParamsError(f"{path}: params: must be a parameter file name")
    params = load_params(path.parent / ref)
    body = data.get(table)
    if not isinstance(body, dict):
        raise ParamsError(f"{path}: missing [{table}] table")
    return params, plain_values(body, f"{path}: {table}"), path


def plain_values(body: Mapping[str, Any], where: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, entry in body.items():
        if isinstance(entry, dict) and "value" in entry:
            if not isinstance(entry.get("source", entry.get("reason", "")), str):
                raise ParamsError(f"{where}.{key}: source must be a string")
            out[key] = entry["value"]
        elif isinstance(entry, dict):
            out[key] = plain_values(entry, f"{where}.{key}")
        else:
            out[key] = entry
    return out


def number(values: Mapping[str, Any], key: str, where: str, minimum: float | None = None,
            integer: bool = False) -> float:
    v = values.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ParamsError(f"{where}.{key}: expected a number, got {v!r}")
    if integer and int(v) != v:
        raise ParamsError(f"{where}.{key}: expected an integer, got {v!r}")
    if minimum is not None and v < minimum:
        raise ParamsError(f"{where}.{key}: must be >= {minimum:g}, got {v!r}")
    return int(v) if integer else float(v)
