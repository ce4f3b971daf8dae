"""Plain-text output shared by the command line, the pipeline and the studies' summaries."""

from __future__ import annotations

import json
import textwrap
from typing import Any


def format_table(rows: list[dict[str, Any]], columns: list[str], width: int = 60,
                 wrap: bool = False) -> str:
    """Plain-text table; cells longer than ``width`` characters are shortened (ending in
    "...") or, with ``wrap``, wrapped onto as many lines as they need, so nothing is lost."""

    def cell(v: Any) -> list[str]:
        s = json.dumps(v) if isinstance(v, list) else str(v)
        if len(s) <= width:
            return [s]
        if wrap:
            return textwrap.wrap(s, width, break_on_hyphens=False) or [""]
        return [s[: width - 3] + "..."]

    cells = [[cell(r[c]) for c in columns] for r in rows]
    widths = [max([len(c)] + [len(line) for row in cells for line in row[i]])
              for i, c in enumerate(columns)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True)).rstrip(),
             "  ".join("-" * w for w in widths)]
    for row in cells:
        for k in range(max(len(c) for c in row)):
            parts = [(c[k] if k < len(c) else "").ljust(w)
                     for c, w in zip(row, widths, strict=True)]
            lines.append("  ".join(parts).rstrip())
    return "\n".join(lines)
