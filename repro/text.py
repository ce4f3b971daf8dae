"""Plain-text output shared by the command line, the pipeline and the studies' summaries."""

from __future__ import annotations

import json
from typing import Any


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
