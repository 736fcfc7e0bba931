"""The tracker's optional states in ``pipeline replay`` and ``pipeline monitor`` (issue 16's
"Replay and monitor do not turn on the soft-iron and reference-offset states"), and a BHA
change the run is told of (``--bha-change``).

The runs are the simulator's, with a typical steel BHA changed for another before station 24
(``--bha``: soft iron 0.5 % -> -0.3 %, hard iron 450 -> -300 nT), scored against its
``truth.json``; the monitor's live run against the replay of its own recording.
"""

from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from estimators.drift import tracked_columns
from estimators.drift.model import N_REFERENCE_OFFSETS, N_SOFT_IRON, N_STATES
from pipeline.cli import main
from pipeline.runtime import ROW_COLUMNS, WellDepth
from pipeline.runtime.sinks import rerun_blueprint as bp
from pipeline.runtime.sinks.mcap_record import DRIFT_SCHEMA
from tests.conftest import run_cli
from tests.test_monitor import _rows

SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")
CHANGE_AT = 24  # the second BHA's first station
BHAS = ("--bha", "0:typical", "--bha", f"{CHANGE_AT}:-300:-0.003:0.0005")
SEEDS = (1, 2)
SETTLE = 10  # issue 16's soft-iron goal counts from ten stations after a BHA goes in
# told of the change, the azimuth RMS against truth from the change on is at most this share
# of the untold run's (both with the soft-iron states)
TOLD_MAX_RATIO = 0.5
SETTLED_AZI_DEG = 0.1  # issue 16: a typical steel BHA, azimuth RMS after ten stations


