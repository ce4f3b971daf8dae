"""Experiments: files that name runs, and the runs themselves, stored once per configuration.

An experiment file (``experiments/fig7.toml`` ...) inherits the physical parameters and adds an
``[experiment]`` table (figure, title, and the simulated duration with its unit and source) and
``[[runs]]`` (label, damper, gains, optional trajectory and seed; ``damper`` is a registered
name or a user's class, ``"package.module:Class"`` or ``"file.py:Class"`` relative to the
experiment file, see :mod:`repro.control.registry`)::

    inherits = "base.toml"
    [experiment]
    figure = 7
    title = "..."
    trajectory = "T1-fast"
    duration = { value = 8.0, unit = "s", source = "assumed: ..." }
    [[runs]]
    label = "kdp8"
    damper = "pd"
    kdp = 8.0
    kdv = 0.0
    source = "paper Fig. 7 caption"

Data flow: file -> validated :class:`Experiment` -> one plain-dict config per run -> closed-loop
simulation (:func:`repro.loop.execute.execute_run`, which needs nothing but that dict) on any
executor of :mod:`repro.runs.executors` (this process, a local process pool, Dask), the same
runner as the studies' -> one Parquet file per run in the :class:`repro.runs.store.RunStore`,
keyed by the config and the code version: an identical request reuses the stored run.
"""

from __future__ import annotations

import contextlib
import math
import tomllib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from repro.control.registry import (
    DAMPER_GROUPS,
    damper_kind,
    damper_names,
    damper_reads,
    damper_source_sha256,
    is_class_path,
    relative_damper_name,
    resolve_damper_name,
)
from repro.identify.signs import SignMatrices
from repro.model.memo import Memo, params_key
from repro.model.params import (
    BASE_FILE,
    EXPERIMENTS_DIR,
    GROUP_NAMES,
    MAX_DURATION,
    MAX_SEED,
    Params,
    ParamsError,
    check_one_sample,
    load_params,
    read_toml,
)
from repro.runs.executors import Executor, PointsReport, ProgressState, run_points
from repro.runs.store import RunStore, StoredRun

_RUN_KEYS = {"label", "damper", "kdp", "kdv", "trajectory", "seed", "nn_seeds", "source",
             "damper_args"}
#: Most network seeds one run may ask for (each is a run of its own).
MAX_NN_SEEDS = 100
#: Label of the i-th extra network seed of a run labelled ``label`` (i = 1, 2, ...).
SEED_LABEL = "{label}.s{i}"
_EXPERIMENT_KEYS = {"figure", "title", "trajectory", "duration"}


@dataclass(frozen=True)
class RunSpec:
    """One run of an experiment."""

    label: str
    damper: str          # a registered name ("none", "pd" eq. 13, "nn" section III.A ...) or
    #                      a user's "package.module:Class" / "/absolute/file.py:Class"
    kdp: float           # N m/[delta], eq. 13
    kdv: float           # N m s/[delta]
    trajectory: str      # "T1-fast", "T1-slow", "T2", "hold"
    duration: float      # s simulated
    seed: int            # sensor-noise seed
    source: str          # where the run's gains come from
    nn_seed: int | None = None   # the network's seed (nn.seed) if not the parameter set's
    # a user's damper class's keyword arguments ([[runs]] damper_args; part of the run key)
    damper_args: tuple[tuple[str, Any], ...] = ()


@dataclass(frozen=True)
class Experiment:
    name: str
    path: Path
    figure: int
    title: str
    params: Params
    runs: tuple[RunSpec, ...]

    def run(self, label: str) -> RunSpec:
        for r in self.runs:
            if r.label == label:
                return r
        raise KeyError(f"{self.name}: no run labelled {label!r}")


#: The experiments the pipeline declares (``repro reproduce`` runs these, figures 7-10, and
#: no other file that lies in ``experiments/`` unless asked to: issue 23).
PIPELINE_EXPERIMENTS = ("fig7", "fig8", "fig9", "fig10")


