"""`pipeline replay` acceptance (issue 4): a simulated 48-station CAN log with drilling and a
jar impact, its MCAP re-recording, cut recordings, damaged logs, and the sample recordings."""

from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import NonSeekingReader, make_reader

from estimators.core.survey import compute_surveys
from pipeline.cli import main
from pipeline.sim import ImpactSpec, Scenario, simulate_run
from pipeline.sim.outputs import write_outputs
from pipeline.sim.run import SimulatedRun
from tests.conftest import ROOT, run_cli
from transports.can.dbc import mwd_database
from transports.can.encoder import quantised

SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")
RECORDINGS = ROOT / "recordings"


class Full:
    def __init__(self, run: SimulatedRun, folder: Path) -> None:
        self.run = run
        self.folder = folder
        self.log = folder / "run.log"
        self.cal = folder / "cal_true.json"
        self.csv = folder / "from-log.csv"
        self.mcap = folder / "replay.mcap"
        self.result: Any = None


@pytest.fixture(scope="module")
def full(tmp_path_factory: pytest.TempPathFactory) -> Full:
    """48 stations, drilling stretches, one jar impact: replayed from its CAN log once."""
    run = simulate_run(Scenario(impacts=(ImpactSpec(20),)))
    folder = tmp_path_factory.mktemp("full")
    write_outputs(run, folder, ("cal", "can-log"))
    f = Full(run, folder)
    f.result = run_cli(
        "replay", f.log, "--cal", f.cal, *SITE, "--surveys", f.csv, "--record", f.mcap, "--quiet"
    )
    return f


def rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def test_replay_of_a_can_log_finds_every_station(full: Full) -> None:
    r = full.result
    assert r.returncode == 0, r.stderr
    assert "warning" not in r.stderr
    got = rows(full.csv)
    assert len(got) == 48 == len(full.run.stations)
    dt = [float(g["time_s"]) - st.t_mid_s for g, st in zip(got, full.run.stations, strict=True)]
    assert max(abs(x) for x in dt) < 3.0
    assert [g["station"] for g in got] == [str(k) for k in range(48)]
    # the station after the jar impact carries it
    assert float(got[21]["shock_max_g"]) == pytest.approx(1000.0, rel=0.01)


def _bound(cal: Any, v: np.ndarray, temp: float, res: np.ndarray) -> tuple[float, float]:
    """Worst-case (linearised) inc/azi change from every mean voltage off by half a count."""

    def sv(x: np.ndarray) -> Any:
        return compute_surveys(
            cal.gravity(x[None, :3], [temp]), cal.field(x[None, 3:], [temp]), 0.05
        )

    base = sv(v)
    d_inc = d_azi = 0.0
    for j in range(6):
        dv = np.zeros(6)
        dv[j] = res[j] / 2
        s = sv(v + dv)
        d_inc += abs(float(s.inc_deg[0] - base.inc_deg[0]))
        d_azi += abs(float(s.azi_deg[0] - base.azi_deg[0]))
    return d_inc, d_azi


def test_bench_surveys_equal_the_calibration_on_the_simulators_samples(full: Full) -> None:
    run = full.run
    cal = run.tool.calibration()
    db = mwd_database()
    res = np.array(
        [db["ACC_RAW"].signal(s).scale for s in ("V_A", "V_B", "V_C")]
        + [db["MAG_RAW"].signal(s).scale for s in ("V_X", "V_Y", "V_Z")]
    )
    q = quantised(run.samples)
    printed = 1e-5  # the CSV's 5 decimals
    worst_ratio = 0.0
    for g in rows(full.csv):
        m = (run.samples.t_s >= float(g["t_start_s"]) - 1e-4) & (
            run.samples.t_s <= float(g["t_end_s"]) + 1e-4
        )
        assert int(m.sum()) == int(g["n_samples"])
        v = run.samples.v[m].mean(axis=0)
        temp = float(run.samples.temp_c[m].mean())
        want = compute_surveys(
            cal.gravity(v[None, :3], [temp]), cal.field(v[None, 3:], [temp]), 0.05
        )
        b_inc, b_azi = _bound(cal, v, temp, res)
        err_inc = abs(float(g["inc_bench_deg"]) - want.inc_deg[0])
        err_azi = abs((float(g["azi_bench_deg"]) - want.azi_deg[0] + 180) % 360 - 180)
        assert err_inc <= b_inc + printed
        assert err_azi <= b_azi + printed
        worst_ratio = max(worst_ratio, err_inc / (b_inc + printed))
        # and exactly what the calibration gives on the DBC-quantised samples
        vq = q.v[m].mean(axis=0)
        tq = float(q.temp_c[m].mean())
        wq = compute_surveys(cal.gravity(vq[None, :3], [tq]), cal.field(vq[None, 3:], [tq]), 0.05)
        assert float(g["inc_bench_deg"]) == pytest.approx(wq.inc_deg[0], abs=printed / 2 + 1e-9)
        assert float(g["azi_bench_deg"]) == pytest.approx(wq.azi_deg[0], abs=printed / 2 + 1e-9)
    assert worst_ratio < 1.0


