"""Pieces every command module shares: one-line errors and plain-text tables."""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable
from typing import Any

import click

from repro.params import ParamsError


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
