"""Outputs the commands write safely (issue 12, item 1): never over one of their inputs (exit 2,
nothing touched, one line naming both; the same file however it is named: ``./x``, a symlink,
a hard link), and never half a file (a kill -9 while writing leaves the old file whole)."""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.conftest import ROOT, run_cli

RECORDINGS = ROOT / "recordings"
SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def stand_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A simulated stand's bench CSV: rows calibrate would fit and survey would survey."""
    folder = tmp_path_factory.mktemp("stand")
    r = run_cli("simulate", "-o", str(folder), "--kind", "stand", "--quiet", timeout=120)
    assert r.returncode == 0, r.stderr
    return folder / "bench.csv"


@pytest.fixture
def inputs(tmp_path: Path, stand_csv: Path) -> Path:
    """A recording (MCAP and CAN log) and its calibration, copied so that a failure can only
    damage copies."""
    shutil.copy(RECORDINGS / "healthy" / "run.mcap", tmp_path / "x.mcap")
    shutil.copy(RECORDINGS / "short-dump" / "run.log", tmp_path / "x.log")
    shutil.copy(RECORDINGS / "short-dump" / "cal_true.json", tmp_path / "c.json")
    (tmp_path / "p.csv").write_text("time_s,pressure_psi\n0.0,2000.0\n0.01,2000.0\n")
    shutil.copy(stand_csv, tmp_path / "b.csv")
    return tmp_path


Alias = Callable[[Path, Path], str]


def _dot(folder: Path, target: Path) -> str:
    return f"./{target.name}"


def _symlink(folder: Path, target: Path) -> str:
    (folder / f"sym-{target.name}").symlink_to(target)
    return f"sym-{target.name}"


def _hard_link(folder: Path, target: Path) -> str:
    os.link(target, folder / f"hard-{target.name}")
    return f"hard-{target.name}"


ALIASES = {"same path": lambda f, t: t.name, "./x": _dot, "symlink": _symlink, "hard": _hard_link}

RECORD = ["record", "can:virtual:no-overwrite", "--cal", "c.json", "--duration", "1"]
MONITOR = ["monitor", "--stations", "2", "--cal", "c.json", "--quiet", "--out", "m", "--speed", "0"]
# (command line with {in} for the input the output names, that input's file)
CASES = {
    "replay --surveys onto the recording": (
        ["replay", "x.mcap", "--cal", "c.json", *SITE, "--surveys", "{in}"],
        "x.mcap",
    ),
    "replay --record onto the recording": (
        ["replay", "x.log", "--cal", "c.json", "--record", "{in}", "--quiet"],
        "x.log",
    ),
    "replay --surveys onto the calibration": (
        ["replay", "x.log", "--cal", "c.json", "--surveys", "{in}", "--quiet"],
        "c.json",
    ),
    "replay --rrd onto the calibration": (
        ["replay", "x.log", "--cal", "c.json", "--rrd", "{in}", "--quiet"],
        "c.json",
    ),
    "replay --witsml onto the calibration": (
        ["replay", "x.log", "--cal", "c.json", "--witsml", "{in}", "--quiet"],
        "c.json",
    ),
    "recover -o onto its input": (["recover", "x.mcap", "-o", "{in}"], "x.mcap"),
    "record -o onto the calibration": (
        [*RECORD, "-o", "{in}"],
        "c.json",
    ),
    "record --surveys onto the calibration": (
        [*RECORD, "-o", "o.mcap", "--surveys", "{in}"],
        "c.json",
    ),
    "monitor --record onto the calibration": (
        [*MONITOR, "--record", "{in}"],
        "c.json",
    ),
    "monitor --surveys onto the calibration": (
        [*MONITOR, "--surveys", "{in}"],
        "c.json",
    ),
    "survey -o onto its calibration": (
        ["survey", "b.csv", "--cal", "c.json", "-o", "{in}"],
        "c.json",
    ),
    "survey -o onto its rows": (["survey", "b.csv", "--cal", "c.json", "-o", "{in}"], "b.csv"),
    "calibrate -o onto its bench rows": (
        ["calibrate", "b.csv", "--params", "12", "-o", "{in}"],
        "b.csv",
    ),
    "calibrate -o onto the accelerometers' calibration": (
        [
            "calibrate",
            "b.csv",
            "--params",
            "12",
            "--sensors",
            "mag",
            "--cal",
            "c.json",
            "-o",
            "{in}",
        ],
        "c.json",
    ),
    "mudpulse-decode --frames onto its pressure": (
        ["mudpulse-decode", "p.csv", "--frames", "{in}", "--quiet"],
        "p.csv",
    ),
}


@pytest.mark.parametrize("alias", ["same path", "./x", "symlink", "hard"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_an_output_onto_an_input_is_refused_and_nothing_touched(
    inputs: Path, case: str, alias: str
) -> None:
    argv, victim = CASES[case]
    target = inputs / victim
    before = {p.name: _digest(p) for p in inputs.iterdir() if p.is_file()}
    name = ALIASES[alias](inputs, target)
    r = run_cli(*[a.replace("{in}", name) for a in argv], cwd=inputs, timeout=120)
    assert r.returncode == 2, r.stderr
    errors = [line for line in r.stderr.splitlines() if "error" in line]
    assert len(errors) == 1, r.stderr
    output = name.removeprefix("./")
    assert output in errors[0]
    assert victim in errors[0].replace(output, "", 1)  # the input named too, not only the output
    assert "Traceback" not in r.stderr
    after = {p.name: _digest(p) for p in inputs.iterdir() if p.is_file()}
    assert {k: after.get(k) for k in before} == before
    assert not any(".tmp" in p for p in after)
    assert not (inputs / "m").exists()  # the monitor made no folder of outputs either


def test_two_outputs_onto_one_file_are_refused(inputs: Path) -> None:
    r = run_cli(
        "replay", "x.log", "--cal", "c.json", "--surveys", "o", "--record", "./o", cwd=inputs
    )
    assert r.returncode == 2
    assert "--record" in r.stderr
    assert "--surveys" in r.stderr
    assert not (inputs / "o").exists()


def _killed_once_writing(argv: list[str], folder: Path, temp_glob: str) -> None:
    """``pipeline ARGV`` killed (-9) as soon as its temporary output appears in ``folder``."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", *argv], cwd=folder, env=env)
    try:
        deadline = time.monotonic() + 120
        while not list(folder.glob(temp_glob)):
            assert proc.poll() is None, "the command ended before it wrote anything"
            assert time.monotonic() < deadline
            time.sleep(0.005)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL


def test_a_replay_killed_half_way_leaves_its_old_outputs_whole(inputs: Path) -> None:
    (inputs / "old.csv").write_text("the old surveys\n")
    (inputs / "old.mcap").write_bytes(b"the old recording")
    argv = ["replay", "x.mcap", "--cal", "c.json", "--surveys", "old.csv", "--record", "old.mcap"]
    _killed_once_writing(argv, inputs, ".old.csv.*.tmp.csv")
    assert (inputs / "old.csv").read_text() == "the old surveys\n"
    assert (inputs / "old.mcap").read_bytes() == b"the old recording"


def test_a_simulation_killed_half_way_leaves_its_old_log_whole(tmp_path: Path) -> None:
    (tmp_path / "run.asc").write_text("the old log\n")
    argv = ["simulate", "-o", ".", "--stations", "6", "--outputs", "can-asc", "--quiet"]
    _killed_once_writing(argv, tmp_path, ".run.asc.*.tmp.asc")
    assert (tmp_path / "run.asc").read_text() == "the old log\n"
