"""`pipeline uncertainty` and `pipeline clearance` as cli.md fixes them: flags, columns, exit codes,
and bad input as one line naming the file and row."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from estimators.core.wellpath import minimum_curvature
from estimators.uncertainty import (
    ISCWSA_MWD_REV4,
    ISCWSA_MWD_REV5,
    SurveyReference,
    well_uncertainty,
)
from pipeline.cli import main
from tests.conftest import run_cli

FIELD = ("--ref-field", "48000", "--ref-dip", "60", "--declination", "3")
REFERENCE = SurveyReference(9.80665, 48000.0, 60.0, 3.0)
SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")
UNCERTAINTY_COLUMNS = [
    "md_m", "n_m", "e_m", "tvd_m", "cov_nn", "cov_ee", "cov_vv", "cov_ne", "cov_nv", "cov_ev",
    "sigma_h_m", "sigma_l_m", "sigma_a_m",
]  # fmt: skip
CLEARANCE_COLUMNS = ["offset", "md_m", "offset_md_m", "ctc_m", "sf"]
WRITTEN_REL = 1e-9  # the CSV's 10 significant figures


def _write_well(
    path: Path,
    md: np.ndarray,
    inc: np.ndarray,
    azi: np.ndarray,
    tie: tuple[float, float, float] | None = None,
) -> Path:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["md_m", "inc_deg", "azi_deg", *(["n_m", "e_m", "tvd_m"] if tie else [])])
        for k, row in enumerate(zip(md, inc, azi, strict=True)):
            extra = list(tie) if tie and k == 0 else ([""] * 3 if tie else [])
            w.writerow([*row, *extra])
    return path


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _main(capsys: pytest.CaptureFixture[str], *args: object) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


MD = np.arange(0.0, 2101.0, 30.0)
INC = np.clip((MD - 300.0) / 12.0, 0.0, 70.0)
AZI = np.where(MD < 300.0, 0.0, np.mod(20.0 + MD / 50.0, 360.0))


@pytest.mark.parametrize(
    ("name", "model"), [("iscwsa-mwd-rev4", ISCWSA_MWD_REV4), ("iscwsa-mwd-rev5", ISCWSA_MWD_REV5)]
)
def test_uncertainty_writes_the_columns_of_cli_md(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, model: object
) -> None:
    well = _write_well(tmp_path / "w.csv", MD, INC, AZI, tie=(100.0, -50.0, 12.5))
    code, _, err = _main(
        capsys, "uncertainty", well, "--model", name, *FIELD, "-o", tmp_path / "u.csv"
    )
    assert code == 0, err
    rows = _rows(tmp_path / "u.csv")
    assert list(rows[0]) == UNCERTAINTY_COLUMNS
    want = well_uncertainty(MD, INC, AZI, model, REFERENCE, (100.0, -50.0, 12.5))  # type: ignore[arg-type]
    got = np.array([[float(r[c]) for c in UNCERTAINTY_COLUMNS] for r in rows])
    c = want.cov_nev
    expect = np.column_stack(
        [
            want.md_m,
            want.position_m,
            c[:, 0, 0],
            c[:, 1, 1],
            c[:, 2, 2],
            c[:, 0, 1],
            c[:, 0, 2],
            c[:, 1, 2],
            want.sigma_hla_m,
        ]
    )
    np.testing.assert_allclose(got, expect, rtol=WRITTEN_REL, atol=1e-12)
    assert got[0, 1:4].tolist() == [100.0, -50.0, 12.5]  # the tie-on


def _uncertainty(tmp_path: Path, well: Path, *flags: str) -> np.ndarray:
    out = tmp_path / f"u{len(list(tmp_path.iterdir()))}.csv"
    r = run_cli("uncertainty", well, "--model", "iscwsa-mwd-rev5", *FIELD, "-o", out, *flags)
    assert r.returncode == 0, r.stderr
    return np.array([[float(x) for x in row.values()] for row in _rows(out)])


def test_grid_and_magnetic_azimuths(tmp_path: Path) -> None:
    """Grid azimuths give grid positions and the covariance on the grid (the true one turned by
    the convergence); magnetic ones are made true with the declination."""
    well = _write_well(tmp_path / "w.csv", MD, INC, AZI)
    true = _uncertainty(tmp_path, well)
    grid = _uncertainty(
        tmp_path,
        _write_well(tmp_path / "g.csv", MD, INC, AZI - 2.0),
        "--azi-ref",
        "grid",
        "--convergence",
        "2",
    )
    g = np.radians(2.0)
    R = np.array([[np.cos(g), np.sin(g), 0], [-np.sin(g), np.cos(g), 0], [0, 0, 1]])  # true -> grid

    def cov(a: np.ndarray) -> np.ndarray:
        nn, ee, vv, ne, nv, ev = a[:, 4:10].T
        return np.stack(
            [np.stack([nn, ne, nv], -1), np.stack([ne, ee, ev], -1), np.stack([nv, ev, vv], -1)], -2
        )

    np.testing.assert_allclose(grid[:, 1:4], true[:, 1:4] @ R.T, atol=1e-6)
    np.testing.assert_allclose(cov(grid), R @ cov(true) @ R.T, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(grid[:, 10:], true[:, 10:], rtol=1e-8)  # HLA does not turn
    mag = _uncertainty(
        tmp_path, _write_well(tmp_path / "m.csv", MD, INC, AZI - 3.0), "--azi-ref", "magnetic"
    )
    np.testing.assert_allclose(mag, true, rtol=1e-8, atol=1e-9)


@pytest.fixture(scope="module")
def run_files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short simulated run: its stations surveyed (`survey`, which keeps md_m) and replayed
    (the tracker's columns; md_m added from the truth, as a depth feed would give it), and a
    calibration of a stand with its coefficient covariance."""
    d = tmp_path_factory.mktemp("run")
    for args in (
        (
            "simulate",
            "-o",
            d,
            "--stations",
            "12",
            "--outputs",
            "stations,truth,cal,can-log",
            "--quiet",
        ),
        ("simulate", "--kind", "stand", "-o", d / "lab", "--quiet"),
        ("calibrate", d / "lab" / "bench.csv", "--params", "12", *SITE, "-o", d / "cal.json"),
        (
            "survey",
            d / "stations.csv",
            "--cal",
            d / "cal_true.json",
            *SITE,
            "-o",
            d / "surveys.csv",
        ),
        (
            "replay",
            d / "run.log",
            "--cal",
            d / "cal_true.json",
            *SITE,
            "--surveys",
            d / "replay.csv",
            "--quiet",
        ),
    ):
        r = run_cli(*args)
        assert r.returncode == 0, r.stderr
    rows, md = _rows(d / "replay.csv"), [r["md_m"] for r in _rows(d / "stations.csv")]
    with open(d / "replay_md.csv", "w", newline="") as f:
        # the log has no depth feed: its estimated md_m replaced by the simulator's stations'
        w = csv.DictWriter(f, fieldnames=list(dict.fromkeys(["md_m", *rows[0]])))
        w.writeheader()
        for m, row in zip(md, rows, strict=True):
            w.writerow({**row, "md_m": m})
    return d


