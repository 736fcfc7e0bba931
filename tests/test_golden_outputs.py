"""What a user sees does not change under a refactoring: the survey CSVs and the doctor's JSON
of the shipped recordings, byte for byte as the code before the restructure (issue 11) wrote
them (``tests/data/golden/``, made on 9081c82).

A change that is meant to change these outputs replaces the files in the same commit and says
why in its message.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

GOLDEN = ROOT / "tests" / "data" / "golden"
REF = ("--site", "31.32,48.68", "--date", "2026-12-01")


def _pipeline(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "pipeline", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )


@pytest.mark.parametrize(
    ("name", "recording", "flags"),
    [
        ("replay-healthy", "healthy/run.mcap", ()),
        ("replay-healthy-notrack", "healthy/run.mcap", ("--no-track",)),
        ("replay-jar-damaged", "jar-damaged/run.mcap", ()),
        ("replay-jar-damaged-notrack", "jar-damaged/run.mcap", ("--no-track",)),
        ("replay-short-dump", "short-dump/run.log", ()),
    ],
)
def test_replay_surveys_are_byte_identical(
    tmp_path: Path, name: str, recording: str, flags: tuple[str, ...]
) -> None:
    rec = ROOT / "recordings" / recording
    out = tmp_path / f"{name}.csv"
    r = _pipeline(
        "replay",
        str(rec),
        "--cal",
        str(rec.parent / "cal_true.json"),
        *REF,
        "--surveys",
        str(out),
        "--quiet",
        *flags,
    )
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() == (GOLDEN / f"{name}.csv").read_bytes()


@pytest.mark.parametrize("name", ["healthy", "jar-damaged"])
def test_doctor_json_is_byte_identical(name: str) -> None:
    rec = f"recordings/{name}"  # relative to ROOT: the JSON names the recording as given
    r = _pipeline("doctor", f"{rec}/run.mcap", "--cal", f"{rec}/cal_true.json", *REF, "--json")
    assert r.returncode == {"healthy": 0, "jar-damaged": 1}[name], r.stderr
    assert r.stdout == (GOLDEN / f"doctor-{name}.json").read_text()


def test_bench_survey_is_byte_identical(tmp_path: Path) -> None:
    out = tmp_path / "surveys.csv"
    r = _pipeline(
        "survey",
        str(GOLDEN / "rolltest-bench.csv"),
        "--cal",
        str(GOLDEN / "rolltest-cal.json"),
        *REF,
        "-o",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() == (GOLDEN / "survey-rolltest.csv").read_bytes()
