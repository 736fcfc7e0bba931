"""``--drift-rates``: the drift-rate process (:class:`estimators.drift.model.DriftProcess`)
reaches the tracker from the command line, and a replay with it surveys differently from the
random walk while every survey still passes QC."""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
from pathlib import Path

import pytest

from estimators.drift.tracker import DRIFT_RATE_TAU_S
from pipeline.cliargs import add_drift_args, tracker_config_from_args
from tests.conftest import ROOT

REF = ("--site", "31.32,48.68", "--date", "2026-12-01")


def _config(*argv: str) -> float | None:
    p = argparse.ArgumentParser()
    add_drift_args(p)
    return tracker_config_from_args(p.parse_args(list(argv))).drift_rate_tau_s


def test_the_flag_sets_the_correlation_time() -> None:
    assert _config() is None  # the random walk stays the default
    assert _config("--drift-rates") == DRIFT_RATE_TAU_S
    assert _config("--drift-rates", "150") == 150.0


@pytest.mark.parametrize("bad", ["0", "-5", "nan", "inf", "fast"])
def test_a_bad_time_is_refused_with_the_flag_named(
    bad: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit):
        _config(f"--drift-rates={bad}")
    err = capsys.readouterr().err
    assert "--drift-rates" in err
    assert "positive time in seconds" in err


def _replay(out: Path, *flags: str) -> list[dict[str, str]]:
    rec = ROOT / "recordings" / "healthy"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pipeline",
            "replay",
            str(rec / "run.mcap"),
            "--cal",
            str(rec / "cal_true.json"),
            *REF,
            *flags,
            "--surveys",
            str(out),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    with out.open(newline="") as f:
        return list(csv.DictReader(f))


def test_a_replay_with_drift_rates_tracks_on_the_rates(tmp_path: Path) -> None:
    walk = _replay(tmp_path / "walk.csv")
    rates = _replay(tmp_path / "rates.csv", "--drift-rates")
    assert len(rates) == len(walk) == 12
    assert all(row["qc"] == "pass" for row in rates)
    # the bench-only columns do not depend on the tracker; the tracked ones do
    assert [r["inc_bench_deg"] for r in rates] == [r["inc_bench_deg"] for r in walk]
    assert [r["azi_deg"] for r in rates] != [r["azi_deg"] for r in walk]