def pipeline_experiment_names(every_file: bool = False) -> list[str]:
    """:data:`PIPELINE_EXPERIMENTS`; with ``every_file`` also every other experiment file in
    ``experiments/`` (:func:`experiment_names`)."""
    names = list(PIPELINE_EXPERIMENTS)
    if every_file:
        names += [n for n in experiment_names() if n not in names]
    return names


def experiment_names() -> list[str]:
    """Experiments shipped in ``experiments/`` (every TOML file with an [experiment] table)."""
    names = []
    for path in sorted(EXPERIMENTS_DIR.glob("*.toml")):
        try:
            if "experiment" in tomllib.loads(path.read_text()):
                names.append(path.stem)
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            continue
    return names


def _resolve(name_or_path: str | Path) -> Path:
    """An experiment file: a path if it ends in ``.toml`` or is an existing file, else
    ``experiments/<name>.toml`` (a folder ``./fig7`` does not shadow experiment ``fig7``)."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.is_file():
        return p
    candidate = EXPERIMENTS_DIR / f"{name_or_path}.toml"
    if not candidate.exists():
        known = ", ".join(experiment_names())
        raise ParamsError(f"{name_or_path}: unknown experiment (known: {known})")
    return candidate


def load_experiment(name_or_path: str | Path) -> Experiment:
    """Load and validate an experiment by name (``fig7``) or path; errors are one-line
    :class:`ParamsError` naming the file and the key."""
    path = _resolve(name_or_path)
    # validates the parameter groups, the inheritance chain and the trajectories
    params = load_params(path)
    return experiment_from_tables(path, read_toml(path), params)


def check_file(path: str | Path | None = None) -> Params:
    """Validate a parameter or experiment file whole (``repro params FILE``): its parameters
    (:func:`repro.model.params.load_params`), the trajectories they define (within the arm's
    reach and joint limits) and, if it has them, its ``[experiment]`` and ``[[runs]]`` tables.
    Returns the parameters; a mistake is a one-line :class:`ParamsError`."""
    from repro.loop.trajectories import TRAJECTORY_NAMES, make_trajectory
    from repro.model.sensors import Layout

    path = Path(path) if path is not None else BASE_FILE
    params = load_params(path)
    try:  # collinear or numerically singular sensors: eq. 9's A cannot be inverted
        Layout(params.sensors.sx, params.sensors.sz).check()
    except ParamsError as e:  # a LayoutError, naming sensors.sx, sensors.sz
        raise type(e)(f"{path}: {e}") from None
    for name in TRAJECTORY_NAMES:
        try:
            make_trajectory(params, name)
        except ParamsError as e:
            raise ParamsError(f"{path}: {e}") from None
    data = read_toml(path)
    if "experiment" in data or "runs" in data:
        experiment_from_tables(path, data, params)
    return params


def foreign_dampers(experiment: Experiment) -> list[dict[str, str]]:
    """Every damper of the experiment that is not built in (foreign code, which its runs
    execute, contained: :mod:`repro.control.contain`), once each: the name as the experiment
    file gives it (a file relative to it), where its code is (the file, or the module's file)
    and the sha256 of that file."""
    out: dict[str, dict[str, str]] = {}
    for r in experiment.runs:
        if not is_class_path(r.damper) or r.damper in out:
            continue
        kind = damper_kind(r.damper)
        out[r.damper] = {"damper": relative_damper_name(r.damper, experiment.path.parent),
                         "code": str(kind.source_file) if kind.source_file else "?",
                         "sha256": kind.source_sha256 or "?",
                         "runs": ", ".join(x.label for x in experiment.runs
                                           if x.damper == r.damper)}
    return list(out.values())


def foreign_code_lines(experiment: Experiment) -> list[str]:
    """:func:`foreign_dampers` as lines for the commands (``repro params``, ``repro run``)."""
    return [f"foreign code: {experiment.name}: damper {d['damper']} (runs {d['runs']}) "
            f"executes {d['code']} sha256 {d['sha256']}" for d in foreign_dampers(experiment)]


def experiment_from_tables(path: Path, data: Mapping[str, Any], params: Params) -> Experiment:
    """The :class:`Experiment` of a file's ``[experiment]`` and ``[[runs]]`` tables (``data``,
    the file's own TOML) on its validated ``params``; one-line :class:`ParamsError` naming the
    file and the key on any mistake (``repro params FILE`` runs these checks too)."""
    from repro.loop.trajectories import TRAJECTORY_NAMES

    where = str(path)
    exp = data.get("experiment")
    if not isinstance(exp, dict):
        raise ParamsError(f"{where}: experiment: missing [experiment] table")
    for key in exp:
        if key not in _EXPERIMENT_KEYS:
            raise ParamsError(f"{where}: experiment.{key}: unknown key (known: "
                              f"{', '.join(sorted(_EXPERIMENT_KEYS))})")
    figure = exp.get("figure", 0)
    if isinstance(figure, bool) or not isinstance(figure, int) or not 0 <= figure <= 99:
        raise ParamsError(f"{where}: experiment.figure: expected an integer 0 .. 99")
    title = exp.get("title", path.stem)
    if not isinstance(title, str):
        raise ParamsError(f"{where}: experiment.title: expected a string")
    default_traj = exp.get("trajectory", "T1-fast")
    if default_traj not in TRAJECTORY_NAMES:
        raise ParamsError(f"{where}: experiment.trajectory: unknown trajectory "
                          f"{default_traj!r} (known: {', '.join(TRAJECTORY_NAMES)})")
    duration = _number_with_unit(exp.get("duration"), "s", f"{where}: experiment.duration")
    if duration > MAX_DURATION:
        raise ParamsError(f"{where}: experiment.duration: {duration:g} s is beyond the "
                          f"{MAX_DURATION:g} s a run may simulate "
                          f"(repro.model.params.MAX_DURATION)")
    check_one_sample(duration, params, f"{where}: experiment.duration")
    runs_data = data.get("runs")
    if not isinstance(runs_data, list) or not runs_data:
        raise ParamsError(f"{where}: runs: expected at least one [[runs]] table")
    runs = []
    for i, r in enumerate(runs_data):
        at = f"{where}: runs[{i}]"
        if not isinstance(r, dict):
            raise ParamsError(f"{at}: expected a table")
        for key in r:
            if key not in _RUN_KEYS:
                raise ParamsError(f"{at}.{key}: unknown key (known: "
                                  f"{', '.join(sorted(_RUN_KEYS))})")
        label = r.get("label")
        if not isinstance(label, str) or not label.strip():
            raise ParamsError(f"{at}.label: missing (a non-empty string)")
        damper = r.get("damper", "none")
        if not isinstance(damper, str):
            raise ParamsError(f"{at}.damper: expected a string (known: "
                              f"{', '.join(damper_names())}, or 'package.module:Class' / "
                              f"'file.py:Class')")
        if ":" not in damper and damper not in damper_names():
            raise ParamsError(f"{at}.damper: unknown controller {damper!r} (known: "
                              f"{', '.join(damper_names())}, or 'package.module:Class' / "
                              f"'file.py:Class')")
        # a user's class is loaded and checked now, so a bad path is one line before any run
        damper = resolve_damper_name(damper, path.parent)
        try:
            damper_kind(damper)
        except ValueError as e:
            raise ParamsError(f"{at}.damper: {e}") from None
        traj = r.get("trajectory", default_traj)
        if traj not in TRAJECTORY_NAMES:
            raise ParamsError(f"{at}.trajectory: unknown trajectory {traj!r} "
                              f"(known: {', '.join(TRAJECTORY_NAMES)})")
        gains = []
        for key in ("kdp", "kdv"):
            v = r.get(key, 0.0)
            if (isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)
                    or v < 0):
                raise ParamsError(f"{at}.{key}: expected a finite number >= 0, got {v!r}")
            gains.append(float(v))
        seed = r.get("seed", params.sensors.seed)
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
            raise ParamsError(f"{at}.seed: expected an integer 0 .. {MAX_SEED} (numpy's seed "
                              f"range)")
        source = r.get("source", where)
        if not isinstance(source, str):
            raise ParamsError(f"{at}.source: expected a string")
        spec = RunSpec(label=label, damper=damper, kdp=gains[0], kdv=gains[1],
                       trajectory=traj, duration=duration, seed=seed, source=source,
                       damper_args=_damper_args(r.get("damper_args", {}), damper,
                                                f"{at}.damper_args"))
        runs.append(spec)
        seeds = r.get("nn_seeds", 1)
        if (isinstance(seeds, bool) or not isinstance(seeds, int)
                or not 1 <= seeds <= MAX_NN_SEEDS):
            raise ParamsError(f"{at}.nn_seeds: expected an integer 1 .. {MAX_NN_SEEDS}")
        if seeds > 1 and damper != "nn":
            raise ParamsError(f"{at}.nn_seeds: only an nn run has network seeds")
        # the run itself keeps nn.seed; each extra seed is a run of its own (issue 13: the
        # NN's verdicts come from many seeds, repro.analysis.claims takes their median)
        runs += [replace(spec, label=SEED_LABEL.format(label=label, i=i),
                         nn_seed=params.nn.seed + i) for i in range(1, seeds)]
    labels = [r.label for r in runs]
    if len(set(labels)) != len(labels):
        dup = next(x for x in labels if labels.count(x) > 1)
        raise ParamsError(f"{where}: runs: labels must be unique ({dup!r} repeats)")
    return Experiment(name=path.stem, path=path, figure=figure, title=str(title),
                      params=params, runs=tuple(runs))


def _damper_args(entry: Any, damper: str, at: str) -> tuple[tuple[str, Any], ...]:
    """A ``[[runs]]`` table's ``damper_args``: keyword arguments for a user's damper class
    (finite numbers, booleans or strings), sorted by name; one-line error otherwise."""
    from repro.control.registry import is_class_path

    if not isinstance(entry, dict):
        raise ParamsError(f"{at}: expected a table of keyword arguments")
    if entry and not is_class_path(damper):
        raise ParamsError(f"{at}: only a user's damper class takes keyword arguments "
                          f"(a built-in's numbers are parameters: damper.kdp, nn.k1, ...)")
    from repro.control.damper_worker import BUILD_KEYWORDS
    from repro.control.registry import damper_kind

    takes = damper_kind(damper).keywords if entry else None  # None: any keyword
    out = []
    for key, value in sorted(entry.items()):
        ok = isinstance(value, bool | str) or (isinstance(value, int | float)
                                               and _finite_number(value))
        if not key.isidentifier() or not ok:
            raise ParamsError(f"{at}.{key}: expected a keyword name and a finite number "
                              f"(an integer of at most {MAX_ARG_INT:.3g} in size), a boolean "
                              f"or a string, got {value!r:.40}")
        if key in BUILD_KEYWORDS or (takes is not None and key not in takes):
            listed = ", ".join(sorted(takes or ())) or "none"
            raise ParamsError(f"{at}.{key}: the class of {damper} does not take {key!r} as a "
                              f"damper argument (its constructor's own keywords: {listed})")
        out.append((key, value))
    return tuple(out)


#: Largest integer magnitude in ``damper_args``: 2**53, the last of the integers a float (and
#: a JSON reader that reads numbers as floats, as the run key's readers may) holds exactly.
MAX_ARG_INT = 2**53


def _finite_number(value: int | float) -> bool:
    """A finite float, or an integer float holds exactly (no OverflowError on a huge one)."""
    if isinstance(value, int):
        return abs(value) <= MAX_ARG_INT
    return math.isfinite(value)


def _number_with_unit(entry: Any, unit: str, at: str) -> float:
    if isinstance(entry, dict):
        if entry.get("unit", unit) != unit:
            raise ParamsError(f"{at}: unit {entry.get('unit')!r} is not {unit!r}")
        if not isinstance(entry.get("source", ""), str) or not entry.get("source"):
            raise ParamsError(f"{at}: needs a source")
        entry = entry.get("value")
    if isinstance(entry, bool) or not isinstance(entry, int | float):
        raise ParamsError(f"{at}: expected a positive number of {unit}, got {entry!r:.40}")
    try:
        value = float(entry)
    except OverflowError:  # an integer beyond any float
        value = math.inf
    if not (math.isfinite(value) and value > 0):
        raise ParamsError(f"{at}: expected a finite positive number of {unit}")
    return value


# --------------------------------------------------------------------------------------------
# One run


#: The parameters every run's config sets from its own run (:class:`RunSpec`), whatever the
#: parameter file says: a stage that runs dampers does not read them
#: (:func:`repro.pipeline.reads_of_dampers`).
RUN_SET_ENTRIES = ("damper.kdp", "damper.kdv")


def run_config(experiment: Experiment, run: RunSpec, signs: SignMatrices | None = None,
               damper_budget: float | None = None) -> dict[str, Any]:
    """The plain-dict configuration of a run: everything
    :func:`repro.loop.execute.execute_run` needs, and what the store hashes: the resolved
    parameters with the run's gains and seed (of ``trajectories`` only the entries the run's
    trajectory reads, :func:`repro.loop.trajectories.trajectory_reads`), the run, and the
    design-time numbers its damper takes (``design``: the sign matrix of eq. 14 with its
    provenance, resolved by ``signs``,
    and for a user's damper class the sha256 of the file defining it). A user's damper file
    is named in ``run.damper`` relative to the experiment file (the key's part); where it is
    now, and ``damper_budget`` (s, the contained damper's time budget, default
    :func:`repro.control.contain.damper_budget`), go into ``runtime``, which the key leaves
    out (:data:`repro.runs.store.UNHASHED`)."""
    try:
        return _run_config(experiment, run, signs, damper_budget)
    except ParamsError as e:  # a trajectory or sensor layout of this file's run: name the file
        text, where = str(e), str(experiment.path)
        raise type(e)(text if text.startswith(where) else f"{where}: {text}") from None


def _run_config(experiment: Experiment, run: RunSpec, signs: SignMatrices | None,
                damper_budget: float | None) -> dict[str, Any]:
    from repro.loop.trajectories import trajectory_reads
    from repro.model.sensors import RopeSensors

    changes: dict[str, Any] = {"damper.kdp": run.kdp, "damper.kdv": run.kdv,
                               "sensors.seed": run.seed}
    if run.nn_seed is not None:
        changes["nn.seed"] = run.nn_seed
    params = experiment.params.replace(**changes)
    # the run is keyed by its resolved motion: of the trajectories group only the entries its
    # trajectory reads (a T1 run holds no t2_*; execute.build_run refuses to read the others)
    motion, reads = trajectory_reads(params, run.trajectory)
    # the layout against the estimator (eq. 12 needs the paper's form): one line naming the
    # file before any run, not a failed run per label
    RopeSensors.from_params(params)
    config: dict[str, Any] = {
        "params": {**params.to_dict(), "trajectories": reads},
        "run": {"label": run.label,
                "damper": relative_damper_name(run.damper, experiment.path.parent),
                "kdp": run.kdp, "kdv": run.kdv,
                "trajectory": run.trajectory, "duration": run.duration, "seed": run.seed,
                "motion_time": float(motion.motion_time)}}
    if run.damper_args:  # only then: the other runs' configs (and keys) stay as they were
        config["run"]["damper_args"] = dict(run.damper_args)
    kind = damper_kind(run.damper)
    if kind.uses_sign_matrix:
        config["design"] = (signs if signs is not None else SignMatrices()).resolve(params)
    source_sha = damper_source_sha256(run.damper)
    if source_sha is not None:
        # the user's damper code is part of the key: an edited damper file is recomputed
        config.setdefault("design", {})["damper_source_sha256"] = source_sha
    if is_class_path(run.damper):
        config["runtime"] = {"damper": run.damper}
        if damper_budget is not None:
            config["runtime"]["damper_budget"] = float(damper_budget)
    if kind.design:
        config.setdefault("design", {}).update(resolve_designs(params, kind.design,
                                                               run.trajectory))
    # and of the dampers' groups only the entries its damper reads (none for rigid-body
    # control; every one for a user's class), recorded as it is built from the design above
    design = config.get("design", {})
    signs_used = None if "sign_matrix" not in design else np.array(design["sign_matrix"])
    config["params"] = {**{g: v for g, v in config["params"].items() if g not in DAMPER_GROUPS},
                        **damper_reads(params, run.damper, signs_used, design)}
    return config


#: The seeds a design-time resolution never reads (the noise's and the network's: the designs
#: use the noise's size, never its draws), set to 0 before a design so that one design, cached
#: by its parameters' content, serves every realisation of a point.
DESIGN_FREE_SEEDS = {"sensors.seed": 0, "nn.seed": 0}


#: Designs by their inputs (every group of the parameters with :data:`DESIGN_FREE_SEEDS`, the
#: keys, the trajectory): the realisations of a point, and a point read again on held-out
#: realisations, share one design (a discrete Riccati pair takes about 50 ms; a contest makes
#: thousands of configs of a few hundred designs).
_DESIGNS = Memo("runs.designs", size=256)
#: The folder designs are also kept in across processes (:func:`designs_kept_in`), or None.
_DESIGN_DIR: list[Path | None] = [None]


@contextlib.contextmanager
def designs_kept_in(folder: str | Path | None) -> Iterator[None]:
    """Within the block, keep every design :func:`resolve_designs` makes in ``folder`` too (a
    study's store's ``.designs``), one pickle per design named by the hash of its inputs and
    of the package's code, so that a study resumed in a new process (a reproduce killed and
    run again) designs nothing twice; None: in memory only."""
    before = _DESIGN_DIR[0]
    _DESIGN_DIR[0] = Path(folder) if folder is not None else None
    try:
        yield
    finally:
        _DESIGN_DIR[0] = before


def _kept_design(key: tuple, build: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """The design of ``key`` from the design folder, or built (and kept there)."""
    import hashlib
    import pickle

    from repro.fileio import atomic_write_bytes
    from repro.provenance import source_version

    folder = _DESIGN_DIR[0]
    if folder is None:
        return build()
    digest = hashlib.sha256(pickle.dumps((key, source_version()), 5)).hexdigest()[:32]
    path = folder / f"{digest}.pkl"
    try:
        return pickle.loads(path.read_bytes())
    except (OSError, pickle.UnpicklingError, EOFError, ValueError):
        pass  # not kept yet (or cut short by a kill): designed now
    design = build()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, pickle.dumps(design, 5))
    except OSError:
        pass  # a read-only or full store: kept in memory only
    return design


def resolve_designs(params: Params, keys: tuple[str, ...],
                    trajectory: str | None = None) -> dict[str, Any]:
    """The run config's ``design`` entries of ``keys`` (``lqr_gain``, ``lqg_controller``,
    ``sof_gain``) for ``params``, designed on ``params`` with :data:`DESIGN_FREE_SEEDS`; the
    same-information designs' models hold the excitation of the run's ``trajectory``
    (:func:`repro.identify.lqg_design.motion_excitation`). Each caller gets its own copy (a
    config is the caller's to change)."""
    import copy

    params = params.replace(**DESIGN_FREE_SEEDS)
    key = (tuple(keys), trajectory, params_key(params, *GROUP_NAMES))
    return copy.deepcopy(_DESIGNS.get(key, lambda: _kept_design(
        key, lambda: _designs(params, keys, trajectory))))


def _designs(params: Params, keys: tuple[str, ...], trajectory: str | None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if "lqr_gain" in keys:
        from repro.identify.lqr_design import resolve_lqr

        out.update(resolve_lqr(params))
    if "lqg_controller" in keys:
        from repro.identify.lqg_design import resolve_lqg

        out.update(resolve_lqg(params, trajectory))
    if "sof_gain" in keys:
        from repro.identify.sof_design import resolve_sof

        out.update(resolve_sof(params, trajectory))
    return out


# --------------------------------------------------------------------------------------------
# Many runs


def stored_signs(store: RunStore) -> SignMatrices:
    """The sign matrices of a store's runs, identified once and kept in ``<root>/signs/``."""
    return SignMatrices(store.root / "signs")


def experiment_configs(experiment: Experiment, signs: SignMatrices | None = None,
                       damper_budget: float | None = None) -> dict[str, dict[str, Any]]:
    """The run configs of an experiment by label (``signs``: resolves the sign matrix; a
    fresh in-memory one by default; ``damper_budget``: :func:`run_config`)."""
    signs = signs if signs is not None else SignMatrices()
    return {r.label: run_config(experiment, r, signs, damper_budget) for r in experiment.runs}


def experiments_configs(experiments: Sequence[Experiment], signs: SignMatrices,
                        damper_budget: float | None = None) -> dict[str, dict[str, Any]]:
    """The run configs of several experiments, labelled ``<experiment>/<label>``."""
    return {f"{e.name}/{label}": config for e in experiments
            for label, config in experiment_configs(e, signs, damper_budget).items()}


def run_experiments(experiments: Sequence[Experiment], store: RunStore | None = None,
                    executor: Executor | None = None, *, force: bool = False,
                    retry_failed: bool = False,
                    progress: Callable[[ProgressState], None] | None = None,
                    damper_budget: float | None = None) -> PointsReport:
    """Compute what is not stored of the experiments' runs on ``executor`` (serial by default;
    a local process pool or Dask: :func:`repro.runs.executors.make_executor`), storing each as
    it completes. The report's runs are labelled ``<experiment>/<label>``. ``damper_budget``:
    s a user's damper may take in each run (:mod:`repro.control.contain`)."""
    store = store if store is not None else RunStore()
    configs = experiments_configs(experiments, stored_signs(store), damper_budget)
    report = run_points(configs, store, executor,
                        force=force, retry_failed=retry_failed, progress=progress)
    report.raise_if_lost("experiment")
    return report


def run_experiment(experiment: Experiment, store: RunStore | None = None,
                   executor: Executor | None = None, *, force: bool = False,
                   retry_failed: bool = False,
                   progress: Callable[[ProgressState], None] | None = None,
                   damper_budget: float | None = None) -> dict[str, StoredRun]:
    """Run what is missing of one experiment (:func:`run_experiments`); its stored runs by
    label."""
    report = run_experiments([experiment], store, executor, force=force,
                             retry_failed=retry_failed, progress=progress,
                             damper_budget=damper_budget)
    prefix = f"{experiment.name}/"
    return {name[len(prefix):]: run for name, run in report.runs.items()}


def experiment_runs(experiment: Experiment, store: RunStore) -> dict[str, StoredRun]:
    """The stored runs (data and metadata) of an experiment, by label (raises if missing)."""
    out = {}
    for label, config in experiment_configs(experiment, stored_signs(store)).items():
        stored = store.get(config)
        if stored is None:
            raise LookupError(f"{experiment.name}: run {label!r} is not stored; run "
                              f"'repro run {experiment.name}' first")
        out[label] = stored
    return out


def experiments_runs(names: Iterable[str], store: RunStore
                     ) -> dict[str, dict[str, StoredRun]]:
    """The stored runs of the named experiments, ``{experiment: {label: run}}``; raises
    ``LookupError`` if a run is not stored (never simulates)."""
    return {name: experiment_runs(load_experiment(name), store)
            for name in dict.fromkeys(names)}


def experiment_frames(experiment: Experiment, store: RunStore) -> dict[str, pd.DataFrame]:
    """The stored data of every run of an experiment (raises if a run is missing)."""
    return {label: run.to_pandas() for label, run in experiment_runs(experiment, store).items()}