def _end_sigmas(path: Path) -> np.ndarray:
    last = _rows(path)[-1]
    return np.array([float(last[c]) for c in ("sigma_h_m", "sigma_l_m", "sigma_a_m")])


def test_a_survey_csv_of_ours_and_the_tools_own_model(run_files: Path) -> None:
    d = run_files
    out = {}
    for name, well, extra in (
        ("generic", "replay_md.csv", ()),
        ("tracked", "replay_md.csv", ()),
        ("calibrated", "surveys.csv", ("--cal", d / "cal.json")),
    ):
        model = "iscwsa-mwd-rev5" if name == "generic" else "tool"
        r = run_cli(
            "uncertainty", d / well, "--model", model, *SITE, *extra, "-o", d / f"{name}.csv"
        )
        assert r.returncode == 0, r.stderr
        out[name] = _end_sigmas(d / f"{name}.csv")
    # the survey CSV's azimuths are magnetic: azi_true_deg is read (true north by default)
    rows = _rows(d / "surveys.csv")
    md = [float(r["md_m"]) for r in rows]
    path = minimum_curvature(
        md, [float(r["inc_deg"]) for r in rows], [float(r["azi_true_deg"]) for r in rows]
    )
    last = _rows(d / "calibrated.csv")[-1]
    assert float(last["n_m"]) == pytest.approx(path.north_m[-1], abs=1e-6)
    assert float(last["e_m"]) == pytest.approx(path.east_m[-1], abs=1e-6)
    # this tool is known better than a typical one: smaller, never larger, across the hole
    for name in ("tracked", "calibrated"):
        assert np.all(out[name][:2] < out["generic"][:2])
        assert out[name][2] == pytest.approx(out["generic"][2], rel=0.05)  # depth terms stay


def test_the_tools_model_needs_its_errors(run_files: Path, tmp_path: Path) -> None:
    d = run_files
    r = run_cli("uncertainty", d / "surveys.csv", "--model", "tool", *SITE)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"pipeline uncertainty: error: {d / 'surveys.csv'}: --model tool needs the drift "
        "tracker's sigmas in the survey CSV (pipeline replay writes them) or --cal CAL.json "
        "with its coefficient covariance"
    ]
    r = run_cli(
        "uncertainty", d / "surveys.csv", "--model", "tool", "--cal", d / "cal_true.json", *SITE
    )
    assert r.returncode == 2
    assert "carries no coefficient covariance" in r.stderr
    plain = _write_well(tmp_path / "plain.csv", MD, INC, AZI)
    r = run_cli("uncertainty", plain, "--model", "tool", *FIELD)
    assert r.returncode == 2
    assert "--model tool needs a survey CSV with gtf_deg, gl_g, hl_nt, dip_deg" in r.stderr


