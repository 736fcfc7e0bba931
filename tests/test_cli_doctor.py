"""`pipeline doctor`: verdicts and exit codes, --json as cli.md, --plot, and bad input (exit 3)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from estimators.core.calibration import Calibration
from estimators.core.sensor_model import ALL_SENSORS
from pipeline.cli import main
from pipeline.files.calibration_file import load_calibration, save_calibration
from pipeline.sim import FaultSpec, simulate_run
from pipeline.sim.outputs import write_outputs
from tests.conftest import run_cli
from tests.doctor_cases import short_scenario

SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")
FAULT_CLASSES = {
    "bias_jump", "scale_change", "stuck", "dead", "noisy", "saturated", "misalignment", "other",
}  # fmt: skip


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("doctor")
    out = {}
    for name, seed, fault in [
        ("healthy", 9001, None),
        ("stuck", 9002, FaultSpec("B", "stuck")),
        ("bias", 9003, FaultSpec("X", "bias_jump", 1200.0)),
    ]:
        folder = root / name
        write_outputs(simulate_run(short_scenario(seed, fault)), folder, ("cal", "raw"))
        out[name] = folder
    # two dead accelerometers: no two-axis solution is left
    with np.load(out["stuck"] / "samples.npz") as z:
        arrays = {k: z[k] for k in z.files}
    after = arrays["t_s"] > 330.5
    arrays["v"][after, 2] = 0.0
    folder = root / "two_failed"
    folder.mkdir()
    np.savez_compressed(folder / "samples.npz", **arrays)
    out["two_failed"] = folder
    return out


def _doctor(capsys: pytest.CaptureFixture[str], *args: str | Path) -> tuple[int, str, str]:
    code = main(["doctor", *map(str, args)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_healthy_exit_0_and_json_exactly_as_cli_md(recordings: dict[str, Path]) -> None:
    folder = recordings["healthy"]
    cal = folder / "cal_true.json"
    r = run_cli("doctor", folder / "samples.npz", "--cal", cal, "--json", *SITE)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["verdict"] == "healthy"
    assert [set(i) >= {"time_s", "peak_g"} for i in out["impacts"]] == [True]
    assert abs(out["impacts"][0]["time_s"] - 330.0) < 1.0
    assert out["impacts"][0]["peak_g"] == pytest.approx(1000.0, rel=0.01)
    assert list(out["sensors"]) == list(ALL_SENSORS)
    for entry in out["sensors"].values():
        assert {"status", "fault", "evidence"} <= set(entry)
        assert entry["status"] == "ok"
        assert entry["fault"] is None
        assert entry["evidence"]
        assert 0.0 <= entry["confidence"] <= 1.0
    assert "continue" in out["next_step"]


def test_stuck_sensor_exit_1_with_the_degraded_solution_and_plots(
    recordings: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = recordings["stuck"]
    code, out, err = _doctor(
        capsys, folder, "--cal", folder / "cal_true.json", "--json", "--plot", tmp_path, *SITE
    )
    assert code == 1, err
    d = json.loads(out)
    assert d["verdict"] == "degraded"
    assert d["sensors"]["B"]["status"] == "failed"
    assert d["sensors"]["B"]["fault"] == "stuck"
    assert all(d["sensors"][s]["status"] == "ok" for s in ALL_SENSORS if s != "B")
    survey = d["degraded_survey"]
    assert survey["without"] == "B"
    assert survey["stations"]
    assert all(s["holds"] or s["reason"] for s in survey["stations"])
    # each station of the table at its MD: without a depth feed, the course-length estimate
    mds = [s["md_m"] for s in survey["stations"]]
    assert [s["md_source"] for s in survey["stations"]] == ["estimated"] * len(mds)
    assert all(m is not None and m % 30.0 == pytest.approx(0.0, abs=1e-9) for m in mds)
    assert mds == sorted(mds)
    assert "degraded solution" in d["next_step"]
    for name in ("residuals.png", "noise.png", "degraded.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        assert len(data) > 10_000


def test_text_verdict_reads_in_ten_seconds(
    recordings: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    folder = recordings["stuck"]
    code, out, _ = _doctor(capsys, folder, "--cal", folder / "cal_true.json", *SITE)
    assert code == 1
    lines = out.splitlines()
    assert lines[0] == "VERDICT: DEGRADED - CONTINUE WITH THE DEGRADED SOLUTION"
    table = lines[lines.index(next(x for x in lines if x.startswith("sensor"))) + 1 :][:6]
    assert [row.split()[0] for row in table] == list(ALL_SENSORS)
    assert table[1].split()[1:3] == ["FAILED", "stuck"]
    assert "impact 1: jar at 330.0" in out


def test_bias_shift_exit_1_and_corrected_calibration(
    recordings: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = recordings["bias"]
    cal_out = tmp_path / "corrected.json"
    code, out, err = _doctor(
        capsys,
        folder,
        "--cal",
        folder / "cal_true.json",
        "--json",
        "--corrected-cal",
        cal_out,
        *SITE,
    )
    assert code == 1, err
    d = json.loads(out)
    assert d["sensors"]["X"] == d["sensors"]["X"] | {"status": "degraded", "fault": "bias_jump"}
    before = load_calibration(folder / "cal_true.json").require("mag").bias[0, 0]
    after = load_calibration(cal_out).require("mag").bias[0, 0]
    assert after - before == pytest.approx(1200.0, rel=0.1)


def test_two_failed_accelerometers_exit_2_pull_the_tool(
    recordings: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    folder = recordings["two_failed"]
    cal = recordings["stuck"] / "cal_true.json"
    code, out, err = _doctor(capsys, folder, "--cal", cal, "--json", *SITE)
    assert code == 2, err
    d = json.loads(out)
    assert d["verdict"] == "failed"
    assert {d["sensors"]["B"]["fault"], d["sensors"]["C"]["fault"]} == {"stuck", "dead"}
    assert d["next_step"].startswith("pull the tool")
    assert all(d["sensors"][s]["fault"] in FAULT_CLASSES | {None} for s in ALL_SENSORS)


def _bad(capsys: pytest.CaptureFixture[str], recording: Path, cal: Path) -> str:
    code, out, err = _doctor(capsys, recording, "--cal", cal, *SITE)
    assert code == 3, err
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("pipeline doctor: error: ")
    assert "Traceback" not in err
    return lines[0]


def test_bad_input_exit_3_with_one_clear_line(
    recordings: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = recordings["healthy"]
    cal = folder / "cal_true.json"
    text = tmp_path / "notes.npz"
    text.write_text("not a recording\n")
    assert str(text) in _bad(capsys, text, cal)
    csv = tmp_path / "stations.csv"
    csv.write_text("station,v_a\n0,1.0\n")
    assert "not a python-can CSV log" in _bad(capsys, csv, cal)
    notes = tmp_path / "notes.txt"
    notes.write_text("not a recording\n")
    assert "not a recording" in _bad(capsys, notes, cal)
    truncated = tmp_path / "truncated.npz"
    data = (folder / "samples.npz").read_bytes()
    truncated.write_bytes(data[: len(data) * 2 // 3])
    assert "truncated or corrupt" in _bad(capsys, truncated, cal)
    wrong = tmp_path / "other_tool.json"
    other = load_calibration(cal).to_mapping() | {"serial": "9999"}
    save_calibration(Calibration.from_mapping(other), wrong)
    line = _bad(capsys, folder, wrong)
    assert "9999" in line
    assert "4242" in line
    assert "missing.npz" in _bad(capsys, tmp_path / "missing.npz", cal)
    empty = tmp_path / "arrays.npz"
    np.savez(empty, t_s=np.arange(3.0))
    assert "no shock_g, status, temp_c, v" in _bad(capsys, empty, cal)


def test_bad_input_through_the_real_command_line(
    recordings: dict[str, Path], tmp_path: Path
) -> None:
    truncated = tmp_path / "cut.npz"
    data = (recordings["healthy"] / "samples.npz").read_bytes()
    truncated.write_bytes(data[:5000])
    r = run_cli("doctor", truncated, "--cal", recordings["healthy"] / "cal_true.json", *SITE)
    assert r.returncode == 3
    assert r.stderr.startswith("pipeline doctor: error: ")
    assert str(truncated) in r.stderr
    assert "Traceback" not in r.stderr


def test_an_output_over_an_input_or_another_output_is_refused(
    recordings: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--corrected-cal over --cal, or over a figure --plot writes: exit 3, one line naming
    both, nothing written (pipeline.files.outputs)."""
    folder = recordings["bias"]
    cal = tmp_path / "cal.json"
    cal.write_bytes((folder / "cal_true.json").read_bytes())
    before = cal.read_bytes()
    code, out, err = _doctor(capsys, folder, "--cal", cal, "--corrected-cal", cal, *SITE)
    assert (code, out) == (3, "")
    [line] = err.splitlines()
    assert f"--corrected-cal {cal} is the input --cal {cal}" in line
    assert cal.read_bytes() == before
    plots = tmp_path / "plots"
    code, out, err = _doctor(
        capsys, folder, "--cal", cal, "--plot", plots, "--corrected-cal", plots / "noise.png"
    )
    assert (code, out, len(err.splitlines())) == (3, "", 1)
    assert f"--plot {plots / 'noise.png'} is also the output --corrected-cal" in err
    assert not plots.exists()
