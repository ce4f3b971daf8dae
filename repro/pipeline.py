"""The whole reproduction as one library call, :func:`reproduce` (what ``repro reproduce`` and
``make reproduce`` run): the plant's summary, the sign identification, the sensor-placement
study, every experiment, Figs. 6-10, the paper's claims, the PD gain sweep, the robustness Monte
Carlo, the platform's modes from the sensors and the shapers (``repro resonance``), the
contest between dampers, the units study of the PD gains (the sensitivity map on request) and
REPORT.md.

Stored runs are reused (:mod:`repro.runs.store`). A study's outputs are reused while a stamp
``<data_dir>/<study>.key`` records the hash of everything the study reads (:func:`study_inputs`:
the parameter set, the study's own files, the claims file and the package's code) and its
outputs exist; ``force`` recomputes everything. The figures, the claims and the report are
stamped the same way, their stamps also holding the keys of the stored runs they read (and the
report's the other studies' stamps): when nothing changed, a warm run only computes the run keys
and prints the recorded results again.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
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


def study_inputs(name: str, params: Params, files: Sequence[Path] = ()) -> dict[str, Any]:
    """What a study's outputs depend on: the parameter set, the contents of ``files`` (the
    study's own file, the claims file, ...) and every source file of the package (a study's
    own code decides its tables as much as the simulation's does)."""
    import hashlib

    def digest(path: Path) -> str:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()

    return {"study": name, "params": params.to_dict(),
            "files": {Path(f).name: digest(f) for f in files}, "code": source_version()}


