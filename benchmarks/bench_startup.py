"""Start-up (issue 11): how long a command takes before it reads a byte.

`pipeline replay --help` and `pipeline survey --help`, each the median wall time of several
fresh processes, against a bare ``python -c pass`` of the same interpreter measured in the same
run (goal: under 0.5 s on an idle machine). The whole-process replay of a CAN log, the other
half of the issue's start-up goal, is in ``bench_transports`` beside the in-process replay.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable

from benchmarks.harness import Row
from benchmarks.processes import median_wall_s, pipeline_command


def rows() -> Iterable[Row]:
    bare = median_wall_s([sys.executable, "-c", "pass"])
    for command in ("replay", "survey"):
        yield Row(
            f"`pipeline {command} --help` wall time",
            median_wall_s([*pipeline_command(), command, "--help"]),
            "python -c pass",
            bare,
            goal="< 0.5 s",
        )
