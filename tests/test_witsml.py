"""--witsml: the run as a WITSML 2.1 Trajectory, valid against the Energistics schema (vendored in
tests/data/witsml21/) and read back with the Energistics data types (energyml-witsml2-1, xsdata),
which did not write it; --plan: CSV or WITSML plans, bad ones one line and exit 2."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import run_cli

HERE = Path(__file__).resolve().parent
XSD = HERE / "data" / "witsml21" / "energyml" / "data" / "witsml" / "v2.1" / "xsd_schemas"
SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")


@pytest.fixture(scope="module")
def run48(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The main job's well (48 stations), as a CAN log, replayed with --witsml."""
    from pipeline.sim import Scenario, simulate_run
    from pipeline.sim.outputs import write_outputs

    folder = tmp_path_factory.mktemp("w48")
    write_outputs(simulate_run(Scenario(seed=3, drill_s=60.0)), folder, ("can-log", "cal"))
    r = run_cli(
        "replay",
        folder / "run.log",
        "--cal",
        folder / "cal_true.json",
        *SITE,
        "--surveys",
        folder / "s.csv",
        "--witsml",
        folder / "run.xml",
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    return folder


def test_the_trajectory_is_valid_and_reads_back_with_another_library(run48: Path) -> None:
    etree = pytest.importorskip("lxml.etree")
    schema = etree.XMLSchema(etree.parse(str(XSD / "Trajectory.xsd")))
    doc = etree.parse(str(run48 / "run.xml"))
    assert schema.validate(doc), schema.error_log
    parser = pytest.importorskip("xsdata.formats.dataclass.parsers")
    w = pytest.importorskip("energyml.witsml.v2_1.witsmlv2")
    traj = parser.XmlParser().parse(str(run48 / "run.xml"), w.Trajectory)
    with (run48 / "s.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(traj.trajectory_station) == len(rows) == 48
    for st, row in zip(traj.trajectory_station, rows, strict=True):
        assert st.type_survey_tool.value == "magnetic MWD"
        assert f"{st.incl.value:.3f}" == f"{float(row['inc_deg']):.3f}"
        assert f"{st.azi.value:.2f}" == f"{float(row['azi_true_deg']):.2f}"
        assert f"{st.md.measured_depth.value:.2f}" == f"{float(row['md_m']):.2f}"
        assert st.raw_data.grav_axial_raw is not None
        assert st.valid.mag_dip_angle_calc is not None
    assert {row["md_source"] for row in rows} == {"estimated"}  # replay without a depth feed
    md = [st.md.measured_depth.value for st in traj.trajectory_station]
    np.testing.assert_allclose(md, 30.0 * np.arange(48))  # the course-length estimate


def test_a_witsml_trajectory_is_a_plan_and_bad_plans_are_one_line(run48: Path) -> None:
    # the run's own trajectory as its plan: on plan everywhere
    out = run48 / "p.csv"
    r = run_cli(
        "replay",
        run48 / "run.log",
        "--cal",
        run48 / "cal_true.json",
        *SITE,
        "--plan",
        run48 / "run.xml",
        "--surveys",
        out,
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    with out.open() as f:
        rows = list(csv.DictReader(f))
    dist = np.array([float(row["plan_dist_m"]) for row in rows])
    assert dist.max() < 0.05  # smoothing revisions move the path by less
    bad = run48 / "bad.csv"
    bad.write_text("md_m,inc_deg,azi_deg\n0,0,0\n30,1,x\n")
    r = run_cli(
        "replay",
        run48 / "run.log",
        "--cal",
        run48 / "cal_true.json",
        *SITE,
        "--plan",
        bad,
        "--quiet",
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert f"{bad}:3" in lines[0], r.stderr
