"""The ``repro`` command line: a thin shell over library functions.

Every command turns bad input into one line on stderr and exit status 2 (click's usage-error
convention); library code raises :class:`repro.model.params.ParamsError` or
:class:`click.UsageError`.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import click

from repro import __version__
from repro.cli_animate import animate_cmd
from repro.cli_common import (
    DURATION,
    FIGURE,
    GAIN,
    JOBS,
    PLACEMENT_SAMPLES,
    SCALE,
    SEED,
    SUBSTEPS,
    LazyChoice,
    LazyHelpOption,
    StudyProgress,
    data_dir_option,
    executor_options,
    fig_dir_option,
    friendly_errors,
    open_executor,
    report_option,
)
from repro.cli_realtime import realtime_cmd
from repro.text import format_table

# Every module below the command line is imported when a command runs (or shows its own
# help), never by ``repro --help`` (issue 34 item 7: it starts in a tenth of a second).


def load_params(path: Path | None = None) -> Any:
    """:func:`repro.model.params.load_params`, imported when a command runs."""
    from repro.model.params import load_params as load

    return load(path)


def _bench_cases() -> tuple[str, ...]:
    from repro.studies.bench import CASES

    return tuple(CASES)


def _damper_names() -> tuple[str, ...]:
    from repro.control.registry import damper_names

    return damper_names()


def _damper_help() -> str:
    from repro.control.registry import DAMPERS

    return "u_d: " + "; ".join(f"{k.name}: {k.description}" for k in DAMPERS.values()) + "."


def _budget_help() -> str:
    from repro.control.contain import BUDGET_BASE, BUDGET_ENV, BUDGET_PER_SECOND

    return ("s of its own time a user's damper may take in each run (default "
            f"{BUDGET_BASE:g} s + {BUDGET_PER_SECOND:g} x the run's simulated s; also "
            f"${BUDGET_ENV}); a damper over it is killed and its run stored failed.")


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="repro")
def main() -> None:
    """Reproduce, in simulation, Bassan, Talebi, Patel & Moallem: "Real-Time Vibration Control
    of an Industrial Manipulator Mounted on a Compliant Base" (PUMA 560 on a spring-supported
    platform, computed-torque control, PD and neural-network vibration dampers)."""


@main.command("params", short_help="Validate a parameter file; print values, units and sources.")
@click.argument("file", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the resolved parameters as JSON.")
@friendly_errors
def params_cmd(file: Path | None, as_json: bool) -> None:
    """Validate a parameter FILE (default experiments/base.toml) and print every resolved
    parameter with its value, unit and source."""
    from repro.model.params import read_toml
    from repro.pipeline import design_warnings
    from repro.runs.experiment import check_file, foreign_code_lines, load_experiment

    p = check_file(file)
    # the foreign code the file's runs execute (issue 23); beside the JSON, never in it
    foreign = (foreign_code_lines(load_experiment(file))
               if file is not None and "runs" in read_toml(file) else [])
    # a designed duration that no longer meets its rule after an edit (issue 24)
    warned = design_warnings(p)
    if as_json:
        click.echo(p.to_json())
        for line in foreign + warned:
            click.echo(line, err=True)
        return
    rows = p.rows()
    click.echo(format_table(rows, ["name", "value", "unit", "source"]))
    for line in foreign + warned:
        click.echo(line)


@main.command("bench")
@click.option("--params", "param_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Parameter file (default experiments/base.toml).")
@click.option("--runs", default=5, show_default=True, type=click.IntRange(min=3, max=100),
              help="Timed runs (with --sweep: timed rounds); the median is reported.")
@click.option("--substeps", type=SUBSTEPS,
              help="Integrator steps per 64 Hz sample (default: the parameter file's).")
@click.option("--damper", "-d", "dampers", multiple=True, type=LazyChoice(_bench_cases),
              help="Loops to time (repeat; default all): rigid (computed torque alone) and "
              "each damper with the rope sensors in the loop.")
@click.option("--sweep", is_flag=True, help="Instead: the contest's throughput, runs per "
              "second of its first round's runs on 1 and 2 workers against the loop alone.")
@click.option("--points", type=click.IntRange(min=1, max=1000),
              help="With --sweep: contest runs per timed round (default: the condition's "
              "whole first round, the size of batch the contest hands its workers most of its "
              "runs in; a small round times its last runs' wait for each other more often).")
@click.option("--duration", type=DURATION,
              help="With --sweep or --env: simulated s per run (default: the contest "
              "condition's).")
@click.option("--env", "env", is_flag=True, help="Instead: the Gymnasium environment's CPU "
              "time per step against the batch loop's per sample, in the same process "
              "(repro.env.bench; --runs rounds in turn, medians).")
@click.option("--condition", metavar="NAME", help="With --env: the contest condition "
              "(default: T1-fast, Kp 100).")
@friendly_errors
def bench_cmd(param_file: Path | None, runs: int, substeps: int | None,
              dampers: tuple[str, ...], sweep: bool, points: int | None,
              duration: float | None, env: bool, condition: str | None) -> None:
    """Time the closed loop (computed torque at 64 Hz with zero-order hold on the fast
    joint-2/3 bench motion) and compare it with a run at a 4x finer step and with the plant
    alone (the ceiling), for rigid-body control and each damper. --env: the Gymnasium
    environment's step against the batch loop's sample instead."""
    from repro.studies.bench import run_bench

    if env:
        from repro.env.bench import env_bench_lines, run_env_bench
        from repro.env.platform_env import DEFAULT_CONDITION

        if sweep or param_file is not None or substeps is not None or dampers:
            raise click.BadParameter("--env times the contest condition's environment: "
                                     "only --runs, --duration and --condition apply",
                                     param_hint="--env")
        try:
            b = run_env_bench(condition or DEFAULT_CONDITION, rounds=runs, duration=duration)
        except ValueError as e:
            raise click.BadParameter(str(e), param_hint="--condition") from None
        for line in env_bench_lines(b):
            click.echo(line)
        return
    if condition is not None:
        raise click.BadParameter("only with --env", param_hint="--condition")
    if sweep:
        from repro.cli_studies import echo_contest_throughput

        if param_file is not None:
            raise click.BadParameter("the contest's runs use its own study file "
                                     "(experiments/contest.toml)", param_hint="--params")
        echo_contest_throughput(points=points, rounds=runs, duration=duration)
        return

    p = load_params(param_file)
    cases = [c for c in _bench_cases() if not dampers or c in dampers]
    click.echo(f"bench: {p.bench.duration:g} s simulated per run, {runs} runs per loop",
               err=True)
    targets = {"rigid": 300, "nn": 250}
    results = [run_bench(p, runs=runs, substeps=substeps, case=case,
                         progress=lambda msg: click.echo(f"  {msg}", err=True))
               for case in cases]
    load = os.getloadavg()[0]
    h = results[0].sample_time / results[0].substeps
    click.echo(f"integrator step        {h * 1e3:.3f} ms ({results[0].substeps} per sample, "
               f"{p.simulation.integrator})")
    titles = {"rigid": "rigid-only (computed torque, sensors read after the run)",
              "nn": "NN damper and rope sensors in the loop"}
    for r in results:
        if r.case not in titles:
            continue
        click.echo(f"{titles[r.case]}:")
        click.echo(f"  wall time per run      {r.wall_median:.3f} s (median of {r.runs}; "
                   f"min {min(r.wall_times):.3f}, max {max(r.wall_times):.3f})")
        click.echo(f"  real-time factor       {r.real_time_factor:.1f}x wall, "
                   f"{r.cpu_real_time_factor:.1f}x CPU (target >= {targets[r.case]}x)")
        note = ("target <= 1e-6" if r.case == "rigid" else
                "not an integrator error: a reading one A/D code apart trains the NN apart")
        click.echo(f"  max joint-angle error  {r.max_joint_error:.2e} rad vs {r.refine}x finer "
                   f"step ({note})")
        click.echo(f"  controller per sample  {r.controller_time_median * 1e6:.1f} us median, "
                   f"{r.controller_time_max * 1e6:.1f} us max (budget "
                   f"{r.sample_time * 1e3:.1f} ms)")
        click.echo(f"  plant alone (ceiling)  {r.plant_real_time_factor:.1f}x CPU: Exudyn "
                   f"integrating the loop's torques, nothing else (its joint angles differ "
                   f"from the loop's by {r.replay_max_difference:.1e} rad)")
        click.echo(f"  loop / plant alone     {r.loop_share_of_ceiling:.2f} (median of "
                   f"{r.runs} pairs run in turn; 1 = the controller, dampers and sensors "
                   f"cost nothing)")
    click.echo(f"each loop against its plant alone (CPU real-time factors, medians of {runs} "
               f"pairs run in turn; load average {load:.2f}; issue 25's targets: rigid >= "
               f"0.9, nn >= 0.8):")
    click.echo(format_table([{"loop": r.case, "loop x": f"{r.cpu_real_time_factor:.1f}",
                              "plant alone x": f"{r.plant_real_time_factor:.1f}",
                              "loop / plant alone": f"{r.loop_share_of_ceiling:.2f}",
                              "vs plant (rad)": f"{r.replay_max_difference:.1e}"}
                             for r in results],
                            ["loop", "loop x", "plant alone x", "loop / plant alone",
                             "vs plant (rad)"]))


@main.command("plant", short_help="The plant (eq 1): mass, static sag, frequencies.")
@click.option("--params", "param_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Parameter file (default experiments/base.toml).")
@friendly_errors
def plant_cmd(param_file: Path | None) -> None:
    """Describe the plant of eq. 1: masses, static sag at the rest pose, damping coefficients,
    the platform's natural frequencies with the arm at rest (locked, and held by its servo with
    and without the motors' armature) and the motors at the link side."""
    from repro.pipeline import plant_text

    click.echo(plant_text(load_params(param_file)))


