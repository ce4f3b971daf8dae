"""Fig. 7-10 by number: one entry point for the CLI, the report, the CI gates and the comparison.

``runs`` is always the figure's experiment's runs by label (``experiments/fig<n>.toml``), as
:class:`repro.runs.store.StoredRun`, :class:`repro.analysis.metrics.StoredRun` or bare DataFrames.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

from matplotlib.figure import Figure

from repro.figures import fig7, fig8, fig9, fig10
from repro.figures.curves import Curve
from repro.figures.style import FORMATS, style

#: The result figures' modules by number.
MODULES: dict[int, ModuleType] = {7: fig7, 8: fig8, 9: fig9, 10: fig10}
#: Their numbers.
FIGURES = tuple(MODULES)


def module(figure: int) -> ModuleType:
    """The module of Fig. ``figure`` (7-10); ``ValueError`` for another number."""
    if figure not in MODULES:
        raise ValueError(f"no result figure {figure} (known: {', '.join(map(str, FIGURES))})")
    return MODULES[figure]


def experiment_name(figure: int) -> str:
    """The experiment whose runs Fig. ``figure`` shows ("fig7" ...)."""
    return module(figure).EXPERIMENT


def figure_curves(figure: int, runs: Mapping[str, Any]) -> list[Curve]:
    """The plotted curves of Fig. ``figure``."""
    return module(figure).curves(runs)


def plot_figure(figure: int, runs: Mapping[str, Any]) -> Figure:
    """Fig. ``figure`` as a matplotlib figure, drawn in the pinned style."""
    with style():
        return module(figure).plot(runs)


def draw_figure(figure: int, runs: Mapping[str, Any], out_dir: str | Path = "figures",
                formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Draw Fig. ``figure`` from its stored runs and save ``<out_dir>/fig<n>.<format>`` (PNG and
    SVG by default); returns the paths. Never simulates."""
    return module(figure).draw(runs, out_dir, formats)


def draw_all(store: Any = None, out_dir: str | Path = "figures",
             formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Draw Fig. 7-10 from the runs in ``store`` (default ``data/``); raises ``LookupError`` if
    a run is not stored (run the experiments first)."""
    from repro.runs.experiment import experiment_runs, load_experiment
    from repro.runs.store import RunStore

    store = store if store is not None else RunStore()
    paths: list[Path] = []
    for n in FIGURES:
        runs = experiment_runs(load_experiment(experiment_name(n)), store)
        paths += draw_figure(n, runs, out_dir, formats)
    return paths
