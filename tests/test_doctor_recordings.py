"""`pipeline doctor` on what users have: the shipped MCAP recordings, CAN logs of every format
python-can reads, several tools on one bus, and bad input (exit 3, one clear line)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from estimators.core.calibration import Calibration
from estimators.core.sensor_model import ALL_SENSORS
from pipeline.cli import main
from pipeline.files.calibration_file import load_calibration, save_calibration
from pipeline.sim import FaultSpec, simulate_run
from pipeline.sim.can_outputs import run_frames
from pipeline.sim.outputs import write_outputs
from tests.conftest import ROOT, run_cli
from tests.doctor_cases import short_scenario
from transports.can.candump import write_candump
from transports.can.logs import write_log

SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")
SHIPPED = ROOT / "recordings"
LOG_FORMATS = (".log", ".log.gz", ".asc", ".blf", ".trc", ".csv")


def _doctor(capsys: pytest.CaptureFixture[str], *args: str | Path) -> tuple[int, str, str]:
    code = main(["doctor", *map(str, args)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _bad(capsys: pytest.CaptureFixture[str], *args: str | Path) -> str:
    """Exit 3, nothing on stdout, one line on stderr (after any warnings): that line."""
    code, out, err = _doctor(capsys, *args)
    assert code == 3, err
    assert out == ""
    assert "Traceback" not in err
    errors = [line for line in err.splitlines() if ": error: " in line]
    assert len(errors) == 1, err
    assert errors[0].startswith("pipeline doctor: error: ")
    return errors[0]


@pytest.fixture(scope="module")
def bias_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short run, a jar impact, X's bias shifted by 1200 nT: as MCAP and every log format."""
    folder = tmp_path_factory.mktemp("forms")
    run = simulate_run(short_scenario(9203, FaultSpec("X", "bias_jump", 1200.0)))
    write_outputs(run, folder, ("cal", "mcap"))
    frames = run_frames(run)
    for form in LOG_FORMATS:
        write_log(folder / f"run{form}", frames)
    return folder


def test_the_shipped_recordings_give_their_verdicts(capsys: pytest.CaptureFixture[str]) -> None:
    healthy = SHIPPED / "healthy"
    code, out, err = _doctor(
        capsys, healthy / "run.mcap", "--cal", healthy / "cal_true.json", "--json", *SITE
    )
    assert code == 0, err
    d = json.loads(out)
    assert d["verdict"] == "healthy"
    assert d["impacts"] == []
    assert all(d["sensors"][s]["status"] == "ok" for s in ALL_SENSORS)
    assert d["tool_serial"] == "4242"
    assert d["stream"] == "can0"

    damaged = SHIPPED / "jar-damaged"
    truth = json.loads((damaged / "truth.json").read_text())
    code, out, err = _doctor(capsys, damaged, "--cal", damaged / "cal_true.json", "--json", *SITE)
    assert code == 1, err
    d = json.loads(out)
    assert d["verdict"] == "degraded"
    assert abs(d["impacts"][0]["time_s"] - truth["impacts"][0]["time_s"]) < 1.0
    assert d["sensors"]["B"]["status"] == "degraded"
    assert d["sensors"]["B"]["fault"] == truth["fault"]["kind"] == "bias_jump"
    assert [s for s in ALL_SENSORS if d["sensors"][s]["status"] != "ok"] == ["B"]
    corr = d["corrections"][0]
    assert corr["sensor"] == "B"
    assert 0.5 * truth["fault"]["size"] < corr["params"][0] < 1.5 * truth["fault"]["size"]