@main.command("reproduce")
@executor_options
@report_option("Where the report is written.")
@click.option("--sensitivity", is_flag=True,
              help="Also the claim sensitivity map (about 600 runs: minutes).")
@click.option("--every-experiment-file", is_flag=True,
              help="Also run every other experiment file in experiments/ (by default only "
                   "the pipeline's own, fig7 .. fig10).")
@friendly_errors
def reproduce_cmd(data_dir: Path, fig_dir: Path, force: bool, retry_failed: bool, jobs: int,
                  address: str | None, report: Path, sensitivity: bool,
                  every_experiment_file: bool) -> None:
    """Everything, in order (repro.pipeline.reproduce; what make reproduce runs). Stored runs
    and up-to-date studies are reused (a study's stamp DATA_DIR/<study>.key); DATA_DIR and
    FIG_DIR below are --data-dir and --fig-dir.

    \b
    the plant's summary          printed only
    the sign matrix (eq. 14)     DATA_DIR/sign_matrix.json, FIG_DIR/sign_identification.png
    sensor placement (IV.A)      DATA_DIR/placement.csv, placement.txt, FIG_DIR/placement.png
    every experiment's runs      DATA_DIR/<key>.parquet (experiments/fig7.toml ... fig10.toml)
    excitation                   DATA_DIR/excitation.csv, FIG_DIR/excitation.png
    the paper's claims           DATA_DIR/claims.txt (the table repro check prints)
    PD gain sweep (T1-fast)      DATA_DIR/sweep_pd_*.csv, FIG_DIR/sweep_pd_*.png
    robustness Monte Carlo       DATA_DIR/montecarlo_*.csv, FIG_DIR/montecarlo.png
    the contest between dampers  DATA_DIR/contest_*.csv, FIG_DIR/contest.png,
                                 contest_motions.png
    units of the PD gains        DATA_DIR/units_study.csv, FIG_DIR/units_study.png
    claim sensitivity map        DATA_DIR/sensitivity.csv, FIG_DIR/sensitivity*.png
                                 (only with --sensitivity)
    figures 6-10                 FIG_DIR/fig6.png ... fig10.png and .svg
    Fig. 8 animated              FIG_DIR/animation-fig8.mp4 and .png
    the report                   --report (REPORT.md; DATA_DIR-REPORT.md beside another
                                 --data-dir)

    --force recomputes every run and study; --retry-failed only the runs stored as failed;
    --jobs and --address say where the runs are computed; only the pipeline's experiment
    files run unless --every-experiment-file."""
    from repro.pipeline import reproduce

    with open_executor(jobs, address) as executor:
        reproduce(data_dir, fig_dir, report, executor, force=force,
                  retry_failed=retry_failed, sensitivity=sensitivity, echo=click.echo,
                  progress=StudyProgress, every_experiment_file=every_experiment_file)