@pytest.mark.parametrize(
    ("rows", "line", "message"),
    [
        (
            [("0", "0", "0"), ("30", "1", "10"), ("30", "2", "10")],
            4,
            "md_m 30 does not increase (the row before has 30)",
        ),
        ([("0", "0", "0"), ("30", "181", "10")], 3, "inc_deg 181 is outside 0-180"),
        ([("0", "0", "0"), ("30", "nan", "10")], 3, "inc_deg is nan"),
        ([("0", "0", "0"), ("30", "5", "")], 3, "azi_deg is empty"),
        ([("0", "0", "0"), ("x", "5", "10")], 3, "md_m 'x' is not a number"),
    ],
)
def test_bad_well_files_are_one_line_naming_file_and_row(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    rows: list[tuple[str, ...]],
    line: int,
    message: str,
) -> None:
    path = tmp_path / "bad.csv"
    path.write_text("md_m,inc_deg,azi_deg\n" + "".join(",".join(r) + "\n" for r in rows))
    code, out, err = _main(capsys, "uncertainty", path, "--model", "iscwsa-mwd-rev5", *FIELD)
    assert code == 2
    assert out == ""
    assert err.splitlines() == [f"pipeline uncertainty: error: {path}:{line}: {message}"]


def test_a_vertical_station_may_leave_its_azimuth_empty(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "v.csv"
    path.write_text("md_m,inc_deg,azi_deg\n0,0,\n30,0,\n60,3,45\n")
    code, _, err = _main(
        capsys, "uncertainty", path, "--model", "iscwsa-mwd-rev4", *FIELD, "-o", tmp_path / "o.csv"
    )
    assert code == 0, err


def test_missing_columns_and_references(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "c.csv"
    path.write_text("md_m,inc_deg\n0,0\n30,1\n")
    code, _, err = _main(capsys, "uncertainty", path, "--model", "iscwsa-mwd-rev5", *FIELD)
    assert code == 2
    assert err.splitlines() == [
        f"pipeline uncertainty: error: {path}:1: missing column azi_deg "
        "(a well file has md_m, inc_deg, azi_deg)"
    ]
    well = _write_well(tmp_path / "w.csv", MD, INC, AZI)
    code, _, err = _main(capsys, "uncertainty", well, "--model", "iscwsa-mwd-rev5")
    assert code == 2
    assert "the error models need the field and dip" in err


def _clearance(tmp_path: Path, *args: str | Path) -> tuple[int, list[dict[str, str]], str]:
    out = tmp_path / "c.csv"
    r = run_cli("clearance", *args, "--model", "iscwsa-mwd-rev5", *FIELD, "-o", out)
    return r.returncode, _rows(out) if out.exists() and r.returncode != 2 else [], r.stderr


def test_clearance_columns_and_exit_codes(tmp_path: Path) -> None:
    ref = _write_well(tmp_path / "ref.csv", MD, INC, AZI)
    near = _write_well(
        tmp_path / "near.csv",
        MD,
        np.clip((MD - 600.0) / 12.0, 0.0, 60.0),
        np.full(MD.size, 200.0),
        tie=(4.0, 0.0, 0.0),
    )
    far = _write_well(tmp_path / "far.csv", MD, INC, AZI, tie=(800.0, 0.0, 0.0))
    code, rows, err = _clearance(tmp_path, ref, near, far)
    assert code == 1, err  # near is below SF 1 where the wells are close
    assert list(rows[0]) == CLEARANCE_COLUMNS
    assert [r["offset"] for r in rows] == ["near"] * MD.size + ["far"] * MD.size
    assert min(float(r["sf"]) for r in rows if r["offset"] == "near") < 1.0
    code, rows, err = _clearance(tmp_path, ref, far)
    assert code == 0, err
    assert min(float(r["sf"]) for r in rows) >= 1.0
    # --from-md-m: shallower reference stations are not judged; --min-sf moves the line
    code, rows, err = _clearance(tmp_path, ref, near, "--from-md-m", "1500")
    assert {float(r["md_m"]) for r in rows} == set(MD[MD >= 1500.0])
    code2, _, _ = _clearance(tmp_path, ref, near, "--min-sf", "0.01", "--from-md-m", "1500")
    low = min(float(r["sf"]) for r in rows)
    assert code == (1 if low < 1.0 else 0)
    assert code2 == (1 if low < 0.01 else 0)


def test_clearance_refuses_an_offset_wholly_above_the_reference(tmp_path: Path) -> None:
    md = np.arange(0.0, 601.0, 30.0)
    ref = _write_well(
        tmp_path / "deep.csv", md, np.zeros(md.size), np.zeros(md.size), tie=(0.0, 0.0, 1000.0)
    )
    shallow = _write_well(
        tmp_path / "shallow.csv", md, np.zeros(md.size), np.zeros(md.size), tie=(20.0, 0.0, 0.0)
    )
    code, _, err = _clearance(tmp_path, ref, shallow)
    assert code == 2
    assert err.strip().splitlines() == [
        f"pipeline clearance: error: {shallow}:{md.size + 1}: no station below the reference's "
        f"start (TVD 1000.00 m in {ref}); the deepest is at TVD 600.00 m"
    ]
