"""The whole reproduction as one library call, :func:`reproduce` (what ``repro reproduce`` and
``make reproduce`` run), walking a declared table of stages, :data:`STAGES`: the sign
identification, the sensor-placement study, the platform's modes from the sensors and the
shapers (``repro resonance``), every experiment, the excitation study, the paper's claims, the
PD gain sweep, the robustness Monte Carlo, the contest between dampers, the units study of the
PD gains (the sensitivity map on request), Figs. 6-10, the animation and REPORT.md. ``repro
status`` walks the same table without computing (``dry_run``).

A :class:`Stage` names what it reads and writes: its own files, the parameters it reads
(``reads``: e.g. every group but ``trajectories`` and, of that group, only the entries the
motions it runs read, :func:`repro.loop.trajectories.trajectory_reads`), the experiments'
stored runs it reads (their keys), the stages it waits for (``needs``), its outputs and the
function that writes them. Its outputs are reused while a stamp ``<data_dir>/<name>.key``
records the hash of those inputs and the package's code (:func:`stage_inputs`) and the
outputs hold the bytes recorded; ``force`` recomputes everything. So an edit of one number
reruns the stages that read it: ``trajectories.t2_radius`` the T2 runs (the others are stored
under unchanged keys, :func:`repro.runs.experiment.run_config`), the studies that run T2 and
what reads them (the figures, the claims, the report), not the T1-only studies.

The walk: before each stage's turn, every stage whose ``needs`` are done is decided (current
or stale); a stale stage that prints and simulates nothing (``side``) starts then as the
executor's side job, and a stale stage's points known up front (``prefetch``) are handed to
the executor's workers then, so that they compute later studies' points while this process
writes the earlier ones' tables. Adding a stage is one entry of :data:`STAGES`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from repro.model.params import BASE_FILE, EXPERIMENTS_DIR, Params, load_params
from repro.provenance import source_version
from repro.runs.executors import Executor, ProgressState, SerialExecutor
from repro.runs.store import RunStore
from repro.studies.cache import StudyRecord

Echo = Callable[[str], None]
Progress = Callable[[str], Callable[[ProgressState], None] | None]


@dataclass
class Reproduction:
    """What :func:`reproduce` did: the files it wrote, the studies it reused, the claims."""

    written: list[Path] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    claims_passed: int = 0
    claims_total: int = 0
    timings: dict[str, float] = field(default_factory=dict)  # s, wall time of each study run
    stale: dict[str, str] = field(default_factory=dict)  # dry run: stale stage -> why
    rerun: list[str] = field(default_factory=list)  # the stages run (not reused)
    restored: list[str] = field(default_factory=list)  # reused from the stages' archive
    runs_computed: int = 0  # the experiments' runs computed (not stored before)
    warnings: list[str] = field(default_factory=list)  # design rules no longer met


def study_inputs(name: str, params: Params | Mapping[str, Any],
                 files: Sequence[Path] = ()) -> dict[str, Any]:
    """What a study's outputs depend on: the parameters it reads (a :class:`Params`: all of
    them; or a mapping, e.g. :func:`reads_of_motions`), the contents of ``files``
    (the study's own file, the claims file, ...) and every source file of the package (a
    study's own code decides its tables as much as the simulation's does)."""
    import hashlib

    def digest(path: Path) -> str:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()

    values = params.to_dict() if isinstance(params, Params) else dict(params)
    return {"study": name, "params": values,
            "files": {Path(f).name: digest(f) for f in files}, "code": source_version()}


# --------------------------------------------------------------------------------------------
# What a stage reads of the parameters


def plant_reads(params: Params) -> dict[str, Any]:
    """The groups every simulation reads whole: all but ``trajectories`` and the dampers'
    (:data:`repro.control.registry.DAMPER_GROUPS`), whose entries a stage reads as far as its
    motions (:func:`reads_of_motions`) and its dampers (:func:`reads_of_dampers`) do."""
    from repro.control.registry import DAMPER_GROUPS

    return {g: v for g, v in params.to_dict().items()
            if g != "trajectories" and g not in DAMPER_GROUPS}


def reads_of_dampers(params: Params, dampers: Sequence[str]) -> dict[str, Any]:
    """The entries of the dampers' groups a stage that runs ``dampers`` (names) reads: every
    entry of each built-in damper's :attr:`repro.control.registry.DamperKind.groups` (a
    user's class: all of them) but those every run sets itself
    (:data:`repro.runs.experiment.RUN_SET_ENTRIES`), under ``"dampers"``."""
    from repro.control.registry import DAMPER_GROUPS, DAMPERS
    from repro.runs.experiment import RUN_SET_ENTRIES

    full = params.to_dict()
    groups = sorted({g for d in dampers
                     for g in (DAMPERS[d].groups if d in DAMPERS else DAMPER_GROUPS)})
    return {"dampers": {g: {k: v for k, v in full[g].items()
                            if f"{g}.{k}" not in RUN_SET_ENTRIES} for g in groups}}


_READS: dict[str, dict[str, Any]] = {}  # trajectory_reads' records by their inputs' text


def motion_reads(params: Params, name: str) -> dict[str, Any]:
    """The ``trajectories`` entries motion ``name`` reads on ``params`` with their values
    (:func:`repro.loop.trajectories.trajectory_reads`; memoised on the group, the arm and
    the name: a stage's decision builds each motion once)."""
    from repro.loop.trajectories import trajectory_reads

    full = params.to_dict()
    memo = json.dumps([name, full["trajectories"], full["arm"]], sort_keys=True)
    if memo not in _READS:
        _READS[memo] = trajectory_reads(params, name)[1]
    return _READS[memo]


def reads_of_motions(params: Params, motions: Sequence[tuple[Params, str]]
                     ) -> dict[str, Any]:
    """A stage's parameter inputs when it runs ``motions`` ((parameters, trajectory name)
    pairs, e.g. a contest condition's overrides): :func:`plant_reads`, and the distinct
    records of what each motion reads of ``trajectories`` (so an entry no motion reads leaves
    the stage up to date)."""
    records = {json.dumps({"trajectory": name, "reads": motion_reads(p, name)},
                          sort_keys=True) for p, name in motions}
    return {**plant_reads(params),
            "trajectories": [json.loads(r) for r in sorted(records)]}


# --------------------------------------------------------------------------------------------
# The stages


@dataclass
class Context:
    """What the stages of one :func:`reproduce` share: where things go, the executor and the
    store, the parameters, the options, the experiments and what earlier stages found."""

    data_dir: Path
    fig_dir: Path
    report: Path
    executor: Executor
    store: RunStore
    params: Params
    force: bool
    retry_failed: bool
    progress: Progress
    dry_run: bool
    sensitivity: bool
    experiments: list[Any]  # repro.runs.experiment.Experiment
    stored: dict[str, list[str]] = field(default_factory=dict)  # experiment -> label=key
    stamps: dict[str, str] = field(default_factory=dict)  # stage -> stamp fingerprint
    facts: dict[str, dict[str, Any]] = field(default_factory=dict)  # stage -> its facts
    out: Reproduction = field(default_factory=Reproduction)

    def signs(self) -> Any:
        """The store's sign matrices (repro.identify.signs.SignMatrices)."""
        from repro.runs.experiment import stored_signs

        return stored_signs(self.store)


@dataclass(frozen=True)
class Prefetch:
    """Points of a stale stage handed to the executor ahead of its turn: ``configs(ctx)``
    once every stage of ``after`` is done (``with_force``: also with ``--force``; ``say``:
    the line printed, with ``{n}`` the points handed; None: counted with the first batch)."""

    configs: Callable[[Context], Mapping[str, dict[str, Any]] | int]
    after: tuple[str, ...] = ()
    with_force: bool = True
    say: str | None = None


def _none(ctx: Context) -> list[Path]:
    return []


def _no_run(ctx: Context, say: Echo) -> list[Path]:
    return []


def _no_reads(ctx: Context) -> dict[str, Any]:
    return {}


def _all_reads(ctx: Context) -> dict[str, Any]:
    return ctx.params.to_dict()


@dataclass(frozen=True)
class Stage:
    """One stage of the pipeline: its stamp's name, title, the function writing its outputs
    (``run(ctx, echo)`` -> files written), its own files (their bytes are inputs), the files
    it must find to be current (``outputs``), the parameters it reads (``reads``), the
    experiments whose stored runs it reads (``runs``: names, ``"*"`` all; their keys are
    inputs), the stages decided and done before it is decided (``needs``; ``"*"``: every
    earlier stage, whose stamps become inputs), whether it runs beside the others (``side``:
    prints and simulates nothing), its points handed ahead (``prefetch``), the facts recorded
    with its stamp (``facts``), when it is part of the pipeline (``enabled``), what it does
    after its turn (``after``) and, for a side stage, its work as a picklable job (``job``).
    ``kind = "runs"``: the experiments' runs (no stamp: the store decides per run)."""

    name: str
    title: str
    run: Callable[[Context, Echo], list[Path]]
    files: Callable[[Context], Sequence[Path]] = _none
    outputs: Callable[[Context], Sequence[Path]] = _none
    reads: Callable[[Context], dict[str, Any]] = _all_reads
    runs: tuple[str, ...] = ()
    needs: tuple[str, ...] = ()
    side: bool = False
    prefetch: tuple[Prefetch, ...] = ()
    facts: Callable[[Context], dict[str, Any]] | None = None
    enabled: Callable[[Context], bool] = lambda ctx: True
    kind: str = "study"
    after: Callable[[Context, dict[str, Any], Echo], None] | None = None
    # a side stage's work as a module-level function and its picklable arguments (what a
    # pool's worker runs); None: ``run`` in this process at the stage's turn
    job: Callable[[Context], tuple[Callable[..., list[Path]], tuple[Any, ...]]] | None = None


def _call(job: tuple[Callable[..., list[Path]], tuple[Any, ...]]) -> list[Path]:
    fn, args = job
    return fn(*args)


def stage_inputs(stage: Stage, ctx: Context) -> dict[str, Any]:
    """What a stage's stamp is matched on: :func:`study_inputs` of what it reads, the keys of
    the stored runs it reads and, for a stage that needs every earlier one (the report), their
    stamps, where it links to and the environment it records."""
    inputs = study_inputs(stage.name, stage.reads(ctx), stage.files(ctx))
    if stage.runs:
        names = ctx.stored if "*" in stage.runs else {n: ctx.stored.get(n, [])
                                                      for n in stage.runs}
        inputs["runs"] = sorted(f"{n}/{entry}" for n, keys in names.items() for entry in keys)
    if "*" in stage.needs:
        from repro.report import environment

        inputs["studies"] = dict(sorted(ctx.stamps.items()))
        # where it links to, as its links name it: the figures from the report's folder,
        # and where the report is from the store (a moved project keeps its report)
        inputs["paths"] = [_relative(ctx.report, ctx.data_dir),
                           _relative(ctx.fig_dir, ctx.report.parent)]
        inputs["environment"] = environment()
    return inputs


def _relative(path: Path, start: Path) -> str:
    """``path`` relative to ``start`` (POSIX), both resolved."""
    import os

    return Path(os.path.relpath(Path(path).resolve(), Path(start).resolve())).as_posix()


def _write_report(report: str | Path, store: RunStore, fig_dir: Path) -> Path:
    from repro.report import write_report

    return write_report(report, store, fig_dir)


def plant_text(params: Params) -> str:
    """The plant's headline numbers (:func:`repro.model.plant.describe_plant`) in lines."""
    from repro.model.plant import describe_plant

    d = describe_plant(params)
    lines = [
        f"total mass on the springs   {d.total_mass:.2f} kg",
        f"static deflection at rest   gamma {d.static_delta[0] * 1e3:.4f} mm, "
        f"alpha {d.static_delta[1] * 1e3:.4f} mrad, beta {d.static_delta[2] * 1e3:.4f} mrad",
        f"  -m g / K_gamma            {d.analytic_sag * 1e3:.4f} mm",
        "natural frequencies (arm locked at rest): "
        + ", ".join(f"{f:.3f} Hz" for f in d.frequencies)
        + " (the motors' armature does not enter: locked rotors turn with their links)",
        "  arm held by its servo (eq. 2, Kp; linearised, undamped): "
        + ", ".join(f"{f:.3f} Hz" for f in d.servo_frequencies)
        + " with the motors' armature, "
        + ", ".join(f"{f:.3f} Hz" for f in d.servo_frequencies_rigid) + " without",
        "damping coefficients        gamma {:.1f} N s/m, alpha {:.1f} N m s/rad, "
        "beta {:.1f} N m s/rad".format(*d.damping),
        "motors at the link side     joint  armature Jm G^2  viscous B G^2  Coulomb Tc|G|  zone"]
    for j in range(6):
        lines.append(f"                            {j + 1:5d}  "
                     f"{d.motors['armature'][j]:8.4f} kg m^2  "
                     f"{d.motors['viscous'][j]:7.3f} N m s/rad  "
                     f"{d.motors['coulomb'][j]:7.3f} N m  {d.motors['zone'][j]:.4f} rad/s")
    return "\n".join(lines)


#: File stem (under the figures) of Fig. 8's animation, its MP4 and its poster PNG.
ANIMATION = "animation-fig8"


def _figures(params: Params, store: RunStore, fig_dir: Path) -> list[Path]:
    """Figs. 6-10 (Fig. 6 from the parameters, 7-10 from the experiments' stored runs)."""
    from repro.figures.fig6 import draw_fig6
    from repro.figures.results import draw_all

    return draw_fig6(params, fig_dir) + draw_all(store, fig_dir)


def _animation(store: RunStore, fig_dir: Path) -> list[Path]:
    """Fig. 8's NN and undamped runs animated side by side (``repro animate fig8:nn
    fig8:kd0``): MP4 (GIF without ffmpeg) and a poster frame for the report."""
    from repro.figures.animate import render_animation
    from repro.runs.experiment import experiment_runs, load_experiment

    runs = experiment_runs(load_experiment("fig8"), store)
    result = render_animation([runs["nn"].with_label("fig8:nn"),
                               runs["kd0"].with_label("fig8:kd0")], fig_dir / f"{ANIMATION}.mp4")
    return [*result.videos.values(), *([result.poster] if result.poster else [])]


def _sign_study(params: Params, store: RunStore, data_dir: Path, fig_dir: Path,
                echo: Echo) -> list[Path]:
    from repro.figures.signs import plot_sign_identification
    from repro.fileio import atomic_write_text
    from repro.identify.signs import compare_with_paper, identify_signs
    from repro.runs.experiment import stored_signs

    ident = identify_signs(params)
    # the experiments resolve their sign matrix from the store's signs/: keep this one there
    stored_signs(store).remember(params, ident)
    rows = compare_with_paper(ident.used, params.damper.paper_sign_matrix)
    echo(f"{sum(r['agree'] for r in rows)} of {len(rows)} entries agree with eq. 15")
    return [atomic_write_text(data_dir / "sign_matrix.json", ident.to_json()),
            plot_sign_identification(ident, fig_dir / "sign_identification.png")]


def _placement_study(params: Params, data_dir: Path, fig_dir: Path) -> list[Path]:
    from repro.figures.placement import FIGURE_NAME, plot_placement
    from repro.studies.placement import placement_study, write_study

    result = placement_study(params)
    return [*write_study(result, data_dir), plot_placement(result.table, fig_dir / FIGURE_NAME)]


def _sweep_study(store: RunStore, executor: Executor, force: bool, progress: Progress,
                 data_dir: Path, fig_dir: Path, echo: Echo) -> list[Path]:
    from repro.figures.sweep_maps import draw_sweep_maps
    from repro.studies.sweep import pd_gain_sweep, summary_lines, write_sweep_tables

    study = pd_gain_sweep(store=store, executor=executor, force=force,
                          progress=progress("sweep"))
    for line in summary_lines(study):
        echo(line)
    return (write_sweep_tables(study, data_dir)
            + draw_sweep_maps(list(study.results.values()), fig_dir))


def _montecarlo_study(store: RunStore, executor: Executor, force: bool, progress: Progress,
                      data_dir: Path, fig_dir: Path, echo: Echo) -> list[Path]:
    from repro.figures.montecarlo import draw_montecarlo
    from repro.studies.montecarlo import run_montecarlo, summary_lines, write_montecarlo_tables

    result = run_montecarlo(store=store, executor=executor, force=force,
                            progress=progress("montecarlo"),
                            sweep_progress=progress("sweep (for the best PD gains)"))
    for line in summary_lines(result):
        echo(line)
    return write_montecarlo_tables(result, data_dir) + draw_montecarlo(result, fig_dir)


def _sensitivity_study(store: RunStore, executor: Executor, force: bool, progress: Progress,
                       data_dir: Path, fig_dir: Path, echo: Echo) -> list[Path]:
    from repro.figures.sensitivity import draw_sensitivity
    from repro.studies.sensitivity import run_sensitivity, write_sensitivity_tables

    result = run_sensitivity(store=store, executor=executor, force=force,
                             progress=progress("sensitivity"))
    for line in result.summary:
        echo(line)
    return write_sensitivity_tables(result, data_dir) + draw_sensitivity(result, fig_dir)


def _contest_study(store: RunStore, executor: Executor, force: bool, progress: Progress,
                   data_dir: Path, fig_dir: Path, echo: Echo) -> list[Path]:
    from repro.figures.contest import draw_contest, draw_motions
    from repro.studies.contest import (
        convergence_lines,
        points_table,
        run_contest,
        summary_lines,
        write_contest_tables,
    )

    result = run_contest(store=store, executor=executor, force=force,
                         progress=progress("contest"), echo=echo)
    _now(echo)(f"{result.computed} runs computed, {result.cached} stored before")
    for line in summary_lines(result.readings, result.transfer, result.claims,
                              result.motions):
        echo(line)
    for line in convergence_lines(result.convergence):
        echo(line)
    return (write_contest_tables(result, data_dir)
            + draw_contest(points_table(result), result.spec.budgets, fig_dir)
            + draw_motions(result.motions, fig_dir))


def _units_study(store: RunStore, executor: Executor, force: bool, progress: Progress,
                 data_dir: Path, fig_dir: Path, echo: Echo) -> list[Path]:
    from repro.figures.units import draw_units_study
    from repro.studies.units import summary_lines, units_study, write_units_table

    result = units_study(store=store, executor=executor, force=force,
                         progress=progress("units"))
    *answer, counts = summary_lines(result)
    for line in answer:
        echo(line)
    _now(echo)(counts)
    return [write_units_table(result, data_dir), *draw_units_study(result, fig_dir)]


def _resonance_study(store: RunStore, executor: Executor, force: bool, progress: Progress,
                     data_dir: Path, fig_dir: Path, echo: Echo) -> list[Path]:
    """``repro resonance``: the modes identified from the sensors against the model's at T1's
    and T2's poses, the shapers designed from them; a ``warning:`` line where base.toml's
    shaper design numbers differ from the identification beyond the study file's tolerances.
    Computed in this process (its pulses are its own short simulations, not stored runs)."""
    from repro.figures.shapers import draw_shapers
    from repro.studies.resonance import resonance_lines, run_resonance, write_resonance_tables

    result = run_resonance()
    for line in resonance_lines(result):
        echo(line)
    return [*write_resonance_tables(result, data_dir), *draw_shapers(result, fig_dir)]


def _now(echo: Echo) -> Echo:
    """Where a stage prints a line about this invocation only (how many runs it computed): to
    the console, not into its stamp's record, so a reused or restored stage never replays it."""
    return getattr(echo, "now", echo)


def _excitation_study(store: RunStore, executor: Executor, force: bool, progress: Progress,
                      data_dir: Path, fig_dir: Path, echo: Echo) -> list[Path]:
    from repro.figures.excitation import draw_excitation
    from repro.studies.excitation import excitation_lines, run_excitation, write_excitation_table

    study = run_excitation(store=store, executor=executor, force=force,
                           progress=progress("excitation"))
    for line in excitation_lines(study):
        echo(line)
    return [write_excitation_table(study, data_dir), *draw_excitation(study, fig_dir)]


# --------------------------------------------------------------------------------------------
# The walk


@dataclass
class _Decision:
    """A stage's decision: its stamp, inputs, expected outputs and the stamp's record if it is
    current (None: the stage runs); a dry run's reason; the side job's result when started."""

    stamp: Path
    inputs: dict[str, Any]
    outputs: list[Path]
    record: StudyRecord | None
    reason: str | None = None
    job: Callable[[], list[Path]] | None = None
    restored: bool = False  # the record's outputs put back from the stage's archive


def reproduce(data_dir: str | Path = "data", fig_dir: str | Path = "figures",
              report: str | Path | None = None, executor: Executor | None = None, *,
              force: bool = False, retry_failed: bool = False, sensitivity: bool = False,
              echo: Echo = print,
              progress: Progress | None = None,
              every_experiment_file: bool = False, dry_run: bool = False,
              stages: Sequence[Stage] | None = None,
              experiments: Sequence[str | Path] | None = None,
              params_file: str | Path | None = None) -> Reproduction:
    """Walk the stages (:data:`STAGES`, or ``stages``) as the module docstring says; print
    what happens through ``echo``; ``progress(label)`` gives the progress callback of a batch
    of runs (None: silent); ``retry_failed`` recomputes the experiments' runs stored as
    failed; the experiments run are the declared ones (``PIPELINE_EXPERIMENTS``), with
    ``every_experiment_file`` also any other experiment file in ``experiments/`` (or
    ``experiments``: names or paths); ``report``: default REPORT.md, or beside another
    ``data_dir`` (:func:`repro.places.report_for`); ``params_file``: the parameters the stages read
    (default ``experiments/base.toml``). ``dry_run`` (``repro status``): compute nothing and
    write nothing, say for each stage whether it is up to date and why not
    (``Reproduction.stale``), and how many of the experiments' runs are stored."""
    from repro.runs.experiment import load_experiment, pipeline_experiment_names

    table = list(STAGES if stages is None else stages)
    names = (list(experiments) if experiments is not None
             else pipeline_experiment_names(every_experiment_file))
    params = load_params(params_file)
    if report is None:
        from repro.places import report_for

        report = report_for(Path(data_dir))
    ctx = Context(data_dir=Path(data_dir), fig_dir=Path(fig_dir), report=Path(report),
                  executor=executor if executor is not None else SerialExecutor(),
                  store=RunStore(data_dir), params=params, force=force,
                  retry_failed=retry_failed, progress=progress or (lambda label: None),
                  dry_run=dry_run, sensitivity=sensitivity,
                  experiments=[load_experiment(n) for n in names])
    out = ctx.out
    for line in design_warnings(params):
        out.warnings.append(line)
        echo(line)
    if not dry_run and stages is None:
        echo("== plant ==")
        echo(plant_text(params))
    table = [st for st in table if st.enabled(ctx)]
    decided: dict[str, _Decision | None] = {}  # None: a runs stage (no stamp)
    done: list[str] = []
    handed: set[tuple[str, int]] = set()
    ahead = [0]  # points handed with no line of their own, printed at the next turn

    def finished(names: Sequence[str]) -> bool:  # a stage not in the table counts as done
        return all(n in done or n not in {x.name for x in table} for n in names)

    def ready(st: Stage, i: int) -> bool:
        return finished([x.name for x in table[:i]] if "*" in st.needs else st.needs)

    def advance() -> None:
        for i, st in enumerate(table):
            if st.name not in decided and ready(st, i):
                decided[st.name] = None if st.kind == "runs" else decide(st)
                d = decided[st.name]
                if (d is not None and d.record is None and st.side and st.job is not None
                        and not dry_run):
                    fn, args = st.job(ctx)
                    d.job = ctx.executor.side_job(fn, *args).result
            if dry_run or st.name not in decided or not ctx.executor.prefetches:
                continue
            d = decided[st.name]
            if d is not None and d.record is not None:
                continue  # current: its points are not asked for
            for k, pf in enumerate(st.prefetch):
                if ((st.name, k) in handed or not finished(pf.after)
                        or (force and not pf.with_force)):
                    continue
                handed.add((st.name, k))
                n = _hand(pf.configs(ctx), ctx)
                if pf.say is None:
                    ahead[0] += n
                elif n:
                    echo(pf.say.format(n=n))

    def decide(st: Stage) -> _Decision:
        from repro.studies.cache import (
            archived_record,
            current_record,
            read_record,
            restore_outputs,
            stale_reason,
        )

        inputs = stage_inputs(st, ctx)
        stamp = ctx.data_dir / f"{st.name}.key"
        outputs = list(st.outputs(ctx))
        if dry_run:  # the same decision, in words, with no warning
            why = stale_reason(stamp, inputs, outputs)
            if why is None:
                return _Decision(stamp, inputs, outputs, read_record(stamp))
            kept = archived_record(stamp, inputs)  # an edit reverted: restored, not rerun
            return _Decision(stamp, inputs, outputs, kept, why, restored=kept is not None)
        if force:
            return _Decision(stamp, inputs, outputs, None)
        record = current_record(stamp, inputs, outputs)
        if record is not None:
            return _Decision(stamp, inputs, outputs, record)
        record = restore_outputs(stamp, inputs)
        if record is not None and not all(Path(p).exists() for p in outputs):
            record = None  # an archive of another layout: the stage runs
        return _Decision(stamp, inputs, outputs, record, restored=record is not None)

    for st in table:
        advance()
        if st.kind == "runs":
            _runs_turn(st, ctx, echo, ahead, "sign_matrix" in out.stale)
        else:
            d = decided[st.name]
            assert d is not None, st.name
            ctx.facts[st.name] = _study_turn(st, d, ctx, echo)
            if st.after is not None:
                st.after(ctx, ctx.facts[st.name], echo)
        done.append(st.name)
    unclaimed = 0 if dry_run else ctx.executor.unclaimed()
    if unclaimed:  # a prefetched config that no study asked for: computed for nothing
        echo(f"warning: {unclaimed} points handed to the workers ahead were not asked for by "
             f"any study")
    return out


def _differing_outputs(d: _Decision) -> list[str]:
    """The outputs of a restorable stage whose files there now (if any) differ from the kept
    version's: what reproduce will put back."""
    from repro.studies.cache import file_digest

    assert d.record is not None
    out = []
    for path in d.record.outputs:
        try:
            same = file_digest(path) == d.record.digests[path]
        except OSError:
            same = False
        if not same:
            out.append(path)
    return out


def _hand(configs: Mapping[str, dict[str, Any]] | int, ctx: Context) -> int:
    """Hand the missing points of ``configs`` to the executor ahead (an int: already handed,
    that many); how many were handed."""
    if isinstance(configs, int):
        return configs
    from repro.runs.executors import prefetch_points

    return prefetch_points(configs, ctx.store, ctx.executor, force=ctx.force)


def _study_turn(st: Stage, d: _Decision, ctx: Context, echo: Echo) -> dict[str, Any]:
    """A stamped stage's turn: run it unless its stamp is current (then print what it
    printed); the dry run says which. Returns the stage's facts (recorded with the stamp)."""
    from repro.studies.cache import archive_outputs, mark_current

    out = ctx.out
    if ctx.dry_run:
        if d.record is not None and d.restored:
            # not up to date: the files there now are another version's
            differ = _differing_outputs(d)
            echo(f"restore     {st.title}: its outputs of these inputs are kept from an "
                 f"earlier run; reproduce puts them back"
                 + (f" ({', '.join(differ)})" if differ else ""))
            out.restored.append(st.name)
            ctx.stamps[st.name] = d.record.fingerprint
            return d.record.facts
        if d.record is not None:
            echo(f"up to date  {st.title}")
            ctx.stamps[st.name] = d.record.fingerprint
            return d.record.facts
        echo(f"stale       {st.title}: {d.reason}"
             + (f"; rewrites {', '.join(map(str, d.outputs))}" if d.outputs else ""))
        out.stale[st.name] = d.reason or "stale"
        ctx.stamps[st.name] = "stale"
        return {}
    echo(f"\n== {st.title} ==")
    if d.record is not None:
        if d.record.summary:  # its lines are those of the run that computed it, not this one's
            echo("(as printed when it was computed:)")
        for line in d.record.summary:
            echo(line)
        echo(("restored, nothing computed (outputs of these inputs kept from an earlier run)"
              if d.restored else "up to date, nothing computed")
             + f": {', '.join(d.record.outputs or map(str, d.outputs))} (--force recomputes)")
        out.reused.append(st.name)
        if d.restored:
            out.restored.append(st.name)
        ctx.stamps[st.name] = d.record.fingerprint
        return d.record.facts
    printed: list[str] = []

    def tee(line: str) -> None:
        printed.append(line)
        echo(line)

    tee.now = echo  # type: ignore[attr-defined]  # a line of this invocation only (_now)

    start = time.perf_counter()
    if d.job is not None:  # started as a side job: its files
        written = d.job()
    else:
        written = st.run(ctx, tee) if st.job is None else _call(st.job(ctx))
    found = st.facts(ctx) if st.facts is not None else {}
    ctx.stamps[st.name] = mark_current(d.stamp, d.inputs, written, printed, found)
    archive_outputs(d.stamp)
    out.written.extend(written)
    out.rerun.append(st.name)
    out.timings[st.name] = time.perf_counter() - start
    echo("wrote " + ", ".join(str(p) for p in written)
         + f" ({out.timings[st.name]:.1f} s)")
    return found


def _runs_turn(st: Stage, ctx: Context, echo: Echo, ahead: list[int],
               signs_stale: bool) -> None:
    """The experiments' turn: compute what is not stored (the store decides per run, by its
    key); what the later stages read of them is their keys (``ctx.stored``). A dry run
    counts the stored ones (unknown while the sign matrix that keys them is not identified
    here: nothing is identified in a dry run)."""
    from repro.runs.experiment import experiment_configs, run_experiments

    if ctx.dry_run:
        if signs_stale:
            echo(f"stale       {st.title}: the sign matrix their runs are keyed by is not "
                 f"identified here")
            ctx.stored = {e.name: ["unknown: the sign matrix is not identified"]
                          for e in ctx.experiments}
            return
        keys = {e.name: {label: ctx.store.key_for(c)
                         for label, c in experiment_configs(e, ctx.signs()).items()}
                for e in ctx.experiments}
        labels = [k for by in keys.values() for k in by.values()]
        stored = {k: ctx.store.path_for(k).exists() for k in set(labels)}
        have = sum(stored[k] for k in labels)
        # counted as reproduce counts them: per run of the experiments (labels), and distinct
        echo(f"{'up to date' if have == len(labels) else 'stale':<11} {st.title}: {have} of "
             f"{len(labels)} runs stored ({sum(stored.values())} of {len(stored)} distinct)")
        ctx.stored = {n: sorted(f"{label}={k}" for label, k in by.items())
                      for n, by in keys.items()}
        return
    echo(f"\n== {st.title} ==")
    if ahead[0]:
        echo(f"{ahead[0]} points of this and later studies handed to the workers at once")
        ahead[0] = 0
    runs = run_experiments(ctx.experiments, ctx.store, ctx.executor, force=ctx.force,
                           retry_failed=ctx.retry_failed, progress=ctx.progress("experiments"))
    distinct = len({r.key for r in runs.runs.values()})
    # (no time: most of them are computed by the workers ahead, while earlier stages run)
    echo(f"{len(runs.computed)} runs computed, {len(runs.cached)} stored before, "
         f"{len(runs.failed)} failed ({distinct} distinct)")
    ctx.out.runs_computed += len(runs.computed)
    stored: dict[str, list[str]] = {e.name: [] for e in ctx.experiments}
    for label, run in runs.runs.items():
        name, _, own = label.partition("/")
        stored[name].append(f"{own}={run.key}")
    ctx.stored = {n: sorted(v) for n, v in stored.items()}


# --------------------------------------------------------------------------------------------
# Design rules


def design_warnings(params: Params) -> list[str]:
    """A ``warning:`` line for each designed quantity of ``params`` that no longer meets its
    design rule (:func:`repro.studies.trajectory_design.design_rule_violations`: the
    durations of ``repro trajectories --design``)."""
    from repro.studies.trajectory_design import design_rule_violations

    return [f"warning: {v}" for v in design_rule_violations(params)]


# --------------------------------------------------------------------------------------------
# The table (the studies' motions are taken on the pipeline's parameters, ``ctx.params``:
# every study file reads base.toml, ``params = "base.toml"``, with its own overrides)


def _claims_file() -> Path:
    from repro.analysis.claims import CLAIMS_FILE

    return Path(CLAIMS_FILE)


_SWEEP_FILE = EXPERIMENTS_DIR / "sweep.toml"
_UNITS_FILE = EXPERIMENTS_DIR / "units.toml"
_MONTECARLO_FILE = EXPERIMENTS_DIR / "montecarlo.toml"
_SENSITIVITY_FILE = EXPERIMENTS_DIR / "sensitivity.toml"


def _experiment_files(ctx: Context) -> list[Path]:
    return [e.path for e in ctx.experiments]


def _placement_outputs(ctx: Context) -> list[Path]:
    return [ctx.data_dir / "placement.csv", ctx.data_dir / "placement.txt",
            ctx.fig_dir / "placement.png"]


def _sign_reads(ctx: Context) -> dict[str, Any]:
    """What the sign study reads: the plant's parameters the identification depends on
    (:func:`repro.identify.signs.identification_inputs`) and eq. 15, which it compares with."""
    from repro.identify.signs import identification_inputs

    return {"identification": identification_inputs(ctx.params),
            "paper_sign_matrix": ctx.params.to_dict()["damper"]["paper_sign_matrix"]}


def _resonance_outputs(ctx: Context) -> list[Path]:
    from repro.figures.shapers import FIGURE_NAME
    from repro.studies.resonance import CURVES_TABLE, MODES_TABLE, SHAPERS_TABLE

    return [ctx.data_dir / MODES_TABLE, ctx.data_dir / SHAPERS_TABLE,
            ctx.data_dir / CURVES_TABLE, ctx.fig_dir / f"{FIGURE_NAME}.png"]


def _excitation_reads(ctx: Context) -> dict[str, Any]:
    """The excitation study's motions: T1-fast at each profile and move time of its file."""
    from repro.studies.excitation import load_excitation_spec

    spec, p = load_excitation_spec(), ctx.params
    motions = [(p.replace(**{"trajectories.profile": profile,
                             "trajectories.t1_fast_move_time": move_time}),
                "T1-fast") for profile in spec.profiles for move_time in spec.move_times]
    return reads_of_motions(p, motions)


def _excitation_outputs(ctx: Context) -> list[Path]:
    from repro.studies.excitation import TABLE_NAME

    return [ctx.data_dir / TABLE_NAME, ctx.fig_dir / "excitation.png"]


def _sweep_reads(ctx: Context) -> dict[str, Any]:
    from repro.studies.sweep import load_sweep_spec

    spec = load_sweep_spec()
    return {**reads_of_motions(ctx.params, [(ctx.params, t) for t in spec.trajectories]),
            **reads_of_dampers(ctx.params, ("pd", "nn"))}


def _montecarlo_reads(ctx: Context) -> dict[str, Any]:
    from repro.studies.montecarlo import CONTROLLERS, load_montecarlo_spec

    spec = load_montecarlo_spec()
    return {**reads_of_motions(ctx.params, [(ctx.params, spec.trajectory)]),
            **reads_of_dampers(ctx.params, tuple(CONTROLLERS))}


def _contest_reads(ctx: Context) -> dict[str, Any]:
    """The contest's motions: each condition's trajectory on its parameters, and the motion
    variants (shapers, profiles) in the conditions they are run in."""
    from repro.studies.contest import load_contest_spec

    spec, p = load_contest_spec(), ctx.params
    motions = [(p.replace(**c.overrides), c.trajectory) for c in spec.conditions]
    motions += [(p.replace(**{**c.overrides, **m.overrides}), c.trajectory) for m in spec.motions
                for c in spec.conditions if c.name in spec.motions_in]
    return {**reads_of_motions(p, motions), **reads_of_dampers(p, spec.dampers)}


def _contest_outputs(ctx: Context) -> list[Path]:
    from repro.studies.contest import TABLES

    return [ctx.data_dir / t for t in TABLES.values()] + [ctx.fig_dir / "contest.png"]


def _units_reads(ctx: Context) -> dict[str, Any]:
    """The units study's motions: its two trajectories, and the runs of Figs. 7 and 9 it
    rescales."""
    from repro.runs.experiment import load_experiment
    from repro.studies.units import load_units_spec

    spec, p = load_units_spec(), ctx.params
    motions = [(p, spec.best_trajectory), (p, spec.larger_trajectory)]
    for name in ("fig7", "fig9"):
        e = load_experiment(name)
        motions += [(p, t) for t in sorted({r.trajectory for r in e.runs})]
    return {**reads_of_motions(p, motions), **reads_of_dampers(p, ("pd", "nn"))}


def _sensitivity_reads(ctx: Context) -> dict[str, Any]:
    from repro.studies.sensitivity import load_sensitivity_spec

    spec = load_sensitivity_spec()
    return {**reads_of_motions(ctx.params, [(ctx.params, spec.trajectory)]),
            **reads_of_dampers(ctx.params, ("pd", "nn"))}


def _figures_reads(ctx: Context) -> dict[str, Any]:
    """Fig. 6 draws every trajectory of the parameters; Figs. 7-10 read stored runs."""
    from repro.loop.trajectories import TRAJECTORY_NAMES

    return reads_of_motions(ctx.params, [(ctx.params, n) for n in TRAJECTORY_NAMES])


def _experiments_prefetch(ctx: Context) -> dict[str, dict[str, Any]]:
    from repro.runs.experiment import experiments_configs

    return experiments_configs(ctx.experiments, ctx.signs())


def _excitation_prefetch(ctx: Context) -> dict[str, dict[str, Any]]:
    from repro.studies.excitation import excitation_configs, load_excitation_spec

    return excitation_configs(load_excitation_spec())


def _sweep_prefetch(ctx: Context) -> dict[str, dict[str, Any]]:
    from repro.studies.sweep import load_sweep_spec, sweep_configs

    return sweep_configs(load_sweep_spec(), ctx.signs())


def _contest_prefetch(ctx: Context) -> dict[str, dict[str, Any]]:
    from repro.runs.experiment import designs_kept_in
    from repro.studies.contest import first_round_configs, load_contest_spec
    from repro.studies.contest.run import DESIGNS_DIR

    # built for seconds to minutes (the bounds' designs): said on the contest's progress line
    with designs_kept_in(ctx.store.root / DESIGNS_DIR):  # the contest's own, when it runs
        return first_round_configs(load_contest_spec(), ctx.signs(), ctx.progress("contest"))


def _units_prefetch(ctx: Context) -> dict[str, dict[str, Any]]:
    from repro.studies.units import first_stage_configs, load_units_spec

    return first_stage_configs(load_units_spec(), ctx.signs())


def _units_second_stage(ctx: Context) -> int:
    """The units study's second stage depends on its first (prefetched, done by the time the
    Monte Carlo is): its points go to the workers then, to be computed while this process
    works on the contest (with --force the first stage would be computed twice: then the
    study runs both in its turn)."""
    from repro.studies.units import load_units_spec, prefetch_second_stage

    return prefetch_second_stage(load_units_spec(), ctx.store, ctx.executor)


def _claims_run(ctx: Context, say: Echo) -> list[Path]:
    from repro.analysis.claims import check_claims, claims_table
    from repro.fileio import atomic_write_text
    from repro.studies.excitation import undamped_lines

    for line in undamped_lines(ctx.store):
        say(line)
    results, rows = check_claims(ctx.store)
    table = claims_table(rows)
    say(table)
    ctx.facts["claims"] = dict(passed=sum(r.verdict == "pass" for r in results),
                               total=len(results),
                               unsure=sum(r.verdict == "inconclusive" for r in results))
    return [atomic_write_text(ctx.data_dir / "claims.txt", table + "\n")]


def _claims_after(ctx: Context, verdicts: dict[str, Any], echo: Echo) -> None:
    out = ctx.out
    out.claims_passed, out.claims_total = verdicts.get("passed", 0), verdicts.get("total", 0)
    if not ctx.dry_run:
        echo(f"{out.claims_passed} of {out.claims_total} claims pass"
             + (f", {verdicts['unsure']} inconclusive (within the sensors' noise)"
                if verdicts.get("unsure") else ""))


def _study(fn: Callable[..., list[Path]]) -> Callable[[Context, Echo], list[Path]]:
    """A study's ``run`` from one of the ``_*_study(store, executor, force, progress,
    data_dir, fig_dir, echo)`` functions below."""
    return lambda ctx, say: fn(ctx.store, ctx.executor, ctx.force, ctx.progress, ctx.data_dir,
                               ctx.fig_dir, say)


#: The pipeline, in the order of the stages' turns (see the module docstring).
STAGES: tuple[Stage, ...] = (
    Stage("sign_matrix", "sign matrix (eq. 14), identified",
          lambda ctx, say: _sign_study(ctx.params, ctx.store, ctx.data_dir, ctx.fig_dir, say),
          outputs=lambda ctx: [ctx.data_dir / "sign_matrix.json",
                               ctx.fig_dir / "sign_identification.png"],
          reads=_sign_reads),
    # drawn on a side worker from the walk's start (it needs nothing), its turn after the
    # sign study's
    Stage("placement", "sensor placement (section IV.A)", _no_run,
          job=lambda ctx: (_placement_study, (ctx.params, ctx.data_dir, ctx.fig_dir)),
          outputs=_placement_outputs, reads=lambda ctx: plant_reads(ctx.params), side=True),
    # the platform's modes from the sensors (issue 26): computed in this process while the
    # workers compute the points handed to them; it reads the plant, the poses of every
    # trajectory and the shapers' design numbers it checks (no damper: its pulses are
    # rigid-body control's, its model's Coulomb law its own choice, modes.FRICTION)
    Stage("resonance", "beyond the paper: the platform's modes from the sensors, and the shapers",
          _study(_resonance_study),
          files=lambda ctx: [EXPERIMENTS_DIR / "resonance.toml"],
          outputs=_resonance_outputs,
          reads=lambda ctx: {**plant_reads(ctx.params),
                             "trajectories": ctx.params.to_dict()["trajectories"]}),
    Stage("experiments", "experiments", _no_run, needs=("sign_matrix",), kind="runs",
          prefetch=(Prefetch(_experiments_prefetch),)),
    Stage("excitation",
          "excitation: residual vibration against move time, rigid-body control only",
          _study(_excitation_study),
          files=lambda ctx: [EXPERIMENTS_DIR / "excitation.toml"],
          outputs=_excitation_outputs, reads=_excitation_reads, needs=("sign_matrix",),
          prefetch=(Prefetch(_excitation_prefetch),)),
    Stage("claims", "the paper's claims", _claims_run,
          files=lambda ctx: [_claims_file(), *_experiment_files(ctx)],
          reads=lambda ctx: plant_reads(ctx.params), runs=("*",),
          needs=("experiments",), facts=lambda ctx: dict(ctx.facts.get("claims", {})),
          after=_claims_after),
    Stage("sweep_pd", "beyond the paper: PD gain sweep (T1-fast)",
          _study(_sweep_study),
          files=lambda ctx: [_SWEEP_FILE, _claims_file()],
          outputs=lambda ctx: [ctx.data_dir / "sweep_pd_T1-fast.csv",
                               ctx.fig_dir / "sweep_pd_T1-fast.png"],
          reads=_sweep_reads, needs=("sign_matrix",), prefetch=(Prefetch(_sweep_prefetch),)),
    Stage("montecarlo", "beyond the paper: robustness Monte Carlo",
          _study(_montecarlo_study),
          files=lambda ctx: [_MONTECARLO_FILE, _SWEEP_FILE, _claims_file()],
          outputs=lambda ctx: [ctx.data_dir / "montecarlo_summary.csv",
                               ctx.fig_dir / "montecarlo.png"],
          reads=_montecarlo_reads, needs=("sign_matrix",)),
    Stage("contest", "beyond the paper: one fair contest between dampers",
          _study(_contest_study),
          # the robustness part perturbs the plant by the Monte Carlo's draws
          files=lambda ctx: [EXPERIMENTS_DIR / "contest.toml", _MONTECARLO_FILE,
                             _claims_file()],
          outputs=_contest_outputs, reads=_contest_reads, needs=("sign_matrix",),
          prefetch=(Prefetch(_contest_prefetch),)),
    Stage("units", "beyond the paper: the units of the PD gains",
          _study(_units_study),
          files=lambda ctx: [_UNITS_FILE, _claims_file(), EXPERIMENTS_DIR / "fig7.toml",
                             EXPERIMENTS_DIR / "fig9.toml"],
          outputs=lambda ctx: [ctx.data_dir / "units_study.csv",
                               ctx.fig_dir / "units_study.png"],
          reads=_units_reads, needs=("sign_matrix",),
          prefetch=(Prefetch(_units_prefetch),
                    Prefetch(_units_second_stage, after=("montecarlo",), with_force=False,
                             say="\n{n} points of the units study's second stage handed to "
                                 "the workers"))),
    Stage("sensitivity", "beyond the paper: claim sensitivity map",
          _study(_sensitivity_study),
          files=lambda ctx: [_SENSITIVITY_FILE, _SWEEP_FILE, _claims_file()],
          outputs=lambda ctx: [ctx.data_dir / "sensitivity.csv",
                               ctx.data_dir / "sensitivity_summary.txt"],
          reads=_sensitivity_reads, needs=("sign_matrix",),
          enabled=lambda ctx: ctx.sensitivity),
    # Figs. 6-10 and the animation read only stored runs and print nothing: they are drawn on
    # the side worker while this process goes on with the studies, and their turns come
    # before the report's (with -j 1 or on Dask they are drawn then, in this process)
    Stage("figures", "figures", _no_run,
          job=lambda ctx: (_figures, (ctx.params, ctx.store, ctx.fig_dir)),
          files=_experiment_files, reads=_figures_reads, runs=("*",),
          needs=("experiments",), side=True),
    Stage("animation", "Fig. 8 animated (NN beside rigid-body control)", _no_run,
          job=lambda ctx: (_animation, (ctx.store, ctx.fig_dir)),
          files=lambda ctx: [EXPERIMENTS_DIR / "fig8.toml"],
          outputs=lambda ctx: [ctx.fig_dir / f"{ANIMATION}.mp4",
                               ctx.fig_dir / f"{ANIMATION}.png"],
          reads=_no_reads, runs=("fig8",), needs=("experiments",), side=True),
    # the report reads every study's tables and figures: its stamp holds their stamps, the
    # runs' keys, where it links to and the environment it records
    Stage("report", "report",
          lambda ctx, say: [_write_report(ctx.report, ctx.store, ctx.fig_dir)],
          files=lambda ctx: [BASE_FILE, _claims_file(), *_experiment_files(ctx)],
          outputs=lambda ctx: [ctx.report], runs=("*",), needs=("*",)),
)
