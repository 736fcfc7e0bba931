"""A dead magnetometer no longer stops the drift tracker for good (issue 16's last stop: "the
tracker is held for good, so accelerometer drift is no longer followed").

The simulator's default five-hour run with a jar at station 10 that kills X: the doctor judges
X failed, the surveys go on without it, and the tracker keeps learning the accelerometers'
drift from G_L, the one measurement no magnetometer enters. Scored against ``truth.json``.
Held for good as before, inclination after the jar was 2.07x, 0.90x and 1.23x the bench-only
error on these seeds (the tracked accelerometer state frozen at the jar while they drift on).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main

SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")
JAR_AT = 10
SEEDS = (1, 2, 3)
# issue 16: after the doctor acts no run is worse than bench only; with the accelerometer
# drift followed, inclination after the jar is at most this share of the bench-only error
INC_MAX_RATIO = 0.6


def _rms(values: list[float]) -> float:
    return math.sqrt(float(np.mean(np.square(values))))


@pytest.mark.parametrize("seed", SEEDS)
def test_after_a_dead_magnetometer_the_accelerometer_drift_is_followed(
    seed: int,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    report: Callable[[str], None],
) -> None:
    folder = tmp_path / "run"
    sim = ["simulate", "-o", str(folder), "--seed", str(seed), "--quiet"]
    assert (
        main(
            [
                *sim,
                "--impact-after",
                str(JAR_AT),
                "--fault",
                "X:dead",
                "--outputs",
                "cal,mcap,truth",
            ]
        )
        == 0
    )
    out = tmp_path / "surveys.csv"
    replay = ["replay", str(folder / "run.mcap"), "--cal", str(folder / "cal_true.json"), *SITE]
    assert main([*replay, "--quiet", "--surveys", str(out)]) == 0
    capsys.readouterr()
    truth = json.loads((folder / "truth.json").read_text())["stations"]
    with out.open(newline="") as f:
        rows = list(csv.DictReader(f))
    after = [(r, t) for r, t in zip(rows, truth, strict=True) if int(r["station"]) > JAR_AT]
    assert all(r["solution"] == "without X" for r, _ in after)
    learnt = [r for r, _ in after if r["drift"] == "accepted"]
    assert learnt
    assert all(
        r["drift_reason"].startswith("gl_mg alone: the doctor judged X failed") for r in learnt
    )
    inc = _rms([float(r["inc_deg"]) - t["inc_deg"] for r, t in after])
    bench = _rms([float(r["inc_bench_deg"]) - t["inc_deg"] for r, t in after])
    report(
        f"dead X after a jar, seed {seed}: inclination RMS after it {inc:.4f} deg against "
        f"{bench:.4f} bench only ({inc / bench:.2f}x); {len(learnt)} of {len(after)} stations "
        "learnt from G_L"
    )
    assert inc <= INC_MAX_RATIO * bench
