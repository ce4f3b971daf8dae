"""Pieces every command module shares: one-line errors and plain-text tables."""

from __future__ import annotations

import functools
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import click

from repro.model.params import ParamsError
from repro.runs.executors import Executor, ProgressState, default_jobs, make_executor, warn_notes


def one_line_errors(lookup_exit: int = 2) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: the library's input errors (:class:`ParamsError`) become one line on stderr
    and exit status 2, never a traceback; a :class:`LookupError` (something needed is not
    stored) exits with ``lookup_exit``."""

    def decorate(func: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(func)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            try:
                return func(*args, **kwargs)
            except ParamsError as e:
                click.echo(f"error: {e}", err=True)
                sys.exit(2)
            except LookupError as e:
                click.echo(f"error: {e.args[0] if e.args else e}", err=True)
                sys.exit(lookup_exit)

        return wrapper

    return decorate


#: The commands' default: bad input and a missing stored run both exit 2.
friendly_errors = one_line_errors()


# ---------------------------------------------------------------------------------------------
# Where runs are computed, and their progress (repro run, the figures and the studies)


def executor_options(func: Callable[..., Any]) -> Callable[..., Any]:
    func = click.option("--address", metavar="URL",
                        help="Dask scheduler (tcp://HOST:PORT), or 'local' for a LocalCluster "
                             "of --jobs single-threaded workers; needs pip install "
                             "'repro[dask]'.")(func)
    func = click.option("--jobs", "-j", type=click.IntRange(min=1), default=default_jobs,
                        show_default="CPUs available",
                        help="Local worker processes (1: compute in this process).")(func)
    func = click.option("--retry-failed", is_flag=True,
                        help="Recompute points stored as failed.")(func)
    func = click.option("--force", is_flag=True,
                        help="Recompute every point, even if stored.")(func)
    func = click.option("--fig-dir", type=click.Path(file_okay=False, path_type=Path),
                        default="figures", show_default=True, help="Where figures go.")(func)
    func = click.option("--data-dir", type=click.Path(file_okay=False, path_type=Path),
                        default="data", show_default=True,
                        help="The run store and the study's tables.")(func)
    return func


@contextmanager
def open_executor(jobs: int, address: str | None) -> Iterator[Executor]:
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
    finally:
        executor.close()


class StudyProgress:
    """Progress of a study on stderr: counts, failures, rate and ETA. On a terminal one line
    is rewritten in place; in a log a line is printed at most every ``interval`` s."""

    def __init__(self, label: str, interval: float = 5.0) -> None:
        self.label = label
        self.interval = interval
        self.tty = sys.stderr.isatty()
        self._last = 0.0
        self._shown = False

    def __call__(self, state: ProgressState) -> None:
        now = time.monotonic()
        final = state.done >= state.total
        if not (self.tty or final or now - self._last >= self.interval or state.done == 0):
            return
        self._last = now
        line = f"{self.label}: {state.format()}"
        if self.tty:
            click.echo(f"\r{line}\x1b[K", err=True, nl=final)
        else:
            click.echo(line, err=True)
        self._shown = True
