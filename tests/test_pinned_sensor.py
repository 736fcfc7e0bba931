"""A jar leaves a sensor pinned at its rail: the surveys go on without it.

Before, every sample with an ADC overflow was left out of station detection, so a B
accelerometer pinned at its rail after a jar (the simulator's ``bias_jump`` of 5 g, far past the
sheet's 2 g range) left the run with no station after the impact: no survey, and no judgement
either, since the doctor judges at the next stations. Now one pinned sensor keeps the stations;
the doctor judges B failed (saturated) at the first of them, every survey after the jar is the
survey without B, against the simulated tool's truth within the tolerances below, and the drift
tracker learns on from H_L (it had rejected every clipped station); a survey whose solution uses
a sensor that overflowed at its station fails QC (``overflow``). B coming off its rail and back
while drilling raised a new saturation event at every stretch, each restarting the judgement;
now the jar is the one event.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from estimators.core import OVERFLOW_BITS, StationReading
from estimators.core.survey import compute_surveys
from pipeline.runtime import Survey
from pipeline.runtime.stages.qc import overflowed_in_use
from tests.conftest import run_cli

STATIONS = 12
IMPACT_AFTER = 5
INC_TOL_DEG = 0.05  # the true bench calibration's survey, a rebuilt B at these attitudes
AZI_TOL_DEG = 0.2


def test_a_pinned_accelerometer_after_a_jar_is_surveyed_without(tmp_path: Path) -> None:
    out = tmp_path / "run"
    r = run_cli(
        *("monitor", "--stations", str(STATIONS), "--station-s", "20", "--drill-s", "40"),
        *("--speed", "0", "--impact-after", str(IMPACT_AFTER), "--fault", "B:bias_jump:5"),
        *("--out", out),
    )
    assert r.returncode == 0, r.stderr
    assert "B failed (saturated" in r.stderr
    # one event, the jar: B clipping again as the tool moves is the same fault, no new impact
    assert r.stderr.count("judging the sensors at the next stations") == 1
    assert "FINAL (6 of 6 stations after the jar)" in r.stderr
    with (out / "surveys.csv").open() as f:
        rows = list(csv.DictReader(f))
    truth = json.loads((out / "truth.json").read_text())["stations"]
    assert [int(row["station"]) for row in rows] == list(range(STATIONS))
    for row, true in zip(rows, truth, strict=True):
        k = int(row["station"])
        assert row["solution"] == ("full" if k <= IMPACT_AFTER else "without B"), k
        if row["qc"] == "solution":  # the rebuilt B's sign undecided at this toolface: said
            assert row["note"], k
            continue
        assert row["qc"] == "pass", k
        assert abs(float(row["inc_deg"]) - true["inc_deg"]) < INC_TOL_DEG, k
        d_azi = (float(row["azi_deg"]) - true["azi_deg"] + 180.0) % 360.0 - 180.0
        assert abs(d_azi) < AZI_TOL_DEG, k
    after = rows[IMPACT_AFTER + 1 :]
    assert sum(row["qc"] == "pass" for row in after) >= 4
    # the tracker learns on from H_L, which B does not enter: B's clipping rejects nothing
    assert all(row["drift"] in ("accepted", "frozen") for row in after)
    learnt = [row for row in after if row["drift"] == "accepted"]
    assert len(learnt) >= 4
    assert all(r["drift_reason"].startswith("hl_nt alone") for r in learnt)


def _survey(status: int, solution: str) -> Survey:
    reading = StationReading("", 0.0, 20.0, np.zeros(6), 25.0, status=status)
    one = compute_surveys([[0.0, 0.0, 1.0]], [[20000.0, 0.0, 40000.0]])
    return Survey("", 0, reading, one, one, solution=solution)


def test_qc_fails_a_survey_that_uses_an_overflowed_sensor() -> None:
    b = OVERFLOW_BITS["B"]
    assert overflowed_in_use(_survey(b, "full")) == ["B"]
    assert overflowed_in_use(_survey(b, "without B")) == []
    assert overflowed_in_use(_survey(b, "without B; corrected X +120 nT")) == []
    assert overflowed_in_use(_survey(b, "without A")) == ["B"]
    assert overflowed_in_use(_survey(0, "full")) == []
