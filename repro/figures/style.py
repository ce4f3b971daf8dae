"""The pinned figure style and reproducible saving.

Every figure is drawn inside :func:`style` (the committed ``figures/matplotlibrc`` over
matplotlib's defaults, so the user's own matplotlibrc has no effect) on a :func:`new_figure`
with an Agg canvas (no pyplot, no global backend switch), and saved by :func:`save_figure`
without software or date metadata, so that the same figure gives the same bytes each time
with the same matplotlib and FreeType versions (the baseline comparison in CI relies on it).
"""

from __future__ import annotations

import io
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from repro.fileio import atomic_write_bytes

#: The one committed style file.
STYLE_FILE = Path(__file__).resolve().parents[2] / "figures" / "matplotlibrc"
#: Formats written by default.
FORMATS = ("png", "svg")
# Metadata that would differ between saves or machines; None removes the entry.
_METADATA: dict[str, dict[str, Any]] = {
    "png": {"Software": None},
    "svg": {"Creator": None, "Date": None},
    "pdf": {"Creator": None, "Producer": None, "CreationDate": None},
}


@contextmanager
def style() -> Iterator[None]:
    """Use the pinned style (``figures/matplotlibrc`` over matplotlib's defaults) inside the
    block; rcParams are restored afterwards."""
    if not STYLE_FILE.is_file():
        raise FileNotFoundError(f"figure style file not found: {STYLE_FILE}")
    with matplotlib.rc_context(fname=STYLE_FILE):
        yield


def new_figure(**kwargs: Any) -> Figure:
    """A figure on an Agg canvas (call inside :func:`style` so it picks up the style)."""
    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, out_dir: str | Path, name: str,
                formats: Sequence[str] = FORMATS) -> list[Path]:
    """Save ``fig`` as ``<out_dir>/<name>.<format>`` for each format (png, svg, pdf) and return
    the paths. Each file is rendered in memory and renamed into place, so no half-written figure
    is ever visible."""
    bad = [fmt for fmt in formats if fmt not in _METADATA]
    if bad:
        raise ValueError(f"unsupported figure format {bad[0]!r} (use one of "
                         f"{', '.join(_METADATA)})")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    engine = fig.get_layout_engine()
    try:
        with style():  # savefig.* and svg.hashsalt are read at save time
            for i, fmt in enumerate(formats):
                buf = io.BytesIO()
                fig.savefig(buf, format=fmt, metadata=_METADATA[fmt])
                paths.append(atomic_write_bytes(out / f"{name}.{fmt}", buf.getvalue()))
                if i == 0 and engine is not None:
                    # a layout engine makes every save draw the figure twice (a dry run to
                    # lay it out, then the drawing); the first format's layout is kept for
                    # the others, so they draw once, with the same axes positions
                    fig.set_layout_engine("none")
    finally:
        if engine is not None:
            fig.set_layout_engine(engine)
    return paths
