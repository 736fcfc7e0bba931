"""Wall time of whole processes, as a user meets it: a fresh interpreter each run, median of N."""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path


def pipeline_command() -> list[str]:
    """How a user starts `pipeline`: the console script beside this interpreter."""
    script = Path(sys.executable).with_name("pipeline")
    return [str(script)] if script.exists() else [sys.executable, "-m", "pipeline"]


def median_wall_s(argv: Sequence[str], repeat: int = 7, cwd: Path | None = None) -> float:
    """Median wall time of ``repeat`` runs of ``argv`` (output discarded; it must exit 0)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(
            argv, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True
        )
        times.append(time.perf_counter() - t0)
    return statistics.median(times)
