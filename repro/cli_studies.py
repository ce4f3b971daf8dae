"""Command-line studies of issue 7: ``repro sweep pd-gains``, ``repro montecarlo``,
``repro sensitivity``, the units study of issue 13 (``repro units``) and the sweep's scaling
benchmark (``repro bench-sweep``; the same report
as ``repro bench --sweep`` through :func:`echo_bench_sweep`).

Standalone click commands, registered on the main group by ``repro.cli``::

    from repro.cli_studies import STUDY_COMMANDS
    for command in STUDY_COMMANDS:
        main.add_command(command)

Every study computes only the runs that are not stored yet (``--force`` recomputes them all,
``--retry-failed`` the failed ones), on ``--jobs N`` local processes (``--jobs 1``: in this
process) or on a Dask cluster (``--address tcp://HOST:PORT``; ``--address local`` starts a
local one), shows progress with counts and an ETA on stderr, and writes its tables to
``--data-dir`` and its figures to ``--fig-dir``.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any

import click

from repro.cli_common import (
    DURATION,
    GAIN,
    JOBS,
    MC_SAMPLES,
    PER_DECADE,
    RANGE_GAIN,
    REPEATS,
    SCALE,
    SEED,
    StudyProgress,
    executor_options,
    one_line_errors,
    open_executor,
    writable_dir,
)
from repro.text import format_table

_TRAJECTORIES = ("T1-fast", "T1-slow", "T2")


# ---------------------------------------------------------------------------------------------
# Shared helpers

#: One clear line instead of a traceback: bad input and unreachable clusters exit 2, points
#: left uncomputed (lost workers: a LookupError) exit 1.
_study_errors = one_line_errors(lookup_exit=1)


def _wrote(paths: list[Path], stamp_dir: Path | None = None) -> None:
    """Say what was written; the stamps under ``stamp_dir`` (``repro reproduce``'s) that list
    one of ``paths`` with other bytes are marked stale: a variant of a study written under its
    names (fewer scales, another grid) is never taken for the full study."""
    click.echo("wrote " + ", ".join(str(p) for p in paths), err=True)
    if stamp_dir is not None:
        from repro.studies.cache import invalidate_stamps

        for stamp in invalidate_stamps(stamp_dir, paths):
            click.echo(f"note: {stamp} marked stale (its study's files were rewritten here; "
                       f"the next repro reproduce recomputes it)", err=True)


def _require_results(what: str, *reports: Any) -> None:
    """Exit 1 with one line (before anything is written) if every point of one of the
    ``reports`` (:class:`repro.runs.executors.PointsReport`, None skipped) failed: such a
    study's tables and figures would be meaningless."""
    for report in reports:
        if report is not None and report.all_failed():
            label, run = next(iter(report.runs.items()))
            click.echo(f"error: every one of the {len(report.runs)} points of the {what} "
                       f"failed (e.g. {label}: {run.reason}); nothing written", err=True)
            sys.exit(1)


def _print_claims(claims: list[Any]) -> None:
    rows = [{"claim": c.id, "trajectory": c.trajectory, "verdict": c.verdict.upper(),
             "measured": c.measured()} for c in claims]
    if rows:
        click.echo(format_table(rows, list(rows[0]), width=140))


# ---------------------------------------------------------------------------------------------
# repro sweep pd-gains


@click.group("sweep", context_settings={"help_option_names": ["-h", "--help"]})
def sweep_group() -> None:
    """Parameter sweeps over the controllers' gains."""


@sweep_group.command("pd-gains")
@click.option("--study", "study_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Study file (default experiments/sweep.toml).")
@click.option("--trajectory", "-t", "trajectories", multiple=True,
              type=click.Choice(_TRAJECTORIES),
              help="Trajectory to sweep (repeat for several; default: the study file's, "
                   "T1-fast).")
@click.option("--per-decade", type=PER_DECADE,
              help="Grid points per decade of gain (default: the study file's, 1).")
@click.option("--kdp-range", type=(RANGE_GAIN, RANGE_GAIN), metavar="MIN MAX",
              help="K_dp from MIN to MAX > 0, log-spaced, plus 0 (damper.delta_units).")
@click.option("--kdv-range", type=(RANGE_GAIN, RANGE_GAIN), metavar="MIN MAX",
              help="K_dv from MIN to MAX > 0, log-spaced, plus 0.")
@click.option("--duration", type=DURATION,
              help="Simulated time per run in s (default: the study file's per trajectory).")
@click.option("--tag", default="", metavar="NAME",
              help="Suffix of the output file names (sweep_pd_<trajectory>_NAME.*), to keep "
                   "a refined grid's tables and maps beside the default ones.")
@executor_options
@_study_errors
def pd_gains_cmd(study_file: Path | None, trajectories: tuple[str, ...],
                 per_decade: int | None, kdp_range: tuple[float, float] | None,
                 kdv_range: tuple[float, float] | None, duration: float | None, tag: str,
                 data_dir: Path, fig_dir: Path, force: bool, retry_failed: bool, jobs: int,
                 address: str | None) -> None:
    """Sweep the PD damper's gains (K_dp, K_dv of eq. 13) over a log grid: one stored run per
    point, maps of residual vibration, joint error and stability, the best PD point, the NN on
    the same axes, and the claims of sections III.A and V (the grid claims of
    experiments/claims.toml)."""
    from repro.figures.sweep_maps import draw_sweep_maps
    from repro.runs.store import RunStore
    from repro.studies.sweep import (
        SWEEP_FILE,
        load_sweep_spec,
        pd_gain_sweep,
        summary_lines,
        write_sweep_tables,
    )

    if tag and not tag.replace("-", "").replace("_", "").isalnum():
        raise click.BadParameter("letters, digits, - and _ only", param_hint="--tag")
    spec = load_sweep_spec(study_file or SWEEP_FILE, per_decade=per_decade,
                           kdp_range=kdp_range, kdv_range=kdv_range,
                           trajectories=trajectories or None, duration=duration)
    click.echo(f"sweep pd-gains: {len(spec.kdp)} x {len(spec.kdv)} gains on "
               f"{', '.join(spec.trajectories)} ({spec.points} runs)", err=True)
    with open_executor(jobs, address) as executor:
        click.echo(f"computing on {executor.describe()}", err=True)
        study = pd_gain_sweep(spec, RunStore(data_dir), executor, force=force,
                              retry_failed=retry_failed, progress=StudyProgress("sweep"))
    rep = study.report
    click.echo(f"{len(rep.computed)} computed, {len(rep.cached)} stored before, "
               f"{len(rep.failed)} failed", err=True)
    _require_results("sweep", rep)
    for line in summary_lines(study):
        click.echo(line)
    _print_claims([c for r in study.results.values() for c in r.claims])
    _wrote(write_sweep_tables(study, data_dir, tag)
           + draw_sweep_maps(list(study.results.values()), fig_dir, tag=tag), data_dir)


# ---------------------------------------------------------------------------------------------
# repro montecarlo


@click.command("montecarlo", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--study", "study_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Study file (default experiments/montecarlo.toml).")
@click.option("--samples", "-n", type=MC_SAMPLES,
              help="Perturbed plants (default: the study file's, 8).")
@click.option("--seed", type=SEED, help="Seed of the perturbations.")
@click.option("--kdp", type=GAIN, help="PD gain K_dp (with --kdv; default: "
              "the best point of the nominal sweep).")
@click.option("--kdv", type=GAIN, help="PD gain K_dv (with --kdp).")
@click.option("--duration", type=DURATION,
              help="Simulated time per run in s (default: the study file's).")
@executor_options
@_study_errors
def montecarlo_cmd(study_file: Path | None, samples: int | None, seed: int | None,
                   kdp: float | None, kdv: float | None, duration: float | None,
                   data_dir: Path, fig_dir: Path, force: bool, retry_failed: bool, jobs: int,
                   address: str | None) -> None:
    """Robustness Monte Carlo: the NN damper vs the best PD gains vs rigid-body control alone on
    plants with perturbed platform stiffness and mass, an end-effector payload, controller-model
    mismatch and sensor noise; distributions as a figure, summary table (CSV and printed)."""
    from repro.figures.montecarlo import draw_montecarlo
    from repro.runs.store import RunStore
    from repro.studies.montecarlo import (
        MONTECARLO_FILE,
        load_montecarlo_spec,
        run_montecarlo,
        summary_lines,
        write_montecarlo_tables,
    )

    if (kdp is None) != (kdv is None):
        raise click.UsageError("give both --kdp and --kdv, or neither (best sweep point)")
    gains = (kdp, kdv) if kdp is not None and kdv is not None else None
    spec = load_montecarlo_spec(study_file or MONTECARLO_FILE, samples=samples, seed=seed,
                                pd_gains=gains, duration=duration)
    click.echo(f"montecarlo: {spec.samples} samples x 3 controllers on {spec.trajectory}",
               err=True)
    with open_executor(jobs, address) as executor:
        click.echo(f"computing on {executor.describe()}", err=True)
        result = run_montecarlo(spec, RunStore(data_dir), executor, force=force,
                                retry_failed=retry_failed,
                                progress=StudyProgress("montecarlo"),
                                sweep_progress=StudyProgress("sweep (for the best PD gains)"))
    _require_results("Monte Carlo", result.report)
    table = result.summary.copy()
    for col in table.columns:
        if table[col].dtype.kind == "f":
            table[col] = table[col].map(lambda v: f"{v:.4g}")
    click.echo(format_table(table.to_dict("records"), list(table.columns), width=80))
    for line in summary_lines(result):
        click.echo(line)
    _wrote(write_montecarlo_tables(result, data_dir) + draw_montecarlo(result, fig_dir),
           data_dir)


# ---------------------------------------------------------------------------------------------
# repro sensitivity


@click.command("sensitivity", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--study", "study_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Study file (default experiments/sensitivity.toml).")
@click.option("--factor", "factors", multiple=True,
              help="Vary only this factor (repeat for several): platform_frequency, "
                   "damping_ratio, servo_bandwidth, servo_damping, move_time_scale.")
@click.option("--no-pairs", is_flag=True, help="Skip the two-factor maps.")
@click.option("--duration", type=DURATION,
              help="Simulated time per run in s (default: the study file's).")
@executor_options
@_study_errors
def sensitivity_cmd(study_file: Path | None, factors: tuple[str, ...], no_pairs: bool,
                    duration: float | None, data_dir: Path, fig_dir: Path, force: bool,
                    retry_failed: bool, jobs: int, address: str | None) -> None:
    """Claim map over the assumed parameters: vary the platform's natural frequency and damping
    ratio, the servo gains of eq. 2 and the trajectory speed one at a time (and in pairs), check
    the sweep claims at each setting, and say whether each verdict is robust or hinges on an
    assumption."""
    from repro.figures.sensitivity import draw_sensitivity
    from repro.runs.experiment import stored_signs
    from repro.runs.store import RunStore
    from repro.studies.sensitivity import (
        SENSITIVITY_FILE,
        load_sensitivity_spec,
        run_sensitivity,
        sensitivity_configs,
        write_sensitivity_tables,
    )

    spec = load_sensitivity_spec(study_file or SENSITIVITY_FILE, factors=factors or None,
                                 pairs=not no_pairs, duration=duration)
    n = len(sensitivity_configs(spec, stored_signs(RunStore(data_dir))))
    click.echo(f"sensitivity: {len(spec.factors)} factors on {spec.trajectory} ({n} runs)",
               err=True)
    with open_executor(jobs, address) as executor:
        click.echo(f"computing on {executor.describe()}", err=True)
        result = run_sensitivity(spec, RunStore(data_dir), executor, force=force,
                                 retry_failed=retry_failed,
                                 progress=StudyProgress("sensitivity"))
    _require_results("sensitivity study", result.report)
    t = result.table
    rows = [{"setting": r.setting, "claim": r.claim, "verdict": r.verdict.upper(),
             "measured": r.measured} for r in t.itertuples()]
    click.echo(format_table(rows, ["setting", "claim", "verdict", "measured"], width=110))
    click.echo("")
    for line in result.summary:
        click.echo(line)
    _wrote(write_sensitivity_tables(result, data_dir) + draw_sensitivity(result, fig_dir),
           data_dir)


# ---------------------------------------------------------------------------------------------
# repro frontier


@click.command("frontier", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--study", "study_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Study file (default experiments/frontier.toml).")
@click.option("--points", type=click.IntRange(min=1, max=100),
              help="LQR weights rho, log-spaced (default: the study file's, 8).")
@click.option("--seeds", type=click.IntRange(min=1, max=1000),
              help="NN seeds (default: the study file's, 10).")
@click.option("--duration", type=DURATION,
              help="Simulated time per run in s, the PD grid's points included (default: the "
                   "study file's).")
@executor_options
@_study_errors
def frontier_cmd(study_file: Path | None, points: int | None, seeds: int | None,
                 duration: float | None, data_dir: Path, fig_dir: Path, force: bool,
                 retry_failed: bool, jobs: int, address: str | None) -> None:
    """The achievable frontier: the optimal linear damper (discrete LQR, damper
    "lqr") swept over its vibration-vs-tracking weight, residual vibration against dynamic
    joint error, with the PD grid of the default sweep, the NN over seeds and rigid-body
    control on the same axes; table data/frontier.csv, figure figures/frontier.png."""
    from repro.figures.frontier import draw_frontier
    from repro.runs.store import RunStore
    from repro.studies.frontier import (
        FRONTIER_FILE,
        load_frontier_spec,
        run_frontier,
        summary_lines,
        write_frontier_table,
    )

    spec = load_frontier_spec(study_file or FRONTIER_FILE, points=points, seeds=seeds,
                              duration=duration)
    click.echo(f"frontier: {len(spec.rhos)} LQR weights, {len(spec.nn_seeds)} NN seeds on "
               f"{spec.trajectory}", err=True)
    with open_executor(jobs, address) as executor:
        click.echo(f"computing on {executor.describe()}", err=True)
        result = run_frontier(spec, RunStore(data_dir), executor, force=force,
                              retry_failed=retry_failed, progress=StudyProgress("frontier"),
                              sweep_progress=StudyProgress("sweep (for the PD points)"))
    _require_results("frontier", result.report)
    for line in summary_lines(result.table):
        click.echo(line)
    _wrote(write_frontier_table(result, data_dir) + draw_frontier(result.table, fig_dir),
           data_dir)


# ---------------------------------------------------------------------------------------------
# repro contest


@click.command("contest", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--study", "study_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Study file (default experiments/contest.toml: the conditions, the dampers, "
                   "the tuning rule's numbers and the budgets).")
@click.option("--condition", "conditions", multiple=True, metavar="NAME",
              help="Only this condition of the study file (repeat for several).")
@click.option("--damper", "dampers", multiple=True, metavar="NAME",
              help="Only these dampers (repeat; a registered name or a user's "
                   "'module:Class' / 'file.py:Class'; default: the study file's).")
@click.option("--per-decade", type=PER_DECADE,
              help="Grid points per decade of every tunable parameter (default: the study "
                   "file's, 1).")
@click.option("--realisations", type=click.IntRange(min=1, max=100),
              help="Realisations (sensor-noise seed i, network seed i) every evaluated point "
                   "runs on (default: the study file's, 5).")
@click.option("--holdout", type=click.IntRange(min=1, max=100),
              help="Fresh realisations each chosen point is read on (default: the study "
                   "file's, 10).")
# max: repro.studies.contest.spec.MAX_ROUNDS (tested equal; the CLI imports no study at start)
@click.option("--refine-rounds", type=click.IntRange(min=0, max=20),
              help="Cap on the search's refinement rounds, the same for every damper "
                   "(default: the study file's, 12; 0: the grid alone).")
@click.option("--check/--no-check", default=None,
              help="Run the convergence check: one more round at doubled effort after the "
                   "search (default: the study file's, on).")
@click.option("--motions/--no-motions", default=True,
              help="Also run the study file's motion variants (input shapers, the ruckig "
                   "profile) with every damper at its tuned point (default: on).")
@click.option("--add", "added", multiple=True, metavar="EXPERIMENT:LABEL",
              help="Place an experiment's run (e.g. fig8:nn, or my.toml:mine) on the "
                   "contest's axes: read in the condition with its trajectory, duration and "
                   "computed-torque gains (repeat for several; data/contest_added.csv).")
@click.option("--robustness", "robustness_plants", type=click.IntRange(min=0, max=1000),
              help="Also run the motion variants with the PD and NN on this many of the "
                   "Monte Carlo's perturbed plants (experiments/montecarlo.toml's draws; the "
                   "shapers stay designed on the nominal modes). Default: the study file's "
                   "robustness_plants.")
@executor_options
@_study_errors
def contest_cmd(study_file: Path | None, conditions: tuple[str, ...],
                dampers: tuple[str, ...], per_decade: int | None, realisations: int | None,
                holdout: int | None, refine_rounds: int | None, check: bool | None,
                motions: bool, added: tuple[str, ...],
                robustness_plants: int | None, data_dir: Path, fig_dir: Path, force: bool,
                retry_failed: bool, jobs: int, address: str | None) -> None:
    """One fair contest between dampers: each damper's declared tunable parameters tuned by
    the same search (a log grid over its ranges, extended upwards until instability bounds
    it, then refined around each reading until no reading can move beyond its interval, at
    most --refine-rounds rounds), every
    point on the same realisations of the sensor noise (and network seeds), its front of
    residual vibration against dynamic joint-2/3 error in each operating condition, every
    damper read at the same tracking-error budgets (x rigid-body control's) on fresh
    realisations the search never saw, with 90 % intervals; the tuned points run in the
    other conditions (transfer) and the claims that compare dampers judged per condition,
    paired: holds, fails or tie. Tables data/contest_*.csv, figure figures/contest.png."""
    from repro.figures.contest import draw_contest, draw_motions
    from repro.runs.store import RunStore
    from repro.studies.contest import (
        ADDED_TABLE,
        CONTEST_FILE,
        convergence_lines,
        load_contest_spec,
        place_runs,
        placed_lines,
        points_table,
        resolve_added,
        run_contest,
        summary_lines,
        write_contest_tables,
    )

    spec = load_contest_spec(study_file or CONTEST_FILE, per_decade=per_decade,
                             realisations=realisations, holdout=holdout,
                             refine_rounds=refine_rounds, check=check,
                             conditions=conditions or None, dampers=dampers or None,
                             with_motions=motions, robustness_plants=robustness_plants)
    resolve_added(added, spec.conditions)  # a bad --add refused now, not after the contest
    from repro.control.registry import display_name
    from repro.studies.contest import memo

    # the memo: the same command on the same inputs and code puts its outputs back (--add's
    # placements are made afresh each time)
    inputs = None if force or retry_failed or added else memo.command_inputs(
        spec, {"conditions": conditions, "dampers": dampers, "per_decade": per_decade,
               "realisations": realisations, "holdout": holdout,
               "refine_rounds": refine_rounds, "check": check, "motions": motions,
               "robustness_plants": robustness_plants}, data_dir, fig_dir)
    record = memo.recall(data_dir, inputs) if inputs is not None else None
    if record is not None:
        click.echo(f"contest: the outputs of an earlier run of this command on the same "
                   f"inputs and code ({memo.memo_stamp(data_dir).parent}): nothing computed "
                   f"or reread (--force recomputes)", err=True)
        for line in record.summary:
            click.echo(line)
        _wrote([Path(p) for p in record.outputs], data_dir)
        return

    click.echo(f"contest: {', '.join(map(display_name, spec.dampers))} in "
               f"{len(spec.conditions)} conditions "
               f"({'; '.join(c.name for c in spec.conditions)}), {spec.per_decade} per "
               f"decade, at most {spec.refine_rounds} refinement rounds, "
               f"{spec.realisations} realisations a point, {spec.holdout} held out, budgets "
               f"{', '.join(f'{b:g}x' for b in spec.budgets)}", err=True)
    with open_executor(jobs, address) as executor:
        click.echo(f"computing on {executor.describe()}", err=True)
        store = RunStore(data_dir)
        result = run_contest(spec, store, executor, force=force,
                             retry_failed=retry_failed, progress=StudyProgress("contest"),
                             echo=lambda line: click.echo(line, err=True))
        placed = place_runs(result, added, store, executor) if added else None
    click.echo(f"{result.computed} runs computed, {result.cached} stored before, "
               f"{result.failed} failed", err=True)
    if result.all_failed():
        click.echo(f"error: every one of the {result.total} runs of the contest failed; "
                   f"nothing written", err=True)
        sys.exit(1)
    printed = [*summary_lines(result.readings, result.transfer, result.claims,
                              result.motions, result.robustness),
               *(convergence_lines(result.convergence) if spec.check else [])]
    extra = []
    if placed is not None:
        from repro.fileio import atomic_write_text

        printed += placed_lines(placed)
        extra = [atomic_write_text(Path(data_dir) / ADDED_TABLE, placed.to_csv(index=False))]
    for line in printed:
        click.echo(line)
    written = (write_contest_tables(result, data_dir)
               + draw_contest(points_table(result), spec.budgets, fig_dir)
               + draw_motions(result.motions, fig_dir) + extra)
    _wrote(written, data_dir)
    if inputs is not None:
        memo.keep(data_dir, inputs, written, printed)


# ---------------------------------------------------------------------------------------------
# repro units


@click.command("units", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--scale", "scales", multiple=True, metavar="UNITS",
              help="Only this damper.delta_units scale, e.g. cm-deg (repeat for several; "
                   "default: the study file's nine).")
@click.option("--prune/--no-prune", default=None,
              help="Run statement (2)'s grid only where (1) and (3) hold (default: the study "
                   "file's).")
@executor_options
@_study_errors
def units_cmd(scales: tuple[str, ...], prune: bool | None, data_dir: Path, fig_dir: Path,
              force: bool, retry_failed: bool, jobs: int, address: str | None) -> None:
    """Units study: for which units of delta (m, cm, mm x rad, mrad, deg) do the
    paper's three PD statements hold together (Kdp = 8 negligible; Kdp = 4, Kdv = 0.25 the
    best; larger gains unstable)? A reading of the paper, not a measurement. Writes
    units_study.csv and figures/units_study.png (and fig7_units/fig9_units at a scale where
    all three hold)."""
    from repro.figures.units import draw_units_study
    from repro.model.params import DELTA_UNITS, ParamsError
    from repro.runs.store import RunStore
    from repro.studies.units import (
        load_units_spec,
        summary_lines,
        units_study,
        write_units_table,
    )

    for s in scales:
        if s not in DELTA_UNITS:
            raise ParamsError(f"--scale: unknown units {s!r} (known: {', '.join(DELTA_UNITS)})")
    spec = load_units_spec(scales=scales or None, prune=prune)
    click.echo(f"units: {len(spec.scales)} scales", err=True)
    with open_executor(jobs, address) as executor:
        click.echo(f"computing on {executor.describe()}", err=True)
        study = units_study(spec, RunStore(data_dir), executor, force=force,
                            retry_failed=retry_failed, progress=StudyProgress("units"))
    if study.points and study.failed == study.points:
        click.echo(f"error: every one of the {study.points} points of the units study failed "
                   f"(see repro runs); nothing written", err=True)
        sys.exit(1)
    for line in summary_lines(study):
        click.echo(line)
    _wrote([write_units_table(study, data_dir), *draw_units_study(study, fig_dir)], data_dir)


# ---------------------------------------------------------------------------------------------
# Scaling benchmark


def echo_bench_sweep(points: int = 8, repeats: int = 3, workers: tuple[int, ...] = (1, 2),
                     duration: float = 8.0, param_file: Path | None = None) -> None:
    """Print the sweep scaling benchmark (``repro bench --sweep`` calls this)."""
    from repro.model.params import load_params
    from repro.studies.sweep import bench_sweep

    if 1 not in workers:
        workers = (1, *workers)
    click.echo(f"bench --sweep: {points} T1-fast points of {duration:g} s, {repeats} repeats, "
               f"warm workers, results stored", err=True)
    b = bench_sweep(load_params(param_file), workers=workers, points=points, repeats=repeats,
                    duration=duration, progress=lambda m: click.echo(f"  {m}", err=True))
    rows = [{"workers": "in-process", "points/s (median)": f"{_median(b.serial_rates):.2f}",
             "repeats": ", ".join(f"{r:.2f}" for r in b.serial_rates), "start-up (s)": "-"}]
    for n in sorted(b.rates):
        rows.append({"workers": str(n), "points/s (median)": f"{b.median(n):.2f}",
                     "repeats": ", ".join(f"{r:.2f}" for r in b.rates[n]),
                     "start-up (s)": f"{b.startup[n]:.1f}"})
    click.echo(format_table(rows, list(rows[0])))
    click.echo(f"per point in process   {b.point_time:.3f} s, of which the closed loop "
               f"{b.loop_time:.3f} s ({b.loop_share:.2f} of the point, median of {b.repeats} pairs "
               f"run in turn; target >= "
               f"0.8); per-point overhead {b.overhead * 1e3:.0f} ms (setup, columns, store)")
    most = max(b.rates)
    click.echo(f"speed-up {most} workers / 1 worker: {b.speedup:.2f}x (target >= 1.8x on 2 "
               f"workers)")


def echo_contest_throughput(points: int | None = None, rounds: int = 3,
                            duration: float | None = None,
                            workers: tuple[int, ...] = (1, 2), condition: str | None = None
                            ) -> None:
    """Print the contest's throughput (``repro bench --sweep``): runs per second of its first
    round's runs on each pool against the loop alone, with the load average."""
    import os

    from repro.studies.bench import contest_configs, run_contest_throughput

    configs = contest_configs(duration, condition)
    first = next(iter(configs.values()))
    points = len(configs) if points is None else min(points, len(configs))
    click.echo(f"bench --sweep: {points} contest runs per round ({len(configs)} in its first "
               f"round in one condition, taken in turn), {first['run']['duration']:g} s "
               f"each, {rounds} rounds, warm workers, results stored", err=True)
    b = run_contest_throughput(configs, workers=workers, points=points, rounds=rounds,
                               progress=lambda m: click.echo(f"  {m}", err=True))
    rows = [{"": "loop alone (in process)", "runs/s (median)": f"{b.loop_rate:.2f}",
             "rounds": ", ".join(f"{1 / t:.2f}" for t in b.loop_times),
             "per worker / loop": "1", "load avg": "-", "start-up (s)": "-"}]
    for n in sorted(b.rates):
        loads = b.loads[n]
        rows.append({"": f"{n} worker{'s' if n > 1 else ''}",
                     "runs/s (median)": f"{b.median_rate(n):.2f}",
                     "rounds": ", ".join(f"{r:.2f}" for r in b.rates[n]),
                     "per worker / loop": f"{b.per_worker_share(n):.2f}",
                     "load avg": f"{min(loads):.2f}-{max(loads):.2f}",
                     "start-up (s)": f"{b.startup[n]:.1f}"})
    click.echo(format_table(rows, list(rows[0])))
    most = max(b.rates)
    click.echo(f"dampers {', '.join(b.dampers)}; per worker / loop: each round's runs/s per "
               f"worker times its runs' loop alone (s per run), median of {b.rounds} rounds "
               f"(target >= 0.8); speed-up {most} workers / 1 worker {b.speedup:.2f}x (rounds "
               f"in turn; target >= 1.8x); load average now {os.getloadavg()[0]:.2f}")


def _median(values: tuple[float, ...]) -> float:
    import statistics

    return statistics.median(values)


@click.command("bench-sweep", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--points", type=click.IntRange(min=2, max=1000), default=8, show_default=True,
              help="Sweep points per timed repeat.")
@click.option("--repeats", type=REPEATS, default=3, show_default=True,
              help="Timed repeats; the median is reported.")
@click.option("--workers", "-w", multiple=True, type=JOBS,
              help="Worker counts to time (repeat; default 1 and 2).")
@click.option("--duration", type=DURATION, default=8.0,
              show_default=True, help="Simulated time per point, s.")
@click.option("--params", "param_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Parameter file (default experiments/base.toml).")
@_study_errors
def bench_sweep_cmd(points: int, repeats: int, workers: tuple[int, ...], duration: float,
                    param_file: Path | None) -> None:
    """Points per second of a sweep on 1 and 2 worker processes (median of repeats) and the
    speed-up; the same report as ``repro bench --sweep``."""
    echo_bench_sweep(points, repeats, workers or (1, 2), duration, param_file)


#: The commands to register on the main group (``main.add_command``).
# ---------------------------------------------------------------------------------------------
# repro trajectories --design, repro excitation (issue 12 section 2)


@click.command("trajectories", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--design", is_flag=True, required=True,
              help="Design T1-fast, T1-slow and T2's durations from the torque limits.")
@click.option("--write", is_flag=True,
              help="Write the designed lines into experiments/base.toml (default: print them).")
@_study_errors
def trajectories_cmd(design: bool, write: bool) -> None:
    """Design the experiments' durations from the arm's limits: T1-fast is the shortest move
    of trajectories.profile whose peak torque on joints 2 and 3 (fixed-base inverse dynamics
    with armature and friction) stays within trajectories.design_torque_fraction of
    arm.torque_limit, T1-slow trajectories.slow_factor times it, T2 by the same rule. Prints
    the base.toml lines (their source is this command), or writes them with --write."""
    from repro.model.params import BASE_FILE, load_params
    from repro.studies.trajectory_design import design_lines, write_design

    lines = design_lines(load_params())
    click.echo("[trajectories]")
    for line in lines:
        click.echo(line)
    if write:
        _wrote([write_design(lines, BASE_FILE)])


@click.command("excitation", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--study", "study_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Study file (default experiments/excitation.toml).")
@executor_options
@_study_errors
def excitation_cmd(study_file: Path | None, data_dir: Path, fig_dir: Path, force: bool,
                   retry_failed: bool, jobs: int, address: str | None) -> None:
    """Residual vibration after T1 against move time for each velocity profile under
    rigid-body control only, with the sensors' noise floor and the designed durations
    marked (figure and data/excitation.csv); then each figure's undamped run in units of the
    noise floor (when the experiments are stored)."""
    from repro.figures.excitation import draw_excitation
    from repro.runs.store import RunStore
    from repro.studies.excitation import (
        EXCITATION_FILE,
        excitation_lines,
        load_excitation_spec,
        run_excitation,
        undamped_lines,
        write_excitation_table,
    )

    spec = load_excitation_spec(study_file or EXCITATION_FILE)
    store = RunStore(data_dir)
    with open_executor(jobs, address) as executor:
        study = run_excitation(spec, store, executor, force=force, retry_failed=retry_failed,
                               progress=StudyProgress("excitation"))
    _require_results("excitation study", study.report)
    for line in excitation_lines(study):
        click.echo(line)
    try:
        for line in undamped_lines(store):
            click.echo(line)
    except LookupError as e:
        click.echo(f"undamped runs: {e}", err=True)
    _wrote([write_excitation_table(study, data_dir), *draw_excitation(study, fig_dir)],
           data_dir)


@click.command("resonance", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--study", "study_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Study file (default experiments/resonance.toml).")
@click.option("--data-dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("data"), show_default=True, callback=writable_dir,
              help="Where the tables go.")
@click.option("--fig-dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("figures"), show_default=True, callback=writable_dir,
              help="Where the figure goes.")
@click.option("--write", is_flag=True,
              help="Write the identified modes into the parameter file the study reads "
                   "(its params; experiments/base.toml by default): "
                   "trajectories.shaper_frequencies, shaper_damping, keeping its comments.")
@_study_errors
def resonance_cmd(study_file: Path | None, data_dir: Path, fig_dir: Path, write: bool) -> None:
    """The platform's modes identified from the rope sensors (matrix pencil on free decays
    after a pulse on joints 2 and 3 at the poses of T1 and T2, and after a rigid-only T1-fast)
    against the linearised model's, the model's spread over the motions' poses, and the input
    shapers (ZV, ZVD, EI, multi-mode) designed from the rest pose's modes with their residuals
    and sensitivity curves (data/resonance.csv, data/shapers.csv, figures/shapers.png). A
    warning: line where base.toml's shaper design numbers differ from the identification
    beyond the study file's tolerances; --write writes the identified ones there."""
    from repro.figures.shapers import draw_shapers
    from repro.model.params import load_params
    from repro.studies.resonance import (
        DESIGN_KEYS,
        RESONANCE_FILE,
        design_lines,
        load_resonance_spec,
        resonance_lines,
        run_resonance,
        write_design,
        write_resonance_tables,
    )
    from repro.studies.trajectory_design import check_design_target

    spec = load_resonance_spec(study_file or RESONANCE_FILE)
    # the file whose modes these are: the study's own parameter file (the last of its chain)
    target = Path(spec.params.files[-1])
    if write:  # refused now, not after the minute of identification
        check_design_target(DESIGN_KEYS, target)
    study = run_resonance(spec)
    if write:  # the lines first: a refused write leaves no table half-updated beside it
        click.echo("[trajectories]")
        for line in design_lines(study):
            click.echo(line)
        _wrote([write_design(study, target)])
        # the check below then reads the file as written
        study = dataclasses.replace(study, spec=dataclasses.replace(
            study.spec, params=load_params(target)))
    for line in resonance_lines(study):
        click.echo(line)
    _wrote([*write_resonance_tables(study, data_dir), *draw_shapers(study, fig_dir)],
           data_dir)


@click.command("linearize", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--pose", default="rest", show_default=True, metavar="NAME|ANGLES",
              help="Where to linearise: rest, T1-far, T2-half (repro resonance's poses) or "
                   "six comma-separated joint angles in rad (e.g. --pose=0,-0.5,0.5,0,0,0).")
@click.option("--servo", type=click.Choice(("closed", "open")), default="closed",
              show_default=True, help="The computed-torque servo closed around the plant, or "
                                      "the plant alone under the equilibrium's torque held.")
@click.option("--friction", type=click.Choice(("zone", "off")), default="zone",
              show_default=True, help="The Coulomb law by its slope at rest (zone, as repro "
                                      "resonance's model) or viscous friction only (off).")
@click.option("--rates", is_flag=True, help="Also the outputs' rates (gamma_dot ... m3_dot).")
@click.option("--out", type=click.Path(path_type=Path), metavar="FILE.npz",
              help="Write A, B, C, D, dt, the pose and the names and units here (numpy .npz; "
                   "repro.identify.linear_model.load_plant reads it).")
@click.option("--pulse", "pulse_scale", type=SCALE, default=None, metavar="SCALE",
              help="Also measure the model against the nonlinear loop: a pulse on joints 2 "
                   "and 3 of SCALE x repro resonance's (0.01: small enough to be linear).")
@click.option("--params", "param_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Parameter file (default experiments/base.toml).")
@_study_errors
def linearize_cmd(pose: str, servo: str, friction: str, rates: bool, out: Path | None,
                  pulse_scale: float | None, param_file: Path | None) -> None:
    """The sampled loop (64 Hz, zero-order hold) linearised about a pose as a python-control
    StateSpace from the dampers' torques u_d2, u_d3 (N m) to the deflections gamma (m), alpha,
    beta (rad) and the rope readings m1..m3 (m), servo closed (or open): its size, names and
    modes (natural frequency and damping ratio of the discrete poles); --out writes it,
    --pulse measures it against a small pulse through the nonlinear loop
    (repro.identify.linear_model)."""
    from repro.identify.linear_model import (
        check_target,
        linear_plant,
        match_lines,
        pulse_match,
        resolve_pose,
        save_plant,
        summary_lines,
    )
    from repro.model.params import load_params

    if out is not None:
        check_target(out)
    p = load_params(param_file)
    angles = resolve_pose(p, pose)
    plant = linear_plant(p, angles, servo=servo, friction=friction, rates=rates)
    for line in summary_lines(plant, pose):
        click.echo(line)
    if pulse_scale is not None:
        for line in match_lines(pulse_match(p, plant, scale=pulse_scale)):
            click.echo(line)
    if out is not None:
        _wrote([save_plant(plant, out)])


#: The commands to register on the main group (``main.add_command``).
STUDY_COMMANDS = (sweep_group, montecarlo_cmd, sensitivity_cmd, bench_sweep_cmd, frontier_cmd,
                  contest_cmd, units_cmd, trajectories_cmd, excitation_cmd, resonance_cmd,
                  linearize_cmd)
