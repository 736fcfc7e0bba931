"""Numbers as a person reads them in the runtime's lines (terminal, status, the rerun view)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pipeline.runtime.records import Survey


def deg_text(x: float, digits: int) -> str:
    """An angle with ``digits`` decimals, or ``-`` where it is undefined (NaN)."""
    return f"{x:.{digits}f}" if math.isfinite(x) else "-"


def md_text(s: Survey) -> str:
    """A survey's measured depth as the lines show it: ``md 530.00 m (wits)``, or ``md -`` with
    where it should have come from when it is not known."""
    if math.isfinite(s.md_m):
        return f"md {s.md_m:.2f} m ({s.md_source})"
    return f"md - ({s.md_source or 'none'})"


def shot_text(s: Survey) -> str:
    """Which shot at its depth a survey is, and its pair's verdict: ``shot 2, pair accepted``
    (empty where the run does not look for second shots)."""
    if not s.shot:
        return ""
    pair = "" if s.pair is None else f", pair {s.pair.status}"
    return f"shot {s.shot}{pair}"