@main.command("status")
@data_dir_option()
@fig_dir_option(writes=False)
@report_option("The report whose stamp is checked.")
@click.option("--sensitivity", is_flag=True, help="Also the claim sensitivity map's stage.")
@friendly_errors
def status_cmd(data_dir: Path, fig_dir: Path, report: Path, sensitivity: bool) -> None:
    """What repro reproduce would recompute, and why, without computing or writing anything
    (like make -n): for every stage, "up to date", "stale" with the reason (never run here,
    its inputs changed, an output missing or changed since its stamp) and the files it
    rewrites, or "restore" (an edit reverted: reproduce puts back the kept outputs of these
    inputs, named where they differ from the files there now), and how many of the
    experiments' runs are stored. Exit status 0 either way; the last line counts the stale
    stages and those to restore."""
    from repro.pipeline import reproduce

    done = reproduce(data_dir, fig_dir, report, sensitivity=sensitivity, echo=click.echo,
                     dry_run=True)
    n, k = len(done.stale), len(done.restored)
    parts = [f"{n} stage{'s' * (n != 1)} stale"
             + (f" ({', '.join(done.stale)}): repro reproduce recomputes them" if n else "")]
    if k:
        parts.append(f"{k} to restore ({', '.join(done.restored)}): repro reproduce puts "
                     f"their kept outputs back")
    click.echo("; ".join(parts) + ("" if n or k else ": nothing to do"))


