"""`pipeline replay` exits 2 when nothing is usable or the calibration is another tool's (issue
12, item 6): a log with every line shuffled gives no survey; a calibration naming another serial
is refused as the doctor refuses it, before any output is written, unless --force-serial."""

from __future__ import annotations

import csv
import json
import random
from pathlib import Path

from tests.conftest import ROOT, run_cli

DUMP = ROOT / "recordings" / "short-dump"


def _cal_of_serial(tmp_path: Path, serial: str) -> Path:
    doc = json.loads((DUMP / "cal_true.json").read_text())
    doc["serial"] = serial
    path = tmp_path / f"cal-{serial}.json"
    path.write_text(json.dumps(doc))
    return path


def test_a_log_with_every_line_shuffled_exits_2(tmp_path: Path) -> None:
    lines = (DUMP / "run.log").read_text().splitlines()
    random.Random(5).shuffle(lines)
    log = tmp_path / "shuffled.log"
    log.write_text("\n".join(lines) + "\n")
    r = run_cli("replay", log, "--cal", DUMP / "cal_true.json", "--quiet")
    assert r.returncode == 2, r.stderr
    assert "0 surveys" in r.stderr
    assert "no survey station" in r.stderr


def test_a_calibration_for_another_tool_exits_2_and_writes_nothing(tmp_path: Path) -> None:
    surveys = tmp_path / "s.csv"
    surveys.write_text("old\n")
    cal = _cal_of_serial(tmp_path, "1111")
    r = run_cli("replay", DUMP / "run.log", "--cal", cal, "--surveys", surveys, "--quiet")
    assert r.returncode == 2, r.stderr
    assert "the calibration is for tool serial 1111, but the tool on can0 says serial" in r.stderr
    assert "--force-serial" in r.stderr
    assert "Traceback" not in r.stderr
    assert surveys.read_text() == "old\n"  # the run stopped before its outputs were renamed


def test_force_serial_replays_and_says_so(tmp_path: Path) -> None:
    surveys = tmp_path / "s.csv"
    cal = _cal_of_serial(tmp_path, "1111")
    args: list[str | Path] = ["replay", DUMP / "run.log", "--surveys", surveys, "--quiet"]
    r = run_cli(*args, "--cal", cal, "--force-serial")
    assert r.returncode == 0, r.stderr
    assert "--force-serial: surveyed with the calibration of serial 1111" in r.stderr
    right = tmp_path / "right.csv"
    good = run_cli("replay", DUMP / "run.log", "--surveys", right, "--cal", DUMP / "cal_true.json")
    assert good.returncode == 0, good.stderr
    with surveys.open() as f, right.open() as g:
        forced, true = list(csv.DictReader(f)), list(csv.DictReader(g))
    assert len(forced) == 3
    assert forced == true  # the same coefficients: only the serial differs
