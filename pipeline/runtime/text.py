"""Numbers as a person reads them in the runtime's lines (terminal, status, the rerun view)."""

from __future__ import annotations

import math


def deg_text(x: float, digits: int) -> str:
    """An angle with ``digits`` decimals, or ``-`` where it is undefined (NaN)."""
    return f"{x:.{digits}f}" if math.isfinite(x) else "-"