def test_replaying_the_recorded_mcap_gives_byte_identical_surveys(full: Full) -> None:
    again = full.folder / "from-mcap.csv"
    r = run_cli("replay", full.mcap, "--cal", full.cal, *SITE, "--surveys", again, "--quiet")
    assert r.returncode == 0, r.stderr
    assert again.read_bytes() == full.csv.read_bytes()


def test_the_record_opens_with_the_indexed_reader_every_channel_with_a_schema(full: Full) -> None:
    with full.mcap.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        assert summary.chunk_indexes
        topics = {c.topic for c in summary.channels.values()}
        assert {"/raw/can/can0", "/samples/can0", "/surveys/can0", "/events"} <= topics
        for c in summary.channels.values():
            assert c.schema_id in summary.schemas
            assert summary.schemas[c.schema_id].encoding == "jsonschema"
            assert summary.schemas[c.schema_id].data
        revisions = [
            json.loads(m.data)["revision"]
            for _, _, m in reader.iter_messages(topics=["/surveys/can0"])
        ]
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    # every station as it was surveyed, then once more after the RTS pass of the drift tracker
    assert revisions.count(0) == revisions.count(1) == 48
    assert meta["mwd.run"]["command"] == "pipeline replay"
    assert "mwd.calibration" in meta


def _frames_line(stderr: str) -> int:
    m = re.search(r"(\d+) frames, (\d+) samples", stderr)
    assert m, stderr
    return int(m.group(1))