def reproduce(data_dir: str | Path = "data", fig_dir: str | Path = "figures",
              report: str | Path = "REPORT.md", executor: Executor | None = None, *,
              force: bool = False, retry_failed: bool = False, sensitivity: bool = False,
              echo: Echo = print,
              progress: Progress | None = None,
              every_experiment_file: bool = False, dry_run: bool = False) -> Reproduction:
    """Run everything (see the module docstring); print what happens through ``echo``;
    ``progress(label)`` gives the progress callback of a batch of runs (None: silent);
    ``retry_failed`` recomputes the experiments' runs stored as failed; the experiments run
    are the declared ones (``PIPELINE_EXPERIMENTS``), with ``every_experiment_file`` also any
    other experiment file in ``experiments/``. ``dry_run`` (``repro status``): compute
    nothing and write nothing, say for each stage whether it is up to date and why not
    (``Reproduction.stale``), and how many of the experiments' runs are stored."""
    from repro.analysis.claims import CLAIMS_FILE as claims_file
    from repro.runs.experiment import (
        load_experiment,
        pipeline_experiment_names,
        run_experiments,
    )
    from repro.studies.cache import current_record, mark_current, read_record, stale_reason

    data_dir, fig_dir = Path(data_dir), Path(fig_dir)
    executor = executor if executor is not None else SerialExecutor()
    progress = progress or (lambda label: None)
    store = RunStore(data_dir)
    params = load_params()
    out = Reproduction()

    if not dry_run:
        echo("== plant ==")
        echo(plant_text(params))

    def stage(name: str, files: Sequence[Path], outputs: Sequence[Path] = (),
              extra: dict[str, Any] | None = None) -> _Stage:
        """A study's stamp: what it reads (``study_inputs`` and ``extra``, e.g. the keys of the
        runs it reads) and, unless ``force``, the stamp's record if that is current."""
        inputs = {**study_inputs(name, params, files), **(extra or {})}
        stamp = data_dir / f"{name}.key"
        if dry_run:  # the same decision, in words, with no warning
            why = stale_reason(stamp, inputs, outputs)
            return _Stage(name, stamp, inputs, list(outputs),
                          read_record(stamp) if why is None else None, why)
        return _Stage(name, stamp, inputs, list(outputs),
                      None if force else current_record(stamp, inputs, outputs))

    def study(title: str, name: str, files: Sequence[Path], outputs: Sequence[Path],
              run: Callable[[Echo], list[Path]], extra: dict[str, Any] | None = None,
              facts: Callable[[], dict[str, Any]] | None = None) -> dict[str, Any]:
        return run_stage(title, stage(name, files, outputs, extra), run, facts)

    def run_stage(title: str, st: _Stage, run: Callable[[Echo], list[Path]],
                  facts: Callable[[], dict[str, Any]] | None = None) -> dict[str, Any]:
        """Run ``run(echo)`` unless the stage's stamp is current (then print what it printed).
        Returns the study's ``facts`` (recorded with the stamp)."""
        if dry_run:
            if st.record is not None:
                echo(f"up to date  {title}")
                stamps[st.name] = st.record.fingerprint
                return st.record.facts
            echo(f"stale       {title}: {st.reason}")
            out.stale[st.name] = st.reason or "stale"
            stamps[st.name] = "stale"
            return {}
        echo(f"\n== {title} ==")
        if st.record is not None:
            for line in st.record.summary:
                echo(line)
            echo(f"up to date: {', '.join(st.record.outputs or map(str, st.outputs))} "
                 f"(--force recomputes)")
            out.reused.append(st.name)
            stamps[st.name] = st.record.fingerprint
            return st.record.facts
        printed: list[str] = []

        def tee(line: str) -> None:
            printed.append(line)
            echo(line)

        start = time.perf_counter()
        written = run(tee)
        found = facts() if facts is not None else {}
        stamps[st.name] = mark_current(st.stamp, st.inputs, written, printed, found)
        out.written.extend(written)
        out.timings[st.name] = time.perf_counter() - start
        echo("wrote " + ", ".join(str(p) for p in written)
             + f" ({out.timings[st.name]:.1f} s)")
        return found

    def beside(st: _Stage, job: Callable[..., list[Path]],
               *args: Any) -> Callable[[Echo], list[Path]]:
        """The ``run`` of a study that prints nothing and simulates nothing: if it is stale,
        ``job(*args)`` starts now as the executor's side job (on a worker of its own, while
        this process goes on), and the study's turn waits for its files."""
        if st.record is not None or dry_run:
            return lambda say: job(*args)  # not called: the study is reused (or a dry run)
        future = executor.side_job(job, *args)
        return lambda say: future.result()

    stamps: dict[str, str] = {}
    placement = stage("placement", [BASE_FILE], [data_dir / "placement.csv",
                                                 data_dir / "placement.txt",
                                                 fig_dir / "placement.png"])
    placement_run = beside(placement, _placement_study, params, data_dir, fig_dir)
    study("sign matrix (eq. 14), identified", "sign_matrix", [BASE_FILE],
          [data_dir / "sign_matrix.json", fig_dir / "sign_identification.png"],
          lambda say: _sign_study(params, store, data_dir, fig_dir, say))
    from repro.studies.excitation import EXCITATION_FILE, TABLE_NAME

    sweep_file = EXPERIMENTS_DIR / "sweep.toml"
    units_file = EXPERIMENTS_DIR / "units.toml"
    excitation = stage("excitation", [EXCITATION_FILE],
                       [data_dir / TABLE_NAME, fig_dir / "excitation.png"])
    sweep = stage("sweep_pd", [sweep_file, claims_file],
                  [data_dir / "sweep_pd_T1-fast.csv", fig_dir / "sweep_pd_T1-fast.png"])
    from repro.studies import contest as contest_study

    contest = stage("contest", [contest_study.CONTEST_FILE, claims_file],
                    [data_dir / contest_study.POINTS_TABLE,
                     data_dir / contest_study.GRIDS_TABLE,
                     data_dir / contest_study.READINGS_TABLE,
                     data_dir / contest_study.TRANSFER_TABLE,
                     data_dir / contest_study.CLAIMS_TABLE,
                     data_dir / contest_study.MOTIONS_TABLE,
                     data_dir / contest_study.ROBUSTNESS_TABLE, fig_dir / "contest.png"])
    units = stage("units", [units_file, claims_file, EXPERIMENTS_DIR / "fig7.toml",
                            EXPERIMENTS_DIR / "fig9.toml"],
                  [data_dir / "units_study.csv", fig_dir / "units_study.png"])
    experiments = [load_experiment(n)
                   for n in pipeline_experiment_names(every_experiment_file)]
    # Every point whose config is known now (they need the sign matrix just identified) is
    # handed to the pool at once: its workers compute the later studies' points while this
    # process writes the studies' tables and figures, and each study then takes its results
    # (nothing changes with -j 1 or on Dask)
    ahead = 0 if dry_run else _prefetch(
        experiments, [st for st in (excitation, sweep, contest, units) if st.record is None],
        store, executor, force)

    run_stage("sensor placement (section IV.A)", placement, placement_run)
    # the platform's modes from the sensors (issue 26): computed here, in this process, while
    # the workers compute the points handed to them above
    from repro.figures.shapers import FIGURE_NAME as SHAPERS_FIGURE
    from repro.studies.resonance import CURVES_TABLE, MODES_TABLE, RESONANCE_FILE, SHAPERS_TABLE

    study("beyond the paper: the platform's modes from the sensors, and the shapers",
          "resonance", [RESONANCE_FILE],
          [data_dir / MODES_TABLE, data_dir / SHAPERS_TABLE, data_dir / CURVES_TABLE,
           fig_dir / f"{SHAPERS_FIGURE}.png"],
          lambda say: _resonance_study(data_dir, fig_dir, say))

    experiment_files = [e.path for e in experiments]
    if dry_run:
        stored = _stored_keys_dry(experiments, store, "sign_matrix" in out.stale, echo)
    else:
        echo("\n== experiments ==")
        if ahead:
            echo(f"{ahead} points of this and later studies handed to the workers at once")
        runs = run_experiments(experiments, store, executor, force=force,
                               retry_failed=retry_failed, progress=progress("experiments"))
        echo(f"{len(runs.computed)} runs computed, {len(runs.cached)} stored before, "
             f"{len(runs.failed)} failed ({runs.elapsed:.1f} s)")
        # what the figures, the claims and the report read: the experiments' stored runs,
        # each named by its key (its config and the simulation code), and their files
        stored = {"runs": sorted(f"{label}={run.key}" for label, run in runs.runs.items())}

    # Figs. 6-10 and the animation read only stored runs and print nothing: they are drawn
    # on the side worker while this process goes on with the studies, and their turns come
    # before the report's (with -j 1 or on Dask they are drawn then, in this process)
    figures = stage("figures", [BASE_FILE, *experiment_files], [], stored)
    figures_run = beside(figures, _figures, params, store, fig_dir)
    animation = stage("animation", [BASE_FILE],
                      [fig_dir / f"{ANIMATION}.mp4", fig_dir / f"{ANIMATION}.png"], stored)
    animation_run = beside(animation, _animation, store, fig_dir)

    run_stage("excitation: residual vibration against move time, rigid-body control only",
              excitation,
              lambda say: _excitation_study(store, executor, force, progress, data_dir,
                                            fig_dir, say))

    claims: dict[str, int] = {}

    def claims_study(say: Echo) -> list[Path]:
        from repro.analysis.claims import check_claims, claims_table
        from repro.fileio import atomic_write_text
        from repro.studies.excitation import undamped_lines

        for line in undamped_lines(store):
            say(line)
        results, rows = check_claims(store)
        table = claims_table(rows)
        say(table)
        claims.update(passed=sum(r.verdict == "pass" for r in results), total=len(results),
                      unsure=sum(r.verdict == "inconclusive" for r in results))
        return [atomic_write_text(data_dir / "claims.txt", table + "\n")]

    verdicts = study("the paper's claims", "claims", [claims_file, *experiment_files], [],
                     claims_study, extra=stored, facts=lambda: dict(claims))
    out.claims_passed, out.claims_total = verdicts.get("passed", 0), verdicts.get("total", 0)
    if not dry_run:
        echo(f"{out.claims_passed} of {out.claims_total} claims pass"
             + (f", {verdicts['unsure']} inconclusive (within the sensors' noise)"
                if verdicts.get("unsure") else ""))

    run_stage("beyond the paper: PD gain sweep (T1-fast)", sweep,
              lambda say: _sweep_study(store, executor, force, progress, data_dir, fig_dir,
                                       say))
    study("beyond the paper: robustness Monte Carlo", "montecarlo",
          [EXPERIMENTS_DIR / "montecarlo.toml", sweep_file, claims_file],
          [data_dir / "montecarlo_summary.csv", fig_dir / "montecarlo.png"],
          lambda say: _montecarlo_study(store, executor, force, progress, data_dir, fig_dir,
                                        say))
    if units.record is None and not force and not dry_run:
        # the units study's second stage depends on its first (prefetched above, done by
        # now): its points go to the workers now, to be computed while this process works on
        # the contest, whose first round is all in (with --force the first stage would be
        # computed twice: then the study runs both in its turn)
        from repro.studies.units import load_units_spec, prefetch_second_stage

        handed = prefetch_second_stage(load_units_spec(), store, executor)
        if handed:
            echo(f"\n{handed} points of the units study's second stage handed to the workers")
    run_stage("beyond the paper: one fair contest between dampers", contest,
              lambda say: _contest_study(store, executor, force, progress, data_dir, fig_dir,
                                         say))
    run_stage("beyond the paper: the units of the PD gains", units,
              lambda say: _units_study(store, executor, force, progress, data_dir, fig_dir,
                                       say))
    if sensitivity:
        study("beyond the paper: claim sensitivity map", "sensitivity",
              [EXPERIMENTS_DIR / "sensitivity.toml", sweep_file, claims_file],
              [data_dir / "sensitivity.csv", data_dir / "sensitivity_summary.txt"],
              lambda say: _sensitivity_study(store, executor, force, progress, data_dir,
                                             fig_dir, say))

    run_stage("figures", figures, figures_run)
    run_stage("Fig. 8 animated (NN beside rigid-body control)", animation, animation_run)

    # the report reads every study's tables and figures: its stamp holds their stamps, the
    # runs' keys, where it links to and the environment it records
    from repro.report import environment

    study("report", "report", [claims_file, *experiment_files], [Path(report)],
          lambda say: [_write_report(report, store, fig_dir)],
          extra={**stored, "studies": dict(sorted(stamps.items())),
                 "paths": [str(Path(report).resolve()), str(fig_dir.resolve())],
                 "environment": environment()})
    unclaimed = 0 if dry_run else executor.unclaimed()
    if unclaimed:  # a prefetched config that no study asked for: computed for nothing
        echo(f"warning: {unclaimed} points handed to the workers ahead were not asked for by "
             f"any study")
    return out