@main.command("identify-signs",
              short_help="Identify the sign matrix (eq 14) by pulsing the joints.")
@click.option("--params", "param_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Parameter file (default experiments/base.toml).")
@data_dir_option("Where sign_matrix.json is written.", writes=True)
@fig_dir_option("Where the evidence figure is written.")
@click.option("--pulse-scale", type=SCALE, default=1.0,
              show_default=True, help="Multiply the identification pulses by this.")
@click.option("--quiet", is_flag=True, help="Print only the comparison with eq. 15.")
@friendly_errors
def identify_signs_cmd(param_file: Path | None, data_dir: Path, fig_dir: Path,
                       pulse_scale: float, quiet: bool) -> None:
    """Identify the sign matrix of eq. 14 the paper's way: pulse each joint from the rest pose
    and record the direction of each deflection and deflection rate; compare with eq. 15."""
    from repro.figures.signs import plot_sign_identification
    from repro.fileio import atomic_write_text
    from repro.identify.signs import SIGNALS, compare_with_paper, identify_signs

    p = load_params(param_file)
    click.echo("identify-signs: 6 pulses from the rest pose ...", err=True)
    ident = identify_signs(p, pulse_scale=pulse_scale)
    header = ["", *SIGNALS]

    def matrix_rows(m: Any, names: list[str]) -> list[dict[str, Any]]:
        return [dict(zip(header, [names[i], *(f"{int(v):+d}" for v in row)], strict=True))
                for i, row in enumerate(m)]

    joints = [f"u{j + 1}" for j in range(6)]
    echo = (lambda *a, **k: None) if quiet else click.echo
    echo(f"identified signs (read {ident.read_time * 1e3:.1f} ms after the pulse starts):")
    echo(format_table(matrix_rows(ident.matrix, joints), header))
    echo("\nresponse per N m at the read instant (m or rad, and per s):")
    echo(format_table([dict(zip(header, [joints[i], *(f"{v:+.2e}" for v in row)],
                                      strict=True)) for i, row in enumerate(ident.response)],
                            header))
    echo("\nquasi-static signs (new equilibrium under a sustained torque):")
    qs_header = ["", *SIGNALS[:3]]
    echo(format_table([dict(zip(qs_header, [joints[i], *(f"{int(v):+d}" for v in row)],
                                      strict=True)) for i, row in enumerate(ident.quasi_static)],
                            qs_header))
    click.echo("\nused by the dampers (rows of joints 2 and 3 only, section V) vs eq. 15:")
    rows = compare_with_paper(ident.used, p.damper.paper_sign_matrix)
    click.echo(format_table(rows, ["joint", "signal", "identified", "paper", "agree"]))
    agree = sum(r["agree"] for r in rows)
    click.echo(f"{agree} of {len(rows)} entries agree with eq. 15")
    out = atomic_write_text(data_dir / "sign_matrix.json", ident.to_json())
    fig = plot_sign_identification(ident, fig_dir / "sign_identification.png")
    click.echo(f"wrote {out} and {fig}")
    _invalidate(data_dir, [out, fig])


@main.command("calibrate-nn")
@click.option("--params", "param_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Parameter file (default experiments/base.toml).")
@click.option("--jobs", "-j", type=JOBS, default=1, show_default=True,
              help="Local worker processes (1: compute in this process).")