@pytest.mark.parametrize("seed", [11, 12])
def test_a_recording_cut_anywhere_replays_what_came_before_with_a_warning(
    full: Full, seed: int
) -> None:
    data = full.mcap.read_bytes()
    cut_at = int(np.random.default_rng(seed).integers(len(data) // 10, len(data)))
    cut = full.folder / f"cut{seed}.mcap"
    cut.write_bytes(data[:cut_at])
    out = full.folder / f"cut{seed}.csv"
    r = run_cli("replay", cut, "--cal", full.cal, *SITE, "--surveys", out, "--quiet")
    assert r.returncode == 2
    assert "truncated at byte" in r.stderr
    assert "Traceback" not in r.stderr
    # at least the frames of every chunk that ended before the cut (mcap's own stream reader)
    with full.mcap.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    ends = [c.chunk_start_offset + c.chunk_length for c in summary.chunk_indexes]
    prefix = data[: max([e for e in ends if e <= cut_at], default=0)]
    frames_before = 0
    try:
        for _, ch, m in NonSeekingReader(io.BytesIO(prefix)).iter_messages(log_time_order=False):
            if ch.topic.startswith("/raw/"):
                frames_before += json.loads(m.data)["count"]
    except Exception:
        pass
    n = _frames_line(r.stderr)
    assert n >= frames_before > 0
    whole = rows(full.csv)
    got = rows(out)
    # surveys of stations wholly before the cut are the uncut ones, byte for byte (what the
    # station and the bench calibration give; the RTS-smoothed best estimate uses every station
    # of the run, so it rightly changes when the run is cut)
    fixed = (
        "station",
        "time_s",
        "inc_bench_deg",
        "azi_bench_deg",
        "temp_c",
        "t_start_s",
        "t_end_s",
        "n_samples",
        "shock_max_g",
    )

    def part(rs: list[dict[str, str]]) -> list[list[str]]:
        return [[r[k] for k in fixed] for r in rs]

    assert part(got[:-1]) == part(whole[: len(got) - 1])


def test_a_damaged_can_log_replays_its_good_frames_and_counts_the_bad(full: Full) -> None:
    lines = full.log.read_text().splitlines(keepends=True)[:40000]
    clean = full.folder / "part.log"
    clean.write_text("".join(lines))
    bad_lines = list(lines)
    t = lines[100].split()[0]
    inserts = {
        500: "this is not a frame\n",
        900: f"{t} can0 7FF#0011223344556677 R\n",
        1300: f"{t} can0 110#001122 R\n",  # ACC_RAW with 3 bytes
        1700: "\x00\x01garbage\xff\n",
        2100: f"{t} can0 123#00 R\n",
        2500: f"{t} can0 111#0011223344 R\n",
        2900: f"{t} can0 7FF# R\n",
        3300: f"{t}) can0 110#00\n",
    }
    for at in sorted(inserts, reverse=True):
        bad_lines.insert(at, inserts[at])
    bad = full.folder / "bad.log"
    bad.write_text("".join(bad_lines))
    a, b = full.folder / "part.csv", full.folder / "bad.csv"
    ra = run_cli("replay", clean, "--cal", full.cal, *SITE, "--surveys", a, "--quiet")
    rb = run_cli("replay", bad, "--cal", full.cal, *SITE, "--surveys", b, "--quiet")
    assert ra.returncode == 0, ra.stderr
    assert rb.returncode == 2
    assert "Traceback" not in rb.stderr
    assert "3 garbage lines" in rb.stderr
    assert "3 unknown ids (0x7FF x2, 0x123 x1)" in rb.stderr
    assert "2 wrong DLC" in rb.stderr
    line_of = {text: bad_lines.index(text) + 1 for text in inserts.values()}
    assert f"{bad}:{line_of['this is not a frame' + chr(10)]}: not a candump frame" in rb.stderr
    short_acc = line_of[f"{t} can0 110#001122 R\n"]
    assert f"{bad}:{short_acc}: dlc: ACC_RAW with 3 bytes" in rb.stderr
    assert _frames_line(rb.stderr) == _frames_line(ra.stderr) + 5
    assert b.read_bytes() == a.read_bytes()  # the good frames give the same surveys


def test_bad_invocations_are_one_line_and_exit_2(
    full: Full, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cases = [
        (("replay", tmp_path / "none.log", "--cal", full.cal), "none.log: no such file"),
        (("replay", "can:virtual:x", "--cal", full.cal), "is a live source, not a recording"),
        (("replay", full.cal, "--cal", full.cal), "not a recording the pipeline replays"),
    ]
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not an mcap file at all")
    cases.append((("replay", garbage, "--cal", full.cal), "not an MCAP file"))
    for args, text in cases:  # in this process: the CLI's own error path, without start-up
        code = main([str(a) for a in args])
        err = capsys.readouterr().err
        assert code == 2, (args, err)
        assert text in err
        assert len(err.strip().splitlines()) == 1, err


def test_recover_cli_saves_a_cut_recording(full: Full) -> None:
    data = full.mcap.read_bytes()
    cut = full.folder / "cut-recover.mcap"
    cut.write_bytes(data[: len(data) // 2])
    fixed = full.folder / "fixed.mcap"
    r = run_cli("recover", cut, "-o", fixed)
    assert r.returncode == 0, r.stderr
    assert "truncated at byte" in r.stderr
    with fixed.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert summary.statistics is not None
    assert summary.statistics.message_count > 0


@pytest.mark.parametrize("folder", ["healthy", "jar-damaged", "short-dump"])
def test_the_sample_recordings_replay(folder: str, tmp_path: Path) -> None:
    rec = RECORDINGS / folder
    recording = rec / ("run.log" if folder == "short-dump" else "run.mcap")
    out = tmp_path / "s.csv"
    r = run_cli(
        "replay", recording, "--cal", rec / "cal_true.json", *SITE, "--surveys", out, "--quiet"
    )
    assert r.returncode == 0, r.stderr
    got = rows(out)
    assert len(got) == {"short-dump": 3}.get(folder, 12)
    shock = [float(g["shock_max_g"]) for g in got]
    if folder == "jar-damaged":
        assert shock[6] == pytest.approx(1000.0, rel=0.01)  # the impact, before station 6
        shock.pop(6)
    assert max(shock) < 10.0
    if folder != "short-dump":  # bench-only surveys of a drifting tool: near the truth
        truth = json.loads((rec / "truth.json").read_text())["stations"]
        for g, t in zip(got, truth, strict=True):
            assert abs(float(g["time_s"]) - t["time_s"]) < 3.0
            assert abs(float(g["inc_bench_deg"]) - t["inc_deg"]) < 0.5
            assert abs((float(g["azi_bench_deg"]) - t["azi_deg"] + 180) % 360 - 180) < 2.0


def test_the_readme_commands_remake_the_sample_recordings(tmp_path: Path) -> None:
    text = (RECORDINGS / "README.md").read_text()
    commands = re.findall(r"`pipeline (simulate -o recordings/[^`]+)`", text)
    assert len(commands) == 3
    for command in commands:
        args = command.split()
        target = Path(args[2])
        args[2] = str(tmp_path / target.name)
        r = run_cli(*args)
        assert r.returncode == 0, r.stderr
        for made in (tmp_path / target.name).iterdir():
            assert made.read_bytes() == (ROOT / target / made.name).read_bytes(), made.name
