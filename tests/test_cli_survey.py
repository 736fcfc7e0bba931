"""`pipeline simulate` + `pipeline survey` end to end, scored against the simulator's truth."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from estimators.core.attitude import earth_field_ned, tool_vectors
from estimators.core.survey import azimuth_rad, inclination_rad, wrap_deg
from pipeline.sim import Scenario
from tests.conftest import run_cli

SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")
# normalised error RMS of a correct survey is 1; allow for 48 stations' sampling spread
Z_RMS_RANGE = (0.6, 1.5)


def _read(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def no_drift_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sim")
    r = run_cli("simulate", "-o", out, "--no-drift", "--seed", "3")
    assert r.returncode == 0, r.stderr
    return out


def _errors(folder: Path, cal: str) -> tuple[np.ndarray, np.ndarray, list[dict[str, str]]]:
    r = run_cli(
        "survey",
        folder / "stations.csv",
        "--cal",
        folder / cal,
        *SITE,
        "-o",
        folder / f"surveys_{cal}.csv",
    )
    assert r.returncode == 0, r.stderr
    rows = _read(folder / f"surveys_{cal}.csv")
    truth = json.loads((folder / "truth.json").read_text())["stations"]
    assert [r["station"] for r in rows] == [str(t["station"]) for t in truth]
    inc = np.array([float(r["inc_deg"]) - t["inc_deg"] for r, t in zip(rows, truth, strict=True)])
    azi = wrap_deg(
        np.array([float(r["azi_deg"]) - t["azi_deg"] for r, t in zip(rows, truth, strict=True)])
    )
    return inc, azi, rows


def _noise_floor(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """1-sigma inc and azi error per station from the station-averaged sensor noise, propagated
    through the survey equations by central differences (independent of the survey code path)."""
    truth = json.loads((folder / "truth.json").read_text())
    sc = Scenario.from_mapping(truth["scenario"])
    n = sc.station_s * sc.rate_hz
    sg, sh = sc.noise_accel_g / np.sqrt(n), sc.noise_mag_nt / np.sqrt(n)
    ref = truth["reference"]
    sig_inc, sig_azi = [], []
    for st in truth["stations"]:
        G, H = tool_vectors(
            np.radians([st["inc_deg"]]),
            np.radians([st["azi_deg"]]),
            np.radians([st["gtf_deg"]]),
            1.0,
            earth_field_ned(ref["field_nt"], ref["dip_deg"]),
        )
        x = np.concatenate([G[0], H[0]])
        J = np.zeros((2, 6))
        for j in range(6):
            d = np.zeros(6)
            d[j] = 1e-7 * (1.0 if j < 3 else 1e4)
            hi, lo = x + d, x - d
            f = [
                np.array(
                    [inclination_rad(v[None, :3])[0], azimuth_rad(v[None, :3], v[None, 3:])[0]]
                )
                for v in (hi, lo)
            ]
            J[:, j] = (f[0] - f[1]) / (2 * d[j])
        cov = J @ np.diag([sg**2] * 3 + [sh**2] * 3) @ J.T
        sig_inc.append(np.degrees(np.sqrt(cov[0, 0])))
        sig_azi.append(np.degrees(np.sqrt(cov[1, 1])))
    return np.array(sig_inc), np.array(sig_azi)


def test_true_coefficients_reproduce_attitude_to_the_noise_floor(no_drift_run: Path) -> None:
    inc, azi, rows = _errors(no_drift_run, "cal_true.json")
    s_inc, s_azi = _noise_floor(no_drift_run)
    z_inc, z_azi = np.sqrt(np.mean((inc / s_inc) ** 2)), np.sqrt(np.mean((azi / s_azi) ** 2))
    rms_inc, rms_azi = np.sqrt(np.mean(inc**2)), np.sqrt(np.mean(azi**2))
    print(f"\ninc error RMS {rms_inc:.2e} deg (floor {s_inc.mean():.2e}), z {z_inc:.2f}")
    print(f"azi error RMS {rms_azi:.2e} deg (floor {s_azi.mean():.2e}), z {z_azi:.2f}")
    assert Z_RMS_RANGE[0] < z_inc < Z_RMS_RANGE[1]
    assert Z_RMS_RANGE[0] < z_azi < Z_RMS_RANGE[1]
    assert all(r["qc"] == "pass" for r in rows)


def test_nominal_coefficients_show_sheet_sized_errors(no_drift_run: Path) -> None:
    inc_true, _, _ = _errors(no_drift_run, "cal_true.json")
    inc, azi, rows = _errors(no_drift_run, "cal_nominal.json")
    print(
        f"\nnominal: inc error max {np.abs(inc).max():.3f} deg, azi error max "
        f"{np.abs(azi).max():.3f} deg"
    )
    # sheet budget: 10 mG bias, 5 % SF, 2 mrad alignment, 180 ppm/degC: a few tenths to ~2 deg
    assert 0.05 < np.abs(inc).max() < 2.5
    assert 0.1 < np.abs(azi).max() < 10.0
    assert np.abs(inc).max() > 100 * np.abs(inc_true).max()
    assert any(r["qc"] != "pass" for r in rows)


def test_bad_rows_one_line_each_nonzero_exit_good_rows_kept(
    no_drift_run: Path, tmp_path: Path
) -> None:
    lines = (no_drift_run / "stations.csv").read_text().splitlines()
    lines[3] = lines[3].replace(",", ",x", 1)  # a non-numeric time_s
    lines[5] = ",".join(lines[5].split(",")[:-1])  # a field short
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    out = tmp_path / "s.csv"
    r = run_cli("survey", bad, "--cal", no_drift_run / "cal_true.json", *SITE, "-o", out)
    assert r.returncode == 2
    warnings = [ln for ln in r.stderr.splitlines() if "warning" in ln]
    assert len(warnings) == 2
    assert f"{bad}:4: time_s 'x" in warnings[0]
    assert f"{bad}:6: 9 fields where the header has 10" in warnings[1]
    assert "Traceback" not in r.stderr
    assert len(_read(out)) == len(lines) - 1 - 2


def test_survey_without_magnetometers_or_temperature(tmp_path: Path, no_drift_run: Path) -> None:
    rows = _read(no_drift_run / "stations.csv")
    p = tmp_path / "acc.csv"
    p.write_text("v_a,v_b,v_c\n" + "\n".join(f"{r['v_a']},{r['v_b']},{r['v_c']}" for r in rows))
    r = run_cli("survey", p, "--cal", no_drift_run / "cal_true.json")
    assert r.returncode == 0, r.stderr
    assert "no v_x, v_y, v_z" in r.stderr
    assert "no temp_c column" in r.stderr
    out = list(csv.DictReader(r.stdout.splitlines()))
    assert out[0]["azi_deg"] == ""
    assert float(out[0]["inc_deg"]) > 0


def test_the_rows_own_depth_is_labelled_input(tmp_path: Path, no_drift_run: Path) -> None:
    """cli.md: md_m and md_source in every survey row; a depth the rows give is ``input``, and
    rows without a depth column have neither (never a made-up depth)."""
    rows = _read(no_drift_run / "stations.csv")[:2]
    volts = [f"{r['v_a']},{r['v_b']},{r['v_c']}" for r in rows]
    with_md = tmp_path / "md.csv"
    with_md.write_text(
        "md_m,v_a,v_b,v_c\n"
        + "\n".join(f"{md},{v}" for md, v in zip(("1500.5", "1530"), volts, strict=True))
    )
    without = tmp_path / "no-md.csv"
    without.write_text("v_a,v_b,v_c\n" + "\n".join(volts))
    got = []
    for p in (with_md, without):
        r = run_cli("survey", p, "--cal", no_drift_run / "cal_true.json")
        assert r.returncode == 0, r.stderr
        got += [(o["md_m"], o["md_source"]) for o in csv.DictReader(r.stdout.splitlines())]
    assert got == [("1500.50", "input"), ("1530.00", "input"), ("", ""), ("", "")]


def test_stand_simulation_writes_a_bench_file(tmp_path: Path) -> None:
    r = run_cli("simulate", "--kind", "stand", "-o", tmp_path, "--rolls", "4", "--temps", "30")
    assert r.returncode == 0, r.stderr
    rows = _read(tmp_path / "bench.csv")
    assert len(rows) == 16
    assert {"tilt_deg", "toolface_deg", "azimuth_deg", "temp_c", "v_a", "v_z", "g_ref"} <= set(
        rows[0]
    )
