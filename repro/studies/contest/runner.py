"""The contest's runs: configs built once, run through the one runner
(:func:`repro.runs.executors.run_points`) and kept with their measures, and a point's runs
gathered and paired with rigid-body control's (:class:`Points`)."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from repro.control.registry import DamperKind, damper_kind
from repro.identify.signs import SignMatrices
from repro.runs.executors import Executor, PhaseTicker, ProgressState, run_points
from repro.runs.store import RunStore, StoredRun, config_hash
from repro.runs.store import run_key as store_key
from repro.runs.task import Task, run_task
from repro.studies.contest.configs import point_config
from repro.studies.contest.measures import (
    MeasureCache,
    MeasuredRun,
    WorkerMeasure,
    measured_run_task,
)
from repro.studies.contest.points import Measure, Point, aggregate, measure
from repro.studies.contest.search import point_label, realisation_label
from repro.studies.contest.spec import Condition, ContestSpec


class Runner:
    """Runs configs through the one runner, keeping every stored run and its measure by key,
    so that each round asks only for what is new."""

    def __init__(self, store: RunStore, executor: Executor | None, force: bool,
                 retry_failed: bool, progress: Callable[[ProgressState], None] | None) -> None:
        self.store, self.executor = store, executor
        self.force, self.retry_failed, self.progress = force, retry_failed, progress
        self.runs: dict[str, StoredRun] = {}
        self.measures: dict[str, Measure] = {}
        self.recorded = MeasureCache(store, enabled=not force)
        self.computed = self.cached = 0

    def ensure(self, configs: Mapping[str, dict[str, Any]]) -> None:
        todo = self._recalled({k: c for k, c in configs.items() if k not in self.runs})
        ahead, rest = self._split_ahead(todo)
        for group, task in ((ahead, run_task), (rest, measured_run_task)):
            if group:
                self._run(group, task)

    def _split_ahead(self, todo: dict[str, dict[str, Any]]
                     ) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
        """(the points handed to the workers ahead with the plain task, by the reproduce's
        prefetch or another study's, the rest): the first are taken as they were handed
        (and measured here), so no point is computed twice under two tasks; the rest run with
        the contest's own task, measured in the workers."""
        if self.executor is None or not self.executor.unclaimed():
            return {}, todo
        ahead: dict[str, dict[str, Any]] = {}
        rest: dict[str, dict[str, Any]] = {}
        for k, config in todo.items():
            key = store_key(config_hash(config), self.store.code_version)
            (ahead if self.executor.has_ahead(key, run_task) else rest)[k] = config
        return ahead, rest

    def _run(self, todo: dict[str, dict[str, Any]], task: Task) -> None:
        """Run (or read) ``todo`` with ``task`` and keep each run with its measure: the
        workers' where the task measured it, else read back and measured here."""
        report = run_points(todo, self.store, self.executor, force=self.force,
                            retry_failed=self.retry_failed, progress=self.progress,
                            task=task)
        report.raise_if_lost("contest")
        self.computed += len(report.computed)
        self.cached += len(report.cached)
        tick = PhaseTicker(self.progress, "reading the runs' numbers", len(report.runs))
        measured: dict[str, tuple[StoredRun, Measure]] = {}
        for i, (k, run) in enumerate(report.runs.items()):
            tick(i)
            taken = report.measures.get(k)
            if isinstance(taken, WorkerMeasure) and run.path is not None:
                # measured where it was computed: its file is not read back
                run = MeasuredRun(run.path, run.metadata, recorded_end_time=taken.end_time)
                self.measures[k] = taken.measure
            else:
                self.measures[k] = measure(run)
            self.runs[k] = run
            measured[k] = (run, self.measures[k])
        self.recorded.put(measured)

    def _recalled(self, todo: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        """Take the runs whose measures are recorded for their files as they are now
        (:class:`~repro.studies.contest.measures.MeasureCache`); the configs left to run or
        read. A point a worker was handed ahead, and a failed run to retry, go to the
        runner."""
        if self.force or not todo or not self.recorded:  # nothing recorded: no key to hash
            return todo
        rest: dict[str, dict[str, Any]] = {}
        tick = PhaseTicker(self.progress, "recalling the runs' measures", len(todo))
        for i, (k, config) in enumerate(todo.items()):
            tick(i)
            key = store_key(config_hash(config), self.store.code_version)
            hit = None
            if self.executor is None or not self.executor.has_ahead(key, run_task):
                hit = self.recorded.get(key, config, k)
            if hit is None or (self.retry_failed and hit[1].status == "failed"):
                rest[k] = config
                continue
            self.runs[k], self.measures[k] = hit
            self.cached += 1
        return rest


def run_key(cond: Condition, label: str, realisation: int) -> str:
    """A run's key in the contest: ``<condition>/<label>[.s<i>]``."""
    return f"{cond.name}/{realisation_label(label, realisation)}"


class Points:
    """Configs and points of one contest: a point is a damper at some values in a condition
    on a set of realisations, paired with rigid-body control on the same ones. Configs are
    built once (a config takes milliseconds: parameters, trajectory check, the bounds'
    designs, and every round asks for the earlier rounds' points again)."""

    def __init__(self, spec: ContestSpec, signs: SignMatrices, runner: Runner | None,
                 progress: Callable[[ProgressState], None] | None = None) -> None:
        self.spec, self.signs, self.runner = spec, signs, runner
        self.cache: dict[str, dict[str, Any]] = {}
        self.kinds: dict[str, DamperKind] = {}
        # thousands of configs at ms to tens of ms each (the bounds' designs): the study's
        # progress (``progress``, else the runner's) hears of them
        if progress is None and runner is not None:
            progress = runner.progress
        self.tick = PhaseTicker(progress, "building run configs", 0)

    def kind(self, damper: str) -> DamperKind:
        if damper not in self.kinds:
            self.kinds[damper] = damper_kind(damper)
        return self.kinds[damper]

    def label(self, damper: str, values: Mapping[str, float]) -> str:
        return "none" if damper == "none" else point_label(damper, self.kind(damper), values)

    def configs(self, cond: Condition, damper: str, values: Mapping[str, float],
                realisations: Iterable[int], label: str | None = None
                ) -> dict[str, dict[str, Any]]:
        label = label or self.label(damper, values)
        out = {}
        for i in realisations:
            key = run_key(cond, label, i)
            if key not in self.cache:
                self.tick(len(self.cache))
                self.cache[key] = point_config(self.spec, cond, damper, values, i, self.signs,
                                               label=label)
            out[key] = self.cache[key]
        return out

    def rigid_configs(self, cond: Condition, realisations: Iterable[int]
                      ) -> dict[str, dict[str, Any]]:
        return self.configs(cond, "none", {}, realisations, "none")

    def point(self, cond: Condition, damper: str, values: Mapping[str, float],
              realisations: Sequence[int], label: str | None = None) -> Point:
        """The point's stored runs (``ensure``d before) paired with rigid-body control's."""
        assert self.runner is not None
        label = label or self.label(damper, values)
        keys = list(self.configs(cond, damper, values, realisations, label))
        rigid = [self.runner.measures[k] for k in self.rigid_configs(cond, realisations)]
        return aggregate(cond.name, damper, label, values, realisations,
                         [self.runner.runs[k] for k in keys],
                         [self.runner.measures[k] for k in keys],
                         None if damper == "none" else rigid)

    def rigid(self, cond: Condition, realisations: Sequence[int]) -> Point:
        return self.point(cond, "none", {}, realisations, "none")
