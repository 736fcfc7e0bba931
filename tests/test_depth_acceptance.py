"""Issue 13's acceptance points about depth, through the command line: a replay of a recording
with its WITS feed gives each station's MD within 0.1 m of the simulator's truth, the same MDs
live through ``pipeline monitor`` over a TCP loopback, garbage and cuts in the feed reported by
line with no good record lost, no depth within 60 s left empty, and ``--wits-out`` records
that parse back."""

from __future__ import annotations

import csv
import functools
import json
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from mcap.reader import make_reader

from pipeline.cli import main
from pipeline.files.calibration_file import save_calibration
from pipeline.sim import Scenario, depth_records, simulate_run, write_outputs
from pipeline.sim.can_outputs import run_frames
from transports.testing.memory import MemoryTransport
from transports.wits import Level0Parser, WitsRecord

TOL_MD_M = 0.1  # the tolerance on each station's MD
TOL_PRINTED = 0.005  # half the last printed decimal of record 07's values
REF = ("--site", "31.32,48.68", "--date", "2026-12-01")
SCENARIO = Scenario(seed=3, n_stations=5, station_s=40.0, drill_s=80.0, sensor_offset_m=17.5)


def _pipeline(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "pipeline", *args],
        capture_output=True,
        text=True,
        check=False,
        timeout=timeout,
    )


@functools.cache
def _sim(folder: Path) -> Path:
    write_outputs(simulate_run(SCENARIO), folder, ("truth", "cal", "can-log", "wits"))
    return folder