@friendly_errors
def calibrate_nn_cmd(param_file: Path | None, jobs: int) -> None:
    """Calibrate the NN damper's eta K1 and eta K2 on their own target (free decays after
    pulses on joints 2 and 3 at two poses on the nominal and perturbed plants; stable at 3x the
    gains there and on the bench motion; never the paper's T1/T2; the rule is in
    repro/studies/calibration.py) and print the grid, the margin and the ablation."""
    import time

    from repro.analysis.metric_registry import REGISTRY, value_text
    from repro.analysis.metric_registry import name as metric_name
    from repro.studies.calibration import MARGIN, calibrate_nn

    start = time.perf_counter()
    p = load_params(param_file)
    with open_executor(jobs, None) as executor:
        res = calibrate_nn(p, executor, progress=lambda msg: click.echo(f"  {msg}", err=True))
    pulses = [s for s in res.scenarios if s.is_pulse]
    click.echo(f"{len(pulses)} pulse scenarios ({REGISTRY['calibration_ratio'].describe()}) "
               f"and {len(res.scenarios) - len(pulses)} motion scenario")
    rows = [{"eta K1": pt.k1, "eta K2": pt.k2,
             "status": "ok" if pt.stable else f"unstable ({pt.first_unstable()})",
             metric_name("calibration_ratio"): f"{pt.residual_ratio:.3f}",
             "max over the scenarios": f"{max(pt.ratios.values()):.3f}" if pt.stable
             else "nan",
             f"stable at {MARGIN:g}x": "yes" if pt.stable_at_margin else
             f"no ({pt.first_unstable(True) or '-'})"}
            for pt in res.points]
    click.echo(format_table(rows, list(rows[0]), width=80))
    best = res.chosen
    click.echo(f"chosen: eta K1 = {best.k1:g}, eta K2 = {best.k2:g} "
               f"({value_text('calibration_ratio', best.residual_ratio, 3)}); set nn.eta = 1, "
               f"nn.k1, nn.k2")
    beyond = (f"unstable at {res.margin_unstable:g}x ({res.margin_failure})"
              if res.margin_failure else "no probe unstable")
    click.echo(f"margin: stable on every scenario up to {res.margin_stable:g}x the chosen "
               f"gains, {beyond}")
    click.echo("ablation on the pulse scenarios (chosen gains):")
    click.echo(format_table([{k: (f"{v:.3f}" if isinstance(v, float) else v)
                              for k, v in r.items()} for r in res.ablation],
                            list(res.ablation[0]), width=80))
    click.echo(f"run time {time.perf_counter() - start:.0f} s ({jobs} job"
               f"{'s' if jobs != 1 else ''})")


@main.command("simulate")
@click.option("--params", "param_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Parameter file (default experiments/base.toml).")
@click.option("--damper", type=LazyChoice(_damper_names), default="none",
              show_default=True, cls=LazyHelpOption, help_text=_damper_help)
@click.option("--kdp", type=GAIN, help="K_dp of eq. 13, with --damper pd (default: the "
              "parameter file's).")
@click.option("--kdv", type=GAIN, help="K_dv of eq. 13, with --damper pd (default: the "
              "parameter file's).")
@click.option("--trajectory", default="bench", show_default=True,
              help="Desired motion: bench (the benchmark's moves), T1-fast, T1-slow, T2, hold.")
@click.option("--duration", type=DURATION,
              help="Simulated time in s (default: bench.duration).")
@friendly_errors
def simulate_cmd(param_file: Path | None, damper: str, kdp: float | None, kdv: float | None,
                 trajectory: str, duration: float | None) -> None:
    """Run one closed loop (computed torque + optional damper at 64 Hz) and print its key
    numbers: status, residual vibration, joint error and controller time per sample."""
    import numpy as np

    from repro.analysis.metric_registry import label as metric_label
    from repro.analysis.metric_registry import name as metric_name
    from repro.analysis.metrics import rms_about_mean
    from repro.control.registry import damper_kind, make_damper
    from repro.identify.signs import sign_matrix
    from repro.loop.simulate import simulate
    from repro.loop.trajectories import bench_motion, make_trajectory

    given = [name for name, v in (("--kdp", kdp), ("--kdv", kdv)) if v is not None]
    if given and damper != "pd":
        click.echo(f"error: {' and '.join(given)}: the PD damper's gains (eq. 13); --damper "
                   f"{damper} does not use them (add --damper pd)", err=True)
        sys.exit(2)
    p = load_params(param_file)
    changes = {k: v for k, v in (("damper.kdp", kdp), ("damper.kdv", kdv)) if v is not None}
    if changes:
        p = p.replace(**changes)
    ts = 1.0 / p.simulation.sample_rate
    if duration is not None and round(duration / ts) < 1:
        raise click.BadParameter(f"{duration:g} s is less than one sample (Ts = {ts:g} s)",
                                 param_hint="--duration")
    if trajectory == "bench":
        motion = bench_motion(p)
    else:
        try:
            motion = make_trajectory(p, trajectory)
        except ValueError as e:
            raise click.BadParameter(f"{e} or bench", param_hint="--trajectory") from None
    signs = sign_matrix(p) if damper_kind(damper).uses_sign_matrix else None
    from repro.runs.experiment import resolve_designs

    keys = damper_kind(damper).design
    design = resolve_designs(p, keys, None if trajectory == "bench" else trajectory) \
        if keys else None
    r = simulate(p, motion, duration or p.bench.duration,
                 damper=make_damper(p, damper, signs, design))
    end = getattr(motion, "motion_time", 0.0)
    after = r.t >= end
    click.echo(f"status                      {r.status}" + (f" ({r.reason})" if r.reason else ""))
    if np.any(after):
        rms = [rms_about_mean(r.delta[after, i]) for i in range(3)]
        click.echo(f"{metric_name('residual_deflection')}, motion end t = {end:g} s:  gamma "
                   f"{1e3 * rms[0]:.4f} mm, alpha {1e3 * rms[1]:.4f} mrad, beta "
                   f"{1e3 * rms[2]:.4f} mrad")
    err = np.sqrt(np.mean(r.joint_error**2, axis=0))
    click.echo(f"{metric_label('joint_error_each')} joints 1-6  "
               + ", ".join(f"{1e3 * v:.3f}" for v in err))
    click.echo(f"{metric_label('peak_damper_torque')} all joints  {np.max(np.abs(r.u_d)):.3f}")
    for key, values in r.damper_state.items():
        click.echo(f"{key:28s}{values[-1]:.4g} (final)")
    ct = r.compute_time
    click.echo(f"controller time per sample  {np.median(ct) * 1e6:.0f} us median, "
               f"{np.max(ct) * 1e6:.0f} us max, budget {1e6 / p.simulation.sample_rate:.0f} us")