def _prefetch(experiments: Sequence[Any], stale: Sequence[_Stage], store: RunStore,
              executor: Executor, force: bool) -> int:
    """Hand the missing points of the experiments and of the ``stale`` studies (among
    excitation, sweep_pd, contest and units: their points whose configs need no earlier
    results; the contest: its first round; units: its first stage) to ``executor`` ahead of
    time; how many were handed."""
    if not executor.prefetches:  # then building the configs would be work for nothing
        return 0
    from repro.runs.executors import prefetch_points
    from repro.runs.experiment import experiments_configs, stored_signs
    from repro.studies.contest import first_round_configs, load_contest_spec
    from repro.studies.excitation import excitation_configs, load_excitation_spec
    from repro.studies.sweep import load_sweep_spec, sweep_configs
    from repro.studies.units import first_stage_configs, load_units_spec

    signs = stored_signs(store)
    builders: dict[str, Callable[[], dict[str, Any]]] = {
        "excitation": lambda: excitation_configs(load_excitation_spec()),
        "sweep_pd": lambda: sweep_configs(load_sweep_spec(), signs),
        "contest": lambda: first_round_configs(load_contest_spec(), signs),
        "units": lambda: first_stage_configs(load_units_spec(), signs)}
    handed = prefetch_points(experiments_configs(experiments, signs), store, executor,
                             force=force)
    for st in stale:
        handed += prefetch_points(builders[st.name](), store, executor, force=force)
    return handed


