"""Run every ``benchmarks/bench_*.py`` and print one table of named ratios.

    python -m benchmarks.run [--only SUBSTRING]

Each module defines ``rows() -> Iterable[Row]``. Nothing here asserts: targets are read from the
table (the ``goal`` column), never enforced in unit tests.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Iterable

import benchmarks
from benchmarks.harness import Row


def _modules(only: str | None) -> Iterable[str]:
    for info in sorted(pkgutil.iter_modules(benchmarks.__path__), key=lambda m: m.name):
        if info.name.startswith("bench_") and (only is None or only in info.name):
            yield f"benchmarks.{info.name}"


def _fmt(x: float, unit: str) -> str:
    if unit == "s":
        for scale, u in ((1.0, "s"), (1e-3, "ms"), (1e-6, "us")):
            if x >= scale or u == "us":
                return f"{x / scale:.3g} {u}"
    return f"{x:.4g} {unit}"


def print_table(rows: list[Row]) -> None:
    header = ("benchmark", "ours", "peer", "peer value", "ratio", "goal")
    table = [header] + [
        (
            r.name,
            _fmt(r.ours, r.unit),
            r.peer_name,
            _fmt(r.peer, r.unit),
            f"{r.ratio:.3g}{' (higher better)' if r.higher_is_better else ''}",
            r.goal,
        )
        for r in rows
    ]
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]
    for i, row in enumerate(table):
        print("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
        if i == 0:
            print("  ".join("-" * w for w in widths))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.run")
    p.add_argument("--only", help="run the modules whose name contains this")
    args = p.parse_args(argv)
    rows: list[Row] = []
    for name in _modules(args.only):
        mod = importlib.import_module(name)
        print(f"# {name}", file=sys.stderr)
        rows.extend(mod.rows())
    print_table(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
