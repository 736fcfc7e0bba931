"""Run every ``benchmarks/bench_*.py`` and print one table of named ratios.

    python -m benchmarks.run [--only SUBSTRING]

Each module defines ``rows() -> Iterable[Row]``. Nothing here asserts: targets are read from the
table (the ``goal`` column), never enforced in unit tests. Every goal is checked, and the ``met``
column says ``yes`` or ``MISSED``: a goal is ``[LABEL] OP NUMBER [UNIT] [REMARK]`` (``<= 1.5``,
``< 0.5 s``, ``>= 1e6 samples/s``, ``p99 < 10 ms``, ``= 12 edges``; ``OP`` one of
``< <= > >= =``), checked against the ratio when it has no unit (or ``x``), against our value
when its unit is the row's (``ms`` and ``us`` for rows in seconds). A remark after it, in
parentheses or after a colon, is for the reader, except ``(to TOL)``: the comparison allowed
that much (``<= 1 (to 1e-12)``). A row without a goal has an empty goal, or one that starts
with ``none`` and says why; a goal in any other words is ``UNCHECKED`` in the table, so that no
row's goal goes unread.

The table is printed once, on stdout, when every module has run; nothing else goes there.
Each module's name goes to stderr as it starts (``# benchmarks.bench_drift``); on a terminal a
progress line says which is running instead, and a line as each ends how long it took.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import re
import sys
import time
from collections.abc import Callable, Iterable

import benchmarks
from benchmarks.harness import Row
from pipeline.progress import ProgressLine, progress_line

PROG = "python -m benchmarks.run"


def _modules(only: str | None) -> Iterable[str]:
    """The benchmark modules ``--only`` picks: the one named ``bench_ONLY`` if there is one
    (``--only scaling`` is ``bench_scaling``, not ``bench_calibration_scaling`` too), else every
    one whose name contains it."""
    names = sorted(m.name for m in pkgutil.iter_modules(benchmarks.__path__))
    names = [n for n in names if n.startswith("bench_")]
    if only is not None:
        exact = f"bench_{only}"
        names = [exact] if exact in names else [n for n in names if only in n]
    yield from (f"benchmarks.{n}" for n in names)


_GOAL = re.compile(
    r"\s*(?:[A-Za-z]\w*\s+)?(<=|<|>=|>|=)\s*([-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?)\s*([^\s:(]*)"
    r"\s*(?:\(to\s+([0-9.]+(?:[eE][-+]?[0-9]+)?)\)|\(.*\)|:.*)?\s*"
)
_OPS: dict[str, Callable[[float, float, float], bool]] = {
    "<": lambda x, n, tol: x < n + tol,
    "<=": lambda x, n, tol: x <= n + tol,
    ">": lambda x, n, tol: x > n - tol,
    ">=": lambda x, n, tol: x >= n - tol,
    "=": lambda x, n, tol: abs(x - n) <= tol,
}
_SECONDS = {"s": 1.0, "ms": 1e-3, "us": 1e-6}
NO_GOAL = "none"  # a goal that starts with it says why the row has none


def goal_met(row: Row) -> bool | None:
    """Whether the row meets its goal; None where it has none or its goal cannot be read."""
    m = _GOAL.fullmatch(row.goal)
    if m is None:
        return None
    op, number, unit = _OPS[m.group(1)], float(m.group(2)), m.group(3)
    tol = float(m.group(4)) if m.group(4) else 0.0
    if unit in ("", "x"):
        return op(row.ratio, number, tol)
    if unit == row.unit:
        return op(row.ours, number, tol)
    if row.unit == "s" and unit in _SECONDS:
        return op(row.ours, number * _SECONDS[unit], tol * _SECONDS[unit])
    return None


def has_goal(row: Row) -> bool:
    return bool(row.goal.strip()) and not row.goal.lstrip().lower().startswith(NO_GOAL)


def _met_text(row: Row) -> str:
    if not has_goal(row):
        return ""
    met = goal_met(row)
    return "UNCHECKED" if met is None else "yes" if met else "MISSED"


def _fmt(x: float, unit: str) -> str:
    if unit == "s":
        for scale, u in ((1.0, "s"), (1e-3, "ms"), (1e-6, "us")):
            if x >= scale or u == "us":
                return f"{x / scale:.3g} {u}"
    return f"{x:.4g} {unit}"


def print_table(rows: list[Row]) -> None:
    header = ("benchmark", "ours", "peer", "peer value", "ratio", "goal", "met")
    table = [header] + [
        (
            r.name,
            _fmt(r.ours, r.unit),
            r.peer_name,
            _fmt(r.peer, r.unit),
            f"{r.ratio:.3g}{' (higher better)' if r.higher_is_better else ''}",
            r.goal,
            _met_text(r),
        )
        for r in rows
    ]
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]
    for i, row in enumerate(table):
        print("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
        if i == 0:
            print("  ".join("-" * w for w in widths))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=PROG)
    p.add_argument(
        "--only",
        metavar="NAME",
        help="run bench_NAME, or if there is none every module whose name contains NAME",
    )
    args = p.parse_args(argv)
    rows: list[Row] = []
    names = list(_modules(args.only))
    with progress_line(PROG) as line:
        for k, name in enumerate(names, 1):
            rows.extend(_run(name, f"{k} of {len(names)}", line))
    print_table(rows)
    return 0


def _run(name: str, place: str, line: ProgressLine | None) -> list[Row]:
    """One module's rows. On a terminal the progress line says which is running and how many
    rows it has given, and a line when it ends says how long it took; elsewhere its name, as
    it starts."""
    if line is None:
        print(f"# {name}", file=sys.stderr)
        return list(importlib.import_module(name).rows())
    t0_s = time.perf_counter()
    line.show(f"{name} ({place})")
    rows = []
    for row in importlib.import_module(name).rows():
        rows.append(row)
        line.show(f"{name} ({place}): {len(rows)} row{'s' if len(rows) != 1 else ''}")
    took_s = time.perf_counter() - t0_s
    print(f"# {name}: {len(rows)} rows in {took_s:.1f} s", file=sys.stderr)
    return rows


if __name__ == "__main__":
    sys.exit(main())
