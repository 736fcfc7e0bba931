"""Replay takes the depth channel ahead of the frames (issue 15).

A loaded live run records the rig's WITS lines late: after the frames of the stations they
date. Here an MCAP is written so (every line 400 s of receive time after its record time,
longer than a station and a stretch). Replayed with the depth feed counted silent at once
(``SILENT_S`` 0: what a replay slower than the feed's pauses, on a loaded machine, met), every
station still gets its WITS depth, the true MD, because the lines are read before the frames
(before, the surveys went on without one). Replayed as it is, the terminal's lines come out in
station order, each judgement after the jar just before its station's survey (before, the
surveys waited for their depth while the judgements of the next stations went out).
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest

from pipeline.cli import main
from pipeline.runtime import depth_track
from pipeline.runtime.context import WellDepth
from pipeline.sim import ImpactSpec, Scenario, depth_records, simulate_run, write_outputs
from pipeline.sim.can_outputs import run_frames
from transports.base import Item, RawFrame
from transports.mcap.recorder import McapRecorder, by_time

REF = ("--site", "31.32,48.68", "--date", "2026-12-01")
SCENARIO = Scenario(
    seed=3, n_stations=9, station_s=40.0, drill_s=80.0, sensor_offset_m=17.5,
    impacts=(ImpactSpec(2),),
)  # fmt: skip
LATE_S = 400.0  # a station and a stretch are 120 s
TOL_MD_M = 0.1


@pytest.fixture(scope="module")
def late(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The run's MCAP with every WITS line recorded ``LATE_S`` after its time."""
    folder = tmp_path_factory.mktemp("late")
    run = simulate_run(SCENARIO)
    write_outputs(run, folder, ("truth", "cal", "can-log", "wits"))
    frames = run_frames(run)
    lines = [RawFrame(t + LATE_S, "wits", data, stream="rig") for t, data in depth_records(run)]
    items: list[Item] = [*by_time(frames, 2.0), *lines]
    items.sort(key=lambda i: i.t_s if isinstance(i, RawFrame) else float(i.t_s[0]))
    settings = WellDepth(sensor_offset_m=SCENARIO.sensor_offset_m, feed="rig").feed_settings()
    with McapRecorder(folder / "run.mcap", metadata={"mwd.depth": settings}) as rec:
        rec.record(items)
    return folder


def _replay(
    folder: Path, monkeypatch: pytest.MonkeyPatch | None = None, *source: str
) -> tuple[int, str]:
    """``pipeline replay`` of the MCAP (or ``source``: a recording and its flags) in-process."""
    if monkeypatch is not None:
        monkeypatch.setattr(depth_track, "SILENT_S", 0.0)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(
            ["replay", *(source or [str(folder / "run.mcap")]), "--cal",
             str(folder / "cal_true.json"), *REF, "--surveys", str(folder / "s.csv"),
             "--no-smooth"]
        )  # fmt: skip
    return code, err.getvalue()


def _station_order(err: str) -> list[int]:
    """The station each survey line and each judgement is about, in the terminal's order."""
    stations = []
    judged = 0
    for line in err.splitlines():
        if "] station " in line and " at " in line:
            stations.append(int(line.split("] station ")[1].split()[0]))
        elif "stations after the jar)" in line:
            judged += 1
            stations.append(SCENARIO.impacts[0].after_station + judged)
    assert judged == 6
    return stations


def test_every_station_gets_its_wits_depth_whatever_the_lines_place(
    late: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    code, err = _replay(late, monkeypatch)
    assert code == 0, err
    rows = (late / "s.csv").read_text().splitlines()
    header = rows[0].split(",")
    got = [dict(zip(header, r.split(","), strict=False)) for r in rows[1:]]
    truth = json.loads((late / "truth.json").read_text())["stations"]
    assert len(got) == len(truth) == SCENARIO.n_stations
    for row, t in zip(got, truth, strict=True):
        assert row["md_source"] == "wits"
        assert float(row["md_m"]) == pytest.approx(t["sensor_md_m"], abs=TOL_MD_M)
    assert "no depth from" not in err


def test_the_terminal_lines_come_in_station_order(late: Path) -> None:
    """With the feed never counted silent: nothing waits for a depth in a replay."""
    code, err = _replay(late)
    assert code == 0, err
    stations = _station_order(err)
    assert stations == sorted(stations)


def test_a_can_log_with_its_feed_beside_it_keeps_station_order(late: Path) -> None:
    """The run's candump log with ``--depth depth.wits``: the feed's lines of a batch come after
    its frames (the whole log is one batch of 65,536 frames); they are taken first."""
    log, wits = str(late / "run.log"), str(late / "depth.wits")
    code, err = _replay(
        late, None, log, "--depth", wits, "--sensor-offset-m", str(SCENARIO.sensor_offset_m)
    )
    assert code == 0, err
    stations = _station_order(err)
    assert stations == sorted(stations)
    assert err.count("(wits)") == SCENARIO.n_stations
