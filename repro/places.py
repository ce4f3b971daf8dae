"""Where a store's outputs go by default: the figures and the report of the default store
``data`` are the project's own (``figures/``, ``REPORT.md``); those of any other store go
beside it, named after it, so a study or a reproduction into another store never overwrites
the project's (nor lands inside the store)."""

from __future__ import annotations

from pathlib import Path

DEFAULT_FIG_DIR = Path("figures")
DEFAULT_DATA_DIR = Path("data")
#: The report of the default store (the project's own, in the working folder).
DEFAULT_REPORT = Path("REPORT.md")


def figures_dir_for(data_dir: Path | None) -> Path:
    """The figures' folder when --fig-dir is not given: ``figures`` beside the default store
    ``data``; for any other --data-dir X a folder ``X-figures`` beside X, so a study written
    to another store never overwrites the default figures (nor lands inside the store)."""
    if data_dir is None or Path(data_dir).resolve() == DEFAULT_DATA_DIR.resolve():
        return DEFAULT_FIG_DIR
    d = Path(data_dir)
    if not d.name:  # ".", "/": name it from the resolved path
        d = d.resolve()
    return d.with_name(f"{d.name}-figures") if d.name else DEFAULT_FIG_DIR


def report_for(data_dir: Path | None) -> Path:
    """The report's path when none is given: ``REPORT.md`` for the default store ``data``;
    for any other --data-dir X a file ``X-REPORT.md`` beside X (as its figures go to
    ``X-figures``, :func:`figures_dir_for`), so a reproduction into another store never
    overwrites the project's report."""
    if data_dir is None or Path(data_dir).resolve() == DEFAULT_DATA_DIR.resolve():
        return DEFAULT_REPORT
    d = Path(data_dir)
    if not d.name:
        d = d.resolve()
    return d.with_name(f"{d.name}-REPORT.md") if d.name else DEFAULT_REPORT