@pytest.fixture
def sim(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _sim(tmp_path_factory.getbasetemp() / "depth-sim")


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _truth_md(folder: Path) -> list[float]:
    truth = json.loads((folder / "truth.json").read_text())
    for s in truth["stations"]:  # the truth's own relation: sensor MD = bit depth - offset
        offset = truth["scenario"]["sensor_offset_m"]
        assert s["sensor_md_m"] == pytest.approx(s["bit_depth_m"] - offset, abs=1e-9)
    return [s["sensor_md_m"] for s in truth["stations"]]


def _replay(sim: Path, out: Path, depth: Path, *flags: str) -> subprocess.CompletedProcess[str]:
    return _pipeline(
        "replay",
        str(sim / "run.log"),
        "--cal",
        str(sim / "cal_true.json"),
        *REF,
        "--depth",
        str(depth),
        "--sensor-offset-m",
        str(SCENARIO.sensor_offset_m),
        "--surveys",
        str(out),
        "--quiet",
        *flags,
    )


def test_a_replay_with_the_wits_feed_gives_each_station_s_true_md(
    sim: Path, tmp_path: Path
) -> None:
    out = tmp_path / "s.csv"
    r = _replay(sim, out, sim / "depth.wits")
    assert r.returncode == 0, r.stderr
    rows = _rows(out)
    truth = _truth_md(sim)
    assert len(rows) == len(truth) == SCENARIO.n_stations
    for row, md in zip(rows, truth, strict=True):
        assert row["md_source"] == "wits"
        assert float(row["md_m"]) == pytest.approx(md, abs=TOL_MD_M)


def _spoil(lines: list[str]) -> tuple[list[str], list[int]]:
    """The feed with garbage, a cut record, a date gone backwards and a jump of more than a
    stand put in after the 10th record; the 1-based line numbers each is reported at."""
    k = 10 * 6  # ten whole records of six lines
    head, tail = lines[:k], lines[k:]
    bad = [
        "\x00\x13?garbage from a noisy line",
        "&&",
        "0105261201",  # a record cut short by the next one
        "&&",
        "0105261130",  # a date gone back to the day before
        "0106000000",
        "0108500.00",
        "!!",
        "&&",
        "0105261201",
        "0106000052",
        "01089500.00",  # 9 km deeper
        "!!",
    ]
    spoiled = head + bad + tail
    at = [k + 1, k + 4, k + 8, k + 13]  # the garbage, the '&&' that cut, the two '!!'
    return spoiled, at


def test_garbage_and_cuts_in_the_feed_are_reported_by_line_and_lose_no_good_record(
    sim: Path, tmp_path: Path
) -> None:
    lines = (sim / "depth.wits").read_bytes().decode().splitlines()
    spoiled, at = _spoil(lines)
    depth = tmp_path / "spoiled.wits"
    depth.write_bytes("".join(line + "\r\n" for line in spoiled).encode("latin-1"))
    out = tmp_path / "s.csv"
    r = _replay(sim, out, depth)
    assert r.returncode == 0, r.stderr
    for line, what in zip(
        at, ("not a WITS line", "cut short", "before the last", "jumps"), strict=True
    ):
        assert any(f"line {line}: " in s and what in s for s in r.stderr.splitlines()), (
            line,
            r.stderr,
        )
    for row, md in zip(_rows(out), _truth_md(sim), strict=True):
        assert float(row["md_m"]) == pytest.approx(md, abs=TOL_MD_M)


def test_no_depth_within_60_s_leaves_md_empty_with_a_warning(sim: Path, tmp_path: Path) -> None:
    lines = (sim / "depth.wits").read_bytes().splitlines(keepends=True)
    first_two = SCENARIO.station_s * 2 + SCENARIO.drill_s  # end of station 1, s
    keep = int(first_two // 5 + 1) * 6  # the records up to it (one every 5 s, six lines each)
    depth = tmp_path / "short.wits"
    depth.write_bytes(b"".join(lines[:keep]))
    out = tmp_path / "s.csv"
    r = _replay(sim, out, depth)
    assert r.returncode == 0, r.stderr
    rows = _rows(out)
    truth = _truth_md(sim)
    assert [row["md_source"] for row in rows] == ["wits"] * SCENARIO.n_stations
    for row, md in zip(rows[:2], truth[:2], strict=True):
        assert float(row["md_m"]) == pytest.approx(md, abs=TOL_MD_M)
    assert [row["md_m"] for row in rows[2:]] == [""] * (SCENARIO.n_stations - 2)
    for k in range(2, SCENARIO.n_stations):
        assert f"station {k}: no depth from {depth} within 60 s" in r.stderr


class _RigListener:
    """The rig's end of --wits-out: a TCP listener on 127.0.0.1 keeping what it receives."""

    def __init__(self) -> None:
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.data = b""
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        conn, _ = self.server.accept()
        with conn:
            while chunk := conn.recv(65536):
                self.data += chunk

    def records(self) -> list[WitsRecord]:
        self.thread.join(timeout=30)
        self.server.close()
        parser, out = Level0Parser(), []
        for line in self.data.decode("ascii").splitlines(keepends=True):
            got, problems = parser.push(line, 0.0)
            assert problems == []
            out += got
        return out


def test_wits_out_sends_record_07_per_accepted_survey(sim: Path, tmp_path: Path) -> None:
    rig = _RigListener()
    out = tmp_path / "s.csv"
    # --no-smooth: the rows are the surveys as first made, the ones sent (revisions are not)
    wits_out = f"tcp:127.0.0.1:{rig.port}"
    r = _replay(sim, out, sim / "depth.wits", "--wits-out", wits_out, "--no-smooth")
    assert r.returncode == 0, r.stderr
    records = rig.records()
    assert b"\r\n" in rig.data
    rows = [row for row in _rows(out) if row["qc"] == "pass" and row["drift"] != "rejected"]
    assert rows  # something was sent
    assert [rec.number for rec in records] == [7] * len(rows)
    for rec, row in zip(records, rows, strict=True):
        # by the dictionary's numbers: 08 survey MD, 13 inclination, 15 azimuth corrected, 17 gtf
        assert float(rec.items[8]) == pytest.approx(float(row["md_m"]), abs=TOL_PRINTED)
        assert float(rec.items[13]) == pytest.approx(float(row["inc_deg"]), abs=TOL_PRINTED)
        assert float(rec.items[15]) == pytest.approx(float(row["azi_true_deg"]), abs=TOL_PRINTED)
        assert rec.items[5] == "261201"


def test_the_monitor_shows_real_mds_over_tcp_and_its_recording_replays_them(tmp_path: Path) -> None:
    out = tmp_path / "run"
    r = _pipeline("monitor", "--stations", "4", "--speed", "600", "--quiet", "--out", str(out))
    assert r.returncode == 0, r.stderr
    truth = _truth_md(out)
    live = _rows(out / "surveys.csv")
    assert [row["md_source"] for row in live] == ["wits"] * 4
    for row, md in zip(live, truth, strict=True):
        assert float(row["md_m"]) == pytest.approx(md, abs=TOL_MD_M)
    again = tmp_path / "replay.csv"
    r = _pipeline(
        "replay",
        str(out / "run.mcap"),
        "--cal",
        str(out / "cal_true.json"),
        *REF,
        "--surveys",
        str(again),
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    assert [(row["md_m"], row["md_source"]) for row in _rows(again)] == [
        (row["md_m"], row["md_source"]) for row in live
    ]


def test_record_takes_the_rig_s_feed_over_tcp_and_records_its_lines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``pipeline record SRC --depth wits:tcp:...``: the surveys at the rig's depths, the lines
    on /wits/rig of the recording."""
    run = simulate_run(SCENARIO)
    records = depth_records(run)
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]

    def serve() -> None:
        conn, _ = server.accept()
        with conn:
            for _, data in records:
                conn.sendall(data)

    threading.Thread(target=serve, daemon=True).start()
    bus = MemoryTransport.named("depth-record")
    for frame in run_frames(run).frames():
        bus.send(frame)
    cal = tmp_path / "cal.json"
    save_calibration(run.tool.calibration(), cal)
    out, surveys = tmp_path / "rec.mcap", tmp_path / "rec.csv"
    args = ["record", "memory:depth-record", "-o", str(out), "--cal", str(cal), *REF]
    args += ["--surveys", str(surveys), "--depth", f"wits:tcp:127.0.0.1:{port}"]
    args += ["--sensor-offset-m", str(SCENARIO.sensor_offset_m), "--idle-timeout", "2", "--quiet"]
    assert main(args) == 0, capsys.readouterr().err
    server.close()
    truth = [s.md_m for s in run.stations]
    rows = _rows(surveys)
    assert [r["md_source"] for r in rows] == ["wits"] * len(truth)
    for row, md in zip(rows, truth, strict=True):
        assert float(row["md_m"]) == pytest.approx(md, abs=TOL_MD_M)
    with out.open("rb") as f:
        topics = [c.topic for _, c, _ in make_reader(f).iter_messages()]
    assert topics.count("/wits/rig") == sum(d.count(b"\n") for _, d in records)
