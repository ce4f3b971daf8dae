"""The ``repro`` command line: a thin shell over library functions.

Every command turns bad input into one line on stderr and exit status 2 (click's usage-error
convention); library code raises :class:`repro.params.ParamsError` or :class:`click.UsageError`.
"""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click
import numpy as np

from repro import __version__
from repro.params import ParamsError, load_params


def friendly_errors(func: Callable[..., Any]) -> Callable[..., Any]:
    """Turn the library's input errors into one line and exit status 2, never a traceback."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except ParamsError as e:
            click.echo(f"error: {e}", err=True)
            sys.exit(2)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="repro")
def main() -> None:
    """Reproduce, in simulation, Bassan, Talebi, Patel & Moallem: "Real-Time Vibration Control
    of an Industrial Manipulator Mounted on a Compliant Base" (PUMA 560 on a spring-supported
    platform, computed-torque control, PD and neural-network vibration dampers)."""


@main.command("params")
@click.argument("file", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the resolved parameters as JSON.")
@friendly_errors
def params_cmd(file: Path | None, as_json: bool) -> None:
    """Validate a parameter FILE (default experiments/base.toml) and print every resolved
    parameter with its value, unit and source."""
    p = load_params(file)
    if as_json:
        click.echo(p.to_json())
        return
    rows = p.rows()
    click.echo(format_table(rows, ["name", "value", "unit", "source"]))


@main.command("bench")
@click.option("--params", "param_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Parameter file (default experiments/base.toml).")
@click.option("--runs", default=5, show_default=True, type=click.IntRange(min=3),
              help="Timed runs; the median wall time is reported.")
@click.option("--substeps", type=click.IntRange(min=1),
              help="Integrator steps per 64 Hz sample (default: the parameter file's).")
@friendly_errors
def bench_cmd(param_file: Path | None, runs: int, substeps: int | None) -> None:
    """Time the closed loop (computed torque at 64 Hz with zero-order hold on the fast
    joint-2/3 bench motion) and compare it with a run at a 4x finer step."""
    from repro.bench import run_bench

    p = load_params(param_file)
    click.echo(f"bench: {p.bench.duration:g} s simulated per run, {runs} runs", err=True)
    r = run_bench(p, runs=runs, substeps=substeps,
                  progress=lambda msg: click.echo(f"  {msg}", err=True))
    h = r.sample_time / r.substeps
    click.echo(f"integrator step        {h * 1e3:.3f} ms ({r.substeps} per sample, "
               f"{p.simulation.integrator})")
    click.echo(f"wall time per run      {r.wall_median:.3f} s (median of {r.runs}; "
               f"min {min(r.wall_times):.3f}, max {max(r.wall_times):.3f})")
    click.echo(f"real-time factor       {r.real_time_factor:.1f}x (target >= 100x)")
    click.echo(f"max joint-angle error  {r.max_joint_error:.2e} rad vs {r.refine}x finer step "
               f"(target <= 1e-6)")
    click.echo(f"controller per sample  {r.controller_time_median * 1e6:.1f} us median, "
               f"{r.controller_time_max * 1e6:.1f} us max (budget {r.sample_time * 1e3:.1f} ms)")


@main.command("plant")
@click.option("--params", "param_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Parameter file (default experiments/base.toml).")
@friendly_errors
def plant_cmd(param_file: Path | None) -> None:
    """Describe the plant of eq. 1: masses, static sag at the rest pose, damping coefficients and
    the platform's natural frequencies with the arm at rest (locked)."""
    from repro.plant import describe_plant

    p = load_params(param_file)
    d = describe_plant(p)
    click.echo(f"total mass on the springs   {d.total_mass:.2f} kg")
    click.echo(f"static deflection at rest   gamma {d.static_delta[0] * 1e3:.4f} mm, "
               f"alpha {d.static_delta[1] * 1e3:.4f} mrad, beta {d.static_delta[2] * 1e3:.4f} mrad")
    click.echo(f"  -m g / K_gamma            {d.analytic_sag * 1e3:.4f} mm")
    click.echo("natural frequencies (arm locked at rest): "
               + ", ".join(f"{f:.3f} Hz" for f in d.frequencies))
    click.echo("damping coefficients        gamma {:.1f} N s/m, alpha {:.1f} N m s/rad, "
               "beta {:.1f} N m s/rad".format(*d.damping))


@main.command("reproduce")
@click.option("--params", "param_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Parameter file (default experiments/base.toml).")
@click.pass_context
@friendly_errors
def reproduce_cmd(ctx: click.Context, param_file: Path | None) -> None:
    """Run everything that exists so far: the plant's summary and the rigid-body-control-only
    baseline (computed torque, u_d = 0) on the fast joint-2/3 bench motion. Later stages
    (experiments, figures 6-10, report) join this command as they are built."""
    from repro.simulate import simulate
    from repro.trajectories import bench_motion

    p = load_params(param_file)
    click.echo("== plant ==")
    ctx.invoke(plant_cmd, param_file=param_file)
    click.echo("== rigid-body control only (eq. 2, u_d = 0), bench motion ==")
    r = simulate(p, bench_motion(p), p.bench.duration)
    err = r.joint_error
    rms = np.sqrt(np.mean(err**2, axis=0))
    after = r.t >= bench_motion(p).motion_time
    click.echo("RMS joint error (mrad)       " + ", ".join(f"{1e3 * v:.3f}" for v in rms))
    swing = r.delta[after] - r.delta[after].mean(axis=0)
    click.echo(f"vibration after the motion  gamma {1e3 * np.max(np.abs(swing[:, 0])):.4f} mm, "
               f"alpha {1e3 * np.max(np.abs(swing[:, 1])):.4f} mrad, "
               f"beta {1e3 * np.max(np.abs(swing[:, 2])):.4f} mrad (peak)")


def format_table(rows: list[dict[str, Any]], columns: list[str], width: int = 60) -> str:
    """Plain-text table; long cells are shortened to ``width`` characters."""

    def cell(v: Any) -> str:
        s = json.dumps(v) if isinstance(v, list) else str(v)
        return s if len(s) <= width else s[: width - 3] + "..."

    cells = [[cell(r[c]) for c in columns] for r in rows]
    widths = [max([len(c)] + [len(row[i]) for row in cells]) for i, c in enumerate(columns)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True)).rstrip(),
             "  ".join("-" * w for w in widths)]
    lines += ["  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)).rstrip()
              for row in cells]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