@dataclass
class _Stage:
    """One study's stamp in :func:`reproduce`: its name, stamp file, inputs, expected outputs
    and the stamp's record if it is current (None: the study runs); a dry run's reason."""

    name: str
    stamp: Path
    inputs: dict[str, Any]
    outputs: list[Path]
    record: StudyRecord | None
    reason: str | None = None


def _stored_keys_dry(experiments: Sequence[Any], store: RunStore, signs_stale: bool,
                     echo: Echo) -> dict[str, Any]:
    """A dry run's view of the experiments' runs: how many are stored, and the keys the
    figures', claims' and report's stamps hold (unknown while the sign matrix that keys them
    is not identified here: nothing is identified in a dry run)."""
    if signs_stale:
        echo("stale       experiments: the sign matrix their runs are keyed by is not "
             "identified here")
        return {"runs": ["unknown: the sign matrix is not identified"]}
    from repro.runs.experiment import experiments_configs, stored_signs

    configs = experiments_configs(experiments, stored_signs(store))
    keys = {label: store.key_for(c) for label, c in configs.items()}
    have = sum(store.path_for(k).exists() for k in set(keys.values()))
    total = len(set(keys.values()))
    echo(f"{'up to date' if have == total else 'stale':<11} experiments: {have} of {total} "
         f"runs stored")
    return {"runs": sorted(f"{label}={key}" for label, key in keys.items())}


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
        points_table,
        run_contest,
        summary_lines,
        write_contest_tables,
    )

    result = run_contest(store=store, executor=executor, force=force,
                         progress=progress("contest"), echo=echo)
    echo(f"{result.computed} runs computed, {result.cached} stored before")
    for line in summary_lines(result.readings, result.transfer, result.claims,
                              result.motions):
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
    for line in summary_lines(result):
        echo(line)
    return [write_units_table(result, data_dir), *draw_units_study(result, fig_dir)]


def _resonance_study(data_dir: Path, fig_dir: Path, echo: Echo) -> list[Path]:
    """``repro resonance``: the modes identified from the sensors against the model's at T1's
    and T2's poses, the shapers designed from them; a ``warning:`` line where base.toml's
    shaper design numbers differ from the identification beyond the study file's tolerances."""
    from repro.figures.shapers import draw_shapers
    from repro.studies.resonance import resonance_lines, run_resonance, write_resonance_tables

    result = run_resonance()
    for line in resonance_lines(result):
        echo(line)
    return [*write_resonance_tables(result, data_dir), *draw_shapers(result, fig_dir)]


def _excitation_study(store: RunStore, executor: Executor, force: bool, progress: Progress,
                      data_dir: Path, fig_dir: Path, echo: Echo) -> list[Path]:
    from repro.figures.excitation import draw_excitation
    from repro.studies.excitation import excitation_lines, run_excitation, write_excitation_table

    study = run_excitation(store=store, executor=executor, force=force,
                           progress=progress("excitation"))
    for line in excitation_lines(study):
        echo(line)
    return [write_excitation_table(study, data_dir), *draw_excitation(study, fig_dir)]
