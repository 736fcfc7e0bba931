"""`pipeline calibrate` and `pipeline qc` end to end, as a calibration lab would run them.

The main paths run as a user's script would (a fresh interpreter each); the error paths call
``pipeline.cli.main`` in this process, which is the same code without the start-up time.
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.commands.qc import POSITIONS_SHOWN
from pipeline.files.bench_csv import ROW_LINES_LIMIT
from pipeline.files.calibration_file import load_calibration
from tests.conftest import run_cli
from tests.terminal import CLEAR, run_on_terminal
from tests.test_stand_free import ZERO_COUNTS, xsens_volts

SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")  # the simulator's lab
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def lab(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A stand run, a 30-parameter calibration of it with figures, and two roll tests."""
    d = tmp_path_factory.mktemp("lab")
    r = run_cli("simulate", "--kind", "stand", "-o", d / "stand", "--quiet")
    assert r.returncode == 0, r.stderr
    for name, extra in (("roll", ()), ("roll_shifted", ("--offset", "B_A=0.005"))):
        r = run_cli(
            "simulate", "--kind", "stand", "-o", d / name, "--tilts", "45", "--temps", "30",
            "--noise-seed", "7", "--quiet", *extra,
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
    r = run_cli(
        "calibrate", d / "stand" / "bench.csv", "--params", "30", "-o", d / "cal.json",
        "--plot", d / "plots", *SITE,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    (d / "calibrate.stdout").write_text(r.stdout)
    return d


def _main(capsys: pytest.CaptureFixture[str], *args: object) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _write(path: Path, rows: list[dict[str, str]], drop: tuple[str, ...] = ()) -> Path:
    names = [n for n in rows[0] if n not in drop]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=names, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return path


def test_calibration_file_holds_the_fit_and_its_statistics(lab: Path) -> None:
    cal = load_calibration(lab / "cal.json")
    truth = load_calibration(lab / "stand" / "cal_true.json")
    assert cal.accel is not None
    assert cal.mag is not None
    assert cal.T_C == 30.0
    fit = cal.extra["fit"]
    for kind in ("accel", "mag"):
        f = fit[kind]
        assert f["converged"]
        assert f["iterations"] <= 10
        assert f["rank"] == "30 of 30"
        assert f["undetermined"] is None
        assert f["outliers"] == []
        assert f["condition_number"] > 1
        assert set(f["weights"]) == (
            {"g", "tilt", "toolface"} if kind == "accel" else {"field", "dip", "azimuth"}
        )
        assert all(w["sigma"] > 0 and w["from"] for w in f["weights"].values())
        cov = np.array(f["covariance"]["matrix"])
        assert cov.shape == (30, 30)
        assert np.allclose(cov, cov.T)
        sd = f["std_errors"]
        assert np.allclose(np.sqrt(np.diag(cov)), [sd[n] for n in f["covariance"]["names"]])
        got = (cal.accel if kind == "accel" else cal.mag).as_dict()
        want = (truth.accel if kind == "accel" else truth.mag).as_dict()  # type: ignore[union-attr]
        z = [(got[n] - want[n]) / sd[n] for n in sd]
        assert max(abs(v) for v in z) < 3.0
    assert "Gauss-Newton" in fit["accel"]["method"]
    assert "eq (22)" in fit["accel"]["method"]
    assert cal.extra["bench"]["rows_used"] == 288
    assert len(cal.extra["bench"]["sha256"]) == 64
    out = (lab / "calibrate.stdout").read_text()
    assert "converged in" in out
    assert "weights: sigma of g 4e-05 g^2" in out


def test_figures_like_the_papers(lab: Path) -> None:
    names = {p.name for p in (lab / "plots").iterdir()}
    expected = {
        "accel_gl_error.png",
        "accel_tilt_error.png",
        "accel_gl_error_vs_temperature.png",
        "accel_tilt_error_vs_temperature.png",
        "mag_hl_error.png",
        "mag_dip_error.png",
        "mag_azimuth_error.png",
    }
    assert expected <= names
    for n in expected:
        data = (lab / "plots" / n).read_bytes()
        assert data.startswith(PNG)
        assert len(data) > 10_000


def test_qc_passes_the_calibrated_tool(lab: Path) -> None:
    r = run_cli("qc", lab / "roll" / "bench.csv", "--cal", lab / "cal.json", *SITE)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "QC: PASS" in r.stdout
    assert (
        len([ln for ln in r.stdout.splitlines() if ln.strip().startswith(tuple("0123456789"))])
        >= 12
    )


def test_qc_fails_after_a_5_mG_bias_shift_naming_the_criteria(
    lab: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    r = run_cli(
        "qc", lab / "roll_shifted" / "bench.csv", "--cal", lab / "cal.json", *SITE, "--json"
    )
    assert r.returncode == 1, r.stderr
    out = json.loads(r.stdout)
    print(
        f"\nfailed: {out['failed']}; "
        + ", ".join(
            f"{c['name']} {c['value']:.4g}" for c in out["criteria"] if c["value"] is not None
        )
    )
    assert not out["passed"]
    assert {"inc_spread", "gl_spread"} <= set(out["failed"])
    assert len(out["positions"]) == 12
    code, out_text, _ = _main(
        capsys, "qc", lab / "roll_shifted" / "bench.csv", "--cal", lab / "cal.json", *SITE
    )
    assert code == 1
    assert "QC: FAIL (inc_spread, gl_spread" in out_text


def test_qc_bad_input_is_exit_2_with_the_line(
    lab: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rows = _rows(lab / "roll" / "bench.csv")
    a = _write(tmp_path / "a.csv", rows, drop=("tilt_deg",))
    code, _, err = _main(capsys, "qc", a, "--cal", lab / "cal.json")
    assert code == 2
    assert f"pipeline qc: error: {a}:1: missing column tilt_deg" in err
    rows[3]["v_b"] = "nan"
    b = _write(tmp_path / "b.csv", rows)
    code, _, err = _main(capsys, "qc", b, "--cal", lab / "cal.json", *SITE)
    assert code == 2
    assert f"{b}:5: v_b is nan" in err


def test_a_misread_tilt_is_reported_and_leaving_it_out_offered(
    lab: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rows = _rows(lab / "stand" / "bench.csv")
    rows[100]["tilt_deg"] = str(float(rows[100]["tilt_deg"]) + 10.0)
    bad = _write(tmp_path / "bad.csv", rows)
    r = run_cli("calibrate", bad, "--params", "30", "-o", tmp_path / "c.json", *SITE, "--quiet")
    assert r.returncode == 0, r.stderr
    warning = [ln for ln in r.stderr.splitlines() if "tilt residual" in ln]
    assert len(warning) == 1
    assert "station 101 (line 102): tilt residual -10" in warning[0]
    assert "--exclude 101 or --drop-outliers" in warning[0]
    stats = json.loads((tmp_path / "c.json").read_text())["fit"]["accel"]["outliers"]
    assert [(o["station"], o["residual"], o["left_out"]) for o in stats] == [("101", "tilt", False)]
    assert stats[0]["value"] == pytest.approx(-10.0, abs=0.01)
    assert stats[0]["unit"] == "deg"
    code, _, err = _main(
        capsys, "calibrate", bad, "--params", "30", "-o", tmp_path / "d.json", *SITE, "--quiet",
        "--drop-outliers",
    )  # fmt: skip
    assert code == 0, err
    assert "left out (--drop-outliers)" in err
    dropped = load_calibration(tmp_path / "d.json")
    clean = load_calibration(lab / "cal.json")
    assert dropped.extra["fit"]["accel"]["outliers"][0]["left_out"] is True
    assert dropped.extra["fit"]["accel"]["positions"] == 287
    assert dropped.accel is not None
    assert clean.accel is not None
    sd = clean.extra["fit"]["accel"]["std_errors"]
    a, b = dropped.accel.as_dict(), clean.accel.as_dict()
    assert max(abs(a[n] - b[n]) / sd[n] for n in sd) < 1.0


def test_bad_rows_missing_columns_and_thin_data(
    lab: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rows = _rows(lab / "stand" / "bench.csv")
    rows[10]["v_b"] = "NaN"
    n = _write(tmp_path / "n.csv", rows)
    code, _, err = _main(
        capsys, "calibrate", n, "--params", "12", "--sensors", "accel", "-o", tmp_path / "n.json",
        "--quiet",
    )  # fmt: skip
    assert code == 2
    assert f"{n}:12: v_b is NaN (row left out)" in err
    left = load_calibration(tmp_path / "n.json").extra["bench"]["rows_left_out"]
    assert left == [{"line": 12, "problem": "v_b is NaN (row left out)"}]
    m = _write(tmp_path / "m.csv", rows, drop=("v_c",))
    code, _, err = _main(capsys, "calibrate", m, "--params", "12", "-o", tmp_path / "m.json")
    assert code == 2
    assert err.strip() == (
        f"pipeline calibrate: error: {m}:1: missing column v_c (header has "
        + ", ".join(k for k in rows[0] if k != "v_c")
        + ")"
    )
    assert not (tmp_path / "m.json").exists()
    t = _write(tmp_path / "t.csv", rows, drop=("temp_c",))
    code, _, err = _main(capsys, "calibrate", t, "--params", "30", "-o", tmp_path / "t.json")
    assert code == 2
    assert "missing column temp_c" in err
    few = _write(tmp_path / "few.csv", rows[:4])
    code, _, err = _main(capsys, "calibrate", few, "--params", "12", "-o", tmp_path / "few.json")
    assert code == 1
    assert "4 usable stand positions" in err
    assert "at least 6 positions" in err
    code, _, err = _main(
        capsys, "calibrate", lab / "stand" / "bench.csv", "--params", "12", "--sensors", "both",
        "-o", tmp_path / "x.json",
    )  # fmt: skip
    assert code == 2
    assert "needs the field and dip" in err


def test_no_stand_on_the_xsens_series(
    public_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    t, v = xsens_volts(public_data)
    raw = tmp_path / "xsens_volts.txt"
    np.savetxt(raw, np.column_stack([t, v]), fmt="%.10g", header="t_s v_a v_b v_c", comments="")
    r = run_cli(
        "calibrate", raw, "--no-stand", "--params", "12", "--ref-gravity", "1.0011003",
        "-o", tmp_path / "x.json",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    cal = load_calibration(tmp_path / "x.json")
    stats = cal.extra["fit"]["accel"]
    assert 38 <= len(stats["still_intervals"]["intervals"]) <= 40
    assert cal.accel is not None
    sf, b = cal.accel.sf[:, 0], cal.accel.bias[:, 0]
    counts_per_ms2 = sf / (10 / 65536) / 9.80665
    np.testing.assert_allclose(counts_per_ms2, [414.4, 412.1, 414.5], rtol=1e-3)
    np.testing.assert_allclose(ZERO_COUNTS + sf * b / (10 / 65536), [33124, 33275, 32364], atol=3)
    assert "still intervals" in r.stdout
    # a hole in the series is an error naming its line
    lines = raw.read_text().splitlines()
    lines[500] = lines[500].replace(lines[500].split()[2], "nan", 1)
    raw.write_text("\n".join(lines) + "\n")
    code, _, err = _main(
        capsys, "calibrate", raw, "--no-stand", "--params", "12", "-o", tmp_path / "y.json"
    )
    assert code == 2
    assert f"{raw}:501: nan is not a finite number" in err


def _no_traceback_or_numpy_warning(stderr: str) -> None:
    assert "Traceback" not in stderr
    assert "Warning" not in stderr  # numpy's RuntimeWarning lines


def test_implausible_rows_are_named_by_line_and_left_out_and_the_fit_goes_on(
    lab: Path, tmp_path: Path
) -> None:
    """Issue 12 item 9: one ``v_a = 1e300`` row crashed calibrate (cho_factor's ValueError), one
    ``temp_c = -1e9`` row lost the whole 30-parameter calibration; survey and qc printed numpy's
    overflow warnings for them."""
    rows = _rows(lab / "stand" / "bench.csv")
    clean = load_calibration(lab / "cal.json")
    assert clean.accel is not None
    sd = clean.extra["fit"]["accel"]["std_errors"]
    for column, value, unit, where in (
        ("v_a", "1e300", "V", "the ADC's range (mwd.dbc) -12.5829..12.5829 V"),
        ("v_y", "-6", "V", "the ADC's range (mwd.dbc) -5.24288..5.24287 V"),
        ("temp_c", "-1e9", "degC", "the sensors' operating range -40..175 degC"),
    ):
        bad = [dict(r) for r in rows]
        bad[10][column] = value
        path = _write(tmp_path / f"{column}.csv", bad)
        out = tmp_path / f"{column}.json"
        r = run_cli("calibrate", path, "--params", "30", "-o", out, *SITE, "--quiet")
        _no_traceback_or_numpy_warning(r.stderr)
        problem = f"{column} = {value} {unit} is outside {where} (row left out)"
        assert r.returncode == 2, (
            r.stderr
        )  # bad rows are bad input: the fit is written all the same
        assert f"{path}:12: {problem}" in r.stderr
        cal = load_calibration(out)
        assert cal.extra["bench"]["rows_left_out"] == [{"line": 12, "problem": problem}]
        assert cal.extra["bench"]["rows_used"] == 287
        assert cal.accel is not None
        a, b = cal.accel.as_dict(), clean.accel.as_dict()
        assert max(abs(a[n] - b[n]) / sd[n] for n in sd) < 1.0  # one position of 288 fewer
        for command in (
            ("survey", path, "--cal", lab / "cal.json", *SITE, "-o", tmp_path / "s.csv"),
            ("qc", path, "--cal", lab / "cal.json", *SITE),
        ):
            r = run_cli(*command)
            _no_traceback_or_numpy_warning(r.stderr)
            assert r.returncode == 2, r.stderr
            assert f"{path}:12: {problem}" in r.stderr


def test_many_bad_rows_and_positions_are_summarised_past_a_limit(
    lab: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 12 item 12: ``qc`` printed 100 MB on a large file (a line per row left out and per
    position). Past the limits their ``--help`` gives, one summary line says how many and where."""
    rows = _rows(lab / "stand" / "bench.csv")
    n_bad = ROW_LINES_LIMIT + 15
    bad = [dict(r) for r in rows]
    for r in bad[:n_bad]:
        r["v_a"] = "1e300"
    path = _write(tmp_path / "bad.csv", bad)
    last_bad_line = n_bad + 1  # the header is line 1
    for command in (
        ("calibrate", path, "--params", "30", "-o", tmp_path / "c.json", *SITE, "--quiet"),
        ("survey", path, "--cal", lab / "cal.json", *SITE, "-o", tmp_path / "s.csv"),
        ("qc", path, "--cal", lab / "cal.json", *SITE),
    ):
        code, out, err = _main(capsys, *command)
        assert code == 2, err
        named = [line for line in err.splitlines() if "(row left out)" in line]
        assert len(named) == ROW_LINES_LIMIT
        summary = f"{path}: 15 more rows left out, lines {ROW_LINES_LIMIT + 2} to {last_bad_line}"
        assert summary in err
        if command[0] == "qc":
            table = [ln for ln in out.splitlines() if ln.strip()[:1].isdigit()]
            assert len(table) == POSITIONS_SHOWN
            assert f"... {len(rows) - n_bad - POSITIONS_SHOWN} more positions, not listed" in out
            assert "QC: " in out  # the verdict over every position still follows
    for name in ("calibrate", "survey", "qc"):
        with pytest.raises(SystemExit):
            main([name, "--help"])
        assert f"the first {ROW_LINES_LIMIT}" in " ".join(capsys.readouterr().out.split())


def test_progress_on_a_terminal_and_nothing_in_a_file(lab: Path, tmp_path: Path) -> None:
    bench = lab / "stand" / "bench.csv"
    n = len(_rows(bench))
    on_tty = run_on_terminal(
        "calibrate", bench, "--params", "30", "--sensors", "accel", "-o", tmp_path / "tty.json",
        *SITE,
    )  # fmt: skip
    assert on_tty.code == 0, on_tty.terminal
    drawn = on_tty.drawn
    assert drawn[0].startswith(f"pipeline calibrate: accel fit: iteration 0, rows {n}/{n}")
    assert any(
        re.search(rf"accel fit: iteration [1-9]\d*, E \d\S*, rows {n}/{n}", d) for d in drawn
    )
    assert CLEAR in on_tty.terminal  # the line cleared when the fit is done
    r = run_cli(
        "calibrate", bench, "--params", "30", "--sensors", "accel", "-o", tmp_path / "file.json",
        *SITE,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "iteration" not in r.stderr
    assert "\r" not in r.stderr
    assert on_tty.lines == r.stderr.replace("file.json", "tty.json")  # only the line differs
    quiet = run_on_terminal(
        "calibrate", bench, "--params", "30", "--sensors", "accel", "-o", tmp_path / "quiet.json",
        "--quiet", *SITE,
    )  # fmt: skip
    assert quiet.code == 0, quiet.terminal
    assert quiet.drawn == []  # --quiet: no progress line either
    assert quiet.lines == ""
    tty_cal, file_cal = (load_calibration(tmp_path / f) for f in ("tty.json", "file.json"))
    assert tty_cal.accel is not None
    assert file_cal.accel is not None
    np.testing.assert_array_equal(tty_cal.accel.to_vector(), file_cal.accel.to_vector())
