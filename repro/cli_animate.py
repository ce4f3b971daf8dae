"""``repro animate RUN [RUN...]``: a video of stored runs side by side (issue 15).

A thin shell over :func:`repro.figures.animate.render_animation`; registered on the main group
by ``repro.cli``. :func:`resolve_run` turns the names a user types into stored runs: a run key
(the Parquet file's stem under the data directory, or a unique prefix of it as ``repro runs``
prints it), the path of a ``.parquet`` run file, or ``EXPERIMENT:LABEL`` (``fig8:nn``: the run
labelled ``nn`` in ``experiments/fig8.toml``, looked up in the store by its configuration).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

import click

from repro.cli_common import data_dir_option, fig_dir_option, friendly_errors

#: Most runs drawn side by side (each takes a 560 px column).
MAX_RUNS = 4
_KEY = re.compile(r"[0-9a-f]{4,}")
#: A run file's stem as the store names it: its full key (repro.runs.store.run_key).
_STORE_NAME = re.compile(r"[0-9a-f]{20}")


def _stored_file(path: Path, name: str) -> Any:
    """The run in ``path``, its columns read and verified against their checksums; a file named
    by a run key (``<20 hex>.parquet``, as the store names them) must hold that key's run
    (:func:`repro.runs.store.check_key`)."""
    from repro.model.params import ParamsError
    from repro.runs.store import StoredRun, StoreError, check_key, read_metadata

    try:
        meta = read_metadata(path)
        if _STORE_NAME.fullmatch(path.stem):
            check_key(path, meta)
        stored = StoredRun(path, meta)
        stored.to_pandas()  # every column verified now: damage is an input error, before work
        return stored
    except StoreError as e:
        text = str(e)  # the store's messages mostly name the file already
        raise ParamsError(text if text.startswith(str(path)) else f"{name}: {text}") from None


def resolve_run(name: str, store: Any) -> Any:
    """The stored run named ``name`` (a key or key prefix in ``store``, a ``.parquet`` path, or
    ``EXPERIMENT:LABEL``) as a :class:`repro.runs.store.StoredRun` labelled ``name``.

    Unknown names raise :class:`ParamsError`; a known experiment run that is not stored raises
    ``LookupError`` saying which ``repro run`` computes it."""
    from repro.model.params import ParamsError

    path = Path(name)
    if name.endswith(".parquet") or (path.suffix and path.is_file()):
        if not path.is_file():
            raise ParamsError(f"{name}: no such run file")
        stored = _stored_file(path, name)
    elif ":" in name:
        from repro.runs.experiment import experiment_configs, load_experiment

        exp_name, label = name.rsplit(":", 1)
        exp = load_experiment(exp_name)
        configs = experiment_configs(exp)
        if label not in configs:
            raise ParamsError(f"{name}: experiment {exp.name} has no run labelled {label!r} "
                              f"(its runs: {', '.join(configs)})")
        stored = store.get(configs[label])
        if stored is None:
            raise LookupError(f"{name}: run {label!r} of {exp.name} is not stored in "
                              f"{store.root}; run 'repro run {exp_name}' first")
    elif _KEY.fullmatch(name):
        matches = sorted(p for p in Path(store.root).glob(f"{name}*.parquet")
                         if not p.name.startswith("."))
        if not matches:
            raise ParamsError(f"{name}: no stored run with this key in {store.root} "
                              "(see 'repro runs')")
        if len(matches) > 1:
            raise ParamsError(f"{name}: {len(matches)} stored runs start with this key; give "
                              "more of it")
        stored = _stored_file(matches[0], name)
    else:
        raise ParamsError(f"{name}: expected a run key, a .parquet file or EXPERIMENT:LABEL "
                          "(e.g. fig8:nn)")
    return stored.with_label(name)


def _slug(name: str) -> str:
    stem = Path(name).stem if name.endswith(".parquet") else name
    return re.sub(r"[^A-Za-z0-9._-]+", "-", stem).strip("-") or "run"


def default_output(names: tuple[str, ...], fmt: str, fig_dir: Path) -> Path:
    """``<fig_dir>/animation-<name>[_<name>...].<fmt>``."""
    return fig_dir / f"animation-{'_'.join(_slug(n) for n in names)}.{fmt}"


def _kb(n: int) -> str:
    return f"{n / 1e3:.0f} kB" if n < 1e6 else f"{n / 1e6:.1f} MB"


@click.command("animate", short_help="A video of stored runs: arm, platform, ropes, sensors.")
@click.argument("runs", nargs=-1, required=True)
@click.option("--out", "-o", type=click.Path(dir_okay=False, path_type=Path),
              help="The video file (.mp4 or .gif; the poster goes beside it as .png). Default: "
                   "FIG_DIR/animation-<runs>.mp4.")
@click.option("--format", "fmt", type=click.Choice(["mp4", "gif", "both"]),
              help="Video format (default: from --out's suffix, else mp4; a GIF is written "
                   "instead of an MP4 when no ffmpeg is available).")
@click.option("--fps", type=float,
              help="Frames per second (default 20); each frame shows the stored sample at or "
                   "just before its time.")
@click.option("--magnification", "-m", type=float,
              help="Drawing factor of the platform deflection's change from t = 0 (default "
                   "50; shown on the frame).")
@click.option("--duration", type=float, help="Animate at most this many seconds of run time.")
@click.option("--sensor", "sensors", multiple=True, type=click.Choice(["m1", "m2", "m3"]),
              help="Sensor traces shown (repeatable; default m2 and m3, as Figs. 7-9).")
@click.option("--poster/--no-poster", default=True, show_default=True,
              help="Also write a still frame (PNG) beside the video.")
@click.option("--poster-time", type=float,
              help="Time (s) of the poster frame (default: the largest sensor change).")
@data_dir_option("The run store.", must_exist=True)
@fig_dir_option("Where the default output goes.", writes=False)  # -o may be elsewhere
@friendly_errors
def animate_cmd(runs: tuple[str, ...], out: Path | None, fmt: str | None, fps: float | None,
                magnification: float | None, duration: float | None, sensors: tuple[str, ...],
                poster: bool, poster_time: float | None, data_dir: Path,
                fig_dir: Path) -> None:
    """Animate stored RUNS side by side (e.g. repro animate fig8:nn fig8:kd0): the arm drawn
    from the stored joint angles on the platform, its deflection magnified, the three ropes,
    and the sensor traces with a moving time cursor. A RUN is a run key (see repro runs), a
    .parquet run file, or EXPERIMENT:LABEL (run the experiment first: repro run fig8)."""
    from repro.analysis.scene import DEFAULT_SENSORS
    from repro.figures.animate import DEFAULT_FPS, DEFAULT_MAGNIFICATION, render_animation
    from repro.model.params import ParamsError
    from repro.runs.store import RunStore

    if len(runs) > MAX_RUNS:
        raise ParamsError(f"RUNS: at most {MAX_RUNS} runs side by side, got {len(runs)}")
    suffix = out.suffix.lower().lstrip(".") if out is not None else ""
    if out is not None and suffix not in ("mp4", "gif"):
        raise ParamsError(f"--out {out}: expected a .mp4 or .gif file")
    if fmt is not None and suffix and fmt != "both" and fmt != suffix:
        raise ParamsError(f"--format {fmt} does not match --out {out}")
    fmt = fmt or suffix or "mp4"
    formats = ("mp4", "gif") if fmt == "both" else (fmt,)
    store = RunStore(data_dir)
    data = [resolve_run(name, store) for name in runs]  # every name checked before any work
    target = out if out is not None else default_output(runs, formats[0], fig_dir)

    bar: Any = None

    def progress(done: int, total: int, message: str) -> None:
        nonlocal bar
        if bar is None:  # opened at the first frame, so input errors come before any output
            bar = click.progressbar(length=total, label="animate", file=sys.stderr,
                                    show_eta=True, show_pos=True)
            bar.__enter__()
        bar.update(done - bar.pos, current_item=message)

    try:
        result = render_animation(data, target, fps=DEFAULT_FPS if fps is None else fps,
                                  magnification=(DEFAULT_MAGNIFICATION if magnification is None
                                                 else magnification),
                                  duration=duration, formats=formats,
                                  sensors=sensors or DEFAULT_SENSORS, poster=poster,
                                  poster_time=poster_time, progress=progress)
    finally:
        if bar is not None:
            bar.__exit__(None, None, None)
    for note in result.notes:
        click.echo(f"note: {note}", err=True)
    sizes = result.sizes
    for fmt_, path in result.videos.items():
        click.echo(f"wrote {path} ({result.frames} frames at {result.fps:g} fps, "
                   f"{result.size[0]}x{result.size[1]} px, {_kb(sizes[fmt_])})")
    if result.poster is not None:
        click.echo(f"wrote {result.poster} (poster, {_kb(sizes['png'])})")
    click.echo(f"rendered {result.duration:.2f} s of run time in {result.render_time:.1f} s")