@main.command("run")
@click.argument("experiments", nargs=-1, required=True)
@executor_options
@click.option("--damper-budget", type=click.FloatRange(min=0.0, min_open=True, max=1e6),
              metavar="S", cls=LazyHelpOption, help_text=_budget_help)
@friendly_errors
def run_cmd(experiments: tuple[str, ...], data_dir: Path, fig_dir: Path, force: bool,
            retry_failed: bool, jobs: int, address: str | None,
            damper_budget: float | None) -> None:
    """Run the runs of EXPERIMENTS (names such as fig7, or paths of experiment files) that are
    not stored yet, and print their status and key numbers. Exit status 1 if a run failed.
    A damper that is not built in (``file.py:Class``, ``module:Class``) is listed with its
    file's sha256 and runs contained (its own process, a time budget: --damper-budget)."""
    from repro.runs.experiment import foreign_code_lines, load_experiment, run_experiments
    from repro.runs.store import RunStore

    data_dir = data_dir.absolute()  # before any damper runs (a damper's chdir moves nothing)
    loaded = [load_experiment(e) for e in experiments]  # all errors before any work
    for experiment in loaded:
        for line in foreign_code_lines(experiment):
            click.echo(line, err=True)
    with open_executor(jobs, address) as executor:
        report = run_experiments(loaded, RunStore(data_dir), executor, force=force,
                                 retry_failed=retry_failed, progress=StudyProgress("runs"),
                                 damper_budget=damper_budget)
    rows = [_run_row(name, stored) for name, stored in report.runs.items()]
    click.echo(format_table(rows, list(rows[0])))
    failed = sorted(set(report.failed))
    if failed:  # a failed run is no result: say so in the exit status too
        click.echo(f"error: {len(failed)} of {len(report.runs)} runs failed "
                   f"({', '.join(failed[:3])}{', ...' if len(failed) > 3 else ''}: see the "
                   f"reason column; --retry-failed runs them again)", err=True)
        sys.exit(1)


@main.command("runs")
@data_dir_option("The run store.", must_exist=True)
@friendly_errors
def runs_cmd(data_dir: Path) -> None:
    """List the stored runs: label, status, duration, wall time and key numbers."""
    from repro.runs.store import RunStore

    store = RunStore(data_dir)
    summaries = store.list_runs()
    if not summaries:
        click.echo(f"no runs stored in {data_dir}")
        return
    rows = []
    for s_ in summaries:
        row = {"key": s_.key[:12], "label": s_.label, "status": s_.status,
               "simulated (s)": f"{s_.duration:.2f}", "wall (s)": f"{s_.wall_time:.2f}",
               "current code": "yes" if s_.current_code else "no", "reason": s_.reason}
        rows.append(row)
    click.echo(format_table(rows, list(rows[0])))


def _run_row(name: str, stored: Any) -> dict[str, Any]:
    """One line of key numbers of a stored run."""
    from repro.analysis.metric_registry import label as metric_label
    from repro.analysis.metric_registry import measure
    from repro.analysis.metrics import residual_rms

    row: dict[str, Any] = {"run": name, "status": stored.status}
    end = stored.end_time
    have = set(stored.to_pandas().columns) if end == end else set()  # a failed run: t only
    for c in ("m2", "m3"):
        r = residual_rms(stored, c, stored.motion_time, end) if c in have else float("nan")
        row[f"{c} {metric_label('sensor_residual')}"] = "-" if r != r else f"{1e3 * r:.4f}"
    joints = {f"theta{j}" for j in (2, 3)} | {f"theta_des{j}" for j in (2, 3)}
    err = measure("joint_error", stored) if joints <= have else float("nan")
    row[metric_label("joint_error")] = "-" if err != err else f"{1e3 * float(err):.3f}"
    row["reason"] = stored.reason
    return row


