"""Pieces every command module shares: one-line errors, checked option types, plain tables."""

from __future__ import annotations

import functools
import math
import sys
import time
import warnings
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from repro.places import DEFAULT_DATA_DIR, figures_dir_for, report_for

if TYPE_CHECKING:  # the runner (pyarrow, the simulator) is imported when a command runs
    from repro.runs.executors import Executor, ProgressState


def _one_line_warning(message: Warning | str, category: type[Warning], filename: str,
                      lineno: int, file: Any = None, line: str | None = None) -> None:
    """``warnings.showwarning`` for the commands: ``warning: <message>`` on one stderr line."""
    text = " ".join(str(message).split())
    click.echo(f"warning: {text}", err=True)


def one_line(text: str) -> str:
    """``text`` on one line: a decoder's message that spans lines (e.g. pyarrow's on a damaged
    file) joined with spaces, so an error stays one ``error:`` line."""
    return " ".join(part.strip() for part in text.splitlines() if part.strip())


def one_line_errors(lookup_exit: int = 2) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: the library's input errors (:class:`ParamsError`) and failed file operations
    (``OSError``: an unwritable path, a read-only store, a full disk) become one line on stderr
    and exit status 2, never a traceback; a :class:`LookupError` (something needed is not
    stored) exits with ``lookup_exit``. Warnings are printed as one ``warning:`` line each."""

    def decorate(func: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(func)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            from repro.model.params import ParamsError  # with the command, not at --help

            with warnings.catch_warnings():
                warnings.showwarning = _one_line_warning
                try:
                    return func(*args, **kwargs)
                except ParamsError as e:
                    click.echo(f"error: {one_line(str(e))}", err=True)
                    sys.exit(2)
                except LookupError as e:
                    click.echo(f"error: {one_line(str(e.args[0] if e.args else e))}", err=True)
                    sys.exit(lookup_exit)
                except OSError as e:
                    where = e.filename if e.filename is not None else ""
                    what = e.strerror or str(e)
                    click.echo(f"error: {where}: {what}" if where else f"error: {what}",
                               err=True)
                    sys.exit(2)

        return wrapper

    return decorate


#: The commands' default: bad input and a missing stored run both exit 2.
friendly_errors = one_line_errors()


# ---------------------------------------------------------------------------------------------
# Option types: click's float accepts "nan" and "inf", and its ranges let NaN through


def params_limit(name: str) -> Callable[[], Any]:
    """A bound of :mod:`repro.model.limits` (``MAX_SEED`` ...; the parameters' own), read
    when first needed: the option types are built when ``repro`` starts."""

    def read() -> Any:
        from repro.model import limits

        return getattr(limits, name)

    return read


class LazyBounds:
    """A click range whose ``min`` and ``max`` may be callables (:func:`params_limit`),
    called on first use."""

    @property
    def min(self) -> Any:
        return self._min() if callable(self._min) else self._min

    @min.setter
    def min(self, value: Any) -> None:
        self._min = value

    @property
    def max(self) -> Any:
        return self._max() if callable(self._max) else self._max

    @max.setter
    def max(self, value: Any) -> None:
        self._max = value


class IntRange(LazyBounds, click.IntRange):
    """:class:`click.IntRange` with bounds read when first needed (:class:`LazyBounds`)."""


class FiniteFloatRange(LazyBounds, click.FloatRange):
    """:class:`click.FloatRange` that also rejects NaN and infinities (bounds as
    :class:`LazyBounds`)."""

    name = "finite float range"

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Any:
        rv = super().convert(value, param, ctx)
        if not math.isfinite(rv):
            self.fail(f"{value!r} is not a finite number.", param, ctx)
        return rv


#: N m/[delta] (or N m s/[delta]). Largest damper gain on the command line: above 1e7 a gain
#: saturates the strongest motor (97 N m, arm.torque_limit) at a deflection below one sensor LSB
#: (24 um, sensors.position_full_scale over 12 bits): a bang-bang switch, not a damper.
MAX_GAIN = 1.0e7
#: Smallest end of a swept gain range: below 1e-3 the damper's torque at the sensors' full
#: range (50 mm or 50 mrad) is under 0.05 N m, nothing against the motors' ~100 N m; the grid
#: always contains 0 anyway. With MAX_GAIN this bounds a range to 10 decades.
MIN_RANGE_GAIN = 1.0e-3

#: s. The shortest simulated duration a command takes: one sample of the paper's 64 Hz loop
#: (section IV.B; base.toml simulation.sample_rate). A run shorter than one sample has no
#: sample to measure (every metric's window is seconds long): a typo (ms for s), not a run.
MIN_DURATION = 1.0 / 64.0


class Duration(FiniteFloatRange):
    """A simulated duration in s: finite, at least :data:`MIN_DURATION` (one sample), at most
    :data:`repro.model.limits.MAX_DURATION`; every command's ``--duration``."""

    name = "duration"

    def __init__(self) -> None:
        super().__init__(min=0.0, min_open=True, max=params_limit("MAX_DURATION"))

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Any:
        rv = super().convert(value, param, ctx)
        if rv < MIN_DURATION:
            self.fail(f"{rv:g} s is less than one sample ({MIN_DURATION:g} s at the 64 Hz "
                      f"loop).", param, ctx)
        return rv


class FigureNumber(click.ParamType):
    """One of the paper's figures drawn from runs, as every command names it (``fig8``) or by
    its number alone (``8``): the number, ``low`` .. ``high``."""

    name = "figure"

    def __init__(self, low: int = 7, high: int = 10) -> None:
        self.low, self.high = low, high

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> int:
        if isinstance(value, int) and not isinstance(value, bool):
            n = value
        else:
            text = str(value).strip().lower()
            digits = text[3:] if text.startswith("fig") else text
            n = int(digits) if digits.isdigit() else -1
        if not self.low <= n <= self.high:
            self.fail(f"{value!r} is not one of fig{self.low} .. fig{self.high} (or "
                      f"{self.low} .. {self.high}).", param, ctx)
        return n


class LazyChoice(click.Choice):
    """:class:`click.Choice` whose choices come from ``load()`` when first needed (the
    damper registry, the bench's cases: modules ``repro --help`` need not import)."""

    def __init__(self, load: Callable[[], Iterable[str]], case_sensitive: bool = True) -> None:
        self._load: Callable[[], Iterable[str]] | None = load
        self._loaded: tuple[str, ...] | None = None
        super().__init__((), case_sensitive)

    @property
    def choices(self) -> tuple[str, ...]:
        if self._loaded is None and self._load is not None:
            self._loaded = tuple(self._load())
        return self._loaded or ()

    @choices.setter
    def choices(self, value: Iterable[str]) -> None:
        if getattr(self, "_load", None) is None:
            self._loaded = tuple(value)


class LazyHelpOption(click.Option):
    """An option whose help text ``help_text()`` makes when help is shown (it names numbers
    of modules ``repro --help`` need not import): ``click.option(..., cls=LazyHelpOption,
    help_text=lambda: ...)``."""

    def __init__(self, *args: Any, help_text: Callable[[], str], **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._help_text = help_text

    @property
    def help(self) -> str | None:
        make = getattr(self, "_help_text", None)
        return make() if make is not None else self._help

    @help.setter
    def help(self, value: str | None) -> None:
        self._help = value


#: The figures drawn from stored runs (Figs. 7-10): ``fig8`` or ``8``.
FIGURE = FigureNumber()
#: s: a simulated duration [MIN_DURATION, repro.model.limits.MAX_DURATION].
DURATION = Duration()
#: A damper gain (eq. 13), 0 .. MAX_GAIN.
GAIN = FiniteFloatRange(min=0.0, max=MAX_GAIN)
#: One end of a swept, log-spaced gain range.
RANGE_GAIN = FiniteFloatRange(min=MIN_RANGE_GAIN, max=MAX_GAIN)
#: A multiplier of a physical input (e.g. the identification pulses): finite and > 0; the
#: library bounds the result physically (the torque limits).
SCALE = FiniteFloatRange(min=0.0, min_open=True)
#: A random seed: numpy's seed range 0 .. 2**32 - 1 (repro.model.limits.MAX_SEED).
SEED = IntRange(min=0, max=params_limit("MAX_SEED"))
#: Worker processes: more than any one machine's cores (each worker holds ~130 MB); a Dask
#: cluster (--address) is the way to go wider.
JOBS = click.IntRange(min=1, max=256)
#: Grid points per decade of a gain sweep: 20 is steps of 12 %, finer than any claim resolves;
#: with RANGE_GAIN's 10 decades at most 201 values per gain.
PER_DECADE = click.IntRange(min=1, max=20)
#: Perturbed plants of the Monte Carlo: 3 runs each, so 10000 is 30000 runs, hours on two cores
#: and the size a Dask cluster is for (the README's example has 500).
MC_SAMPLES = click.IntRange(min=1, max=10_000)
#: Samples per layout of the placement Monte Carlo (repro.model.limits.MAX_PLACEMENT_SAMPLES).
PLACEMENT_SAMPLES = IntRange(min=1, max=params_limit("MAX_PLACEMENT_SAMPLES"))
#: Integrator steps per sample (repro.model.limits.MAX_SUBSTEPS).
SUBSTEPS = IntRange(min=1, max=params_limit("MAX_SUBSTEPS"))
#: Timed repeats of a benchmark: the median of 100 is plenty; more is minutes of waiting.
REPEATS = click.IntRange(min=1, max=100)


# ---------------------------------------------------------------------------------------------
# Where runs are computed, and their progress (repro run, the figures and the studies)


#: Where figures go by default: beside the default run store.


def writable_dir(ctx: click.Context | None, param: click.Parameter | None,
                 value: Path | None) -> Path | None:
    """Click callback: an output folder checked writable while the command line is read,
    before any work (:func:`repro.fileio.check_writable_dir`); one ``Error:`` line, exit 2."""
    from repro.fileio import check_writable_dir

    if value is None:
        return None
    try:
        check_writable_dir(value)
    except OSError as e:
        raise click.BadParameter(f"{e.filename}: {e.strerror}", ctx, param) from None
    return value


def _fig_dir_default(ctx: click.Context, param: click.Parameter, value: Path | None) -> Path:
    return value if value is not None else figures_dir_for(ctx.params.get("data_dir"))


def _report_default(ctx: click.Context, param: click.Parameter, value: Path | None) -> Path:
    return value if value is not None else report_for(ctx.params.get("data_dir"))


def report_option(help_text: str, name: str = "--report") -> Callable[..., Any]:
    """``--report`` (or ``name``): by default REPORT.md, or ``X-REPORT.md`` beside a
    ``--data-dir X`` (:func:`report_for`)."""
    return click.option(name, "report", type=click.Path(dir_okay=False, path_type=Path),
                        default=None, callback=_report_default,
                        show_default="REPORT.md, or DATA_DIR-REPORT.md beside a --data-dir",
                        help=help_text)


def _writable_fig_dir(ctx: click.Context, param: click.Parameter, value: Path | None) -> Path:
    return writable_dir(ctx, param, _fig_dir_default(ctx, param, value))


def data_dir_option(help_text: str = "The run store.", *, must_exist: bool = False,
                    writes: bool = False) -> Callable[..., Any]:
    """``--data-dir`` (processed first, so that ``--fig-dir``'s default can follow it);
    ``must_exist`` for a command that only reads the store (a missing folder is a typo: one
    line and exit 2, never an empty listing with exit 0); ``writes`` for one that stores in
    it (checked writable before any work, :func:`writable_dir`)."""
    return click.option("--data-dir", type=click.Path(file_okay=False, path_type=Path,
                                                      exists=must_exist),
                        default=str(DEFAULT_DATA_DIR), show_default=True, is_eager=True,
                        callback=writable_dir if writes else None, help=help_text)


def fig_dir_option(help_text: str = "Where figures go.", *,
                   writes: bool = True) -> Callable[..., Any]:
    """``--fig-dir``; by default ``figures``, or ``X-figures`` beside a ``--data-dir X``
    (:func:`figures_dir_for`); if the command ``writes`` there, checked writable before any
    work (:func:`writable_dir`)."""
    return click.option("--fig-dir", type=click.Path(file_okay=False, path_type=Path),
                        default=None,
                        callback=_writable_fig_dir if writes else _fig_dir_default,
                        show_default="figures, or DATA_DIR-figures beside a --data-dir",
                        help=help_text)


def default_jobs() -> int:
    """``--jobs``' default: :func:`repro.runs.executors.default_jobs` (imported when it is
    needed, so that ``--help`` never loads the runner)."""
    from repro.runs.executors import default_jobs as cpus

    return cpus()


def executor_options(func: Callable[..., Any]) -> Callable[..., Any]:
    func = click.option("--address", metavar="URL",
                        help="Dask scheduler (tcp://HOST:PORT), or 'local' for a LocalCluster "
                             "of --jobs single-threaded workers; needs pip install "
                             "'repro[dask]'.")(func)
    func = click.option("--jobs", "-j", type=JOBS, default=default_jobs,
                        show_default="CPUs available",
                        help="Local worker processes (1: compute in this process).")(func)
    func = click.option("--retry-failed", is_flag=True,
                        help="Recompute points stored as failed.")(func)
    func = click.option("--force", is_flag=True,
                        help="Recompute every point, even if stored.")(func)
    func = fig_dir_option()(func)
    func = data_dir_option("The run store and the study's tables.", writes=True)(func)
    return func


@contextmanager
def open_executor(jobs: int, address: str | None) -> Iterator[Executor]:
    from repro.runs.executors import make_executor, warn_notes

    try:
        executor = make_executor(jobs, address)
    except RuntimeError as e:  # the dask extra is missing
        click.echo(f"error: {e}", err=True)
        sys.exit(2)
    except (OSError, TimeoutError, ValueError) as e:
        click.echo(f"error: --address: cannot connect to the Dask scheduler at {address}: {e}",
                   err=True)
        sys.exit(2)
    warn_notes(executor)
    try:
        yield executor
    except BaseException:  # Ctrl-C or an error: end the workers now, wait for nothing
        executor.abort()
        raise
    executor.close()


#: s between two progress lines of a study in a log: with the runner's calls at least every
#: :data:`repro.runs.executors.PHASE_EVERY` s (0.25) while it reads stored runs, a line comes
#: at least every 2 s of work.
PROGRESS_INTERVAL = 1.5


class StudyProgress:
    """Progress of a study on stderr: counts, failures, rate and ETA, or the phase before the
    computing (looking up and reading stored runs). On a terminal one line is rewritten in
    place; in a log a line is printed at most every ``interval`` s."""

    def __init__(self, label: str, interval: float = PROGRESS_INTERVAL,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.label = label
        self.interval = interval
        self.clock = clock  # s (a test's fake clock)
        self.tty = sys.stderr.isatty()
        self._last = 0.0
        self._shown = False

    def __call__(self, state: ProgressState) -> None:
        now = self.clock()
        final = not state.phase and state.done >= state.total  # a phase is never the end
        if not (self.tty or final or now - self._last >= self.interval
                or (state.done == 0 and not state.phase)):
            return
        self._last = now
        line = f"{self.label}: {state.format()}"
        if self.tty:
            click.echo(f"\r{line}\x1b[K", err=True, nl=final)
        else:
            click.echo(line, err=True)
        self._shown = True