def _rows_of(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _azi_rms(rows: list[dict[str, str]], truth: list[dict[str, Any]], first: int) -> float:
    errors = [
        (float(r["azi_deg"]) - t["azi_deg"] + 180.0) % 360.0 - 180.0
        for r, t in zip(rows, truth, strict=True)
        if int(r["station"]) >= first
    ]
    return math.sqrt(float(np.mean(np.square(errors))))


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    """A simulated run per seed with the BHA change, its recording and truth."""
    out = {}
    for seed in SEEDS:
        folder = tmp_path_factory.mktemp(f"bha{seed}")
        args = ["simulate", "-o", str(folder), "--seed", str(seed), *BHAS, "--quiet"]
        assert main([*args, "--outputs", "cal,mcap,truth"]) == 0
        out[seed] = folder
    return out


def _truth(folder: Path) -> list[dict[str, Any]]:
    stations: list[dict[str, Any]] = json.loads((folder / "truth.json").read_text())["stations"]
    return stations


def _change_time_s(truth: list[dict[str, Any]]) -> float:
    """A time in the trip: between the last station of the first BHA and the first of the next."""
    return 0.5 * float(truth[CHANGE_AT - 1]["t_end_s"] + truth[CHANGE_AT]["t_start_s"])


def _replay(folder: Path, out: Path, *flags: str) -> list[dict[str, str]]:
    recording, cal = str(folder / "run.mcap"), str(folder / "cal_true.json")
    args = ["replay", recording, "--cal", cal, *SITE, "--quiet", "--surveys", str(out)]
    assert main([*args, *flags]) == 0
    return _rows_of(out)


def test_replay_told_of_the_bha_change_follows_the_new_bha(
    runs: dict[int, Path],
    tmp_path: Path,
    report: Any,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """With the soft-iron states and the change told (by time, or by depth: the same surveys),
    azimuth RMS against truth from the change on is at most TOLD_MAX_RATIO of the untold
    run's, smoothed and live; from ten stations after it, within issue 16's 0.1 deg."""
    lines = []
    for seed, folder in runs.items():
        truth = _truth(folder)
        at_s = f"{_change_time_s(truth):.1f}s"
        # without a depth feed a replay's MDs are the course estimate: station 24 at 720 m
        at_m = f"{WellDepth().md_m(CHANGE_AT):g}m"
        for smooth in ((), ("--no-smooth",)):
            untold = _replay(folder, tmp_path / "untold.csv", "--soft-iron", *smooth)
            told = _replay(folder, tmp_path / "s.csv", "--soft-iron", "--bha-change", at_s, *smooth)
            _replay(folder, tmp_path / "m.csv", "--soft-iron", "--bha-change", at_m, *smooth)
            assert (tmp_path / "s.csv").read_bytes() == (tmp_path / "m.csv").read_bytes()
            assert told != untold
            r_told, r_untold = _azi_rms(told, truth, CHANGE_AT), _azi_rms(untold, truth, CHANGE_AT)
            settled = _azi_rms(told, truth, CHANGE_AT + SETTLE)
            kind = "live" if smooth else "smoothed"
            lines.append(
                f"seed {seed} {kind}: azimuth RMS from the change {r_told:.3f} deg told, "
                f"{r_untold:.3f} untold ({r_told / r_untold:.2f}x); from 10 after {settled:.3f}"
            )
            assert r_told <= TOLD_MAX_RATIO * r_untold
            assert settled <= SETTLED_AZI_DEG
    capsys.readouterr()
    for line in lines:
        report(f"BHA change in replay, {line}")


def test_the_optional_states_reach_the_csv_and_the_mcap(
    runs: dict[int, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Every state with its sigma in the survey CSV, after the core 12, and on ``/drift``;
    the BHA change an event on ``/events`` at its station."""
    folder = runs[SEEDS[0]]
    at_s = f"{_change_time_s(_truth(folder)):.1f}s"
    mcap = tmp_path / "r.mcap"
    flags = ("--soft-iron", "--reference-offsets", "--bha-change", at_s, "--record", str(mcap))
    rows = _replay(folder, tmp_path / "r.csv", *flags)
    capsys.readouterr()
    n = N_STATES + N_SOFT_IRON + N_REFERENCE_OFFSETS
    header = (tmp_path / "r.csv").read_text().splitlines()[0].split(",")
    assert header == [*ROW_COLUMNS, *tracked_columns(n)]
    assert all(r["si_axial_ppm"] and r["ref_dip_deg_sigma"] for r in rows)
    docs: dict[str, list[dict[str, Any]]] = defaultdict(list)
    with mcap.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if not channel.topic.startswith("/raw"):
                docs[channel.topic].append(json.loads(message.data))
    drift = docs["/drift/can0"]
    assert drift
    for doc in drift:
        assert set(DRIFT_SCHEMA["required"]) <= set(doc)
        assert set(doc) - set(DRIFT_SCHEMA["properties"]) == set(tracked_columns(n)) - {
            "drift",
            "drift_reason",
            "nis",
        }
    # the smoothed revision has the first BHA's soft iron before the change, the second's after
    last = {d["station"]: d for d in drift if d["revision"] == 1}
    assert last[CHANGE_AT - 1]["si_axial_ppm"] > 0 > last[len(last) - 1]["si_axial_ppm"]
    changes = [e for e in docs["/events"] if "BHA change at" in e["text"]]
    assert [e["data"]["station"] for e in changes] == [CHANGE_AT]
    assert [e["kind"] for e in changes] == ["bha"]


def test_the_terminal_says_when_the_tracker_takes_the_new_bha(
    runs: dict[int, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A driller told of a BHA change sees, in the run's log, the station it took effect at."""
    folder = runs[SEEDS[0]]
    at_s = f"{_change_time_s(_truth(folder)):.1f}s"
    recording, cal = str(folder / "run.mcap"), str(folder / "cal_true.json")
    args = ["replay", recording, "--cal", cal, *SITE, "--surveys", str(tmp_path / "s.csv")]
    assert main([*args, "--soft-iron", "--bha-change", at_s]) == 0
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "takes a new BHA" in line]
    assert len(lines) == 1, err[-2000:]
    assert f"station {CHANGE_AT}: BHA change at " in lines[0]


def test_the_monitor_told_of_the_change_live_as_its_replay(
    runs: dict[int, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], report: Any
) -> None:
    """The monitor on the simulated tool with the same BHAs (its rig's WITS depths), told of
    the change by MD: live surveys byte-identical to the replay of its recording with the same
    flags, and without ``--bha-change`` (the recording keeps it), better than untold by
    TOLD_MAX_RATIO, and the soft iron on the rerun drift tab."""
    truth = _truth(runs[1])  # the monitor's simulated tool is seed 1's run
    md_m = 0.5 * (truth[CHANGE_AT - 1]["sensor_md_m"] + truth[CHANGE_AT]["sensor_md_m"])
    out = tmp_path / "mon"
    flags = ("--soft-iron", "--bha-change", f"{md_m:g}m")
    r = run_cli("monitor", "--speed", "0", *BHAS, *flags, "--quiet", "--out", out, timeout=600)
    assert r.returncode == 0, r.stderr
    assert _truth(out) == truth
    live = _rows_of(out / "surveys.csv")
    assert [row["md_source"] for row in live] == ["wits"] * len(truth)
    again = _replay(out, tmp_path / "again.csv", *flags, "--no-smooth")
    assert (tmp_path / "again.csv").read_bytes() == (out / "surveys.csv").read_bytes()
    # the recording keeps the change it was told of: a replay takes it again unasked
    _replay(out, tmp_path / "recorded.csv", "--soft-iron", "--no-smooth")
    assert f"the recorded run's BHA change at {md_m:g} m" in capsys.readouterr().err
    assert (tmp_path / "recorded.csv").read_bytes() == (out / "surveys.csv").read_bytes()
    # and so does the doctor's tracker, whose states across an impact are its evidence
    doctor = ["doctor", str(out / "run.mcap"), "--cal", str(out / "cal_true.json"), *SITE]
    assert main([*doctor, "--soft-iron", "--json"]) == 0
    assert f"the recorded run's BHA change at {md_m:g} m" in capsys.readouterr().err
    # not told: the same tool's run recorded without the change (and without the rig's depths)
    untold = _replay(runs[1], tmp_path / "untold.csv", "--soft-iron", "--no-smooth")
    capsys.readouterr()
    r_live, r_untold = _azi_rms(live, truth, CHANGE_AT), _azi_rms(untold, truth, CHANGE_AT)
    report(
        f"BHA change in the monitor (by MD, {md_m:g} m): azimuth RMS from the change "
        f"{r_live:.3f} deg told live, {r_untold:.3f} untold ({r_live / r_untold:.2f}x)"
    )
    assert again == live
    assert r_live <= TOLD_MAX_RATIO * r_untold
    rows = _rows(out / "run.rrd")
    soft = [row for row in rows[bp.drift_path("soft_iron")] if row["time"] is not None]
    assert len(soft) == len(truth)
    assert all(len(row["Scalars:scalars"]) == N_SOFT_IRON for row in soft)
    assert bp.drift_path("ref_offset") not in rows  # not asked for: no plot


def test_a_bha_change_no_station_comes_after_is_said_and_a_bad_one_refused(
    runs: dict[int, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = runs[SEEDS[0]]
    plain = _replay(folder, tmp_path / "plain.csv", "--soft-iron")
    late = _replay(folder, tmp_path / "late.csv", "--soft-iron", "--bha-change", "1e9s")
    assert late == plain
    assert "BHA change at 1e+09 s: no station after it" in capsys.readouterr().err
    for bad in ("12h", "m", "s", "nanm", "5400"):
        with pytest.raises(SystemExit) as stop:
            _replay(folder, tmp_path / "bad.csv", "--bha-change", bad)
        assert stop.value.code == 2
        assert "a tool time in s (5400s) or a measured depth in m (720m)" in capsys.readouterr().err
