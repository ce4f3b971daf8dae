"""A real-time run of an experiment's run, stored like the others (issue 27).

``EXPERIMENT:LABEL`` names the run (:func:`realtime_config`); the real-time loop
(:func:`repro.loop.realtime.run_realtime`) runs it; the store keeps it as one Parquet file with
the batch run's columns plus the timing columns (:data:`repro.model.signals.TIMING_SIGNALS`)
and the timing summary in its metadata (``facts["realtime"]``). Its config is the batch run's
with a ``realtime`` entry (the pacing and fault settings, and the run's start time), so its key
differs from the batch run's: a real-time run is never read as the batch run of the same
configuration. The start time (UTC, to the microsecond) makes every real-time run a record of its
own (issue 33 item 5): a second run of the same configuration, or a killed one, never replaces
an earlier one, and ``repro runs`` lists each with its start.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from typing import Any

from repro.loop.realtime import (
    ControllerLost,
    Faults,
    Observer,
    RealtimeResult,
    RealtimeSettings,
    run_realtime,
)
from repro.model.params import MAX_DURATION, ParamsError, check_one_sample
from repro.runs.store import RunStore, StoredRun


class RealtimeRunFailed(RuntimeError):
    """The plant's side raised during a real-time run: stored as "failed" (``stored``)."""

    def __init__(self, reason: str, stored: StoredRun) -> None:
        super().__init__(reason)
        self.stored = stored


def resolve_run_name(name: str, duration: float | None, store: RunStore
                     ) -> tuple[str, dict[str, Any]]:
    """The label and batch config of ``EXPERIMENT:LABEL`` (e.g. ``fig8:nn``), its duration
    replaced by ``duration`` s if given, the sign matrix resolved as the store's runs resolve
    it; a one-line :class:`ParamsError` on a bad name."""
    from repro.runs.experiment import load_experiment, run_config, stored_signs

    if ":" not in name:
        raise ParamsError(f"{name}: expected EXPERIMENT:LABEL (e.g. fig8:nn)")
    exp_name, label = name.rsplit(":", 1)
    exp = load_experiment(exp_name)
    labels = [r.label for r in exp.runs]
    if label not in labels:
        raise ParamsError(f"{name}: experiment {exp.name} has no run labelled {label!r} "
                          f"(its runs: {', '.join(labels)})")
    spec = exp.run(label)
    if duration is not None:
        if not 0.0 < duration <= MAX_DURATION:
            raise ParamsError(f"--duration: expected 0 < S <= {MAX_DURATION:g} s")
        check_one_sample(duration, exp.params, "--duration")  # at the experiment's rate
        spec = dataclasses.replace(spec, duration=float(duration))
    return f"{exp.name}:{label}", run_config(exp, spec, stored_signs(store))


def realtime_config(config: Mapping[str, Any], settings: RealtimeSettings,
                    started: str) -> dict[str, Any]:
    """The batch ``config`` with its ``realtime`` entry (``settings`` and ``started``, the run's
    start, UTC ISO 8601): the config a real-time run is stored under."""
    return {**config, "realtime": {**settings.to_dict(), "started": started}}


def start_time() -> str:
    """Now, UTC, ISO 8601 to the microsecond: a real-time run's ``started``."""
    from datetime import UTC, datetime

    return datetime.now(UTC).isoformat(timespec="microseconds")


def run_realtime_stored(config: Mapping[str, Any], store: RunStore,
                        settings: RealtimeSettings | None = None, label: str = "",
                        faults: Faults | None = None, observer: Observer | None = None,
                        load: int = 0) -> tuple[StoredRun, RealtimeResult]:
    """Run the batch ``config`` in real time and store it (always recomputed: a real-time run
    is a measurement of this machine, not a cached result); the stored run and the result.
    ``load``: the CPU-bound processes the caller runs beside it (recorded in the facts)."""
    from repro.loop.execute import result_columns, run_facts

    settings = settings if settings is not None else RealtimeSettings()
    batch = {k: v for k, v in config.items() if k != "realtime"}
    started = start_time()
    name = f"{label} (realtime {started})" if label else f"realtime {started}"
    start = time.perf_counter()
    try:
        out = run_realtime(batch, settings, faults, observer)
    except ControllerLost:
        raise  # nothing ran: the caller says so, nothing is stored
    except Exception as e:  # noqa: BLE001 - as a batch run: stored as failed with the reason
        reason = " ".join(f"{type(e).__name__}: {e}".split())
        stored = store.put_run(realtime_config(batch, settings, started), {"t": []},
                               status="failed", reason=reason,
                               wall_time=time.perf_counter() - start, label=name)
        raise RealtimeRunFailed(reason, stored) from e
    wall = time.perf_counter() - start
    columns = {**result_columns(out.result), **out.timing}
    facts = {**run_facts(out.result), "realtime": {**out.summary, "load_processes": load}}
    if out.events:
        facts["realtime_events"] = list(out.events)
    stored = store.put_run(realtime_config(batch, settings, started), columns,
                           status=out.result.status, reason=out.result.reason, wall_time=wall,
                           label=name, facts=facts)
    return stored, out


def timing_rows(summary: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The summary's percentiles as table rows (ms): quantity, p50, p99, max."""
    rows = []
    for key, name in (("compute_time_s", "compute time"), ("latency_s", "latency"),
                      ("release_jitter_s", "release jitter")):
        p = summary[key]
        rows.append({"quantity": name,
                     **{q: "-" if p[q] is None else f"{p[q] * 1e3:.3f}"
                        for q in ("p50", "p99", "max")}})
    return rows