@pytest.fixture(scope="module")
def stressed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped runs remade with the old default's drift (``--run-end-drift``: a 12-station
    run ending with the five-hour run's drift, about twice the sheets' rate)."""
    out = tmp_path_factory.mktemp("stressed")
    for name, flags in (
        ("healthy", ()),
        ("jar-damaged", ("--impact-after", "5", "--fault", "B:bias_jump:0.005")),
    ):
        r = run_cli(
            "simulate", "-o", out / name, "--stations", "12", *flags, "--run-end-drift",
            "--outputs", "mcap,cal", "--quiet",
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
    return out


def test_without_the_drift_evidence_the_verdicts_are_wrong(
    stressed: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """What the drift tracker adds. On runs drifting at twice the sheets' rate, without its
    baseline the healthy run's drift reads as a bias shift of A, and the 5 mg shift of B after
    the jar is lost in the drift. On the shipped jar-damaged run (the sheets' rate), without it
    the 5 mg shift of B reads as a failure, not as the correctable change it is."""
    for folder, want_code in ((stressed / "healthy", 0), (stressed / "jar-damaged", 1)):
        code, out, err = _doctor(capsys, folder, "--cal", folder / "cal_true.json", "--json", *SITE)
        assert code == want_code, err
    healthy = stressed / "healthy"
    code, out, _ = _doctor(
        capsys, healthy, "--cal", healthy / "cal_true.json", "--json", "--no-drift", *SITE
    )
    assert code == 1
    assert json.loads(out)["sensors"]["A"]["fault"] == "bias_jump"
    damaged = stressed / "jar-damaged"
    code, out, _ = _doctor(
        capsys, damaged, "--cal", damaged / "cal_true.json", "--json", "--no-drift", *SITE
    )
    assert code == 0
    assert json.loads(out)["sensors"]["B"]["status"] == "ok"
    shipped = SHIPPED / "jar-damaged"
    code, out, _ = _doctor(
        capsys, shipped, "--cal", shipped / "cal_true.json", "--json", "--no-drift", *SITE
    )
    assert code == 1
    assert json.loads(out)["sensors"]["B"]["status"] == "failed"


def test_every_can_log_format_gives_the_verdict_of_the_mcap(
    bias_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cal = bias_run / "cal_true.json"
    verdicts = {}
    for form in (".mcap", *LOG_FORMATS):
        code, out, err = _doctor(capsys, bias_run / f"run{form}", "--cal", cal, "--json", *SITE)
        assert code == 1, (form, err)
        assert "warning" not in err, (form, err)
        d = json.loads(out)
        verdicts[form] = (
            d["verdict"],
            [round(i["time_s"], 2) for i in d["impacts"]],
            {s: (d["sensors"][s]["status"], d["sensors"][s]["fault"]) for s in ALL_SENSORS},
            d["tool_serial"],
        )
    assert verdicts[".mcap"][2]["X"] == ("degraded", "bias_jump")
    assert all(v == verdicts[".mcap"] for v in verdicts.values()), verdicts


def test_text_report_names_the_recording_and_the_tool(
    bias_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, _ = _doctor(capsys, bias_run / "run.blf", "--cal", bias_run / "cal_true.json", *SITE)
    assert code == 1
    assert out.splitlines()[0] == "VERDICT: DEGRADED - CONTINUE WITH THE DEGRADED SOLUTION"
    assert f"{bias_run / 'run.blf'} (tool 4242): 10 static stations" in out


def test_a_calibration_for_another_tool_is_exit_3(
    bias_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    other = tmp_path / "tool_9999.json"
    mapping = load_calibration(bias_run / "cal_true.json").to_mapping() | {"serial": "9999"}
    save_calibration(Calibration.from_mapping(mapping), other)
    for form in (".mcap", ".log"):
        line = _bad(capsys, bias_run / f"run{form}", "--cal", other, *SITE)
        assert str(other) in line
        assert "9999" in line
        assert "4242" in line
        assert "TOOL_ID frames" in line


def test_a_truncated_recording_is_exit_3_saying_what_was_read_and_lost(
    bias_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cal = bias_run / "cal_true.json"
    data = (bias_run / "run.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    line = _bad(capsys, cut, "--cal", cal, *SITE)
    assert str(cut) in line
    assert "truncated at byte" in line
    assert "read before the cut: can0 (serial 4242):" in line
    assert "stations" in line
    assert "is lost" in line
    assert "pipeline recover" in line
    # judged on what was read, when asked for, with the warning
    code, out, err = _doctor(capsys, cut, "--cal", cal, "--allow-truncated", "--json", *SITE)
    assert code in (0, 1, 2), err
    assert "judged on what was read" in err
    assert json.loads(out)["impacts"]
    # `pipeline recover` saves what was read as a whole file, which the doctor takes
    whole = tmp_path / "recovered.mcap"
    assert main(["recover", str(cut), "-o", str(whole)]) == 0
    code, out, err = _doctor(capsys, whole, "--cal", cal, "--json", *SITE)
    assert code in (0, 1, 2), err
    # a candump log cut inside a line
    text = (bias_run / "run.log").read_text()
    cut_log = tmp_path / "cut.log"
    cut_log.write_text(text[: len(text) // 2 + 7])
    line = _bad(capsys, cut_log, "--cal", cal, *SITE)
    assert "ends inside this line" in line
    assert "read before the cut" in line


def test_not_a_recording_is_exit_3(
    bias_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cal = bias_run / "cal_true.json"
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x00\x01 not an mcap file at all" * 10)
    assert "not an MCAP file" in _bad(capsys, junk, "--cal", cal, *SITE)
    text = tmp_path / "notes.log"
    text.write_text("drilled to 1500 m\npumps off\n")
    line = _bad(capsys, text, "--cal", cal, *SITE)
    assert str(text) in line
    assert "not a recording" in line
    empty = tmp_path / "empty.log"
    empty.write_text("")
    assert "not a recording" in _bad(capsys, empty, "--cal", cal, *SITE)
    other = tmp_path / "report.pdf"
    other.write_bytes(b"%PDF-1.4")
    assert "not a recording: the doctor reads MCAP" in _bad(capsys, other, "--cal", cal, *SITE)
    assert "no such file" in _bad(capsys, tmp_path / "missing.mcap", "--cal", cal, *SITE)
    folder = tmp_path / "empty_folder"
    folder.mkdir()
    assert "no recording in it" in _bad(capsys, folder, "--cal", cal, *SITE)


@pytest.fixture(scope="module")
def two_tools(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One candump log of two buses: can0 a healthy tool 4242, can1 tool 777 with Y dead."""
    folder = tmp_path_factory.mktemp("two_tools")
    runs = [
        simulate_run(short_scenario(9301)),
        simulate_run(dataclasses.replace(short_scenario(9302, FaultSpec("Y", "dead")), serial=777)),
    ]
    lines: list[str] = []
    for n, run in enumerate(runs):
        part = folder / f"part{n}.log"
        write_candump(part, run_frames(run), channel=f"can{n}")
        lines += part.read_text().splitlines(keepends=True)
        write_outputs(run, folder / f"tool{n}", ("cal",))
    lines.sort(key=lambda line: float(line[1 : line.index(")")]))
    (folder / "bus.log").write_text("".join(lines))
    return folder


def test_several_tools_are_judged_one_at_a_time(
    two_tools: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = two_tools / "bus.log"
    cal0, cal1 = two_tools / "tool0" / "cal_true.json", two_tools / "tool1" / "cal_true.json"
    line = _bad(capsys, log, "--cal", cal1, *SITE)
    assert "2 tools in one recording" in line
    assert "can0 (serial 4242)" in line
    assert "can1 (serial 777)" in line
    assert "--stream" in line
    code, out, err = _doctor(capsys, log, "--cal", cal1, "--stream", "can1", "--json", *SITE)
    assert code == 1, err
    d = json.loads(out)
    assert d["stream"] == "can1"
    assert d["tool_serial"] == "777"
    assert [s for s in ALL_SENSORS if d["sensors"][s]["status"] != "ok"] == ["Y"]
    assert d["sensors"]["Y"]["fault"] == "dead"
    code, out, err = _doctor(capsys, log, "--cal", cal0, "--stream", "can0", "--json", *SITE)
    assert code == 0, err
    assert json.loads(out)["verdict"] == "healthy"
    assert "777" in _bad(capsys, log, "--cal", cal1, "--stream", "can0", *SITE)
    assert "no stream 'can7'" in _bad(capsys, log, "--cal", cal1, "--stream", "can7", *SITE)


def test_bad_input_through_the_real_command_line(bias_run: Path, tmp_path: Path) -> None:
    cut = tmp_path / "cut.mcap"
    data = (bias_run / "run.mcap").read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    r = run_cli("doctor", cut, "--cal", bias_run / "cal_true.json", *SITE)
    assert r.returncode == 3
    assert r.stdout == ""
    assert r.stderr.startswith("pipeline doctor: error: ")
    assert "truncated" in r.stderr
    assert "Traceback" not in r.stderr
    other = tmp_path / "other.json"
    mapping = load_calibration(bias_run / "cal_true.json").to_mapping() | {"serial": "31"}
    save_calibration(Calibration.from_mapping(mapping), other)
    r = run_cli("doctor", bias_run / "run.log", "--cal", other, *SITE)
    assert r.returncode == 3
    assert "serial 31" in r.stderr
    assert "Traceback" not in r.stderr
