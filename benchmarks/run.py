"""Run every ``benchmarks/bench_*.py`` and print one table of named ratios.

    python -m benchmarks.run [--only SUBSTRING]

Each module defines ``rows() -> Iterable[Row]``. Nothing here asserts: targets are read from the
table (the ``goal`` column), never enforced in unit tests. A goal of the form ``OP NUMBER [UNIT]``
(``<= 1.5``, ``< 0.5 s``, ``>= 1e6 samples/s``; ``OP`` one of ``< <= > >=``) is checked: against
the ratio when it has no unit (or ``x``), against our value when its unit is the row's (``ms`` and
``us`` for rows in seconds); the ``met`` column says ``yes`` or ``MISSED``, and is empty for goals
in other words (a goal with a remark, ``<= 1 (to 1e-12)``, is read by a person).

Each module's name goes to stderr as it starts (``# benchmarks.bench_drift``); on a terminal a
progress line says which is running instead, and a line as each ends how long it took.
"""

from __future__ import annotations

import argparse
import importlib
import operator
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
    for info in sorted(pkgutil.iter_modules(benchmarks.__path__), key=lambda m: m.name):
        if info.name.startswith("bench_") and (only is None or only in info.name):
            yield f"benchmarks.{info.name}"


_GOAL = re.compile(r"\s*(<=|<|>=|>)\s*([-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?)\s*(\S*)\s*")
_OPS: dict[str, Callable[[float, float], bool]] = {
    "<": operator.lt,
    "<=": operator.le,
    ">": operator.gt,
    ">=": operator.ge,
}
_SECONDS = {"s": 1.0, "ms": 1e-3, "us": 1e-6}


def goal_met(row: Row) -> bool | None:
    """Whether the row meets its goal, or None where the goal is not ``OP NUMBER [UNIT]``."""
    m = _GOAL.fullmatch(row.goal)
    if m is None:
        return None
    op, number, unit = _OPS[m.group(1)], float(m.group(2)), m.group(3)
    if unit in ("", "x"):
        return op(row.ratio, number)
    if unit == row.unit:
        return op(row.ours, number)
    if row.unit == "s" and unit in _SECONDS:
        return op(row.ours, number * _SECONDS[unit])
    return None


def _met_text(row: Row) -> str:
    met = goal_met(row)
    return "" if met is None else "yes" if met else "MISSED"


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
    p.add_argument("--only", help="run the modules whose name contains this")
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