@main.command("fig6", short_help="Draw Fig 6: the trajectories T1 (slow, fast) and T2.")
@fig_dir_option("Where the figure goes.")
@click.option("--params", "param_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Parameter file (default experiments/base.toml).")
@friendly_errors
def fig6_cmd(fig_dir: Path, param_file: Path | None = None) -> None:
    """Draw Fig. 6: the trajectories T1 (slow, fast) and T2."""
    from repro.figures.fig6 import draw_fig6

    paths = draw_fig6(load_params(param_file), fig_dir)
    click.echo("wrote " + ", ".join(str(p) for p in paths))


def _figure_command(n: int) -> click.Command:
    @click.command(f"fig{n}", short_help=f"Draw Fig {n} from stored runs (runs what is missing).")
    @data_dir_option("The run store.", writes=True)
    @fig_dir_option("Where the figure goes.")
    @click.option("--jobs", "-j", default=1, show_default=True, type=JOBS,
                  help="Runs computed in parallel, if any are missing.")
    @friendly_errors
    def command(data_dir: Path, fig_dir: Path, jobs: int) -> None:
        from repro.figures.results import draw_figure, experiment_name
        from repro.runs.experiment import experiment_runs, load_experiment, run_experiment
        from repro.runs.store import RunStore

        exp = load_experiment(experiment_name(n))
        store = RunStore(data_dir)
        with open_executor(jobs, None) as executor:
            run_experiment(exp, store, executor, progress=StudyProgress(f"{exp.name} runs"))
        paths = draw_figure(n, experiment_runs(exp, store), fig_dir)
        click.echo("wrote " + ", ".join(str(p) for p in paths))

    command.help = (f"Run what is missing of experiment fig{n}, then draw Fig. {n} from the "
                    "stored runs (PNG and SVG).")
    return command


for _n in (7, 8, 9, 10):
    main.add_command(_figure_command(_n))


def _register_studies() -> None:
    from repro.cli_studies import STUDY_COMMANDS  # sweep, montecarlo, sensitivity (issue 7)

    for command in STUDY_COMMANDS:
        main.add_command(command)


@main.command("check")
@data_dir_option("The run store.", must_exist=True)
@click.option("--claims", "claims_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Claims file (default experiments/claims.toml).")
@friendly_errors
def check_cmd(data_dir: Path, claims_file: Path | None) -> None:
    """Check the paper's claims on the stored runs: claim, criterion, measured value,
    threshold and verdict (run the experiments first: repro reproduce)."""
    from repro.analysis.claims import check_claims, claims_table
    from repro.runs.store import RunStore

    results, rows = check_claims(RunStore(data_dir), claims_file)
    click.echo(claims_table(rows))
    passed = sum(1 for r in rows if r["verdict"] == "pass")
    unsure = sum(1 for r in rows if r["verdict"] == "inconclusive")
    click.echo(f"{passed} of {len(rows)} claims pass"
               + (f", {unsure} inconclusive (within the sensors' noise)" if unsure else ""))


@main.command("report")
@data_dir_option("The run store.", must_exist=True)
@fig_dir_option("The figures the report links to.", writes=False)
@report_option("The report's path.", "--out")
@friendly_errors
def report_cmd(data_dir: Path, fig_dir: Path, report: Path) -> None:
    """Write REPORT.md: the reproduction's claims table, figures, assumed parameters,
    deviations and environment, from the stored runs (never simulates)."""
    from repro.fileio import check_writable_dir, write_target
    from repro.report import write_report
    from repro.runs.store import RunStore

    check_writable_dir(write_target(report).parent)  # before the store is read: one line
    click.echo(f"wrote {write_report(report, RunStore(data_dir), fig_dir)}")


@main.command("glossary")
@click.option("--write", "readme", type=click.Path(dir_okay=False, path_type=Path),
              is_flag=False, flag_value="README.md", default=None,
              help="Rewrite the glossary block of this file (default README.md) instead of "
                   "printing.")
