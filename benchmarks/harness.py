"""What every benchmark module uses: a row type and a best-of-N timer."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Row:
    """One comparison: ours against a named peer on the same work, in the same run.

    ``ratio`` is ours / peer for times (lower is better) unless ``higher_is_better``.
    """

    name: str
    ours: float
    peer_name: str
    peer: float
    unit: str = "s"
    goal: str = ""
    higher_is_better: bool = False

    @property
    def ratio(self) -> float:
        return self.ours / self.peer if self.peer else float("inf")


def best_of(fn: Callable[[], object], repeat: int = 5, number: int = 1) -> float:
    """Best wall time of ``repeat`` runs of ``number`` calls, per call, in seconds."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def best_of_pair(
    a: Callable[[], object], b: Callable[[], object], repeat: int = 5
) -> tuple[float, float]:
    """Best wall times of ``a`` and ``b``, run in turns (a b, b a, ...): where the two differ by
    little, load from elsewhere on the machine falls on both alike."""
    best = {a: float("inf"), b: float("inf")}
    for k in range(repeat):
        for fn in (a, b) if k % 2 == 0 else (b, a):
            t0 = time.perf_counter()
            fn()
            best[fn] = min(best[fn], time.perf_counter() - t0)
    return best[a], best[b]
