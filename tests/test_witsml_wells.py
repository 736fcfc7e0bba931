"""A WITSML 2.1 Trajectory is a well file too (issue 14: ``--offsets`` takes WITSML
trajectories, and so do ``uncertainty`` and ``clearance``): the stations the pipeline wrote read
back as the same well, and a bad one is one line naming the file and station."""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path

import numpy as np
import pytest

from pipeline.files.well_file import read_well_file
from tests.conftest import ROOT, run_cli

SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")
HEALTHY = ROOT / "recordings" / "healthy"


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("witsml_wells")
    r = run_cli("replay", HEALTHY / "run.mcap", "--cal", HEALTHY / "cal_true.json", *SITE,
                "--surveys", d / "s.csv", "--witsml", d / "w.xml", "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    return d


def test_the_trajectory_written_reads_back_as_the_surveys_well(written: Path) -> None:
    rows = list(csv.DictReader(io.StringIO((written / "s.csv").read_text())))
    wf = read_well_file(written / "w.xml")
    assert len(wf) == len(rows) == 12
    np.testing.assert_allclose(wf.md_m, [float(r["md_m"]) for r in rows], atol=1e-6)
    np.testing.assert_allclose(wf.inc_deg, [float(r["inc_deg"]) for r in rows], atol=1e-5)
    np.testing.assert_allclose(wf.azi_deg, [float(r["azi_true_deg"]) for r in rows], atol=1e-5)
    # and the commands take it: the same positions as from the survey CSV (true north)
    for well in ("s.csv", "w.xml"):
        r = run_cli("uncertainty", written / well, "--model", "iscwsa-mwd-rev5", *SITE,
                    "-o", written / f"u-{well}.csv")  # fmt: skip
        assert r.returncode == 0, r.stderr
    a, b = (list(csv.DictReader(io.StringIO((written / f"u-{w}.csv").read_text())))
            for w in ("s.csv", "w.xml"))  # fmt: skip
    for col in ("n_m", "e_m", "tvd_m", "cov_nn"):
        np.testing.assert_allclose([float(x[col]) for x in a], [float(x[col]) for x in b],
                                   rtol=1e-5, atol=1e-4)  # fmt: skip


def test_a_trajectory_whose_md_goes_back_is_one_line_naming_the_station(
    written: Path, tmp_path: Path
) -> None:
    text = (written / "w.xml").read_text()
    depths = re.findall(r"(<(?:\w+:)?MeasuredDepth[^>]*>)([^<]+)(<)", text)
    assert len(depths) >= 3
    head, value, tail = depths[2]
    bad = text.replace(head + value + tail, head + "1.0" + tail, 1)
    (tmp_path / "bad.xml").write_text(bad)
    r = run_cli("uncertainty", tmp_path / "bad.xml", "--model", "iscwsa-mwd-rev5", *SITE,
                "-o", tmp_path / "u.csv")  # fmt: skip
    assert r.returncode == 2
    errors = [line for line in r.stderr.splitlines() if "error" in line]
    assert len(errors) == 1, r.stderr
    assert "bad.xml: station 3" in errors[0]
    assert "does not increase" in errors[0]
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "u.csv").exists()