@friendly_errors
def glossary_cmd(readme: Path | None) -> None:
    """Print the glossary of the metrics every command prints (name, formula, window, sensors,
    noise handling, unit: repro/analysis/metric_registry.py), or write it into README.md's
    generated block (--write)."""
    from repro.analysis.metric_registry import glossary_markdown, with_glossary
    from repro.fileio import atomic_write_text, read_for_rewrite

    if readme is None:
        click.echo(glossary_markdown())
        return
    # a regular file (links written through) of at most fileio.MAX_REWRITE_BYTES, or one
    # error line before anything is read: an OSError is friendly_errors' line
    text = read_for_rewrite(readme)
    try:
        text = with_glossary(text)
    except ValueError as e:
        click.echo(f"error: {readme}: {e}", err=True)
        sys.exit(2)
    click.echo(f"wrote {atomic_write_text(readme, text)}")


@main.command("compare")
@click.argument("figure", type=FIGURE)
@click.argument("csv_files", nargs=-1, required=True,
                type=click.Path(exists=True, dir_okay=False, path_type=Path))
@data_dir_option("The run store.", must_exist=True)
@fig_dir_option("Where the overlay figure goes.")
@friendly_errors
def compare_cmd(figure: int, csv_files: tuple[Path, ...], data_dir: Path, fig_dir: Path) -> None:
    """Overlay digitized curves of the published FIGURE (fig7 .. fig10, or 7 .. 10) from
    CSV files (format in repro/compare.py and REPORT.md) on the reproduced ones and score
    them: RMS difference after alignment, peak amplitude ratio, dominant frequency, decay
    rate."""
    from repro.compare import compare_figure
    from repro.figures.results import experiment_name
    from repro.runs.experiment import experiment_runs, load_experiment
    from repro.runs.store import RunStore

    runs = experiment_runs(load_experiment(experiment_name(figure)), RunStore(data_dir))
    comparison = compare_figure(figure, list(csv_files), runs, fig_dir)
    rows = [score.row() for score in comparison.scores]
    click.echo(format_table(rows, list(rows[0])))
    click.echo("wrote " + ", ".join(str(p) for p in comparison.paths))


@main.command("placement")
@click.option("--params", "param_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Parameter file (default experiments/base.toml).")
@click.option("--samples", type=PLACEMENT_SAMPLES,
              help="Monte Carlo samples per layout (default: sensors.placement_samples).")
@click.option("--seed", type=SEED,
              help="Seed of the Monte Carlo and the optimiser's starts (default: sensors.seed).")
@data_dir_option("Where placement.csv and placement.txt are written.", writes=True)
@fig_dir_option("Where placement.png is written.")
@friendly_errors
def placement_cmd(param_file: Path | None, samples: int | None, seed: int | None,
                  data_dir: Path, fig_dir: Path) -> None:
    """Sensor-placement study of section IV.A: minimise cond(A) of eq. 10 with the rope sensors
    on one half of each arm of the X, anywhere on the arms, or anywhere within the platform's
    radius, with lengths in m and in mm; Monte Carlo the RMS error of gamma, alpha, beta for
    the paper's layout and each optimum; print the table and say under which constraints the
    paper's optimum Sx1 = Sz2 = Sz3 = Sx3 = 0 is optimal."""
    from repro.figures.placement import FIGURE_NAME, plot_placement
    from repro.studies.placement import placement_study, write_study

    p = load_params(param_file)
    with click.progressbar(length=1, label="placement study", file=sys.stderr) as bar:

        def progress(done: int, total: int, label: str) -> None:
            bar.length = total
            bar.update(done - bar.pos)
            bar.label = label

        study = placement_study(p, samples=samples, seed=seed, progress=progress)
    rows = study.display_rows()
    click.echo(format_table(rows, list(rows[0])))
    click.echo("")
    for line in study.verdicts:
        click.echo(line)
    table, summary = write_study(study, data_dir)
    figure = plot_placement(study.table, fig_dir / FIGURE_NAME)
    click.echo(f"wrote {table}, {summary}, {figure}", err=True)
    _invalidate(data_dir, [table, summary, figure])


def _invalidate(stamp_dir: Path, written: list[Path]) -> None:
    """Mark stale the ``repro reproduce`` stamps that list one of ``written`` with other bytes
    (a variant of a study, e.g. another pulse scale, written under the study's names)."""
    from repro.studies.cache import invalidate_stamps

    for stamp in invalidate_stamps(stamp_dir, written):
        click.echo(f"note: {stamp} marked stale (its study's files were rewritten here; the "
                   f"next repro reproduce recomputes it)", err=True)


_register_studies()
main.add_command(animate_cmd)  # repro animate (issue 15)
main.add_command(realtime_cmd)  # repro realtime (issue 27)

if __name__ == "__main__":
    main()
