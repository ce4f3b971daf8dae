"""The plotted curves of Fig. 7-10 as data, and the helpers every result figure shares.

A figure is drawn from its :class:`Curve` list, so the curves a reader sees are exactly the ones
the numerical CI gate (:mod:`repro.figure_gates`) and the comparison with digitized published
curves (:mod:`repro.compare`) use. Curves come from stored runs only (plotting never
simulates).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from repro.runs.store import StoredRun

#: Colour and marker of the point where an unstable run stopped.
UNSTABLE_STYLE = {"marker": "X", "color": "C3", "markersize": 7, "linestyle": "none",
                  "zorder": 5}


@dataclass(frozen=True)
class Line:
    """One line of a figure: the run it shows and how (matplotlib keyword arguments)."""

    run: str                    # run label in the experiment, or "desired"
    legend: str
    style: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Curve:
    """One plotted curve: panel ("a", "b", ...), line name (a run label or "desired"), the x
    and y values as plotted and their names with units (e.g. "t (s)", "m2 - m2(0) (mm)"); the
    run's status and, if it stopped early, why."""

    panel: str
    line: str
    x: np.ndarray
    y: np.ndarray
    x_name: str
    y_name: str
    status: str = "ok"
    note: str = ""

    @property
    def key(self) -> str:
        """"<panel>/<line>", unique within a figure."""
        return f"{self.panel}/{self.line}"


def mark_stop(ax: Axes, run: StoredRun, x: np.ndarray, y: np.ndarray) -> None:
    """Mark where an unstable run stopped (a result of the experiment, not a crash) with a
    cross and a note; a failed run has no data and gets a note only."""
    if run.status == "ok":
        return
    if len(x):
        ax.plot([x[-1]], [y[-1]], **UNSTABLE_STYLE)
        ax.annotate(f"{run.label}: {run.stop_note}", xy=(x[-1], y[-1]), xytext=(4, 4),
                    textcoords="offset points", fontsize=7, color="C3")
    else:
        ax.text(0.5, 0.5, f"{run.label}: {run.stop_note}", transform=ax.transAxes,
                ha="center", va="center", fontsize=7, color="C3")


def legend_label(line: Line, run: StoredRun | None) -> str:
    """The line's legend, with the run's stop noted ("(unstable at t = ... s)")."""
    if run is not None and run.status != "ok":
        return f"{line.legend} ({run.stop_note})"
    return line.legend


def seed_labels(label: str, runs: Mapping[str, Any]) -> list[str]:
    """``label`` and its extra network seeds' labels (``<label>.s1``, ...) present in ``runs``,
    in seed order."""
    extra = sorted((int(lb[len(label) + 2:]), lb) for lb in runs
                   if lb.startswith(f"{label}.s") and lb[len(label) + 2:].isdigit())
    return [label, *(lb for _, lb in extra)]


def seed_of(run: StoredRun) -> int | None:
    """The NN's network seed of a run (``nn.seed`` of its parameters), if it has one."""
    seed = run.config.get("params", {}).get("nn", {}).get("seed")
    return int(seed) if seed is not None else None


def seeded_legend(line: Line, runs: Mapping[str, Any]) -> str:
    """The line's legend, naming the seed it draws when the run comes in several seeds."""
    labels = seed_labels(line.run, runs)
    seed = seed_of(runs[line.run])
    if len(labels) < 2 or seed is None:
        return legend_label(line, runs[line.run])
    return legend_label(Line(line.run, f"{line.legend}, seed {seed} (1 of {len(labels)})",
                             line.style), runs[line.run])


def require_runs(figure: int, lines: tuple[Line, ...], runs: dict[str, StoredRun]) -> None:
    """Raise ``KeyError`` naming the missing run labels of a figure."""
    missing = [ln.run for ln in lines if ln.run != "desired" and ln.run not in runs]
    if missing:
        raise KeyError(f"Fig. {figure}: no stored run labelled {', '.join(map(repr, missing))} "
                       f"(have {', '.join(map(repr, runs)) or 'none'})")


def strip_text(fig: Figure) -> Figure:
    """Remove every text element (titles, labels, tick labels, legends, notes) from ``fig``, for
    the text-free PNG baselines of the CI image gate: what is left does not depend on fonts or
    the FreeType version."""
    if fig._suptitle is not None:  # noqa: SLF001 - matplotlib has no public remover
        fig._suptitle.set_text("")  # noqa: SLF001
    for ax in fig.get_axes():
        ax.set_title("")
        ax.set_xlabel("")
        ax.set_ylabel("")
        ax.tick_params(labelbottom=False, labelleft=False, labeltop=False, labelright=False)
        legend = ax.get_legend()
        if legend is not None:
            legend.remove()
        for text in list(ax.texts):
            text.remove()
    return fig
