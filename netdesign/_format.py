"""Plain-text formatting helpers shared by the CLI tables."""

from __future__ import annotations

import math


def num(x: float, digits: int = 6) -> str:
    """A number for a table: ``inf`` spelled out, otherwise ``digits`` significant digits."""
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}g}"


def table(headers: list[str], rows: list[list[object]]) -> str:
    """Right-aligned columns under a header line."""
    cells = [headers] + [[c if isinstance(c, str) else num(c) if isinstance(c, float) else str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
